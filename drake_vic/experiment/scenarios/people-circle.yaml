# People-like demonstrations (issue 14): a small quick circle on the board, the period
# jittering by 3 % (std) per cycle and getting 10 % shorter over the demonstration.
name: people-circle
description: "a 3 cm radius circle at ~3 s on the board, human-like timing (3 % jitter std, -10 % drift)"
standstill: 2.0
demonstrations:
  - name: circle
    shape: circle
    surface: board
    center: [0.0, -0.05]
    size: [0.03]
    period: 3.0
    cycles: 9
    human: {period_jitter: 0.03, amplitude_jitter: 0.03, period_drift: -0.1, seed: 2,
            release_when_autonomous: true}
    autonomous_duration: 15.0
