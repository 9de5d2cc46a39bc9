"""The fast-path registry: defaults, a scoped override, and bad names."""

import pytest

from drake_vic.control.fast_paths import DEFAULT_FAST_PATHS, fast_paths, use_fast_path


def test_override_is_scoped_and_restored():
    assert set(DEFAULT_FAST_PATHS) == {"PeriodicDMP", "AFO", "AutonomyRegulator", "TankQP",
                                       "FDCC"}
    before = use_fast_path("AFO")
    with fast_paths(AFO=not before):
        assert use_fast_path("AFO") is (not before)
        with fast_paths(AFO=before):
            assert use_fast_path("AFO") is before
        assert use_fast_path("AFO") is (not before)
    assert use_fast_path("AFO") is before


def test_unknown_system_is_named():
    with pytest.raises(ValueError, match="'Afo'.*expected one of"):
        use_fast_path("Afo")
    with pytest.raises(ValueError, match="'Tank'"):
        with fast_paths(Tank=False):
            pass
    assert use_fast_path("TankQP") is DEFAULT_FAST_PATHS["TankQP"]
