# One phase of the paper's experiment: a line back and forth along the table edge.
name: edge
description: "teach a line along the table edge, then run it alone"
standstill: 2.0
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
