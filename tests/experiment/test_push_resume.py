"""A push on the robot running alone, nobody after it: the robot takes the task it held back
(autonomy_regulator_core.py, task_resume.py), closed loop. The case: draw 0 of the shipped
`robustness` sweep (a 12 cm line on the table at ~3.1 s, an 18 N push 3.7 s after the
release), where without the resume the robot stood compliant for the rest of the run."""

import numpy as np
import pytest

from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import build_timeline
from drake_vic.experiment.sweep_spec import load_sweep

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pushed_run():
    scenario = load_sweep("robustness").sample(0).scenario
    result = run_scenario(scenario)
    assert result.complete, result.reason
    return scenario, build_timeline(scenario), result


def test_pushed_and_left_it_takes_its_task_back(pushed_run):
    scenario, timeline, result = pushed_run
    log = result.log
    t, g, res = log["t"], log["autonomy"], log["resuming"]
    push = scenario.pushes[0]
    t_push = timeline.releases[0] + push.start
    end = t_push + push.duration
    assert np.all(g[(t >= t_push - 3.0) & (t < t_push)] >= 0.95)  # alone before it
    assert g[(t >= end) & (t < end + 1.0)].min() < 0.05  # handed back, as by a grasp
    start = t[(t >= end) & (res == 1.0)][0]  # the resume began ...
    back = t[(t > start) & (g >= 0.95)][0]  # ... and the task runs alone again
    # not before 1 s (resume_quiet_time) with gamma at 0
    assert np.all(g[(t >= start - 1.0) & (t < start)] == 0.0)
    # gamma 0 -> 0.9 at >= 3/4 of 1 /s (the held error halves the bracket at most), then the
    # walk back at 5 cm/s over at most the taught path's extent plus the robot's distance
    # from it, then 0.9 -> 0.95; 1 s of margin
    T_demo = timeline.demonstrated_period(0)
    taught = (t >= timeline.releases[0] - 3.0 * T_demo) & (t < timeline.releases[0])
    p = log["pose"][:, :3]
    extent = float(np.linalg.norm(p[taught].max(axis=0) - p[taught].min(axis=0)))
    away = float(np.min(np.linalg.norm(p[taught] - p[np.searchsorted(t, start)], axis=1)))
    assert back - start <= 0.9 / 0.75 + (extent + away) / 0.05 + 1.0
    # alone from then on, at the period it ran alone at before the push (the logged period
    # is the one the DMP is given), tracking as well as before
    before = (t >= t_push - 3.0) & (t < t_push)
    later = (t >= back + 3.0)
    assert later.sum() > 500 and np.all(g[later] >= 0.95)
    T0 = np.median(log["period"][before])
    assert abs(np.median(log["period"][later]) / T0 - 1.0) < 0.005
    e = log["pose"][:, :2] - log["pose_desired"][:, :2]
    rms = [float(np.sqrt(np.mean(np.sum(e[m] ** 2, axis=1)))) for m in (before, later)]
    assert rms[1] < 1.5 * rms[0] + 2e-4, rms
    v = result.summary["constraint_violations"]
    assert v["tank_below_T_min"] == 0 and v["power_below_rho"] == 0
