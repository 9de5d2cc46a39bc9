# A task library of six (recall-tasks/: the edge, the circle on the board, the tilt on the
# T-slot profile, a figure-eight and a small circle on the table, a line on the board, each
# taught and taken over once), then one person who shows a task: a stored one again, at
# +-10 % of its period and up to 1.5-3.5 cm from where it was taught (the edge, which runs
# between the board and the profile, and the figure-eight beside them: 2-3.5 cm along x,
# 3-4 mm across), or one not stored (a smaller circle on the board, a line across the
# table, a figure-eight on the board). Each kind is a grid cell, so every sample shows all
# nine.
#   drake-vic sweep recall --out runs/recall
name: recall
description: "a library of six tasks; a stored task shown again (+-10 % period, moved) or a new one"
base: edge
profile: default
seed: 31
samples: 6
scenario:
  standstill: 2.0
  tasks: recall-tasks              # read only: a sweep never writes a library
parameters:
  - path: demonstrations[0]
    distribution: >-
      grid([
        {name: edge, shape: line, surface: table, center: [0.47, -0.06], size: [0.12],
         direction_deg: 90.0, period: 4.0},
        {name: circle, shape: circle, surface: board, center: [0.0, -0.05], size: [0.05],
         direction_deg: 0.0, period: 5.0},
        {name: tilted, shape: tilt, surface: tslot, center: [0.0, 0.0], size: [0.12],
         direction_deg: 0.0, tilt_deg: 15.0, period: 6.0},
        {name: figure8, shape: figure8, surface: table, center: [0.3, -0.06],
         size: [0.06, 0.03], direction_deg: 0.0, period: 3.5},
        {name: board-line, shape: line, surface: board, center: [0.0, 0.05], size: [0.10],
         direction_deg: 0.0, period: 3.0},
        {name: table-circle, shape: circle, surface: table, center: [0.25, -0.35],
         size: [0.03], direction_deg: 0.0, period: 4.0},
        {name: new-small-circle, shape: circle, surface: board, center: [0.05, 0.0],
         size: [0.03], direction_deg: 0.0, period: 4.0},
        {name: new-cross-line, shape: line, surface: table, center: [-0.15, -0.2], size: [0.14],
         direction_deg: 0.0, period: 4.0},
        {name: new-board-figure8, shape: figure8, surface: board, center: [0.0, 0.0],
         size: [0.08, 0.04], direction_deg: 0.0, period: 4.0}])
  - path: demonstrations[0].cycles
    distribution: "choice([4])"
  - path: demonstrations[0].autonomous_duration
    distribution: "choice([8.0])"
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == edge",
     distribution: "uniform(3.6, 4.4)"}
  - {path: "demonstrations[0].center[0]", when: "demonstrations[0].name == edge",
     distribution: "uniform(0.45, 0.47)"}
  - {path: "demonstrations[0].center[1]", when: "demonstrations[0].name == edge",
     distribution: "uniform(-0.063, -0.060)"}
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == circle",
     distribution: "uniform(4.5, 5.5)"}
  - {path: "demonstrations[0].center[0]", when: "demonstrations[0].name == circle",
     distribution: "uniform(-0.015, 0.015)"}
  - {path: "demonstrations[0].center[1]", when: "demonstrations[0].name == circle",
     distribution: "uniform(-0.065, -0.035)"}
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == tilted",
     distribution: "uniform(5.4, 6.6)"}
  - {path: "demonstrations[0].center[0]", when: "demonstrations[0].name == tilted",
     distribution: "uniform(-0.015, 0.015)"}
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == figure8",
     distribution: "uniform(3.15, 3.85)"}
  - {path: "demonstrations[0].center[0]", when: "demonstrations[0].name == figure8",
     distribution: "uniform(0.295, 0.33)"}
  - {path: "demonstrations[0].center[1]", when: "demonstrations[0].name == figure8",
     distribution: "uniform(-0.064, -0.0615)"}
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == board-line",
     distribution: "uniform(2.7, 3.3)"}
  - {path: "demonstrations[0].center[0]", when: "demonstrations[0].name == board-line",
     distribution: "uniform(-0.015, 0.015)"}
  - {path: "demonstrations[0].center[1]", when: "demonstrations[0].name == board-line",
     distribution: "uniform(0.035, 0.065)"}
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == table-circle",
     distribution: "uniform(3.6, 4.4)"}
  - {path: "demonstrations[0].center[0]", when: "demonstrations[0].name == table-circle",
     distribution: "uniform(0.235, 0.265)"}
  - path: demonstrations[0].human.period_jitter
    distribution: uniform(0.0, 0.02)
  - path: demonstrations[0].human.amplitude_jitter
    distribution: uniform(0.0, 0.02)
  - path: demonstrations[0].human.seed
    distribution: uniform(0, 1000000)
