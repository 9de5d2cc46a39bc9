# A few short runs of the edge scenario, for the tests and a first try of the machinery:
# 2 random draws x a 2-value grid = 4 runs of 2 simulated seconds (standstill and the start
# of the approach: nothing is learnt, the figures of the autonomous phases stay empty).
name: quick
description: "4 runs of 2 s on edge: friction, F/T noise and a period drawn, K_am z on a grid"
base: edge
seed: 1
samples: 2
duration: 2.0
scenario:
  standstill: 1.0
parameters:
  - path: station.friction
    distribution: uniform(0.15, 0.4)
  - path: station.ft_force_noise_std
    distribution: normal(0.1, 0.05)     # clipped to >= 0, what StationConfig allows
  - path: demonstrations[0].period
    distribution: choice([3.5, 4.0, 4.5])
  - path: controller.tank.K_am[2]
    distribution: grid([500.0, 600.0])
