# Six tasks taught one after the other into a task library in the run's folder: the library
# the `recall` sweep reads (drake_vic/experiment/sweeps/recall-tasks/, copied from this run).
name: six-tasks
description: "six tasks taught and stored: the recall sweep's library"
tasks: run
standstill: 2.0
demonstrations:
  - {name: edge, shape: line, surface: table, center: [0.47, -0.06], size: [0.12],
     direction_deg: 90.0, period: 4.0, cycles: 6, autonomous_duration: 5.0}
  - {name: circle, shape: circle, surface: board, center: [0.0, -0.05], size: [0.05],
     period: 5.0, cycles: 6, autonomous_duration: 5.0}
  - {name: tilted, shape: tilt, surface: tslot, center: [0.0, 0.0], size: [0.12],
     direction_deg: 0.0, tilt_deg: 15.0, period: 6.0, cycles: 6, autonomous_duration: 5.0}
  - {name: figure8, shape: figure8, surface: table, center: [0.3, -0.06], size: [0.06, 0.03],
     period: 3.5, cycles: 6, autonomous_duration: 5.0}
  - {name: board-line, shape: line, surface: board, center: [0.0, 0.05], size: [0.10],
     direction_deg: 0.0, period: 3.0, cycles: 6, autonomous_duration: 5.0}
  - {name: table-circle, shape: circle, surface: table, center: [0.25, -0.35], size: [0.03],
     period: 4.0, cycles: 6, autonomous_duration: 5.0}
