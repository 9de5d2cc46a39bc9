# Robustness of the tuned controller over what a person and a cell may do: one demonstration
# of a shipped shape at its shipped place, with its period, size and press depth drawn and a
# human-like timing (period and size variability, drift, dwell); the
# surface friction, the sponge, the F/T sensor's noise and bias; a push on the handle and a
# move of the board at random times while the robot runs alone. Each run: 2 s standstill,
# 3 s approach, 5 demonstrated periods (15-30 s), 20 s alone: 40-55 s simulated.
#   drake-vic sweep robustness --out runs/robustness
name: robustness
description: "200 randomized demonstrations, surfaces, sponges, F/T errors and disturbances"
base: edge
profile: default
seed: 15
samples: 200
scenario:
  standstill: 2.0
  demonstrations:
    - {name: demo, cycles: 5, autonomous_duration: 20.0}
  pushes:
    - {after_demonstration: 0, start: 8.0, duration: 0.5, wrench: [0.0, 10.0, 0.0, 0.0, 0.0, 0.0]}
  board_moves:
    - {after_demonstration: 0, start: 6.0, duration: 3.0, displacement: [0.02, 0.0, 0.0],
       return_after: 4.0}
parameters:
  # the demonstration: a shipped shape at its shipped place (edge, circle, figure8, tilted
  # scenarios; the circle 3 cm lower on the board so that radii up to 10 cm stay on it)
  - path: demonstrations[0]
    distribution: >-
      choice([
        {shape: line, surface: table, center: [0.47, -0.06], size: [0.12], direction_deg: 90.0},
        {shape: circle, surface: board, center: [0.0, -0.08], size: [0.05]},
        {shape: figure8, surface: board, center: [0.0, 0.0], size: [0.06, 0.06]},
        {shape: tilt, surface: tslot, center: [0.0, 0.0], size: [0.12], tilt_deg: 15.0}])
  # how human-like the hand is (drake_vic.sim.human): cycle-to-cycle period and size
  # variability up to 5 % std, a drift of the period up to +-10 % over the demonstration,
  # a rest at the stroke ends up to 15 % of each cycle, each run its own draw
  - path: demonstrations[0].human.period_jitter
    distribution: uniform(0.0, 0.05)
  - path: demonstrations[0].human.amplitude_jitter
    distribution: uniform(0.0, 0.05)
  - path: demonstrations[0].human.period_drift
    distribution: uniform(-0.1, 0.1)
  - path: demonstrations[0].human.dwell
    distribution: uniform(0.0, 0.15)
  - path: demonstrations[0].human.seed
    distribution: uniform(0, 1000000)
  - path: demonstrations[0].period
    distribution: uniform(3.0, 6.0)          # s
  - path: demonstrations[0].size[0]
    distribution: uniform(0.04, 0.10)        # m: line length, circle radius, figure8 a
  - path: demonstrations[0].press_depth
    distribution: uniform(0.005, 0.025)      # m below the surface
  # the cell
  - path: station.friction
    distribution: uniform(0.1, 0.5)
  - path: station.sponge_hydroelastic_modulus
    distribution: loguniform(1.5e3, 6.0e3)   # Pa
  # the wrist F/T sensor: noise, and a constant bias (there from the start, so the
  # standstill tare should remove it)
  - path: station.ft_force_noise_std
    distribution: uniform(0.0, 0.5)          # N per axis
  - path: station.ft_torque_noise_std
    distribution: uniform(0.0, 0.02)         # N m per axis
  - path: station.ft_bias[0]
    distribution: normal(0.0, 0.5)           # N
  - path: station.ft_bias[1]
    distribution: normal(0.0, 0.5)
  - path: station.ft_bias[2]
    distribution: normal(0.0, 0.5)
  - path: station.ft_bias[3]
    distribution: normal(0.0, 0.02)          # N m
  - path: station.ft_bias[4]
    distribution: normal(0.0, 0.02)
  - path: station.ft_bias[5]
    distribution: normal(0.0, 0.02)
  # disturbances while the robot runs alone (times in s after the release)
  - path: pushes[0].start
    distribution: uniform(3.0, 15.0)
  - path: pushes[0].wrench[0]
    distribution: uniform(-15.0, 15.0)       # N, world x
  - path: pushes[0].wrench[1]
    distribution: uniform(-15.0, 15.0)       # N, world y
  - path: board_moves[0].start
    distribution: uniform(3.0, 12.0)
  - path: board_moves[0].displacement[0]
    distribution: uniform(-0.03, 0.03)       # m, world
  - path: board_moves[0].displacement[1]
    distribution: uniform(-0.03, 0.03)
  - path: board_moves[0].displacement[2]
    distribution: uniform(0.0, 0.01)
