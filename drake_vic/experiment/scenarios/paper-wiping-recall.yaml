# The paper's three tasks taught as in paper-wiping (edge, circle on the board, tilted
# motion on the T-slot profile), each stored in a task library when the robot takes it
# over; then each shown again, in another order and at a slightly different period: the
# robot recognizes it from the library and takes it over sooner than it learned it.
name: paper-wiping-recall
description: "the paper's three tasks taught, stored, then shown again and recalled"
tasks: run                  # a library in the run's folder (drake-vic run --tasks DIR)
standstill: 3.0
demonstrations:
  - name: edge
    shape: line
    surface: table
    center: [0.47, -0.06]
    size: [0.12]
    direction_deg: 90.0
    period: 4.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 15.0
  - name: circle
    shape: circle
    surface: board
    center: [0.0, -0.05]
    size: [0.05]
    period: 5.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 15.0
  - name: tilted
    shape: tilt
    surface: tslot
    center: [0.0, 0.0]
    size: [0.12]
    direction_deg: 0.0
    tilt_deg: 15.0
    period: 6.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 15.0
  # shown again: another order, periods 4-6 % off, the circle 1 cm from where it was taught
  - name: circle-again
    shape: circle
    surface: board
    center: [0.01, -0.05]
    size: [0.05]
    period: 5.3
    cycles: 4
    press_depth: 0.015
    autonomous_duration: 15.0
  - name: edge-again
    shape: line
    surface: table
    center: [0.47, -0.06]
    size: [0.12]
    direction_deg: 90.0
    period: 3.8
    cycles: 4
    press_depth: 0.015
    autonomous_duration: 15.0
  - name: tilted-again
    shape: tilt
    surface: tslot
    center: [0.0, 0.0]
    size: [0.12]
    direction_deg: 0.0
    tilt_deg: 15.0
    period: 6.3
    cycles: 4
    press_depth: 0.015
    autonomous_duration: 15.0
