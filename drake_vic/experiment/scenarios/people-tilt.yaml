# People-like demonstrations (issue 14): a tilting stroke along the T-slot profile, with
# rests at the stroke ends and a jittering, drifting period.
name: people-tilt
description: "a 12 cm line tilting 15 deg at ~5 s on the T-slot, human-like timing (3 % jitter std, +5 % drift, dwell)"
standstill: 2.0
demonstrations:
  - name: tilt
    shape: tilt
    surface: tslot
    center: [0.0, 0.0]
    size: [0.12]
    tilt_deg: 15.0
    period: 5.0
    cycles: 8
    human: {period_jitter: 0.03, amplitude_jitter: 0.03, period_drift: 0.05, dwell: 0.15, seed: 4,
            release_when_autonomous: true}
    autonomous_duration: 15.0
