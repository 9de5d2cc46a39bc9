"""The UR5e's kinematics: Universal Robots' published DH chain, the fixed tool contract
(TCP and handle offsets along tool0's z), forward kinematics of the TCP pose and twist,
and a damped-Newton inverse kinematics (Drake-free: numpy and floats).

Frames: base_link B (the DH base frame), tool0 (the flange, the DH frame 6), tcp T (the
sponge's contact face, ``p_tool0_T = (0, 0, 0.16) m``, no rotation), handle H (the
operator's grasp, ``p_tool0_H = (0, 0, 0.0735) m``). ``models/ur5e.urdf`` is generated
from the same DH table (:mod:`drake_vic.sim.make_ur5e_urdf`); tests/sim check the plant
against this module.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.pose_math import (
    quat_from_rotation_rows,
    rotation_to_quat,
    rotation_vector,
)

__all__ = [
    "HANDLE_OFFSET_Z",
    "TCP_OFFSET_Z",
    "UR5E_DH_A",
    "UR5E_DH_ALPHA",
    "UR5E_DH_D",
    "UR5E_JOINT_NAMES",
    "X_tool0_handle",
    "solve_tcp_ik",
    "tcp_offset",
    "ur5e_fk",
    "ur5e_tcp_pose_twist",
    "ur5e_tcp_pose_twist_reference",
]

#: UR5e DH parameters published by Universal Robots (m, rad): prod_i Rz(q_i) Tz(d_i)
#: Tx(a_i) Rx(alpha_i) is the pose of tool0 in base_link.
UR5E_DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
UR5E_DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
UR5E_DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
#: The arm's joints in models/ur5e.urdf, base to flange.
UR5E_JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
#: The fixed contract: tcp is 0.16 m along tool0's z, no rotation.
TCP_OFFSET_Z = 0.16
#: Operator grasp point on the handle, along tool0's z (models/wiping_tool.sdf, frame handle).
HANDLE_OFFSET_Z = 0.0735


def tcp_offset() -> np.ndarray:
    """``p_tool0_tcp`` [m] in tool0 (no rotation): the fixed tool contract."""
    return np.array([0.0, 0.0, TCP_OFFSET_Z])


def X_tool0_handle():
    """Pose of the ``handle`` frame in ``tool0`` (a ``RigidTransform``, no rotation)."""
    from pydrake.math import RigidTransform

    return RigidTransform([0.0, 0.0, HANDLE_OFFSET_Z])


def _dh_frames(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DH frames of the UR5e: returns (R_B0..R_B6 [7,3,3], p_B0..p_B6 [7,3], R_B6)."""
    R = np.empty((7, 3, 3))
    p = np.empty((7, 3))
    R[0] = np.eye(3)
    p[0] = 0.0
    Rc = R[0]
    pc = p[0]
    for i in range(6):
        ct, st = math.cos(q[i]), math.sin(q[i])
        ca, sa = math.cos(UR5E_DH_ALPHA[i]), math.sin(UR5E_DH_ALPHA[i])
        # Rz(q) Tz(d) Tx(a) Rx(alpha)
        Ti = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
        ti = np.array([UR5E_DH_A[i] * ct, UR5E_DH_A[i] * st, UR5E_DH_D[i]])
        pc = pc + Rc @ ti
        Rc = Rc @ Ti
        R[i + 1] = Rc
        p[i + 1] = pc
    return R, p, Rc


