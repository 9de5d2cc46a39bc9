# Issue 14's family, randomized: people-like demonstrations of the six `people-*` kinds
# (line, circle, figure-eight, tilt, the two recordings), each sample drawing a period and
# a size per kind, a human-like timing and a surface friction; the person lets go once
# the robot is autonomous (release_when_autonomous), as in the `people-*` scenarios. The
# six kinds are a grid, so each sample's timing draw is run on all six (paired). Periods
# 2-10 s and sizes 2-25 cm, each kind's ranges chosen so that the hand's mean speed stays
# within ~2.3-25 cm/s (a person wiping; a 3 cm line at 10 s would move below the
# regulator's motion threshold, 2.5 cm/s, where the paper's gamma does not rise by design).
#   drake-vic sweep people --out runs/people
name: people
description: "people-like demonstrations of the six people-* kinds: period, size, timing, friction drawn"
base: people-figure8               # (its size has two entries, a figure-eight's)
profile: default
seed: 14
samples: 4
scenario:
  standstill: 2.0
parameters:
  # the kind of demonstration, placed as in the people-* scenarios but for the circle (3 cm
  # lower) and the figure-eight (10 cm nearer), so that their larger sizes stay on their
  # surfaces (a grid: every sample runs all six); cycles enough that the takeover, not the
  # end of the strokes, ends the demonstration
  - path: demonstrations[0]
    distribution: >-
      grid([
        {name: line, shape: line, surface: table, center: [0.2, -0.06], size: [0.15],
         direction_deg: 0.0, recording: "", cycles: 12.0},
        {name: circle, shape: circle, surface: board, center: [0.0, -0.08], size: [0.05],
         recording: "", cycles: 12.0},
        {name: figure8, shape: figure8, surface: table, center: [0.3, -0.06],
         size: [0.06, 0.03], recording: "", cycles: 12.0},
        {name: tilt, shape: tilt, surface: tslot, center: [0.0, 0.0], size: [0.12],
         tilt_deg: 15.0, recording: "", cycles: 12.0},
        {name: kidney, shape: recorded, surface: board, center: [0.0, 0.0],
         recording: ../recordings/board-kidney.npz, cycles: 12.0},
        {name: loop, shape: recorded, surface: board, center: [0.0, 0.0],
         recording: ../recordings/table-slow-loop.csv, cycles: 12.0}])
  # period [s] and size [m] per kind
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == line",
     distribution: "uniform(3.0, 8.0)"}
  - {path: "demonstrations[0].size[0]", when: "demonstrations[0].name == line",
     distribution: "uniform(0.10, 0.25)"}          # length
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == circle",
     distribution: "uniform(2.5, 6.0)"}
  - {path: "demonstrations[0].size[0]", when: "demonstrations[0].name == circle",
     distribution: "uniform(0.025, 0.08)"}         # radius
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == figure8",
     distribution: "uniform(2.0, 5.0)"}
  - {path: "demonstrations[0].size[0]", when: "demonstrations[0].name == figure8",
     distribution: "uniform(0.04, 0.12)"}          # extent along the path
  - {path: "demonstrations[0].size[1]", when: "demonstrations[0].name == figure8",
     distribution: "uniform(0.02, 0.06)"}          # extent across it
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == tilt",
     distribution: "uniform(3.0, 7.0)"}
  - {path: "demonstrations[0].size[0]", when: "demonstrations[0].name == tilt",
     distribution: "uniform(0.08, 0.14)"}
  - {path: "demonstrations[0].tilt_deg", when: "demonstrations[0].name == tilt",
     distribution: "uniform(5.0, 20.0)"}
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == kidney",
     distribution: "uniform(3.0, 7.0)"}            # its own: 5 s
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == loop",
     distribution: "uniform(7.0, 10.0)"}           # its own: 9 s, ~20 cm
  - path: demonstrations[0].press_depth
    distribution: uniform(0.01, 0.02)              # m below the surface
  # how human-like the hand is (drake_vic.sim.human): the people-* scenarios' 3 % std of
  # period and size from cycle to cycle at most, a drift up to +-10 %, a dwell at the
  # stroke ends up to 15 % of each cycle
  - path: demonstrations[0].human.period_jitter
    distribution: uniform(0.0, 0.03)
  - path: demonstrations[0].human.amplitude_jitter
    distribution: uniform(0.0, 0.03)
  - path: demonstrations[0].human.period_drift
    distribution: uniform(-0.1, 0.1)
  - {path: "demonstrations[0].human.dwell", when: "demonstrations[0].shape != recorded",
     distribution: "uniform(0.0, 0.15)"}  # (a recording has its own speed profile)
  - path: demonstrations[0].human.seed
    distribution: uniform(0, 1000000)
  - path: station.friction
    distribution: uniform(0.15, 0.4)
