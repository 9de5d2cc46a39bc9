"""Closed loop, default profile: the circle taught on the board, then, while the robot wipes
alone, the board drops 2 cm in 0.2 s. The press depth follows the force error
(``PressOffset``): out of contact the desired pose goes ``k_f f_des`` = 3 cm/s deeper, so the
sponge touches again within a fraction of a second and presses 5 +- 1 N within 1 s of the
drop; with the depth held (``press_force_gain: 0``, the fixed offset) the robot reaches its
learned pose, ~1 cm above the dropped board, and wipes air (measured: 0.00 N to the end)."""

import numpy as np
import pytest

from drake_vic import load_scenario, run_scenario
from drake_vic.cli import summary_lines
from drake_vic.experiment.metrics import contact_force

DROP = 3.0  # s after the release

SCENARIO = f"""\
name: circle-board-drops
description: "the circle on the board, which drops 2 cm while the robot wipes alone"
standstill: 2.0
demonstrations:
  - name: circle
    shape: circle
    surface: board
    center: [0.0, -0.05]
    size: [0.05]
    period: 4.0
    cycles: 5
    press_depth: 0.015
    autonomous_duration: 6.0
board_moves:
  - after_demonstration: 0
    start: {DROP}
    duration: 0.2
    displacement: [0.0, 0.0, -0.02]
"""


def _run(tmp_path_factory, gain):
    path = tmp_path_factory.mktemp("drop") / "circle-board-drops.yaml"
    path.write_text(SCENARIO)
    scenario = load_scenario(path)
    if gain is not None:
        scenario.controller.press_force_gain = gain
    return run_scenario(scenario)


@pytest.fixture(scope="module")
def adaptive(tmp_path_factory):
    return _run(tmp_path_factory, None)


@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    return _run(tmp_path_factory, 0.0)


def _alone(run):
    return next(p for p in run.summary["phases"] if p["name"] == "auto:circle")


def _force_after_drop(run):
    t = run.log["t"]
    f = contact_force(np.asarray(run.log["contact_wrench"]))
    drop = next(p for p in run.summary["phases"] if p["name"] == "teach:circle")["end_s"] + DROP
    return t - drop, f


def test_contact_lost_is_pressed_again_within_a_second(adaptive):
    phase = _alone(adaptive)
    assert phase["learned"] is True and adaptive.log["autonomy"][-1] >= 0.95
    dt, f = _force_after_drop(adaptive)
    assert f[(dt >= -0.5) & (dt < 0.0)].min() > 4.0  # in contact before the drop
    lost = dt[(dt > 0.0) & (f < 1.0)]
    assert lost.size and lost[0] < 0.25  # the contact was lost as the board dropped
    back = dt[(dt > lost[0]) & (np.abs(f - 5.0) <= 1.0)]
    assert back.size and back[0] - lost[0] <= 1.0, (lost[0], back[:1])  # 5 +- 1 N in 1 s
    assert np.all(np.abs(f[dt >= 1.5] - 5.0) <= 1.0)  # and held there
    assert phase["longest_out_of_contact_s"] < 1.0
    v = adaptive.summary["constraint_violations"]
    assert v["tank_below_T_min"] == 0 and v["power_below_rho"] == 0  # within the bounds
    assert not any("OUT OF CONTACT" in line for line in summary_lines(adaptive.summary))


def test_with_the_depth_held_the_robot_wipes_air_and_the_summary_says_so(fixed):
    dt, f = _force_after_drop(fixed)
    assert np.all(f[dt >= 1.0] < 0.5)  # never back: the learned pose is above the board
    out = _alone(fixed)["longest_out_of_contact_s"]
    assert out > 2.0
    assert any(line.strip().startswith(f"OUT OF CONTACT while alone for {out:.1f} s")
               for line in summary_lines(fixed.summary))
