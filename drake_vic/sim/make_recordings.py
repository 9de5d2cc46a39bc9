"""Write the shipped recorded motions (``drake_vic/experiment/recordings/``): closed curves of
several harmonics, with the tool's orientation changing about all three axes, in the
recording frame of :mod:`drake_vic.sim.recordings` (x, y in the surface, z out of it).

``python -m drake_vic.sim.make_recordings [--out DIR]`` rewrites them; the files are the
functions below sampled at 100 Hz over one period, the last sample equal to the first.

* ``table-slow-loop.csv``: period 9 s, 22 cm x 14 cm on the table: a loop of three
  harmonics in x and y (so the coordinates run at T, T/2 and T/3), the surface pressed 2 mm
  unevenly, the tool rocking +-8 deg and +-6 deg about x and y and turning +-15 deg about
  the normal;
* ``board-kidney.npz``: period 5 s, 10 cm x 8 cm on the board: a kidney-shaped loop of three
  harmonics, the tool tilting +-10 deg and turning +-20 deg;
* ``robot-logged.csv``: period 8.32 s, 20 x 20 cm, as a UR robot logs a wiping motion: in
  its base frame, on a plane tilted 54 deg (so about 16 cm in base z too), 125 Hz, a header
  ``timestamp,x,y,z,qx,qy,qz,qw`` (the quaternion scalar last, ``qw >= 0``): a scenario
  places it with ``frame: fit`` (:mod:`drake_vic.sim.recording_files`).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from drake_vic.control.pose_math import quat_multiply, rotation_to_quat, rpy_to_rotation
from drake_vic.sim.recordings import save_recording

__all__ = ["RECORDINGS", "ROBOT_LOGS", "board_kidney", "harmonic_motion", "make_all",
           "recordings_dir",
           "robot_logged", "robot_logged_surface", "robot_plane_rotation", "table_slow_loop"]

RATE = 100.0  # Hz, samples per second of the recordings


def recordings_dir() -> Path:
    """The shipped recordings' folder (package data of ``drake_vic.experiment``)."""
    return Path(__file__).resolve().parent.parent / "experiment" / "recordings"


