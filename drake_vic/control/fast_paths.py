"""Which implementation of each controller core runs: the readable one, or its fast path.

Each of the five cores is written once in numpy in the paper's symbols (the readable core, the
one a reader checks against the paper). Where it pays in the loop (at least 10 us per 2 ms
cycle, measured side by side: ``docs/performance.md``), a private fast path computes the same
numbers (bitwise, or to 1e-12 relative; tested against the readable core on random inputs and
on inputs recorded in the loop) in another form. A system picks its core when it is built::

    AFO()                                   # the default of DEFAULT_FAST_PATHS
    with fast_paths(AFO=False):
        AFO()                               # the readable core, e.g. to measure both

The choice is made at construction only, so a run stays a pure function of its scenario.
Drake-free.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["DEFAULT_FAST_PATHS", "fast_paths", "use_fast_path"]

# system -> whether its fast path runs by default (the measurements: docs/performance.md)
DEFAULT_FAST_PATHS: dict[str, bool] = {
    "PeriodicDMP": True,
    "AFO": True,
    "AutonomyRegulator": True,
    "TankQP": True,
    "FDCC": True,
}

_overrides: dict[str, bool] = {}


def use_fast_path(system: str) -> bool:
    """Whether ``system`` (a key of :data:`DEFAULT_FAST_PATHS`) is built with its fast path."""
    if system not in DEFAULT_FAST_PATHS:
        raise ValueError(f"fast path of {system!r}: expected one of {sorted(DEFAULT_FAST_PATHS)}")
    return _overrides.get(system, DEFAULT_FAST_PATHS[system])


@contextlib.contextmanager
def fast_paths(**choice: bool) -> Iterator[None]:
    """Build systems inside this block with the given choice (``AFO=False``: readable)."""
    for system in choice:
        use_fast_path(system)  # names checked before anything changes
    saved = dict(_overrides)
    _overrides.update({k: bool(v) for k, v in choice.items()})
    try:
        yield
    finally:
        _overrides.clear()
        _overrides.update(saved)
