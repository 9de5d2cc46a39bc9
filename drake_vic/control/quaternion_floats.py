"""Quaternion and rotation helpers on Python floats, the per-cycle form of the fast paths.

Quaternions are ``(w, x, y, z)``, scalar first, passed as four floats (no array: numpy's
per-call cost dominates on 4-vectors). The array forms, in the paper's symbols, are in
:mod:`drake_vic.control.pose_math`, which re-exports the rotation-row helpers from here.

* :func:`product`: the Hamilton product ``a b``;
* :func:`log_error`: ``Log(a conj(b))``, the half-angle Log of the paper's orientation
  error, the product taken with ``w >= 0`` (the shortest rotation);
* :func:`rotation_error`: ``2 Log(a conj(b))``, the same as a rotation vector;
* :func:`rotation_error_near`: ``2 Log(a conj(b))`` with the product in the hemisphere of a
  given one (the last, so the log stays continuous past 180 deg; the DMP's spring);
* :func:`rotate_half`: ``Exp(r / 2) b``, renormalised (the integration of a rotation
  vector ``r``);
* :func:`to_rotation_rows` / :func:`from_rotation_rows`: a rotation matrix as three rows.

Near the identity ``atan2(|v|, w) / |v| -> 1 / w``; for a unit quaternion ``|v| ~ 0``
implies ``|w| ~ 1``, so the limit ``1 / w`` is taken below ``|v| = 1e-12`` (after the flip
``w >= 0``; a zero ``w`` there is not a unit quaternion and gives 0).
"""

from __future__ import annotations

import math

__all__ = ["from_rotation_rows", "log_error", "product", "rotate_half", "rotation_error",
           "rotation_error_near", "to_rotation_rows"]


def product(aw, ax, ay, az, bw, bx, by, bz) -> tuple[float, float, float, float]:
    """The Hamilton product ``a b`` as four floats."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _product_conj_shortest(aw, ax, ay, az, bw, bx, by, bz):
    """``a conj(b)``, its sign taken so that ``w >= 0``."""
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    if w < 0.0:
        return -w, -x, -y, -z
    return w, x, y, z


def log_error(aw, ax, ay, az, bw, bx, by, bz) -> tuple[float, float, float]:
    """``Log(a conj(b)) = atan2(|v|, w) v / |v|`` of the shortest product (``w >= 0``), the
    rotational part of the paper's pose error; ``a``, ``b`` unit quaternions."""
    w, x, y, z = _product_conj_shortest(aw, ax, ay, az, bw, bx, by, bz)
    n = math.sqrt(x * x + y * y + z * z)
    s = math.atan2(n, w) / n if n > 1e-12 else (1.0 / w if w > 1e-12 else 0.0)
    return s * x, s * y, s * z


def rotation_error(aw, ax, ay, az, bw, bx, by, bz) -> tuple[float, float, float]:
    """``2 Log(a conj(b))``, the rotation vector of the shortest rotation from ``b`` to
    ``a`` (angle in [0, pi]); ``a``, ``b`` unit quaternions."""
    w, x, y, z = _product_conj_shortest(aw, ax, ay, az, bw, bx, by, bz)
    n = math.sqrt(x * x + y * y + z * z)
    s = 2.0 * math.atan2(n, w) / n if n > 1e-12 else 2.0 / max(w, 1e-12)
    return s * x, s * y, s * z


def rotation_error_near(aw, ax, ay, az, bw, bx, by, bz, rw, rx, ry, rz) -> tuple:
    """``2 Log(p)`` of ``p = a conj(b)`` taken in the hemisphere of ``r`` (``p . r >= 0``),
    and ``p``: seven floats, the rotation vector (angle in [0, 2 pi)) then ``p``.

    With ``r = (1, 0, 0, 0)`` it is :func:`rotation_error`; with ``r`` the last call's
    ``p`` the log is continuous as ``b`` turns past 180 deg from ``a``
    (``periodic_dmp_equations.goal_error`` with a previous product)."""
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    if w * rw + x * rx + y * ry + z * rz < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    s = 2.0 * math.atan2(n, w) / n if n > 1e-12 else (2.0 / w if abs(w) > 1e-12 else 0.0)
    return s * x, s * y, s * z, w, x, y, z


def rotate_half(bw, bx, by, bz, rx, ry, rz) -> tuple[float, float, float, float]:
    """``Exp(r / 2) b`` for the unit quaternion ``b`` and the rotation vector ``r``,
    renormalised to a unit quaternion."""
    rx, ry, rz = 0.5 * rx, 0.5 * ry, 0.5 * rz
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    if n > 1e-8:
        aw = math.cos(n)
        s = math.sin(n) / n
    else:  # the Taylor series, exact to rounding for n < 1e-8
        aw = 1.0 - 0.5 * n * n
        s = 1.0
    w, x, y, z = product(aw, s * rx, s * ry, s * rz, bw, bx, by, bz)
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


def to_rotation_rows(w: float, x: float, y: float, z: float) -> tuple:
    """The rotation matrix of the unit quaternion ``(w, x, y, z)`` as three rows of three
    floats."""
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def from_rotation_rows(rows, reference=None) -> tuple[float, float, float, float]:
    """Unit quaternion ``(w, x, y, z)`` as four floats of a rotation matrix given as three
    rows of three floats.

    Shepperd's method (from the largest of the trace and the diagonal), accurate at every
    angle, also near ``w = 0`` (the tool pointing down). The sign: the hemisphere of
    ``reference`` (four floats, ``q . reference >= 0``) if given, else ``w >= 0``.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = rows
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if reference is None:
        flip = w < 0.0
    else:
        rw, rx, ry, rz = reference
        flip = w * rw + x * rx + y * ry + z * rz < 0.0
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if flip:
        n = -n
    return w / n, x / n, y / n, z / n
