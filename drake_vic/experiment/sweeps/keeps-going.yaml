# People who keep going after the robot has taken over: each guides for all of their 5-12
# cycles (they do not let go when the robot is autonomous), their period drifting up to
# +-12 % over the demonstration, then lets go; the robot should run alone at their latest
# timing. Four shipped shapes at the people-* places, a grid (every sample runs all four).
#   drake-vic sweep keeps-going --out runs/keeps-going
name: keeps-going
description: "people who keep guiding after the takeover: 5-12 cycles, drift up to +-12 %, then let go"
base: people-figure8               # (its size has two entries, a figure-eight's)
profile: default
seed: 30
samples: 6
scenario:
  standstill: 2.0
parameters:
  - path: demonstrations[0]
    distribution: >-
      grid([
        {name: line, shape: line, surface: table, center: [0.2, -0.06], size: [0.15],
         direction_deg: 0.0, recording: ""},
        {name: circle, shape: circle, surface: board, center: [0.0, -0.08], size: [0.05],
         recording: ""},
        {name: figure8, shape: figure8, surface: table, center: [0.3, -0.06],
         size: [0.06, 0.03], recording: ""},
        {name: tilt, shape: tilt, surface: tslot, center: [0.0, 0.0], size: [0.12],
         tilt_deg: 15.0, recording: ""}])
  - path: demonstrations[0].cycles
    distribution: "choice([5, 6, 7, 8, 9, 10, 11, 12])"
  - path: demonstrations[0].autonomous_duration
    distribution: "uniform(12.0, 15.0)"          # s alone after the release
  - path: demonstrations[0].human.release_when_autonomous
    distribution: "choice([false])"             # they keep going
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == line",
     distribution: "uniform(3.0, 6.0)"}
  - {path: "demonstrations[0].size[0]", when: "demonstrations[0].name == line",
     distribution: "uniform(0.10, 0.20)"}          # length
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == circle",
     distribution: "uniform(2.5, 5.0)"}
  - {path: "demonstrations[0].size[0]", when: "demonstrations[0].name == circle",
     distribution: "uniform(0.03, 0.06)"}          # radius
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == figure8",
     distribution: "uniform(2.5, 5.0)"}
  - {path: "demonstrations[0].size[0]", when: "demonstrations[0].name == figure8",
     distribution: "uniform(0.05, 0.10)"}          # extent along the path
  - {path: "demonstrations[0].size[1]", when: "demonstrations[0].name == figure8",
     distribution: "uniform(0.03, 0.05)"}          # extent across it
  - {path: "demonstrations[0].period", when: "demonstrations[0].name == tilt",
     distribution: "uniform(3.0, 6.0)"}
  - path: demonstrations[0].press_depth
    distribution: uniform(0.01, 0.02)              # m below the surface
  - path: demonstrations[0].human.period_jitter
    distribution: uniform(0.0, 0.03)
  - path: demonstrations[0].human.amplitude_jitter
    distribution: uniform(0.0, 0.03)
  - path: demonstrations[0].human.period_drift
    distribution: uniform(-0.12, 0.12)
  - path: demonstrations[0].human.dwell
    distribution: uniform(0.0, 0.1)
  - path: demonstrations[0].human.seed
    distribution: uniform(0, 1000000)
  - path: station.friction
    distribution: uniform(0.15, 0.4)
