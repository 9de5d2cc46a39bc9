# A recording as a UR robot logs it (issue 29): in the robot's base frame, the wiping plane
# tilted 54 deg from horizontal, the quaternion x, y, z, w, a header; 8.32 s per loop of
# 20 x 20 cm, several harmonics, the tool turning about all axes. frame: fit places it on
# the board by its mean plane and tool axis; no hand conversion.
name: robot-logged
description: "a UR robot's log (base frame, 54 deg plane, xyzw) placed on the board by its mean plane, human-like timing (3 % jitter std, +5 % drift)"
standstill: 2.0
demonstrations:
  - name: logged
    shape: recorded
    recording: ../recordings/robot-logged.csv
    frame: fit
    surface: board
    center: [0.0, 0.0]
    period: 0.0
    cycles: 7
    human: {period_jitter: 0.03, amplitude_jitter: 0.02, period_drift: 0.05, seed: 7,
            release_when_autonomous: true}
    autonomous_duration: 20.0
