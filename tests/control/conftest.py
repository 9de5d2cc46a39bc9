"""Shared fixtures of the controller's tests."""

import pytest


@pytest.fixture(scope="session")
def loop_trace():
    """Inputs and states of the five systems recorded in a closed loop, cycle by cycle.

    20 s of the bench scenario (2 s still, 3 s approach, then teaching a 4 s line; the
    default profile finds the task period two periods into the strokes, at ~13 s, then the
    locked DMP learns, and gamma rises once it has learned a period, at ~17 s):
    ``trace[f"{system}/in/{port}"]`` (cycles, size), ``trace[f"{system}/x0/0"]`` the state
    before each update and ``x1/0`` after it (:mod:`drake_vic.perf.trace`). For checking a
    fast path against the readable core on inputs the loop really produces.
    """
    from drake_vic.perf import trace

    return trace.record_arrays(duration=20.0)
