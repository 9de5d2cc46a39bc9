# One phase of the paper's experiment: a circle on the wooden board.
name: circle
description: "teach a circle on the wooden board, then run it alone"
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
    autonomous_duration: 15.0
