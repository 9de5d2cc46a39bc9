"""Per-system micro-benchmarks of TankQP and FDCC: one control cycle of the core and of the
Drake system, timed alone (``python -m drake_vic.perf.module_benchmarks``).

Figures are medians and 99th percentiles in microseconds; compare them only side by side on
one machine (``docs/performance.md``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from drake_vic.control.fdcc import FDCC
from drake_vic.control.fdcc_core import STATE_LAYOUT
from drake_vic.control.pose_math import quat_exp, quat_multiply, rotation_to_quat
from drake_vic.control.tank_qp import TankQP
from drake_vic.perf.timing import benchmark_figures, time_periodic_update

__all__ = ["fdcc_benchmark", "tank_qp_benchmark"]


def tank_qp_benchmark(cycles: int = 3000, seed: int = 0) -> dict[str, float]:
    """Time one control cycle on a periodic motion with noisy twists (warm-started OSQP).

    Returns medians and 99th percentiles in microseconds of: the OSQP update + solve
    (``osqp_*``, :meth:`TankQPCore.osqp_solve`), the core's ``update`` (``core_*``) and the
    system's periodic update through Drake (``system_*``, ``EvalUniquePeriodicDiscreteUpdate``
    with fixed inputs). The core is the one a :class:`TankQP` is built with (its fast path by
    default, :mod:`drake_vic.control.fast_paths`).
    """

    rng = np.random.default_rng(seed)
    core = TankQP().core
    solve_times = []
    solve = core.osqp_solve

    def timed_solve(*args):
        start = time.perf_counter()
        result = solve(*args)
        solve_times.append(time.perf_counter() - start)
        return result

    core.osqp_solve = timed_solve  # the instance's hook shadows the class's method
    pose_measured = np.array([0.5, 0.0, 0.3, 0.0, 1.0, 0.0, 0.0])
    state = core.initial_state()
    inputs = []
    for i in range(cycles):
        t = i * core.time_step
        pose_desired = pose_measured.copy()
        pose_desired[:3] += 0.03 * np.array([math.sin(2 * math.pi * t / 4),
                                             math.cos(2 * math.pi * t / 3), 0.3])
        rotation = 0.05 * np.array([math.sin(t), math.cos(1.3 * t), 0.2])
        pose_desired[3:] = quat_multiply(quat_exp(rotation), pose_measured[3:])
        inputs.append((pose_desired, 0.05 * rng.standard_normal(6), pose_measured,
                       0.05 * rng.standard_normal(6), min(1.0, t / 3.0)))
    core_times = []
    for args in inputs:
        start = time.perf_counter()
        state = core.update(state, *args)
        core_times.append(time.perf_counter() - start)

    system = TankQP()
    context = system.CreateDefaultContext()
    names = ("pose_desired", "twist_desired", "pose_measured", "twist_measured", "autonomy")
    for name, value in zip(names, inputs[cycles // 2]):
        system.GetInputPort(name).FixValue(context, np.atleast_1d(value))
    system_times = time_periodic_update(system, context, min(cycles, 2000))
    warm = cycles // 10
    return benchmark_figures((("osqp", solve_times[warm:]), ("core", core_times[warm:]),
                     ("system", system_times[warm:])))


def fdcc_benchmark(cycles: int = 3000, seed: int = 0) -> dict[str, float]:
    """Time one FDCC control cycle on a moving target with noisy F/T readings.

    The measured joints follow the command (an ideal servo), so every cycle runs the
    whole path (FK, Jacobians, mass matrix, solve, limits). Returns medians and 99th
    percentiles in microseconds of :meth:`FDCCCore.step` (``core_*``) and of the system's
    periodic update through Drake (``system_*``, ``EvalUniquePeriodicDiscreteUpdate``
    with the inputs fixed).
    """

    rng = np.random.default_rng(seed)
    system = FDCC()
    core = system.core
    q0 = np.array([0.0, -1.9, 1.9, -math.pi / 2, -math.pi / 2, 0.0])
    core.arm.set_positions(q0)
    p0, R0 = core.arm.tcp_pose()
    stiffness = np.array([600.0, 600.0, 600.0, 60.0, 60.0, 70.0])
    damping = 2.0 * 0.707 * np.sqrt(stiffness)
    x = core.initial_state(q0)
    q, v = q0.copy(), np.zeros(6)
    core_times = []
    for i in range(cycles):
        t = i * core.time_step
        pose_desired = np.empty(7)
        pose_desired[:3] = p0 + 0.03 * np.array([math.sin(2 * math.pi * t / 4),
                                                 math.cos(2 * math.pi * t / 3) - 1.0, 0.0])
        pose_desired[3:] = rotation_to_quat(R0)
        wrench = 0.2 * rng.standard_normal(6)
        start = time.perf_counter()
        x = core.step(x, pose_desired, np.zeros(6), stiffness, damping, wrench, q, v)
        core_times.append(time.perf_counter() - start)
        v = (x[STATE_LAYOUT.q_command] - q) / core.time_step
        q = x[STATE_LAYOUT.q_command].copy()

    context = system.CreateDefaultContext()
    values = {"pose_desired": pose_desired, "twist_desired": np.zeros(6),
              "stiffness": stiffness, "damping": damping, "wrench_measured": wrench,
              "joint_position_measured": q, "joint_velocity_measured": v}
    for name, value in values.items():
        system.GetInputPort(name).FixValue(context, value)
    context.SetDiscreteState(x)
    system_times = time_periodic_update(system, context, min(cycles, 2000))
    warm = cycles // 10
    return benchmark_figures((("core", core_times[warm:]), ("system", system_times[warm:])))


def main() -> int:
    for label, bench in (("TankQP", tank_qp_benchmark), ("FDCC", fdcc_benchmark)):
        for name, value in bench().items():
            print(f"{label:7s} {name:18s} {value:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
