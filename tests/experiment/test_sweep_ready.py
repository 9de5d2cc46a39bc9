"""A run is a pure function of its typed config (what a distributed sweep needs): the same
scenario gives the same log, bit for bit, a second time in the same process and in a fresh
spawned process, and the config and the result pickle."""

import pickle
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import load_scenario

DURATION = 6.0  # standstill, the approach and the first second of teaching in contact
TIMING_KEYS = {"real_time_factor", "wall_time_s"}


def _run(scenario):
    return run_scenario(scenario, duration=DURATION)


def _same(a, b):
    assert a.log.keys() == b.log.keys()
    for key in a.log:
        np.testing.assert_array_equal(a.log[key], b.log[key], err_msg=key)
    strip = lambda s: {k: v for k, v in s.items() if k not in TIMING_KEYS}  # noqa: E731
    assert strip(a.summary) == strip(b.summary)


def test_same_config_same_log_in_process_and_in_a_fresh_process():
    scenario = load_scenario("edge")
    scenario.station.ft_force_noise_std = 0.2  # the seeded noise must be reproduced too
    first = _run(scenario)
    assert first.complete and len(first.log["t"]) == int(DURATION / 0.002) + 1
    assert np.any(first.log["operator_grasping"])  # the operator is teaching by the end
    _same(first, _run(scenario))  # nothing carried over from the first run
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        remote = pool.submit(_run, pickle.loads(pickle.dumps(scenario))).result()
    _same(first, remote)
    back = pickle.loads(pickle.dumps(first))
    _same(first, back)