def _sample(period: float, position, rpy,
            rate: float = RATE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``t`` (n,), ``p`` (n, 3), ``q`` (n, 4) of one period at ``rate`` [Hz], from the
    position [m] and the tool's roll-pitch-yaw [rad] (applied to the tool pointing into the
    surface, ``R_x(pi)``) as functions of the phase angle ``theta``."""
    n = int(round(period * rate))
    t = np.arange(n + 1) / rate
    theta = 2.0 * math.pi * t / period
    p = np.array([position(th) for th in theta])
    down = rpy_to_rotation((math.pi, 0.0, 0.0))
    q = []
    for th in theta:
        R = rpy_to_rotation(rpy(th)) @ down
        q.append(rotation_to_quat(R, reference=q[-1] if q else None))
    p[-1], q[-1] = p[0], q[0]  # one period of a closed curve
    return t, p, np.array(q)


def table_slow_loop():
    """Period 9 s, 22 x 14 cm: the slow and large one."""
    def position(th):
        return (0.12 * math.sin(th) + 0.02 * math.sin(3.0 * th + 0.4),
                0.06 * math.sin(2.0 * th + 0.3) + 0.015 * math.cos(3.0 * th),
                0.002 * math.sin(2.0 * th + 1.0))

    def rpy(th):
        return (math.radians(8.0) * math.sin(th + 0.5),
                math.radians(6.0) * math.sin(2.0 * th),
                math.radians(15.0) * math.sin(th) + math.radians(4.0) * math.cos(3.0 * th))

    return _sample(9.0, position, rpy)


def board_kidney():
    """Period 5 s, 10 x 8 cm, on the board."""
    def position(th):
        return (0.05 * math.cos(th) + 0.012 * math.cos(2.0 * th),
                0.035 * math.sin(th) - 0.01 * math.sin(2.0 * th) + 0.006 * math.sin(3.0 * th),
                0.0)

    def rpy(th):
        return (math.radians(10.0) * math.sin(th),
                math.radians(10.0) * math.cos(th + 0.7),
                math.radians(20.0) * math.sin(2.0 * th + 0.2))

    return _sample(5.0, position, rpy)


def harmonic_motion(seed: int, period: float, size: float = 0.1):
    """A recorded-style motion of its own (``seed``): a closed loop of three harmonics in
    each in-plane axis, in-plane extent ~``size`` [m] (the first harmonic's amplitudes
    ``size/2 x [0.5, 1]`` and ``size/2 x [0.3, 0.8]``, the second and third 15-45 % and
    5-20 % of it, random phases), the surface pressed 1-3 mm unevenly (second harmonic),
    the tool rocking 4-12 deg about x and y and turning 5-20 deg about the normal (first
    and second harmonics); ``period`` [s]. Returns ``t, p, q`` as the shipped ones (for the
    offline benchmark of the demonstration phase and the wider family's sweep)."""
    rng = np.random.default_rng(seed)
    half = 0.5 * size
    amp = [rng.uniform(0.5, 1.0) * half, rng.uniform(0.3, 0.8) * half]
    harmonics = []  # per in-plane axis: (amplitude, phase) of harmonics 1, 2, 3
    for a in amp:
        harmonics.append([(a, rng.uniform(0, 2 * math.pi)),
                          (a * rng.uniform(0.15, 0.45), rng.uniform(0, 2 * math.pi)),
                          (a * rng.uniform(0.05, 0.2), rng.uniform(0, 2 * math.pi))])
    press, press_phase = rng.uniform(0.001, 0.003), rng.uniform(0, 2 * math.pi)
    turns = [(math.radians(rng.uniform(4.0, 12.0)), math.radians(rng.uniform(1.0, 5.0))),
             (math.radians(rng.uniform(4.0, 12.0)), math.radians(rng.uniform(1.0, 5.0))),
             (math.radians(rng.uniform(5.0, 20.0)), math.radians(rng.uniform(1.0, 6.0)))]
    turn_phases = rng.uniform(0, 2 * math.pi, size=(3, 2))

    def position(th):
        xy = [sum(a * math.cos(h * th + ph) for h, (a, ph) in enumerate(axis, start=1))
              for axis in harmonics]
        return (xy[0], xy[1], press * math.sin(2.0 * th + press_phase))

    def rpy(th):
        return tuple(a1 * math.sin(th + f[0]) + a2 * math.sin(2.0 * th + f[1])
                     for (a1, a2), f in zip(turns, turn_phases))

    return _sample(period, position, rpy)


# the robot-logged motion: the base frame B's pose of its plane (S, z out of the surface):
# tilted ROBOT_TILT_DEG from horizontal about the horizontal axis at ROBOT_TILT_AXIS_DEG
# from base x, its origin at ROBOT_ORIGIN_M; logged at ROBOT_RATE from ROBOT_CLOCK_S
ROBOT_TILT_DEG = 54.0
ROBOT_TILT_AXIS_DEG = 30.0
ROBOT_ORIGIN_M = (0.42, -0.18, 0.35)
ROBOT_RATE = 125.0  # Hz, a UR controller's RTDE rate
ROBOT_CLOCK_S = 1523.208  # s, the robot's clock at the first sample


def robot_plane_rotation() -> np.ndarray:
    """``R_BS``: the turn by ROBOT_TILT_DEG about the base's horizontal axis
    ``(cos a, sin a, 0)``, ``a`` = ROBOT_TILT_AXIS_DEG (Rodrigues' formula)."""
    a, b = math.radians(ROBOT_TILT_AXIS_DEG), math.radians(ROBOT_TILT_DEG)
    u = np.array([math.cos(a), math.sin(a), 0.0])
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(b) * K + (1.0 - math.cos(b)) * (K @ K)


def robot_logged_surface():
    """The robot-logged motion in its plane's frame ``S``: period 8.32 s, 20 x 20 cm of
    three harmonics in x and y, pressed +-5 mm unevenly at the 5th and 6th (so its
    least-squares plane is ``S``'s xy exactly), the tool rocking +-12 and +-9 deg about x
    and y and turning +-30 deg about the normal; :data:`ROBOT_RATE` samples per second."""
    def position(th):
        return (0.085 * math.sin(th) + 0.018 * math.sin(2.0 * th + 0.5)
                + 0.008 * math.sin(3.0 * th + 1.1),
                0.08 * math.sin(th + 1.3) + 0.02 * math.sin(2.0 * th)
                + 0.007 * math.cos(3.0 * th),
                0.003 * math.sin(5.0 * th + 0.2) + 0.002 * math.cos(6.0 * th))

    def rpy(th):
        return (math.radians(12.0) * math.sin(th + 0.4),
                math.radians(9.0) * math.sin(2.0 * th + 1.0),
                math.radians(24.0) * math.sin(th) + math.radians(6.0) * math.cos(3.0 * th))

    return _sample(8.32, position, rpy, rate=ROBOT_RATE)


def robot_logged():
    """:func:`robot_logged_surface` as the robot logs it: in its base frame
    (``p_B = ROBOT_ORIGIN_M + R_BS p_S``, ``R_BT = R_BS R_ST``), its clock from
    ROBOT_CLOCK_S, each quaternion's sign with ``qw >= 0`` (as many loggers write it)."""
    t, p, q = robot_logged_surface()
    R_BS = robot_plane_rotation()
    p_B = np.asarray(ROBOT_ORIGIN_M) + p @ R_BS.T
    q_BS = rotation_to_quat(R_BS)
    q_B = np.array([quat_multiply(q_BS, qi) for qi in q])
    q_B[q_B[:, 0] < 0.0] *= -1.0
    return ROBOT_CLOCK_S + t, p_B, q_B


def save_robot_log(path: Path, t, p, q, comment: str = "") -> Path:
    """Write timed poses as a robot's log: a header ``timestamp, x, y, z, qx, qy, qz, qw``
    (the quaternion scalar last), positions to the micrometre."""
    lines = [f"# {ln}" for ln in comment.splitlines()]
    lines.append("timestamp,x,y,z,qx,qy,qz,qw")
    for ti, pi, qi in zip(t, p, q):
        lines.append(f"{ti:.3f},{pi[0]:.6f},{pi[1]:.6f},{pi[2]:.6f},"
                     f"{qi[1]:.7f},{qi[2]:.7f},{qi[3]:.7f},{qi[0]:.7f}")
    path.write_text("\n".join(lines) + "\n")
    return path


RECORDINGS = {
    "table-slow-loop.csv": (table_slow_loop, "a slow, large loop on the table: period 9 s"),
    "board-kidney.npz": (board_kidney, "a kidney-shaped loop on the board: period 5 s"),
    "robot-logged.csv": (robot_logged, "a motion as a UR robot logs it: period 8.32 s"),
}
ROBOT_LOGS = ("robot-logged.csv",)  # written as a robot's log, placed with frame: fit


def make_all(out: Path | None = None) -> list[Path]:
    """Write every recording of :data:`RECORDINGS` into ``out`` (default: the shipped
    folder)."""
    out = Path(out) if out is not None else recordings_dir()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (make, what) in RECORDINGS.items():
        t, p, q = make()
        if name in ROBOT_LOGS:
            comment = (f"{what}\nwritten by python -m drake_vic.sim.make_recordings\n"
                       f"frame: the robot's base [m], on a plane tilted {ROBOT_TILT_DEG:g} deg;"
                       " TCP quaternion x, y, z, w")
            written.append(save_robot_log(out / name, t, p, q, comment=comment))
            continue
        comment = (f"{what}\nwritten by python -m drake_vic.sim.make_recordings\n"
                   "frame: x, y in the surface, z out of it [m]; TCP quaternion w, x, y, z")
        written.append(save_recording(out / name, t, p, q, comment=comment))
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="output folder")
    args = parser.parse_args(argv)
    for path in make_all(args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
