"""The diagram's own small system: the press offset (by hand)."""

import math

import numpy as np
import pytest


@pytest.mark.parametrize("quaternion, z_axis", [
    ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # identity
    ((0.0, 1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),  # 180 deg about x: the tool points down
    ((math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0), (1.0, 0.0, 0.0)),  # 90 deg about y
])
def test_press_offset_moves_the_pose_along_its_z_axis(quaternion, z_axis):
    # by hand: p + gamma * offset * z_T, the orientation unchanged
    from drake_vic.experiment.diagram import PressOffset

    press = PressOffset(0.01)
    context = press.CreateDefaultContext()
    pose = np.r_[0.4, -0.1, 0.2, quaternion]
    press.GetInputPort("pose_desired").FixValue(context, pose)
    press.GetInputPort("autonomy").FixValue(context, [0.5])
    out = press.get_output_port().Eval(context)
    np.testing.assert_allclose(out[:3], pose[:3] + 0.005 * np.asarray(z_axis), atol=1e-15)
    np.testing.assert_array_equal(out[3:], pose[3:])
    pose[0] = np.nan  # a non-finite pose passes through unchanged (FDCC holds on it)
    press.GetInputPort("pose_desired").FixValue(context, pose)
    out = press.get_output_port().Eval(context)
    assert np.isnan(out[0])
    np.testing.assert_array_equal(out[1:], pose[1:])
