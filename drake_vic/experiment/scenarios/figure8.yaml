# A figure-eight on the wooden board (not in the paper; shows the operator's fourth shape).
name: figure8
description: "teach a figure-eight on the wooden board, then run it alone"
standstill: 2.0
demonstrations:
  - name: figure8
    shape: figure8
    surface: board
    center: [0.0, 0.0]
    size: [0.06, 0.06]
    period: 6.0
    cycles: 6
    press_depth: 0.015
    autonomous_duration: 15.0
