# People-like demonstrations (issue 14): the shipped board recording (a kidney-shaped
# curve, 10 x 8 cm) at its own 5 s period, with a jittering, drifting period.
name: people-kidney
description: "the board-kidney recording at ~5 s on the board, human-like timing (3 % jitter std, +10 % drift)"
standstill: 2.0
demonstrations:
  - name: kidney
    shape: recorded
    recording: ../recordings/board-kidney.npz
    surface: board
    center: [0.0, 0.0]
    period: 0.0
    cycles: 8
    human: {period_jitter: 0.03, amplitude_jitter: 0.03, period_drift: 0.1, seed: 6,
            release_when_autonomous: true}
    autonomous_duration: 15.0
