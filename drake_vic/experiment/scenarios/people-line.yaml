# People-like demonstrations (issue 14): a long slow line on the table, taught by a hand
# whose stroke period varies from cycle to cycle, drifts, and that rests at the ends.
name: people-line
description: "a 25 cm line at ~8 s on the table, human-like timing (3 % jitter std, +5 % drift, dwell)"
standstill: 2.0
demonstrations:
  - name: line
    shape: line
    surface: table
    center: [0.2, -0.06]                # between the T-slot profile and the board
    size: [0.25]
    direction_deg: 0.0
    period: 8.0
    cycles: 7
    human: {period_jitter: 0.03, amplitude_jitter: 0.03, period_drift: 0.05, dwell: 0.1, seed: 1,
            release_when_autonomous: true}
    autonomous_duration: 15.0
