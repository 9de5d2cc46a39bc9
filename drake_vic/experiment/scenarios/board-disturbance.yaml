# One phase of the paper's experiment: the robot wipes a circle on the board alone while the
# board is moved (3 cm sideways and 1 cm up, then back).
name: board-disturbance
description: "circle on the board, then the board is moved while the robot runs alone"
standstill: 2.0
demonstrations:
  - name: circle
    shape: circle
    surface: board
    center: [0.0, -0.05]
    size: [0.05]
    period: 5.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 25.0
board_moves:
  - after_demonstration: 0
    start: 8.0
    duration: 3.0
    displacement: [0.03, 0.0, 0.01]
    return_after: 6.0
