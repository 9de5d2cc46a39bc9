"""Quaternion and pose-error maths shared by the controller modules (Drake-free).

Conventions (``../shared/design.md``, the contract between modules):

* a pose is a 7-vector ``(p_x, p_y, p_z, q_w, q_x, q_y, q_z)``: position in metres in
  the robot base frame B, unit quaternion scalar-first (Drake's order);
* 6-vectors are translation first: twist ``(v, w)``, wrench ``(f, tau)``;
* ``Log(q) = atan2(|v|, w) * v / |v|`` is the half-angle logarithmic map of S^3, so
  ``2 Log(q)`` is the rotation vector; ``Exp`` is its inverse;
* the pose error of the paper (after ``eq:impedancemodel``) is
  ``x_tilde = (p_des - p, Log(q_des * conj(q)))``, shortest rotation (``w >= 0``).

The controller's compliance frame is the TCP T, so :func:`pose_error_tcp` and
:func:`twist_error_tcp` express the error in T (``R_BT^T`` applied to the base-frame
error). The time derivative of the rotational error is taken to first order,
``d/dt Log(q_des * conj(q)) ~= (w_des - w) / 2`` (exact as the error goes to zero), so
that ``x_tilde . d(x_tilde)/dt`` is the power the tank of ``eq:tank_dynamics`` books.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.quaternion_floats import from_rotation_rows as quat_from_rotation_rows
from drake_vic.control.quaternion_floats import log_error, product
from drake_vic.control.quaternion_floats import to_rotation_rows as quat_to_rotation_rows

__all__ = [
    "quat_multiply",
    "quat_conjugate",
    "quat_log",
    "quat_exp",
    "quat_to_rotation",
    "quat_to_rotation_rows",
    "quat_from_rotation_rows",
    "rotation_to_quat",
    "quat_normalize",
    "quat_same_hemisphere",
    "pose_error",
    "pose_error_tcp",
    "twist_error_tcp",
    "tcp_errors",
    "check_unit_quaternion",
    "rotation_vector",
    "quat_error_rotation_vector",
    "rpy_to_rotation",
    "ORIENTATION_LENGTH",
    "pose_feature_scale",
]

# The lever arm [m] at which a rotation counts as a distance where a pose's change is
# measured as one number (whether a motion repeats: the AFO's period analysis, the DMP's
# past cycles): a rotation of 1 rad weighs as 10 cm.
ORIENTATION_LENGTH = 0.1


def pose_feature_scale(orientation_length: float = ORIENTATION_LENGTH) -> np.ndarray:
    """The scale (7,) that makes a pose ``(p, q)`` a feature vector whose squared distance
    is a squared distance in metres: 1 for the position, ``2 L`` for each quaternion
    component (a change ``dq`` is a rotation of ~``2 |dq|`` rad, at the lever arm ``L``).
    Squared, it weighs the channels' squared differences (the AFO's pose difference
    function)."""
    return np.r_[1.0, 1.0, 1.0, np.full(4, 2.0 * orientation_length)]


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of two quaternions, shape (4,), scalar first."""
    return np.array(product(*a, *b))


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)``, shape (4,)."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion in the direction of ``q``; raises ``ValueError`` for a zero vector."""
    n = math.sqrt(float(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]))
    if not n > 1e-12:
        raise ValueError(f"expected a non-zero quaternion, got {q}")
    return np.asarray(q, dtype=float) / n


def quat_log(q: np.ndarray) -> np.ndarray:
    """Half-angle logarithmic map ``Log(q) = atan2(|v|, w) v/|v|``, shape (3,).

    ``q`` is a unit quaternion ``(w, x, y, z)``. The sign of ``q`` is *not* changed here:
    call :func:`quat_same_hemisphere` or use :func:`pose_error` for the shortest rotation.
    """
    w = float(q[0])
    vx, vy, vz = float(q[1]), float(q[2]), float(q[3])
    nv = math.sqrt(vx * vx + vy * vy + vz * vz)
    if nv < 1e-12:
        # atan2(n, w)/n -> 1/w as n -> 0 (w = +-1 for a unit quaternion).
        s = 1.0 / w if abs(w) > 1e-12 else 0.0
    else:
        s = math.atan2(nv, w) / nv
    return np.array([s * vx, s * vy, s * vz])


def quat_exp(r: np.ndarray) -> np.ndarray:
    """Exponential map, inverse of :func:`quat_log`: ``(cos|r|, sin|r| r/|r|)``, shape (4,)."""
    rx, ry, rz = float(r[0]), float(r[1]), float(r[2])
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    if n < 1e-12:
        return quat_normalize(np.array([1.0, rx, ry, rz]))
    s = math.sin(n) / n
    return np.array([math.cos(n), s * rx, s * ry, s * rz])


def quat_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrix, shape (3, 3), of the unit quaternion ``q = (w, x, y, z)``."""
    return np.array(quat_to_rotation_rows(*np.asarray(q, dtype=float).tolist()))


def rotation_to_quat(R: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)``, shape (4,), of a rotation matrix, shape (3, 3).

    :func:`quat_from_rotation_rows` on an array: the sign is the hemisphere of ``reference``
    (shape (4,)) if given, else ``w >= 0``.
    """
    ref = None if reference is None else np.asarray(reference, dtype=float).tolist()
    return np.array(quat_from_rotation_rows(np.asarray(R, dtype=float).tolist(), ref))


