"""The paper's periodic DMP (Sec. II-B, ``ssec:pDMP``) as pure functions, Drake-free.

One phase ``phi`` (``dphi/dt = Omega = 2 pi / T_d``) drives a position DMP
(``eq:singledmp``, ``x, y, z``) and a quaternion DMP (``eq:quaterniondmp``; Abu-Dakka,
Saveriano, Kyrki 2021) whose forcing terms are normalised sums of ``N`` periodic kernels::

    f(phi) = sum_i Psi_i(phi) w_i / sum_i Psi_i(phi),
    Psi_i(phi) = exp(h_i (cos(phi - c_i) - 1)),  c_i = 2 pi i / N,  h_i = 2.5 N,

    dz/dt   = Omega (alpha (beta (g - y) - z) + f_p),           dy/dt = Omega z
    deta/dt = Omega (alpha_z (beta_z 2 Log(g * conj(q)) - eta) + f_q),
    dq/dt   = Omega / 2 eta * q                                  (eta = omega_B / Omega)

learned by the per-kernel RLS of ``eq:dmpupdate`` (forgetting factor ``lambda``, learning
factor ``zeta``) towards the target ``f_d`` that makes the demonstration a solution::

    f_d = ddot y_d / Omega^2 - alpha (beta (g - y_d) - dot y_d / Omega)

(orientation: ``e_g = 2 Log(g * conj(q_d))``, ``dot y_d -> omega_d``).

Departures from the paper: the spring of the quaternion DMP is ``2 Log(g * conj(q))`` with
the product's sign kept continuous from cycle to cycle (below); the covariance update is written
``P <- P / (lambda + Psi P)``, equal to the paper's and free of its division by ``Psi``;
the integration is semi-implicit Euler with the quaternion advanced on the manifold
(``q <- Exp(h eta / 2) * q``, renormalised), so ``|q| = 1`` to rounding.

The continuous log. ``g * conj(q)`` and its negative are the same rotation; the shortest
rotation (the sign with ``w >= 0``, angle in [0, pi]) jumps from ``pi n`` to ``-pi n`` when
``q`` passes 180 deg from ``g``: a wrist turning +-90 deg about its mean, from one extreme
(``g``, the start) to the other, makes ``f_d`` and the spring jump by ``2 pi alpha_z beta_z``
there. So each use (the learning target on the filtered ``q_d``, the integration on the
DMP's ``q``) keeps its last product (state ``learning_goal_product``,
``integration_goal_product``) and takes the new one in its hemisphere (``p . p_prev >= 0``):
the lift of the path in SO(3) to the unit quaternions, continuous, so ``|e_g|`` grows past
``pi`` (up to ``2 pi``) instead of jumping. Started (and reset, when ``q`` and ``g`` are set
to the same pose) at the identity, it is the shortest rotation until the rotation from ``g``
reaches 180 deg, so a motion that stays below that learns the same numbers. Why this and
not a goal at the demonstration's mean: ``g`` moved while learning would make the weights
learned so far inconsistent, and an unlocked DMP starts at the hand before any mean is
known (docs/design/periodic_dmp.md).
"""

from __future__ import annotations

import numpy as np

from drake_vic.control import pose_math as pm

__all__ = [
    "dmp_integrate",
    "forcing_target",
    "forcing_term",
    "goal_error",
    "goal_product",
    "periodic_kernels",
    "rls_update",
    "rotate",
]


