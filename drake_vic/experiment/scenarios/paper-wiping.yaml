# The full sequence of paper Sec. III-B / Fig. 3: standstill; edge demonstration; autonomous;
# circle on the wooden board; autonomous while the board is moved; tilted motion on the
# T-slot profile; autonomous. Surfaces at the station's default places (StationConfig).
name: paper-wiping
description: "the paper's full experiment: edge, circle on the board (moved), tilted T-slot"
standstill: 3.0
demonstrations:
  - name: edge
    shape: line
    surface: table
    center: [0.47, -0.06]     # 3 cm in from the table edge (x = 0.65 m in the world)
    size: [0.12]
    direction_deg: 90.0       # along the edge (world y)
    period: 4.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 20.0
  - name: circle
    shape: circle
    surface: board
    center: [0.0, -0.05]
    size: [0.05]
    period: 5.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 30.0
  - name: tilted
    shape: tilt
    surface: tslot
    center: [0.0, 0.0]
    size: [0.12]
    direction_deg: 0.0        # along the profile (world x)
    tilt_deg: 15.0
    period: 6.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 25.0
board_moves:
  - after_demonstration: 1    # while the circle runs alone
    start: 8.0
    duration: 3.0
    displacement: [0.03, 0.0, 0.01]
    return_after: 6.0
