# A person who keeps guiding after the robot has taken over (they do not let go when it is
# autonomous), their timing 12 % slower by the end: the robot runs alone at their latest
# timing once they let go.
name: people-keeps-going
description: "a 4.5 cm circle at ~3.8 s on the board, guided for 11 cycles, +12 % drift, then let go"
standstill: 2.0
demonstrations:
  - name: circle
    shape: circle
    surface: board
    center: [0.0, -0.05]
    size: [0.045]
    period: 3.8
    cycles: 11
    human: {period_jitter: 0.03, amplitude_jitter: 0.03, period_drift: 0.12, seed: 7}
    autonomous_duration: 15.0
