"""Simulated F/T sensor faults: the scenario-configured injector.

The injector (:class:`SensorFaultInjector`, over the Drake-free :class:`FaultInjectorCore`)
sits between the station's ``wrench_measured`` and the controller and corrupts the reading
as a failing sensor or driver would (:data:`FAULT_KINDS`):

* ``nan`` / ``inf``: the chosen axes read NaN / ``+-inf`` (sign of ``value``, + if 0);
* ``stuck``: every axis repeats the last sample delivered before the fault (a frozen driver);
* ``saturated``: the chosen axes read the rail ``value`` (N or N m, > 0) with the sign of
  the true reading (an overloaded gauge);
* ``bias_step``: ``value`` is added to the chosen axes (a gauge offset jump, a knock);
* ``dropped``: a fraction ``value`` in (0, 1] of the samples, evenly spread, is not
  refreshed: the driver delivers the previous sample again (1 = every sample: stuck).

The controller's side (what FDCC detects and does) is
:mod:`drake_vic.control.wrench_conditioning`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_vic.config_util import (
    ConfigError,
    require_finite,
    require_in_range,
    require_nonnegative,
    require_positive,
)

__all__ = [
    "FAULT_KINDS",
    "FaultInjectorCore",
    "SensorFaultConfig",
    "SensorFaultInjector",
]

FAULT_KINDS = ("nan", "inf", "stuck", "saturated", "bias_step", "dropped")


@dataclass
class SensorFaultConfig:
    """One F/T sensor fault injected during a run (module docstring for the kinds)."""

    kind: str = "nan"  # nan | inf | stuck | saturated | bias_step | dropped
    start: float = 1.0  # s from the start of the run
    duration: float = 0.2  # s
    value: float = 0.0  # inf: sign; saturated: rail (N, N m); bias_step: offset; dropped: fraction
    axes: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4, 5])  # (fx, fy, fz, tx, ty, tz)

    def validate(self, where: str = "sensor_fault") -> None:
        """Raise :class:`ConfigError` naming the first field out of range."""
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"{where}.kind = {self.kind!r}: expected one of {FAULT_KINDS}")
        require_nonnegative(f"{where}.start", self.start)
        require_positive(f"{where}.duration", self.duration)
        require_finite(f"{where}.value", self.value)
        if not self.axes:
            raise ConfigError(f"{where}.axes = []: expected at least one axis in 0..5")
        for a in self.axes:
            if not isinstance(a, int) or not 0 <= a <= 5:
                raise ConfigError(f"{where}.axes = {list(self.axes)!r}: expected integers in 0..5")
        if self.kind == "saturated":
            require_positive(f"{where}.value (saturated: the sensor's rail)", self.value)
        if self.kind == "dropped":
            require_in_range(f"{where}.value (dropped: fraction of samples)", self.value,
                             0.0, 1.0, low_open=True)


class FaultInjectorCore:
    """The corruption of the F/T reading, sample by sample (Drake-free).

    Sample ``k`` is taken at ``t = k time_step``; a fault is active for the samples
    ``round(start / dt) <= k < round((start + duration) / dt)``. :meth:`apply` maps the
    true sample and the last delivered one to the delivered sample and the code of the
    active fault (``1 + FAULT_KINDS.index(kind)`` of the last active one, 0 none). Faults
    are applied in list order.
    """

    def __init__(self, faults: list[SensorFaultConfig], time_step: float):
        if not time_step > 0.0:
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.time_step = float(time_step)
        self.faults = list(faults)
        self._windows = []
        for i, f in enumerate(self.faults):
            f.validate(f"sensor_faults[{i}]")
            k0 = int(round(f.start / time_step))
            k1 = max(int(round((f.start + f.duration) / time_step)), k0 + 1)
            mask = np.zeros(6, dtype=bool)
            mask[list(f.axes)] = True
            self._windows.append((k0, k1, f.kind, float(f.value), mask,
                                  1 + FAULT_KINDS.index(f.kind)))

    def sample_index(self, t: float) -> int:
        return int(round(t / self.time_step))

    def active(self, k: int) -> int:
        """Code of the fault active at sample ``k`` (0: none)."""
        code = 0
        for k0, k1, _, _, _, c in self._windows:
            if k0 <= k < k1:
                code = c
        return code

    def apply(self, k: int, w: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, int]:
        """``(delivered sample (6,), active code)`` for true sample ``w`` (6,) at ``k``;
        ``last`` (6,) is the sample delivered at ``k - 1``."""
        out = np.array(w, dtype=float)
        code = 0
        for k0, k1, kind, value, mask, c in self._windows:
            if not k0 <= k < k1:
                continue
            code = c
            if kind == "nan":
                out[mask] = math.nan
            elif kind == "inf":
                out[mask] = -math.inf if value < 0.0 else math.inf
            elif kind == "stuck":
                out[:] = last
            elif kind == "saturated":
                out[mask] = np.where(out[mask] < 0.0, -value, value)
            elif kind == "bias_step":
                out[mask] += value
            elif kind == "dropped":
                j = k - k0
                if math.floor((j + 1) * value) > math.floor(j * value):
                    out[:] = last
        return out, code


class SensorFaultInjector(LeafSystem):
    """Corrupts the F/T reading on the way to the controller, as scheduled.

    .. pydrake_system::

        name: SensorFaultInjector
        input_ports:
        - wrench_in
        output_ports:
        - wrench_out
        - fault_injected

    ``wrench_in`` [6]: the sensor's reading (f N, tau N m, TCP frame); ``wrench_out`` [6]:
    the reading delivered to the controller, same units and frame; ``fault_injected`` [1]:
    the code ``1 + FAULT_KINDS.index(kind)`` of the fault active now, 0 none (ground truth).

    ``wrench_out`` is a direct feedthrough of ``wrench_in`` at the sample instant (a sensor
    driver adds no cycle of delay; the controller's outputs come from its state, so there
    is no algebraic loop); the discrete state is the sample delivered at the last periodic
    event (``time_step``), which a stuck or dropping driver repeats.
    """

    def __init__(self, faults: list[SensorFaultConfig], *, time_step: float = 0.002):
        super().__init__()
        self.core = FaultInjectorCore(faults, time_step)
        self._in = self.DeclareVectorInputPort("wrench_in", 6)
        self._last = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self.core.time_step, offset_sec=0.0, update=self._update)
        self._out = self.DeclareVectorOutputPort("wrench_out", BasicVector(6), self._calc_out)
        self._fault_out = self.DeclareVectorOutputPort(
            "fault_injected", BasicVector(1), self._calc_fault,
            prerequisites_of_calc={self.time_ticket()})

    def _delivered(self, context) -> np.ndarray:
        k = self.core.sample_index(context.get_time())
        last = context.get_discrete_state(self._last).value()
        out, _ = self.core.apply(k, self._in.Eval(context), last)
        return out

    def _update(self, context, discrete_state):
        discrete_state.set_value(self._last, self._delivered(context))

    def _calc_out(self, context, output):
        output.SetFromVector(self._delivered(context))

    def _calc_fault(self, context, output):
        output.SetAtIndex(0, float(self.core.active(self.core.sample_index(context.get_time()))))
