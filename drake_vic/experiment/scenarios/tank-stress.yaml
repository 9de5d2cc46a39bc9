# The passivity layer at work: a tank that starts 2 mJ above T_min and may bank damping only
# up to 4 mJ above it (T_max), so the pulls, twist and releases of the autonomous robot draw it
# down to T_min, where the tank row of the QP limits what the stiffness draws, and the power
# rows reach rho_p and rho_q. The recomputed tank (drake_vic.experiment.passivity) must never
# go below T_min (tests/experiment/test_tank_stress.py).
name: tank-stress
description: "a nearly empty tank: the robot pulled, twisted and released while running alone"
standstill: 2.0
demonstrations:
  - name: edge
    shape: line
    surface: table
    center: [0.47, -0.06]
    size: [0.12]
    direction_deg: 90.0
    period: 4.0
    cycles: 5
    press_depth: 0.015
    autonomous_duration: 9.5
pushes:  # pulls on the handle of the autonomous robot, released at once (world frame, N, N m)
  - {after_demonstration: 0, start: 1.5, duration: 0.5, wrench: [15.0, 0.0, 0.0, 0.0, 0.0, 0.0]}
  - {after_demonstration: 0, start: 3.5, duration: 0.5, wrench: [0.0, 15.0, 0.0, 0.0, 0.0, 0.0]}
  # a twist of the handle about the vertical, so that the rotational power row is reached by
  # design: with the pulls alone it was reached or not as what was learned changed (-1.40 W;
  # -0.83 W with the default profile's timing tolerance; -0.78 W with its R_am,z 0.1). Before
  # the last pull, while the robot is stiff: that pull presses the sponge against the T-slot
  # profile's side and hands the autonomy back (the 6 cm sponge box of the station reaches
  # the side higher up than the 3 cm one did; twisted after it, at gamma 0: -0.87 W)
  - {after_demonstration: 0, start: 5.5, duration: 0.5, wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 5.0]}
  - {after_demonstration: 0, start: 7.5, duration: 0.5, wrench: [-15.0, -15.0, 0.0, 0.0, 0.0, 0.0]}
controller:
  tank:
    T_min: 0.1
    T_max: 0.104
    initial_energy: 0.102
