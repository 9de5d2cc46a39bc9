"""Learning outside the loop (drake_vic.experiment.offline_learning): the shape error
measure by hand, and issue 14's figure on the slow recording (slow)."""

import math

import numpy as np
import pytest

from drake_vic.experiment.offline_learning import _segment_of, shape_error
from drake_vic.experiment.offline_learning import teach_offline
from drake_vic.sim.human import HumanConfig
from drake_vic.sim.operator import hand_path_pose, segment_replace
from drake_vic.control.controller import controller_profile
from drake_vic.control.pose_math import rotation_to_quat


def _circle_segment():
    seg = _segment_of("circle", 0)
    return segment_replace(seg, human=HumanConfig())


@pytest.mark.parametrize("period_ratio", [1.0, 1.07])
def test_shape_error_ignores_phase_and_period_but_not_shape(period_ratio):
    # one "DMP" period: the demonstrated circle itself, started a third of a turn in and
    # run at another period: zero error at the best shift; pushed 2 mm along the world
    # z (off the path's every point by 2 mm): 2 mm
    seg = _circle_segment()
    T = seg.period
    T_dmp = period_ratio * T
    t = np.arange(0.0, T_dmp, 0.01)
    poses = []
    for ti in t:
        p, R = hand_path_pose(seg, ti / T_dmp * T + T / 3.0)
        poses.append(np.r_[p, rotation_to_quat(R)])
    poses = np.array(poses)
    pos, rot = shape_error(t, poses, T_dmp, seg)
    assert pos < 2e-4 and rot < 1e-3  # the shift grid (T / 4000) and the interpolation
    poses[:, 2] += 0.002
    pos, _ = shape_error(t, poses, T_dmp, seg)
    assert pos == pytest.approx(0.002, abs=2e-4)


@pytest.mark.slow
def test_slow_recording_learned_within_1_3_of_the_true_period():
    # issue 14: PeriodicDMP + AFO fed the slow recording (9 s, 22 x 14 cm, 3-D
    # orientation) for 10 periods then alone; the learned shape's error at the best time
    # shift within 1.3 x the error with the true period, in the default profile (the
    # fundamental selector, the phase lock). Measured: 9.1 mm against 8.0 mm (1.14; 7.6 mm
    # before the detection, hysteresis and window phase; the paper's selector: 54 mm, its
    # AFO reads 4.65 s at the release)
    seg = segment_replace(_segment_of("people-slow-loop", 0), human=HumanConfig(), period=9.0)
    controller = controller_profile("default")
    assert type(controller.afo.selector).__name__ == "FundamentalSelector"
    assert controller.dmp.phase_coupling > 0
    learned = teach_offline(seg, controller, cycles=10)
    true = teach_offline(seg, controller, cycles=10, period_source="true")
    assert abs(learned.period_error) < 0.02
    assert learned.channel_changes <= 1
    assert learned.shape_error_position <= 1.3 * true.shape_error_position
    assert true.shape_error_position < 0.015  # the DMP's own accuracy at 9 s, 25 kernels
    assert math.degrees(learned.shape_error_orientation) < 3.0


@pytest.mark.parametrize("seed, period", [(3, 2.5), (11, 6.0)])
def test_a_multi_harmonic_3d_motion_is_learned_as_with_the_true_phase(seed, period, tmp_path):
    # issue 29: a recorded-style motion of three harmonics per axis with the tool turning
    # about all three (harmonic_motion), repeated exactly, taught 8 periods then alone: the
    # DMP locked to the AFO's whole-pose phase learns it within 1.2 x the error of the same
    # DMP given the true period and phase (uncoupled, phi = Omega t: the reference, computed
    # without the AFO). Measured 1.00 x on both (1.05 / 1.14 mm); the phase it replaced
    # (the selected oscillator's, corrected towards one channel's fundamental): 1.98 and
    # 1.35 x (docs/design/afo.md)
    from drake_vic.sim.make_recordings import harmonic_motion
    from drake_vic.sim.operator import HandSegment
    from drake_vic.sim.recordings import save_recording

    path = save_recording(tmp_path / "motion.npz", *harmonic_motion(seed, period, 0.12))
    seg = HandSegment(shape="recorded", recording=str(path), period=period, cycles=8.0)
    controller = controller_profile("default")
    learned = teach_offline(seg, controller)
    true = teach_offline(seg, controller, period_source="true")
    assert abs(learned.period_error) < 0.02
    assert learned.shape_error_position <= 1.2 * true.shape_error_position, (
        learned.shape_error_position, true.shape_error_position)
    assert learned.shape_error_orientation <= 1.2 * true.shape_error_orientation + math.radians(0.1)


def test_the_incremental_dmp_after_two_periods_is_the_batch_fit_of_its_kernels(tmp_path):
    # issue 29: the DMP's per-kernel RLS (eq:dmpupdate, the profile's forgetting factor)
    # fed two periods of a multi-harmonic motion at its true period, against the same samples' targets fitted
    # at once (batch_reference): the batch form of the same per-kernel fit (each kernel's
    # weighted mean of f_d, as batch rhythmic DMPs fit it) within 1.1 x (measured 1.007);
    # the least-squares fit of the forcing term as a whole, numpy's lstsq, several times
    # better (measured 11 x): the per-kernel scheme smooths what its kernels overlap
    from drake_vic.experiment.offline_learning import batch_reference
    from drake_vic.sim.make_recordings import harmonic_motion
    from drake_vic.sim.operator import HandSegment
    from drake_vic.sim.recordings import save_recording

    path = save_recording(tmp_path / "motion.npz", *harmonic_motion(11, 6.0, 0.12))
    seg = HandSegment(shape="recorded", recording=str(path), period=6.0, cycles=2.0)
    r = batch_reference(seg)
    assert r["incremental_position"] <= 1.1 * r["lwr_position"], r
    assert r["global_position"] < 0.5 * r["incremental_position"], r
