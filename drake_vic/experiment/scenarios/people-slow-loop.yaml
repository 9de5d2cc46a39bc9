# People-like demonstrations (issue 14): the shipped slow recording (a 22 x 14 cm loop with
# harmonics and orientation changes about all axes), replayed at 10 s per loop.
name: people-slow-loop
description: "the table-slow-loop recording at ~10 s on the board, human-like timing (3 % jitter std, -5 % drift)"
standstill: 2.0
demonstrations:
  - name: loop
    shape: recorded
    recording: ../recordings/table-slow-loop.csv
    surface: board                      # 31 x 21 cm with the sponge: the board holds it
    center: [0.0, 0.0]
    period: 10.0
    cycles: 7
    human: {period_jitter: 0.03, amplitude_jitter: 0.02, period_drift: -0.05, seed: 5,
            release_when_autonomous: true}
    autonomous_duration: 15.0