def periodic_kernels(
    phi: float, centers: np.ndarray, widths: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Kernels ``Psi_i(phi) = exp(h_i (cos(phi - c_i) - 1))``, shape (N,).

    ``centers`` (``c_i``) and ``widths`` (``h_i``) have shape (N,); ``out`` (shape (N,)) is
    written if given.
    """
    if out is None:
        out = np.empty_like(centers)
    # the kernels after eq:singledmp, in place: exp(h_i (cos(phi - c_i) - 1))
    np.subtract(phi, centers, out=out)
    np.cos(out, out=out)
    out -= 1.0
    out *= widths
    return np.exp(out, out=out)


def forcing_term(weights: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``f = W Psi / sum(Psi)``; ``weights`` shape (D, N), ``psi`` shape (N,); returns (D,)."""
    return (weights @ psi) * (1.0 / float(psi.sum()))  # f(phi), after eq:singledmp


def rls_update(
    weights: np.ndarray,
    covariance: np.ndarray,
    psi: np.ndarray,
    target: np.ndarray,
    learning_factor: float,
    forgetting_factor: float,
) -> None:
    """One step of the per-kernel RLS of ``eq:dmpupdate``, in place, vectorised over kernels.

    ``weights`` and ``covariance`` have shape (D, N) (one row per degree of freedom),
    ``psi`` shape (N,), ``target`` (``f_d``) shape (D,). The covariance update
    ``P <- (P - P^2 / (lambda / Psi + P)) / lambda`` is evaluated in the algebraically
    equal form ``P <- P / (lambda + Psi P)``, which has no cancellation and no division
    by ``Psi`` (an inactive kernel, ``Psi -> 0``, just forgets: ``P <- P / lambda``).
    Then ``w <- w + zeta Psi P (f_d - w)`` (``e = f_d - w_i`` of ``eq:dmpupdate``), with
    ``0 <= Psi P < 1`` after the update, so a step never overshoots the target. The
    covariance is updated whatever ``zeta`` (as in the paper); ``zeta = 0`` leaves the
    weights exactly unchanged.
    """
    covariance /= forgetting_factor + psi * covariance  # eq:dmpupdate, P(t_{j+1})
    if learning_factor > 0.0:
        gain = (learning_factor * psi) * covariance  # zeta Psi_i P_i(t_{j+1})
        weights += gain * (target[:, None] - weights)  # eq:dmpupdate, e = f_d - w_i


def forcing_target(
    goal_error: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    omega: float,
    alpha,
    beta,
) -> np.ndarray:
    """Forcing target ``f_d = a / Omega^2 - alpha (beta e_g - v / Omega)``, shape (D,).

    Position (the equation after the kernels of ``eq:singledmp``): ``e_g = g - y_d``,
    ``v = dy_d/dt``, ``a = d^2 y_d/dt^2``. Orientation (``eq:quaterniondmp``, module
    docstring): ``e_g = 2 Log(g * conj(q_d))``, ``v = omega_d``, ``a = d omega_d/dt``
    (base frame). ``alpha``, ``beta`` are scalars or arrays of shape (D,); all other
    arrays have shape (D,), translation first when D = 6.
    """
    inv = 1.0 / omega  # 1 / Omega
    return acceleration * (inv * inv) - alpha * (beta * goal_error - velocity * inv)


def goal_product(goal_quaternion: np.ndarray, quaternion: np.ndarray,
                 previous: np.ndarray) -> np.ndarray:
    """``g * conj(q)``, shape (4,), its sign the hemisphere of ``previous`` (shape (4,), the
    last cycle's product): ``p . previous >= 0`` (the continuous log, module docstring).
    With ``previous = (1, 0, 0, 0)`` it is the shortest rotation (``w >= 0``)."""
    product = pm.quat_multiply(goal_quaternion, pm.quat_conjugate(quaternion))
    return pm.quat_same_hemisphere(product, previous)


def goal_error(
    goal_position: np.ndarray,
    goal_quaternion: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    out: np.ndarray | None = None,
    previous_product: np.ndarray | None = None,
) -> np.ndarray:
    """``(g_p - p, 2 Log(g_q * conj(q)))``, shape (6,), base frame [m, rad].

    Without ``previous_product`` the rotation part is the shortest rotation (the product
    taken with ``w >= 0``, angle in [0, pi]; the demonstration filter's error). With it (shape
    (4,), read and written in place) the product is :func:`goal_product`, continuous with
    the last one, and its Log's angle runs on past ``pi`` (the DMP's spring and ``f_d``:
    the continuous log of the module docstring). ``out`` (shape (6,)) is written if given.
    """
    if previous_product is None:
        # pose_error: (g_p - p, Log(g_q * conj(q))), shortest rotation; the DMP takes 2 Log
        error = pm.pose_error(np.concatenate((goal_position, goal_quaternion)),
                              np.concatenate((position, quaternion)))  # fmt: skip
    else:
        product = goal_product(goal_quaternion, quaternion, previous_product)
        previous_product[:] = product
        error = np.empty(6)
        error[:3] = goal_position - position
        error[3:] = pm.quat_log(product)
    error[3:] *= 2.0
    if out is None:
        return error
    out[:] = error
    return out


def rotate(quaternion: np.ndarray, rotation: np.ndarray) -> None:
    """``q <- Exp(r / 2) * q`` in place for the base-frame rotation vector ``r``, renormalised."""
    quaternion[:] = pm.quat_normalize(pm.quat_multiply(pm.quat_exp(0.5 * rotation), quaternion))



def dmp_integrate(
    position: np.ndarray,
    quaternion: np.ndarray,
    scaled_twist: np.ndarray,
    forcing: np.ndarray,
    goal_position: np.ndarray,
    goal_quaternion: np.ndarray,
    h: float,
    alpha,
    alpha_beta,
    error: np.ndarray | None = None,
    goal_product: np.ndarray | None = None,
) -> None:
    """One semi-implicit Euler step of ``eq:singledmp`` + ``eq:quaterniondmp``, in place.

    ``scaled_twist`` (6,) = ``(z, eta)``, ``forcing`` (6,) = ``f(phi)``, ``h = Omega dt``::

        (z, eta) += h (alpha (beta e_g - (z, eta)) + f),  e_g = goal_error(g, (y, q))
        y += h z,   q <- Exp(h eta / 2) * q   (renormalised, so |q| = 1 to rounding)

    ``alpha`` and ``alpha_beta`` (= alpha beta) are scalars or arrays of shape (6,)
    (``alpha``, ``alpha_z``); ``error`` (6,), if given, is written with ``e_g``;
    ``goal_product`` (4,), if given, is the last step's ``g * conj(q)``, read and written
    (``e_g``'s log kept continuous, :func:`goal_error`; without it the shortest rotation).
    """
    e_g = goal_error(goal_position, goal_quaternion, position, quaternion,
                     previous_product=goal_product)  # fmt: skip
    # eq:singledmp (z) and eq:quaterniondmp (eta), alpha (beta e_g - z) as alpha beta e_g - alpha z
    scaled_twist += (alpha_beta * e_g - alpha * scaled_twist + forcing) * h
    position += h * scaled_twist[:3]  # eq:singledmp, dy/dt = Omega z
    rotate(quaternion, h * scaled_twist[3:])  # eq:quaterniondmp, dq/dt = Omega eta * q / 2
    if error is not None:
        error[:] = e_g