def quat_same_hemisphere(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``q`` or ``-q``, whichever lies in the hemisphere of ``reference`` (dot >= 0).

    Keeps a measured quaternion's sign continuous from sample to sample, so that
    per-component learners (AFO, DMP) do not see fake jumps when ``q_w ~ 0``.
    """
    if float(np.dot(q, reference)) < 0.0:
        return -np.asarray(q, dtype=float)
    return np.asarray(q, dtype=float)


def pose_error(pose_desired: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Paper error ``x_tilde = (p_des - p, Log(q_des * conj(q)))`` in the base frame, shape (6,).

    The quaternion product is flipped to ``w >= 0`` before the Log so that the shortest
    rotation is used.
    """
    q_err = quat_multiply(pose_desired[3:7], quat_conjugate(pose[3:7]))
    if q_err[0] < 0.0:
        q_err = -q_err
    out = np.empty(6)
    out[:3] = pose_desired[:3] - pose[:3]
    out[3:] = quat_log(q_err)
    return out


def pose_error_tcp(pose_desired: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``x_tilde`` of :func:`pose_error` expressed in the measured TCP frame, shape (6,)."""
    R_BT = quat_to_rotation(pose[3:7])
    e = pose_error(pose_desired, pose)
    out = np.empty(6)
    out[:3] = R_BT.T @ e[:3]
    out[3:] = R_BT.T @ e[3:]
    return out


def twist_error_tcp(
    twist_desired: np.ndarray, twist: np.ndarray, pose: np.ndarray
) -> np.ndarray:
    """``d(x_tilde)/dt`` in the TCP frame, shape (6,), from base-frame twists ``(v, w)``.

    Translation: ``R_BT^T (v_des - v)``; rotation: ``R_BT^T (w_des - w) / 2``, the
    first-order derivative of the half-angle Log (module docstring).
    """
    R_BT = quat_to_rotation(pose[3:7])
    out = np.empty(6)
    out[:3] = R_BT.T @ (twist_desired[:3] - twist[:3])
    out[3:] = 0.5 * (R_BT.T @ (twist_desired[3:6] - twist[3:6]))
    return out


def tcp_errors(
    pose_desired: np.ndarray, twist_desired: np.ndarray, pose: np.ndarray, twist: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(pose_error_tcp(pose_desired, pose), twist_error_tcp(twist_desired, twist, pose))``.

    The same maths written in scalars with one rotation matrix for both (a control cycle
    needs the pair; about 4x cheaper than the two array functions, which the tests check
    it against). Both quaternions must be unit; returns two arrays of shape (6,).
    """
    px, py, pz, w, x, y, z = pose.tolist()
    dx, dy, dz, dw, ddx, ddy, ddz = pose_desired.tolist()
    vdx, vdy, vdz, odx, ody, odz = twist_desired.tolist()
    vx, vy, vz, ox, oy, oz = twist.tolist()
    # R_BT of the measured quaternion
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_to_rotation_rows(w, x, y, z)
    # Log(q_des * conj(q)), the shortest rotation (w >= 0)
    ex, ey, ez = log_error(dw, ddx, ddy, ddz, w, x, y, z)
    tx, ty, tz = dx - px, dy - py, dz - pz
    ux, uy, uz = vdx - vx, vdy - vy, vdz - vz
    wx, wy, wz = 0.5 * (odx - ox), 0.5 * (ody - oy), 0.5 * (odz - oz)
    # R_BT^T applied to each base-frame vector: component i is column i . vector
    x_tilde = np.array((
        r00 * tx + r10 * ty + r20 * tz, r01 * tx + r11 * ty + r21 * tz,
        r02 * tx + r12 * ty + r22 * tz, r00 * ex + r10 * ey + r20 * ez,
        r01 * ex + r11 * ey + r21 * ez, r02 * ex + r12 * ey + r22 * ez))
    dx_tilde = np.array((
        r00 * ux + r10 * uy + r20 * uz, r01 * ux + r11 * uy + r21 * uz,
        r02 * ux + r12 * uy + r22 * uz, r00 * wx + r10 * wy + r20 * wz,
        r01 * wx + r11 * wy + r21 * wz, r02 * wx + r12 * wy + r22 * wz))
    return x_tilde, dx_tilde


def check_unit_quaternion(q, name: str, tol: float = 1e-6) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``q`` is a finite unit quaternion."""
    q = np.asarray(q, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: expected a finite quaternion (w, x, y, z), got {q.tolist()}")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > tol:
        raise ValueError(f"{name}: expected a unit quaternion (|q| = 1 within {tol}), got |q| = {n}")


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector (unit axis times angle, angle in [0, pi]), shape (3,), of a rotation
    matrix, shape (3, 3): ``2 Log(q)`` of its quaternion (:func:`rotation_to_quat`,
    ``w >= 0``), accurate at every angle, also near 0 and pi (as Drake's
    ``RotationMatrix.ToAngleAxis``)."""
    return 2.0 * quat_log(rotation_to_quat(R))


def quat_error_rotation_vector(a, b) -> tuple[float, float, float]:
    """Rotation vector (angle in [0, pi]) of ``R(a) R(b)^T`` from two quaternions
    ``(w, x, y, z)`` given as four floats each (the per-cycle form: no array).

    ``2 Log(a * conj(b))`` with the shortest rotation (the product's sign taken so that its
    ``w >= 0``), i.e. twice the rotational part of :func:`pose_error`; neither quaternion
    needs a unit norm (the map is invariant to their scale).
    """
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        return 0.0, 0.0, 0.0
    k = 2.0 * math.atan2(n, abs(w)) / n
    if w < 0.0:
        k = -k
    return k * x, k * y, k * z


def rpy_to_rotation(rpy) -> np.ndarray:
    """Rotation matrix, shape (3, 3), of roll-pitch-yaw angles ``(r, p, y)`` [rad] about
    fixed axes X, Y, Z: ``R = R_z(y) R_y(p) R_x(r)`` (Drake's ``RollPitchYaw``)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
