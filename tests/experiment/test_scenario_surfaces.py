"""Scenario fields of the simulated cell: sensor faults from YAML, the surfaces' extents
against the model files, and demonstrations that leave their surface."""

import pytest

from drake_vic.config_util import ConfigError
from drake_vic.sim.fault_injection import SensorFaultConfig


# ------------------------------------------------------------------ scenario fields


def test_scenario_sensor_faults_from_yaml(tmp_path):
    from drake_vic.experiment.scenario import load_scenario

    f = tmp_path / "s.yaml"
    f.write_text("sensor_faults:\n  - {kind: bias_step, start: 2.5, duration: 0.3, "
                 "value: 40.0, axes: [1]}\n")
    s = load_scenario(f)
    assert s.sensor_faults == [SensorFaultConfig("bias_step", 2.5, 0.3, 40.0, [1])]
    f.write_text("sensor_faults:\n  - {kind: dropped, value: 2.0}\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert str(f) in msg and "sensor_faults[0].value" in msg and "2.0" in msg


def _box_top_extent(sdf_name, link_collisions):
    """Half-extents (x, y) of the union of the named collision boxes of a model file
    (read as text: the files use the undeclared ``drake:`` prefix)."""
    import re

    from drake_vic.paths import model_path

    text = model_path(sdf_name).read_text()
    xs, ys, zs = [], [], []
    for name, body in re.findall(r'<collision name="([^"]+)">(.*?)</collision>', text, re.S):
        if name not in link_collisions:
            continue
        pose = [float(v) for v in re.search(r"<pose>(.*?)</pose>", body).group(1).split()]
        size = [float(v) for v in re.search(r"<size>(.*?)</size>", body).group(1).split()]
        xs += [pose[0] - size[0] / 2, pose[0] + size[0] / 2]
        ys += [pose[1] - size[1] / 2, pose[1] + size[1] / 2]
        zs += [pose[2] - size[2] / 2]
    return max(xs), max(ys), -min(zs)  # the last: the depth of its bottom below the top


def test_surface_extents_match_the_models():
    from drake_vic.sim.surfaces import surface_by_name

    for name, sdf, boxes in (
            ("table", "table.sdf", {"top_collision"}), ("board", "board.sdf", {"board_collision"}),
            # T-slot: 0.45 m long; the 90 mm profile's sides reach y = +-(0.039 + 0.006)
            ("tslot", "tslot_profile.sdf", {"core_collision", "side_up_p_collision",
                                            "side_up_n_collision"})):
        hx, hy, depth = _box_top_extent(sdf, boxes)
        s = surface_by_name(name)
        assert s.half_extents == pytest.approx((hx, hy)), name
        assert s.thickness == pytest.approx(depth), name


@pytest.mark.parametrize("demo, ok", [
    ("{surface: board, center: [0.15, 0.0], size: [0.15]}", False),  # x up to 0.225 > 0.2
    ("{surface: board, center: [0.12, 0.0], size: [0.15]}", True),  # x up to 0.195
    ("{surface: board, center: [0.0, 0.0], size: [0.15], direction_deg: 90}", True),
    ("{surface: board, shape: circle, center: [0.0, 0.1], size: [0.03]}", False),  # y 0.16
    ("{surface: tslot, center: [0.0, 0.0], size: [0.1], direction_deg: 90}", False),
    ("{surface: table, center: [0.45, 0.0], size: [0.2]}", False),  # past the table edge
])
def test_demonstration_off_its_surface(tmp_path, demo, ok):
    from drake_vic.experiment.scenario import load_scenario

    f = tmp_path / "s.yaml"
    f.write_text(f"demonstrations:\n  - {demo}\n")
    if ok:
        load_scenario(f)
        return
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert str(f) in msg and "demonstrations[0].center" in msg and "expected within" in msg
