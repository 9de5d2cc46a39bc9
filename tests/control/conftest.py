"""Shared fixtures of the controller's tests."""

import numpy as np
import pytest


@pytest.fixture(scope="session")
def loop_trace(tmp_path_factory):
    """Inputs and states of the five systems recorded in a closed loop, cycle by cycle.

    16 s of the bench scenario (2 s still, 3 s approach, then teaching a 4 s line; the
    default profile finds the task period two periods into the strokes, at ~13 s, and only
    then does the locked DMP learn and gamma rise):
    ``trace[f"{system}/in/{port}"]`` (cycles, size), ``trace[f"{system}/x0/0"]`` the state
    before each update and ``x1/0`` after it (:mod:`drake_vic.perf.trace`). For checking a
    fast path against the readable core on inputs the loop really produces.
    """
    from drake_vic.perf import trace

    path = tmp_path_factory.mktemp("trace") / "loop.npz"
    trace.record(str(path), duration=16.0)
    data = np.load(path)
    return {k: data[k] for k in data.files}