def ur5e_fk(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose of tool0 in base_link from the DH chain: ``(R_B_tool0 [3,3], p_B_tool0 [3])``."""
    R, p, _ = _dh_frames(np.asarray(q, dtype=float))
    return R[6], p[6]


def ur5e_tcp_pose_twist_reference(q: np.ndarray, v: np.ndarray,
                                   quat_reference: np.ndarray | None = None
                                   ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ur5e_tcp_pose_twist` written with numpy arrays (the readable reference the
    tests compare the scalar version against)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    R, p, R6 = _dh_frames(q)
    p_T = p[6] + R6[:, 2] * TCP_OFFSET_Z
    Z = R[:6, :, 2]  # [6, 3] joint axes
    D = p_T - p[:6]  # [6, 3] lever arms
    cross = np.empty((6, 3))
    cross[:, 0] = Z[:, 1] * D[:, 2] - Z[:, 2] * D[:, 1]
    cross[:, 1] = Z[:, 2] * D[:, 0] - Z[:, 0] * D[:, 2]
    cross[:, 2] = Z[:, 0] * D[:, 1] - Z[:, 1] * D[:, 0]
    pose = np.empty(7)
    pose[:3] = p_T
    pose[3:] = rotation_to_quat(R6, quat_reference)
    twist = np.empty(6)
    twist[:3] = v @ cross
    twist[3:] = v @ Z
    return pose, twist


# DH constants of each joint as (a, d, cos alpha, sin alpha), for the scalar chain.
_DH_SCALARS = tuple((a, d, math.cos(alpha), math.sin(alpha))
                    for a, d, alpha in zip(UR5E_DH_A, UR5E_DH_D, UR5E_DH_ALPHA))


def ur5e_tcp_pose_twist(q: np.ndarray, v: np.ndarray, quat_reference: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """TCP pose [7] (p, q_wxyz) and twist [6] (v, w) in base_link from joints.

    The quaternion's sign is the hemisphere of ``quat_reference`` (else ``w >= 0``).

    The twist is the geometric Jacobian times ``v``: joint i turns about z_{i-1} of the DH
    chain through o_{i-1}, so ``v_T = sum z_{i-1} x (p_T - o_{i-1}) qdot_i``,
    ``w = sum z_{i-1} qdot_i``. Written in scalars (it runs every control cycle, ~5x
    cheaper than the array version :func:`ur5e_tcp_pose_twist_reference`, which the
    tests check it against): the frame's columns ``c0, c1, c2`` and origin ``o`` advance
    as ``o += a (ct c0 + st c1) + d c2`` and ``R <- R Rz(q) Rx(alpha)``.
    """
    qs = np.asarray(q, dtype=float).tolist()
    vs = np.asarray(v, dtype=float).tolist()
    # columns of R_B,i-1 (c0, c1, c2) and origin o; start at the base frame
    c0x, c0y, c0z = 1.0, 0.0, 0.0
    c1x, c1y, c1z = 0.0, 1.0, 0.0
    c2x, c2y, c2z = 0.0, 0.0, 1.0
    ox = oy = oz = 0.0
    axes = []  # (z_{i-1}, o_{i-1}) of each joint
    for (a, d, ca, sa), qi in zip(_DH_SCALARS, qs):
        axes.append((c2x, c2y, c2z, ox, oy, oz))
        ct, st = math.cos(qi), math.sin(qi)
        # R Rz(q): x' = ct c0 + st c1, y' = -st c0 + ct c1; then Rx(alpha) on (y', z)
        nx0, ny0, nz0 = ct * c0x + st * c1x, ct * c0y + st * c1y, ct * c0z + st * c1z
        yx, yy, yz = ct * c1x - st * c0x, ct * c1y - st * c0y, ct * c1z - st * c0z
        # origin: o + R (a ct, a st, d) = o + a x' + d z
        ox, oy, oz = ox + a * nx0 + d * c2x, oy + a * ny0 + d * c2y, oz + a * nz0 + d * c2z
        c1x, c1y, c1z, c2x, c2y, c2z = (
            ca * yx + sa * c2x, ca * yy + sa * c2y, ca * yz + sa * c2z,
            ca * c2x - sa * yx, ca * c2y - sa * yy, ca * c2z - sa * yz)
        c0x, c0y, c0z = nx0, ny0, nz0
    px = ox + TCP_OFFSET_Z * c2x
    py = oy + TCP_OFFSET_Z * c2y
    pz = oz + TCP_OFFSET_Z * c2z
    vx = vy = vz = wx = wy = wz = 0.0
    for (zx, zy, zz, jx, jy, jz), qd in zip(axes, vs):
        dx, dy, dz = px - jx, py - jy, pz - jz
        vx += (zy * dz - zz * dy) * qd
        vy += (zz * dx - zx * dz) * qd
        vz += (zx * dy - zy * dx) * qd
        wx += zx * qd
        wy += zy * qd
        wz += zz * qd
    ref = None if quat_reference is None else np.asarray(quat_reference, dtype=float).tolist()
    quat = quat_from_rotation_rows(((c0x, c1x, c2x), (c0y, c1y, c2y), (c0z, c1z, c2z)), ref)
    return (np.array((px, py, pz) + quat), np.array((vx, vy, vz, wx, wy, wz)))


def solve_tcp_ik(p_B_target: np.ndarray, R_B_target: np.ndarray, q_guess: np.ndarray, *,
                 tol: float = 1e-10, max_iterations: int = 100) -> np.ndarray:
    """Joint positions putting the TCP at ``(R_B_target, p_B_target)`` in base_link.

    Damped Newton on the DH chain (position error and ``R_err = R_target R^T`` rotation
    vector, both in base_link) from ``q_guess``; raises RuntimeError if it does not
    converge.
    """
    q = np.array(q_guess, dtype=float)
    p_B_target = np.asarray(p_B_target, dtype=float)
    R_B_target = np.asarray(R_B_target, dtype=float)
    for _ in range(max_iterations):
        R, p = ur5e_fk(q)
        p_T = p + R[:, 2] * TCP_OFFSET_Z
        e = np.empty(6)
        e[:3] = p_B_target - p_T
        e[3:] = rotation_vector(R_B_target @ R.T)
        if np.linalg.norm(e) < tol:
            return q
        J = np.empty((6, 6))
        for i in range(6):
            v = np.zeros(6)
            v[i] = 1.0
            J[:, i] = ur5e_tcp_pose_twist(q, v)[1]
        q = q + np.linalg.solve(J.T @ J + 1e-12 * np.eye(6), J.T @ e)
    raise RuntimeError(f"solve_tcp_ik: no convergence (error {np.linalg.norm(e):.3g})")
