"""The run's progress line in words: learning, autonomous, and not learned when the person
let go before gamma reached 0.95 (no simulation: the timeline and gammas by hand)."""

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
