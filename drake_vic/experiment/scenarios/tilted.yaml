# One phase of the paper's experiment: a motion along the T-slot profile that tilts the tool.
name: tilted
description: "teach a tilting motion along the T-slot profile, then run it alone"
standstill: 2.0
demonstrations:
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
    autonomous_duration: 20.0
