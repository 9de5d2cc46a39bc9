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
  harmonics, the tool tilting +-10 deg and turning +-20 deg.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from drake_vic.control.pose_math import rotation_to_quat, rpy_to_rotation
from drake_vic.sim.recordings import save_recording

__all__ = ["RECORDINGS", "board_kidney", "make_all", "recordings_dir", "table_slow_loop"]

RATE = 100.0  # Hz, samples per second of the recordings


def recordings_dir() -> Path:
    """The shipped recordings' folder (package data of ``drake_vic.experiment``)."""
    return Path(__file__).resolve().parent.parent / "experiment" / "recordings"


def _sample(period: float, position, rpy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``t`` (n,), ``p`` (n, 3), ``q`` (n, 4) of one period at :data:`RATE`, from the
    position [m] and the tool's roll-pitch-yaw [rad] (applied to the tool pointing into the
    surface, ``R_x(pi)``) as functions of the phase angle ``theta``."""
    n = int(round(period * RATE))
    t = np.arange(n + 1) / RATE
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


RECORDINGS = {
    "table-slow-loop.csv": (table_slow_loop, "a slow, large loop on the table: period 9 s"),
    "board-kidney.npz": (board_kidney, "a kidney-shaped loop on the board: period 5 s"),
}


def make_all(out: Path | None = None) -> list[Path]:
    """Write every recording of :data:`RECORDINGS` into ``out`` (default: the shipped
    folder)."""
    out = Path(out) if out is not None else recordings_dir()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (make, what) in RECORDINGS.items():
        t, p, q = make()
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
