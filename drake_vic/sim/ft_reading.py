"""The wrist F/T sensor's reading as a Drake-free function of the weld's reaction: gravity
compensation, the moment shifted to the TCP, expressed in the TCP frame; the sensor's 6 x 9
matrix form of it, and its seeded noise. :class:`drake_vic.sim.station_systems.FTSensor`
samples it every step."""

from __future__ import annotations

import numpy as np

__all__ = ["GRAVITY", "ft_reading_at_tcp", "ft_reading_matrix", "noise_block", "shift_wrench"]

GRAVITY = 9.81  # [m/s^2]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def shift_wrench(f: np.ndarray, tau_P: np.ndarray, p_QP: np.ndarray) -> np.ndarray:
    """Moment about Q of a wrench (f, tau_P) given about P: ``tau_Q = tau_P + p_QP x f``.

    All three vectors in the same frame; returns ``tau_Q``.
    """
    return tau_P + _cross(p_QP, f)


def ft_reading_at_tcp(
    F_CJc_Jc: np.ndarray,
    R_WJc: np.ndarray,
    tool_mass: float,
    p_JcScm_Jc: np.ndarray,
    p_JcT_Jc: np.ndarray,
    R_JcT: np.ndarray,
    gravity_W: np.ndarray,
) -> np.ndarray:
    """F/T reading (f, tau) at the TCP in the TCP frame from the sensor weld's reaction.

    ``F_CJc_Jc`` (Drake order: torque, force) is what the sensor body applies on the tool
    body C at the weld frame Jc. For a tool at rest ``F_joint + F_gravity + F_ext = 0``, so
    what the environment and operator apply is ``-F_joint - F_gravity``: the reading minus
    the reaction, minus the tool's weight (gravity compensation); the tool's inertial forces
    remain, as with a real sensor. Then the moment is shifted from Jc to T and both vectors
    are expressed in T.
    """
    tau_J = F_CJc_Jc[:3]
    f_J = F_CJc_Jc[3:]
    weight_Jc = R_WJc.T @ (tool_mass * gravity_W)
    f = -f_J - weight_Jc
    tau_Jc = -tau_J - _cross(p_JcScm_Jc, weight_Jc)
    tau_T = shift_wrench(f, tau_Jc, -p_JcT_Jc)
    out = np.empty(6)
    out[:3] = R_JcT.T @ f
    out[3:] = R_JcT.T @ tau_T
    return out


def ft_reading_matrix(tool_mass, p_JcScm_Jc, p_JcT_Jc, R_JcT, R_CJc) -> np.ndarray:
    """The 6 x 9 matrix ``M`` with ``ft_reading_at_tcp(F, R_WJc, ...) = M (F, R_WC^T g)``.

    :func:`ft_reading_at_tcp` is linear in ``F`` and in the gravity in Jc,
    ``R_WJc^T g = R_CJc^T (R_WC^T g)``; its columns are the reference function evaluated
    on unit inputs (so the two agree to rounding by construction)."""
    M = np.empty((6, 9))
    zero = np.zeros(3)
    eye = np.eye(3)
    for j in range(6):
        M[:, j] = ft_reading_at_tcp(np.eye(6)[j], eye, tool_mass, p_JcScm_Jc, p_JcT_Jc,
                                    R_JcT, zero)
    for j in range(3):
        M[:, 6 + j] = ft_reading_at_tcp(np.zeros(6), eye, tool_mass, p_JcScm_Jc, p_JcT_Jc,
                                        R_JcT, eye[j])
    M[:, 6:] = M[:, 6:] @ np.asarray(R_CJc).T
    return M


def noise_block(seed: int, block: int, size: int) -> np.ndarray:
    """Standard normal noise, rows of 6, a pure function of (seed, block)."""
    return np.random.default_rng([seed, block]).standard_normal((size, 6))
