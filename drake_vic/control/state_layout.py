"""Named parts of a flat state vector: the one state-layout helper of the five systems.

Each controller system keeps its state in one Drake discrete-state group (so a context can be
saved, compared and resumed as one vector). :class:`StateLayout` names the parts of that
vector once, in order, and gives each part's index (a scalar) or slice (a vector, or an array
stored row-major)::

    layout = StateLayout(T=(), K=6, D=6, weights=(6, 25))
    x = layout.zeros()
    x[layout.T] = 1.0                 # a scalar part: an int index
    x[layout.K] = k                   # a vector part: a slice
    W = layout.view(x, "weights")     # an array part: a (6, 25) view into x
    x[layout.span("K", "D")]          # adjacent parts as one slice

Drake-free (numpy only); pydrake's ``namedview`` names scalar entries only, and the cores must
import without pydrake.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["StateLayout"]


class StateLayout:
    """The named, ordered parts of a flat state vector.

    Args:
        **parts: ``name=shape`` in storage order; ``()`` a scalar (indexed by an ``int``),
            ``n`` a vector of ``n`` entries, ``(n, m)`` an array stored row-major (both
            indexed by a ``slice``).
    """

    def __init__(self, **parts: int | tuple[int, ...]):
        self._index: dict[str, int | slice] = {}
        self._shape: dict[str, tuple[int, ...]] = {}
        start = 0
        for name, shape in parts.items():
            shape = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(shape)
            if any(n < 0 for n in shape):
                raise ValueError(f"StateLayout part {name!r}: expected sizes >= 0, got {shape}")
            size = math.prod(shape)
            if name.startswith("_") or hasattr(StateLayout, name) or name == "size":
                raise ValueError(f"StateLayout part {name!r}: the name is taken by the layout "
                                 "itself (choose another)")
            self._index[name] = start if shape == () else slice(start, start + size)
            self._shape[name] = shape
            start += size
        self.size = start
        # each part as a plain attribute: ``layout.K`` is read per cycle, a dict lookup
        # through __getattr__ cost ~1.7 us
        self.__dict__.update(self._index)

    def __getattr__(self, name: str) -> int | slice:
        # only reached when ``name`` is not a part (parts are instance attributes)
        raise AttributeError(f"the state layout has no part {name!r}")

    def __getitem__(self, name: str) -> int | slice:
        return self._index[name]

    def __contains__(self, name: str) -> bool:
        return name in self._index

    @property
    def names(self) -> tuple[str, ...]:
        """The parts' names in storage order."""
        return tuple(self._index)

    def shape(self, name: str) -> tuple[int, ...]:
        """The shape of part ``name`` (``()`` for a scalar)."""
        return self._shape[name]

    def span(self, first: str, last: str) -> slice:
        """One slice over the adjacent parts ``first`` .. ``last`` (inclusive)."""
        a, b = self._index[first], self._index[last]
        start = a if isinstance(a, int) else a.start
        stop = b + 1 if isinstance(b, int) else b.stop
        if stop <= start:
            raise ValueError(f"StateLayout.span: {last!r} is stored before {first!r}")
        return slice(start, stop)

    def view(self, x: np.ndarray, name: str) -> np.ndarray:
        """Part ``name`` of ``x`` with its shape, a view (writes go into ``x``)."""
        index = self._index[name]
        if isinstance(index, int):
            return x[index:index + 1].reshape(())
        return x[index].reshape(self._shape[name])

    def zeros(self) -> np.ndarray:
        """A state vector of zeros."""
        return np.zeros(self.size)

    def __repr__(self) -> str:
        parts = ", ".join(f"{n}={self._shape[n]}" for n in self._index)
        return f"StateLayout({parts}; size={self.size})"
