<?xml version="1.0"?>
<!-- models/ as the package drake_vic_models: Drake resolves package://drake_vic_models/...
     URIs (models/wiping_station.dmd.yaml) to this folder once the file is added to a
     parser's PackageMap (drake_vic.paths.add_models_package), or through ROS_PACKAGE_PATH. -->
<package format="2">
  <name>drake_vic_models</name>
  <version>0.1.0</version>
  <description>The simulated wiping cell of drake_vic: a UR5e, the wiping tool with its F/T sensor, a table, a wooden board and a T-slot profile.</description>
  <license>BSD-3-Clause</license>
</package>
