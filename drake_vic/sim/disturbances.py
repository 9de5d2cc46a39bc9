"""Scheduled disturbances of the simulated world: the board moved, a push on the tool."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

__all__ = ["BoardMove", "DisturbanceSource", "Push", "min_jerk"]


def min_jerk(s: float) -> float:
    """Min-jerk blend 0 -> 1 for ``s`` in [0, 1] (clamped outside): ``10 s^3 - 15 s^4 +
    6 s^5``, zero velocity and acceleration at both ends. The smooth onsets of the world's
    disturbances and of the simulated operator's grasp, release and approach."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


class BoardMove:
    """Board displaced smoothly by ``displacement`` over ``[start, start + duration]``,
    optionally moved back over the same time starting at ``back_start``."""

    def __init__(self, start: float, duration: float, displacement, back_start: float | None):
        self.start, self.duration = float(start), float(duration)
        self.displacement = np.asarray(displacement, float)
        self.back_start = back_start

    def offset(self, t: float) -> np.ndarray:
        s = min_jerk((t - self.start) / self.duration)
        if self.back_start is not None:
            s -= min_jerk((t - self.back_start) / self.duration)
        return s * self.displacement


class Push:
    """A constant wrench (world frame, at the handle) for ``[start, start + duration)``,
    with 50 ms smooth edges."""

    EDGE = 0.05  # s

    def __init__(self, start: float, duration: float, wrench):
        self.start, self.duration = float(start), float(duration)
        self.wrench = np.asarray(wrench, float)

    def value(self, t: float) -> np.ndarray:
        on = min_jerk((t - self.start) / self.EDGE)
        off = 1.0 - min_jerk((t - self.start - self.duration) / self.EDGE)
        return min(on, off) * self.wrench


class DisturbanceSource(LeafSystem):
    """Time-scheduled board displacement and push wrench.

    .. pydrake_system::

        name: DisturbanceSource
        output_ports:
        - board_displacement
        - push_wrench

    ``board_displacement`` [3]: m, world frame, the board's offset from its configured pose.
    ``push_wrench`` [6]: (f, tau) in N, N m, world frame, applied at the tool's handle.
    """

    def __init__(self, board_moves: list[BoardMove], pushes: list[Push]):
        super().__init__()
        self._moves = list(board_moves)
        self._pushes = list(pushes)
        self.DeclareVectorOutputPort("board_displacement", 3, self._calc_board,
                                     prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("push_wrench", 6, self._calc_push,
                                     prerequisites_of_calc={self.time_ticket()})

    def board_offset(self, t: float) -> np.ndarray:
        out = np.zeros(3)
        for m in self._moves:
            out += m.offset(t)
        return out

    def push(self, t: float) -> np.ndarray:
        out = np.zeros(6)
        for p in self._pushes:
            out += p.value(t)
        return out

    def _calc_board(self, context, output):
        output.SetFromVector(self.board_offset(context.get_time()))

    def _calc_push(self, context, output):
        output.SetFromVector(self.push(context.get_time()))
