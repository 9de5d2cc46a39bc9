"""The run's progress line in words: learning, autonomous, and not learned when the person
let go before gamma reached 0.95 (no simulation: the timeline and gammas by hand)."""

import numpy as np

from drake_vic.experiment.run import LearningStatus
from drake_vic.experiment.scenario import DemonstrationConfig, Scenario, build_timeline


def _timeline():
    # grasp 1, path 4, release 8, alone until 14; grasp again 14, release 21, alone to 27
    demos = [DemonstrationConfig(name=n, center=[0.3, 0.0], size=[0.12], period=4.0,
                                 cycles=1.0, autonomous_duration=6.0) for n in ("a", "b")]
    return build_timeline(Scenario(standstill=1.0, demonstrations=demos))


def test_status_words_follow_gamma_and_the_release():
    status = LearningStatus(_timeline())
    assert status(0.5, 0.0) == ""
    assert status(5.0, 0.2) == "learning"
    assert status(7.5, 0.3) == "learning"  # the last word before the release: not autonomous
    assert status(9.0, 0.3) == "NOT LEARNED: let go before autonomy; the robot stays compliant"
    assert status(12.0, 0.96) == "autonomous"  # it got there after all
    assert status(13.0, 0.9) == "autonomous, gamma reduced"
    # the second demonstration: autonomous before the release
    assert status(20.5, 0.97) == "learned: autonomous"
    assert status(22.0, 0.97) == "autonomous"


def test_a_figure_is_rounded_to_its_decimals_unless_a_coarser_print_would_move():
    from drake_vic.experiment.run import round_figure

    # by hand: the unrounded example, and a tracking RMS in mm to the micrometre
    assert round_figure(11.548000000000002, 3) == 11.548
    assert round_figure(0.5707940060673516, 3) == 0.571
    # 0.4565 is 0.45649999... in binary: it prints "0.456" at 3 decimals where 0.456521...
    # prints "0.457", so one more decimal is kept
    assert round_figure(0.456521739, 4) == 0.45652
    rng = np.random.default_rng(7)
    plain = 0
    for x in rng.uniform(-1.0, 1.0, 2000) * 10.0 ** rng.integers(-3, 4, 2000):
        for d in (1, 2, 3, 4):
            r = round_figure(float(x), d)
            assert abs(r - x) <= 0.5 * 10.0 ** -d * (1 + 1e-9)
            plain += r == round(float(x), d)
            for j in range(d + 1):  # every coarser print of the value and its percentage
                assert f"{r:.{j}f}" == f"{x:.{j}f}"
                if j <= d - 2:
                    assert f"{100 * r:.{j}f}" == f"{100 * x:.{j}f}"
    assert plain >= 0.8 * 8000  # most figures carry just their decimals


def test_summary_rounding_follows_the_unit_of_each_key():
    from drake_vic.experiment.run import rounded_summary

    got = rounded_summary({
        "tracking_rms_plane_mm": 0.5707940060673516,  # 3 decimals: micrometres
        "phases": [{"period_estimated_s": 2.9750017963446953,  # 3: milliseconds
                    "force_median_N": 5.4740798020565755,  # 3: millinewtons
                    "demonstrated_periods_s": [3.017014804361418, 2.916040732263399]}],
        "booking_error_max": 3.1086244689504383e-15,  # no unit: four significant digits
        "cycles": 7501, "passed": True, "reason": "", "bad": float("nan")})
    assert got == {"tracking_rms_plane_mm": 0.571,
                   "phases": [{"period_estimated_s": 2.975, "force_median_N": 5.474,
                               "demonstrated_periods_s": [3.017, 2.916]}],
                   "booking_error_max": 3.109e-15, "cycles": 7501, "passed": True,
                   "reason": "", "bad": None}


def test_the_figure_names_the_phases_the_log_reaches():
    from drake_vic.experiment.figures import phase_spans

    log = {"t": np.arange(6) * 0.5, "phase": np.array([0, 0, 1, 1, 1, 2]),
           "phase_names": np.array(["standstill", "teach:edge", "auto:edge", "teach:more"])}
    assert phase_spans(log) == [("standstill", 0.0, 1.0), ("teach:edge", 1.0, 2.5),
                                ("auto:edge", 2.5, 2.5)]
