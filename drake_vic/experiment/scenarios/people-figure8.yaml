# People-like demonstrations (issue 14): a small fast figure-eight on the table; its y
# runs at half the task period (the harmonic that used to win the period selection).
name: people-figure8
description: "a 6 x 3 cm figure-eight at ~2 s on the table, human-like timing (3 % jitter std, +10 % drift)"
standstill: 2.0
demonstrations:
  - name: figure8
    shape: figure8
    surface: table
    center: [0.4, -0.06]
    size: [0.06, 0.03]
    period: 2.0
    cycles: 12
    human: {period_jitter: 0.03, amplitude_jitter: 0.02, period_drift: 0.1, seed: 3,
            release_when_autonomous: true}
    autonomous_duration: 15.0
