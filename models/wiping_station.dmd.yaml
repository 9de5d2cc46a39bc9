# The simulated wiping cell (paper Sec. III-A, Fig. 2) as Drake model directives: which
# models the station loads and where each is welded. drake_vic.sim.station loads this file
# and sets the welds of the robot base and of the three surfaces from StationConfig
# (base_position/base_rpy, {table,board,tslot}_top_position/_rpy); the poses written here
# are StationConfig's defaults (a test keeps them so), so the file alone is the default
# cell, e.g. for Drake's model visualizer:
#   ROS_PACKAGE_PATH=models python -m pydrake.visualization.model_visualizer \
#       package://drake_vic_models/wiping_station.dmd.yaml
# Poses: world W (z up, floor at z = 0); each surface's welded frame is the centre of its
# top face, z out of the face. Angles in degrees (Drake's schema), metres.
directives:
- add_model:
    name: ur5e
    file: package://drake_vic_models/ur5e.urdf
- add_model:
    name: wiping_tool
    file: package://drake_vic_models/wiping_tool.sdf
- add_model:
    name: table
    file: package://drake_vic_models/table.sdf
- add_model:
    name: board
    file: package://drake_vic_models/board.sdf
- add_model:
    name: tslot_profile
    file: package://drake_vic_models/tslot_profile.sdf
# ceiling mount: base_link 1.70 m above the floor, z down
- add_weld:
    parent: world
    child: ur5e::base_link
    X_PC:
      translation: [0.0, 0.0, 1.70]
      rotation: !Rpy { deg: [180.0, 0.0, 0.0] }
# the F/T sensor body on the flange (the tool's own weld ft_sensor_weld is the sensor)
- add_weld:
    parent: ur5e::tool0
    child: wiping_tool::ft_sensor
# table top, its straight edge along y at x = 0.65
- add_weld:
    parent: world
    child: table::table_link
    X_PC:
      translation: [0.15, 0.0, 0.75]
      rotation: !Rpy { deg: [0.0, 0.0, 0.0] }
# T-slot profile on the table, along world x
- add_weld:
    parent: world
    child: tslot_profile::tslot_link
    X_PC:
      translation: [0.38, -0.20, 0.84]
      rotation: !Rpy { deg: [0.0, 0.0, 0.0] }
# the board's base on the table: the board itself moves on its three prismatic joints
- add_weld:
    parent: world
    child: board::board_base
    X_PC:
      translation: [0.38, 0.18, 0.768]
      rotation: !Rpy { deg: [0.0, 0.0, 0.0] }
