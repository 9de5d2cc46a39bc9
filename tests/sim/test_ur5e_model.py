"""models/ur5e.urdf against Universal Robots' published UR5e data: forward kinematics of
tool0 in base_link equals the standard DH chain (written out here, independently of the
generator script and of drake_vic), and the joint limits, effort limits and masses are the
published values."""

import math

import numpy as np
import pytest

from drake_vic.paths import model_path

# UR5e DH table (Universal Robots, "DH parameters for calculations of kinematics and dynamics")
DH_D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
DH_A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
DH_ALPHA = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]
JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
          "wrist_2_joint", "wrist_3_joint"]
LINKS = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
         "wrist_3_link"]


def dh_transform(theta, d, a, alpha):
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha) as a 4x4 matrix."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def dh_fk(q):
    T = np.eye(4)
    for i in range(6):
        T = T @ dh_transform(q[i], DH_D[i], DH_A[i], DH_ALPHA[i])
    return T


@pytest.fixture(scope="module")
def plant():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(model_path("ur5e.urdf")))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    return plant


def test_fk_matches_dh_at_random_configurations(plant):
    context = plant.CreateDefaultContext()
    base = plant.GetFrameByName("base_link")
    tool0 = plant.GetFrameByName("tool0")
    rng = np.random.default_rng(12345)
    for _ in range(300):
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
        q[2] = rng.uniform(-math.pi, math.pi)
        plant.SetPositions(context, q)
        X = plant.CalcRelativeTransform(context, base, tool0)
        T = dh_fk(q)
        np.testing.assert_allclose(X.translation(), T[:3, 3], atol=1e-9, rtol=0)
        np.testing.assert_allclose(X.rotation().matrix(), T[:3, :3], atol=1e-9, rtol=0)


def test_fk_at_zero_is_the_published_home_pose(plant):
    # at q = 0 the UR5e is stretched along -x of the base: x = a2 + a3, y = -(d4 + d6),
    # z = d1 - d5 (worked out from the DH table by hand)
    context = plant.CreateDefaultContext()
    X = plant.CalcRelativeTransform(context, plant.GetFrameByName("base_link"),
                                    plant.GetFrameByName("tool0"))
    np.testing.assert_allclose(X.translation(), [-0.8172, -0.2329, 0.0628], atol=1e-12)


def test_joint_limits_are_present(plant):
    for i, name in enumerate(JOINTS):
        joint = plant.GetJointByName(name)
        limit = math.pi if name == "elbow_joint" else 2 * math.pi
        assert joint.position_lower_limits()[0] == pytest.approx(-limit, abs=1e-8)
        assert joint.position_upper_limits()[0] == pytest.approx(limit, abs=1e-8)
        assert joint.velocity_lower_limits()[0] == pytest.approx(-math.pi, abs=1e-8)
        assert joint.velocity_upper_limits()[0] == pytest.approx(math.pi, abs=1e-8)


def test_effort_limits_are_the_published_values(plant):
    from pydrake.multibody.tree import JointActuatorIndex

    expected = dict(zip(JOINTS, [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]))
    found = {}
    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        found[actuator.joint().name()] = actuator.effort_limit()
    assert found == expected


def test_link_masses_are_the_published_values(plant):
    masses = [plant.GetBodyByName(name).default_mass() for name in LINKS]
    np.testing.assert_allclose(masses, [3.761, 8.058, 2.846, 1.37, 1.3, 0.365], rtol=0, atol=1e-12)
