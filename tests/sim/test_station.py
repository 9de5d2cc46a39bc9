"""The simulated wiping station: directives, ports, layout, F/T sensor, steady contact, board.

Expected values are worked out independently of the station code: by hand (wrench shifts,
the tool's weight), from Drake's own kinematics (plant frames), or from a second physical
measurement (the board's drive sag times its stiffness is the contact force on it)."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.sim import station as st
from drake_vic.sim.ft_reading import ft_reading_matrix, noise_block
from drake_vic.sim import ur5e_kinematics as kin
from drake_vic.sim.station import StationConfig

DT = 0.002


def _quat_to_R(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _run(config, q_command, *, duration, operator_wrench=None, board_displacement=None,
         start_q=None, ramp=None):
    """Simulates the station holding ``q_command`` (or ramping to it); logs every port."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (
        ConstantVectorSource,
        LogVectorOutput,
        TrajectorySource,
    )
    from pydrake.trajectories import PiecewisePolynomial

    builder = DiagramBuilder()
    handles = st.AddWipingStation(builder, config)
    q_start = np.asarray(config.initial_joint_positions if start_q is None else start_q)
    if ramp is None:
        source = builder.AddSystem(ConstantVectorSource(np.asarray(q_command)))
    else:
        t0, t1 = ramp
        times = [0.0, t0, t1, t1 + 100.0]
        knots = [q_start, q_start, q_command, q_command]
        if t0 == 0.0:
            times, knots = times[1:], knots[1:]
        traj = PiecewisePolynomial.FirstOrderHold(times, np.array(knots).T)
        source = builder.AddSystem(TrajectorySource(traj))
    builder.Connect(source.get_output_port(), handles.inputs["joint_position_command"])
    if operator_wrench is not None:
        w = builder.AddSystem(ConstantVectorSource(np.asarray(operator_wrench, dtype=float)))
        builder.Connect(w.get_output_port(), handles.inputs["operator_wrench"])
    if board_displacement is not None:
        b = builder.AddSystem(ConstantVectorSource(np.asarray(board_displacement, dtype=float)))
        builder.Connect(b.get_output_port(), handles.inputs["board_displacement"])
    names = ["wrench_measured", "contact_wrench", "tcp_pose_world", "board_pose",
             "pose_measured", "joint_position_measured"]
    loggers = {n: LogVectorOutput(handles.outputs[n], builder, publish_period=DT)
               for n in names}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    handles.set_default_state(handles.plant.GetMyMutableContextFromRoot(context), q_start)
    simulator.AdvanceTo(duration)
    logs = {n: lg.FindLog(context) for n, lg in loggers.items()}
    t = logs["wrench_measured"].sample_times()
    return t, {n: log.data() for n, log in logs.items()}, handles, context


@pytest.fixture(scope="module")
def config():
    return StationConfig()


@pytest.fixture(scope="module")
def pressed(config):
    """The sponge ramped down to a commanded TCP 1 cm into the board, then held."""
    noisy = StationConfig(ft_force_noise_std=0.2, ft_torque_noise_std=0.01,
                          ft_bias=[0.3, -0.2, 0.1, 0.01, 0.0, -0.02], seed=7)
    q_press = st.press_configuration(noisy, 0.01)
    return _run(noisy, q_press, duration=3.5, ramp=(0.2, 1.2)), noisy


# ---------------------------------------------------------------------------------------
# configuration, ports, layout
# ---------------------------------------------------------------------------------------


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="sponge_hydroelastic_modulus"):
        StationConfig(sponge_hydroelastic_modulus=-1.0).validate()
    with pytest.raises(ConfigError, match="servo_kp"):
        StationConfig(servo_kp=[1.0] * 5).validate()
    StationConfig().validate()


def test_make_wiping_station_ports():
    diagram = st.MakeWipingStation(StationConfig())
    assert diagram.get_name() == "wiping_station"
    inputs = {"joint_position_command": 6, "operator_wrench": 6, "board_displacement": 3}
    for name, size in inputs.items():
        assert diagram.GetInputPort(name).size() == size
    outputs = {"joint_position_measured": 6, "joint_velocity_measured": 6, "pose_measured": 7,
               "twist_measured": 6, "wrench_measured": 6, "contact_wrench": 6,
               "handle_pose": 7, "handle_twist": 6, "tcp_pose_world": 7, "board_pose": 7}
    for name, size in outputs.items():
        assert diagram.GetOutputPort(name).size() == size
    for name in ("query_object", "plant_state"):
        diagram.GetOutputPort(name)


def _welds(directives):
    """``child -> X_PC`` (RigidTransform) of every add_weld of the directives."""
    from pydrake.math import RigidTransform

    return {d.add_weld.child: (d.add_weld.X_PC.GetDeterministicValue() if d.add_weld.X_PC
                               else RigidTransform())
            for d in directives.directives if d.add_weld is not None}


def test_the_directives_file_is_the_default_cell():
    # models/wiping_station.dmd.yaml on its own (as Drake's tools load it) welds the base
    # and the surfaces where StationConfig's defaults put them, to the last bit
    from pydrake.multibody.parsing import LoadModelDirectives

    from drake_vic.paths import model_path

    file_welds = _welds(LoadModelDirectives(model_path(st.STATION_DIRECTIVES)))
    config_welds = _welds(st.station_directives(StationConfig()))
    assert list(file_welds) == list(config_welds)
    for child, X in file_welds.items():
        np.testing.assert_array_equal(X.GetAsMatrix4(), config_welds[child].GetAsMatrix4())
    np.testing.assert_array_equal(file_welds["ur5e::base_link"].GetAsMatrix4(),
                                  st.X_WB(StationConfig()).GetAsMatrix4())
    # the sensor body sits on the flange, no offset
    np.testing.assert_array_equal(file_welds["wiping_tool::ft_sensor"].GetAsMatrix4(),
                                  np.eye(4))


def test_the_directives_load_every_model_from_the_models_package():
    from pydrake.multibody.parsing import LoadModelDirectives

    from drake_vic.paths import MODELS_PACKAGE, model_path, models_dir

    directives = LoadModelDirectives(model_path(st.STATION_DIRECTIVES)).directives
    files = [d.add_model.file for d in directives if d.add_model is not None]
    shipped = sorted(p.name for p in models_dir().iterdir() if p.suffix in (".urdf", ".sdf"))
    assert sorted(files) == [f"package://{MODELS_PACKAGE}/{name}" for name in shipped]
    assert f"<name>{MODELS_PACKAGE}</name>" in model_path("package.xml").read_text()


def test_configured_poses_move_the_welds():
    # every config-posed weld (base, table, board base, T-slot) lands in the plant at the
    # configured pose (rotated and moved off the defaults), as surface_top_frame and X_WB
    # say; the board still rides on its joints
    from pydrake.math import RollPitchYaw, RotationMatrix
    from pydrake.systems.framework import DiagramBuilder

    cfg = StationConfig(base_position=[0.02, -0.01, 1.72], base_rpy=[math.pi, 0.02, -0.1],
                        table_top_position=[0.16, 0.01, 0.74], table_rpy=[0.0, 0.01, 0.2],
                        board_top_position=[0.35, 0.2, 0.76], board_rpy=[0.05, 0.0, 0.4],
                        tslot_top_position=[0.4, -0.22, 0.83], tslot_rpy=[0.0, 0.0, -0.3])
    handles = st.AddWipingStation(DiagramBuilder(), cfg)
    plant = handles.plant
    context = plant.CreateDefaultContext()
    frames = {"table": ("table_link", handles.table), "board": ("board_base", handles.board),
              "tslot": ("tslot_link", handles.tslot)}
    for name, (frame, instance) in frames.items():
        X = plant.GetFrameByName(frame, instance).CalcPoseInWorld(context)
        np.testing.assert_array_equal(X.GetAsMatrix4(),
                                      st.surface_top_frame(cfg, name).GetAsMatrix4())
        np.testing.assert_allclose(X.translation(), getattr(cfg, f"{name}_top_position"),
                                   atol=1e-15)
        np.testing.assert_allclose(
            X.rotation().matrix(), RotationMatrix(RollPitchYaw(getattr(cfg, f"{name}_rpy")))
            .matrix(), atol=1e-15)
    X = handles.base_frame.CalcPoseInWorld(context)
    np.testing.assert_array_equal(X.GetAsMatrix4(), st.X_WB(cfg).GetAsMatrix4())
    np.testing.assert_allclose(X.rotation().matrix(),
                               RotationMatrix(RollPitchYaw(cfg.base_rpy)).matrix(), atol=1e-15)
    assert [plant.GetJointByName(n, handles.board).type_name()
            for n in ("board_x", "board_y", "board_z")] == ["prismatic"] * 3


def test_initial_tcp_points_down_above_the_board(config):
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    handles = st.AddWipingStation(builder, config)
    plant = handles.plant
    context = plant.CreateDefaultContext()
    X_WT = handles.tcp_frame.CalcPoseInWorld(context)
    top = st.surface_top_frame(config, "board")
    # TCP z = world -z, 5 cm above the centre of the board's top face (rounding of q0: 1e-4)
    np.testing.assert_allclose(X_WT.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-4)
    np.testing.assert_allclose(X_WT.translation(), top.translation() + [0, 0, 0.05], atol=1e-4)
    # the wrist is far from its singularity (wrist_2 = +-pi/2) and the elbow bent
    q = np.asarray(config.initial_joint_positions)
    assert abs(abs(q[4]) - math.pi / 2) < 0.1 and abs(q[2]) > 0.5
    # base_link hangs from the ceiling, z down
    np.testing.assert_allclose(st.X_WB(config).rotation().matrix()[:, 2], [0, 0, -1],
                               atol=1e-12)
    # the contract's tool frames
    X_tool0_tcp = plant.CalcRelativeTransform(context, handles.tool0_frame, handles.tcp_frame)
    np.testing.assert_allclose(X_tool0_tcp.GetAsMatrix4(),
                               np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.16],
                                         [0, 0, 0, 1.0]]), atol=1e-12)
    X_tool0_handle = plant.CalcRelativeTransform(context, handles.tool0_frame,
                                                 handles.handle_frame)
    np.testing.assert_allclose(X_tool0_handle.GetAsMatrix4(),
                               kin.X_tool0_handle().GetAsMatrix4(), atol=1e-12)


def test_handle_ground_truth_matches_the_plant(config):
    # handle_pose / handle_twist (world) against the plant's handle frame, arm moving
    diagram = st.MakeWipingStation(config)
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm = plant.GetModelInstanceByName("ur5e")
    handle = plant.GetFrameByName("handle")
    rng = np.random.default_rng(5)
    q0 = np.asarray(config.initial_joint_positions)
    for _ in range(5):
        plant.SetPositions(plant_context, arm, q0 + rng.uniform(-0.3, 0.3, 6))
        plant.SetVelocities(plant_context, arm, rng.uniform(-1.0, 1.0, 6))
        pose = diagram.GetOutputPort("handle_pose").Eval(context)
        twist = diagram.GetOutputPort("handle_twist").Eval(context)
        X_WH = handle.CalcPoseInWorld(plant_context)
        np.testing.assert_allclose(pose[:3], X_WH.translation(), atol=1e-12)
        np.testing.assert_allclose(_quat_to_R(pose[3:]), X_WH.rotation().matrix(), atol=1e-12)
        V_WH = handle.CalcSpatialVelocityInWorld(plant_context)
        np.testing.assert_allclose(twist[:3], V_WH.translational(), atol=1e-12)
        np.testing.assert_allclose(twist[3:], V_WH.rotational(), atol=1e-12)


def test_tcp_and_board_ground_truth_match_the_plant(config):
    # tcp_pose_world and board_pose (world) against the plant's own frames, arm moving and
    # board displaced: the ground truth is computed from the joint states, not the plant's
    # body poses, so this is a second method
    diagram = st.MakeWipingStation(config)
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm = plant.GetModelInstanceByName("ur5e")
    board = plant.GetModelInstanceByName("board")
    tcp = plant.GetFrameByName("tcp")
    top = plant.GetFrameByName("top_center", board)
    rng = np.random.default_rng(7)
    q0 = np.asarray(config.initial_joint_positions)
    for _ in range(5):
        plant.SetPositions(plant_context, arm, q0 + rng.uniform(-0.3, 0.3, 6))
        plant.SetVelocities(plant_context, arm, rng.uniform(-1.0, 1.0, 6))
        plant.SetPositions(plant_context, board, rng.uniform(-0.05, 0.05, 3))
        pose = diagram.GetOutputPort("tcp_pose_world").Eval(context)
        X_WT = tcp.CalcPoseInWorld(plant_context)
        np.testing.assert_allclose(pose[:3], X_WT.translation(), atol=1e-12)
        np.testing.assert_allclose(_quat_to_R(pose[3:]), X_WT.rotation().matrix(), atol=1e-12)
        board_pose = diagram.GetOutputPort("board_pose").Eval(context)
        X_Wb = top.CalcPoseInWorld(plant_context)
        np.testing.assert_allclose(board_pose[:3], X_Wb.translation(), atol=1e-12)
        np.testing.assert_allclose(_quat_to_R(board_pose[3:]), X_Wb.rotation().matrix(),
                                   atol=1e-12)
        assert board_pose[3] >= 0.0


# ---------------------------------------------------------------------------------------
# F/T sensor
# ---------------------------------------------------------------------------------------


def test_free_space_sensor_reads_zero_after_gravity_compensation(config):
    # holding the initial pose in free space: the sensor must cancel the tool's weight
    # (0.21 kg * 9.81 = 2.06 N, so an uncompensated sensor would fail)
    _t, logs, handles, _ = _run(config, config.initial_joint_positions, duration=0.5)
    assert handles.tool_body.default_mass() * 9.81 > 2.0
    w = logs["wrench_measured"][:, -1]
    np.testing.assert_allclose(w, np.zeros(6), atol=1e-4)
    np.testing.assert_allclose(logs["contact_wrench"][:, -1], np.zeros(6), atol=1e-12)


def test_operator_wrench_is_read_at_the_tcp(config):
    # a known wrench (world frame) at the handle, free space; once the robot holds still the
    # sensor reads it at the TCP in the TCP frame. By hand: f_T = R_TW f_W and
    # tau_T = R_TW (tau_W + p_TH_W x f_W), with p_TH = (0, 0, 0.0735 - 0.16) in T.
    f_W = np.array([3.0, -2.0, 4.0])
    tau_W = np.array([0.1, 0.2, -0.05])
    _t, logs, _, _ = _run(config, config.initial_joint_positions, duration=1.0,
                         operator_wrench=np.r_[f_W, tau_W])
    R_WT = _quat_to_R(logs["tcp_pose_world"][3:, -1])
    p_TH_W = R_WT @ np.array([0.0, 0.0, 0.0735 - 0.16])
    m = np.array([p_TH_W[1] * f_W[2] - p_TH_W[2] * f_W[1],
                  p_TH_W[2] * f_W[0] - p_TH_W[0] * f_W[2],
                  p_TH_W[0] * f_W[1] - p_TH_W[1] * f_W[0]])
    expected = np.r_[R_WT.T @ f_W, R_WT.T @ (tau_W + m)]
    np.testing.assert_allclose(logs["wrench_measured"][:, -1], expected, atol=2e-3)
    # and it is not just the world wrench copied (the TCP frame is flipped: z down)
    assert abs(logs["wrench_measured"][2, -1] - f_W[2]) > 1.0


def test_sensor_equals_contact_wrench_within_noise(pressed):
    (t, logs, _, _), cfg = pressed
    steady = t >= 1.5
    diff = logs["wrench_measured"][:, steady] - logs["contact_wrench"][:, steady]
    n = diff.shape[1]
    std = np.array([cfg.ft_force_noise_std] * 3 + [cfg.ft_torque_noise_std] * 3)
    # mean of the difference = the configured bias (4 sigma of the mean), spread = the noise
    np.testing.assert_array_less(np.abs(diff.mean(axis=1) - cfg.ft_bias), 4 * std / math.sqrt(n))
    np.testing.assert_allclose(diff.std(axis=1), std, rtol=0.1)
    # in contact the wrench is far above the noise
    assert logs["contact_wrench"][2, steady].max() < -3.0


def test_noise_is_deterministic_in_the_seed():
    a = noise_block(7, 3, 16)
    np.testing.assert_array_equal(a, noise_block(7, 3, 16))
    assert not np.allclose(a, noise_block(8, 3, 16))
    assert not np.allclose(a, noise_block(7, 4, 16))


def test_sensor_update_is_the_reference_reading_plus_bias_and_noise():
    # the FTSensor system's cycle (floats) against ft_reading_at_tcp (numpy) on the plant's
    # own reaction and pose, arm moving and pushed, with bias and noise on: sample k reads
    # reference + bias + std * _noise_block(seed, 0)[k]
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce

    cfg = StationConfig(ft_force_noise_std=0.3, ft_torque_noise_std=0.02,
                        ft_bias=[0.5, -0.2, 0.1, 0.01, 0.02, -0.03], seed=11)
    diagram = st.MakeWipingStation(cfg)
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    sensor = diagram.GetSubsystemByName("ft_sensor")
    pc = plant.GetMyMutableContextFromRoot(context)
    sc = sensor.GetMyMutableContextFromRoot(context)
    arm = plant.GetModelInstanceByName("ur5e")
    tool = plant.GetBodyByName("tool")
    weld = plant.GetJointByName("ft_sensor_weld")
    X_CJc = weld.frame_on_child().GetFixedPoseInBodyFrame()
    X_CT = plant.GetFrameByName("tcp").GetFixedPoseInBodyFrame()
    R_CJc = X_CJc.rotation().matrix()
    p_JcScm = R_CJc.T @ (tool.default_com() - X_CJc.translation())
    p_JcT = R_CJc.T @ (X_CT.translation() - X_CJc.translation())
    R_JcT = R_CJc.T @ X_CT.rotation().matrix()
    std = np.array([0.3] * 3 + [0.02] * 3)
    noise = noise_block(11, 0, 1024) * std
    rng = np.random.default_rng(2)
    q0 = np.asarray(cfg.initial_joint_positions)
    push = ExternallyAppliedSpatialForce()
    push.body_index = tool.index()
    for k in range(4):
        plant.SetPositions(pc, arm, q0 + rng.uniform(-0.3, 0.3, 6))
        plant.SetVelocities(pc, arm, rng.uniform(-0.5, 0.5, 6))
        push.F_Bq_W = SpatialForce(rng.normal(0, 0.5, 3), rng.normal(0, 5, 3))
        plant.get_applied_spatial_force_input_port().FixValue(pc, [push])
        F = plant.get_reaction_forces_output_port().Eval(pc)[int(weld.index())]
        R_WC = plant.EvalBodyPoseInWorld(pc, tool).rotation().matrix()
        expected = st.ft_reading_at_tcp(
            np.r_[F.rotational(), F.translational()], R_WC @ R_CJc, tool.default_mass(),
            p_JcScm, p_JcT, R_JcT, np.array([0.0, 0.0, -9.81]))
        expected += np.asarray(cfg.ft_bias) + noise[k]
        sc.get_mutable_discrete_state(1).SetAtIndex(0, k)
        update = sensor.EvalUniquePeriodicDiscreteUpdate(sc)
        np.testing.assert_allclose(update.get_vector(0).get_value(), expected, atol=1e-12)
        assert update.get_vector(1).GetAtIndex(0) == k + 1


def test_ft_core_by_hand():
    # tool at rest, sensor frame = world (R = I), only gravity on a 0.5 kg tool whose centre
    # of mass is 0.1 m below Jc along -z... the reaction balances the weight exactly:
    # F_joint = +m g up, tau = 0 (CoM on the z axis): the compensated reading is zero.
    m, g = 0.5, np.array([0.0, 0.0, -9.81])
    F = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, m * 9.81]
    zero = st.ft_reading_at_tcp(F, np.eye(3), m, np.array([0, 0, -0.1]), np.array([0, 0, 0.2]),
                                np.eye(3), g)
    np.testing.assert_allclose(zero, np.zeros(6), atol=1e-12)
    # plus a 2 N push along +x at the TCP (0.2 m along z): the joint carries -2 N in x and
    # a moment about Jc of r x f = (0,0,0.2) x (-2,0,0)... reaction tau_J = -(0.2 * 2) on y.
    F2 = F + np.r_[0.0, -0.4, 0.0, -2.0, 0.0, 0.0]
    w = st.ft_reading_at_tcp(F2, np.eye(3), m, np.array([0, 0, -0.1]), np.array([0, 0, 0.2]),
                             np.eye(3), g)
    np.testing.assert_allclose(w, [2.0, 0, 0, 0, 0, 0], atol=1e-12)


def test_ft_reading_matrix_matches_the_reference_function():
    # the sensor applies ft_reading_at_tcp as one 6 x 9 matrix on (F, R_WC^T g)
    rng = np.random.default_rng(8)
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    def rotation():
        q = rng.normal(size=4)
        return RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()

    m, p_S, p_T, R_JcT, R_CJc = 0.3, rng.normal(size=3), rng.normal(size=3), rotation(), rotation()
    M = ft_reading_matrix(m, p_S, p_T, R_JcT, R_CJc)
    g = np.array([0.0, 0.0, -9.81])
    for _ in range(20):
        F, R_WC = rng.normal(size=6) * 10.0, rotation()
        expected = st.ft_reading_at_tcp(F, R_WC @ R_CJc, m, p_S, p_T, R_JcT, g)
        np.testing.assert_allclose(M @ np.r_[F, R_WC.T @ g], expected, atol=1e-12)


# ---------------------------------------------------------------------------------------
# contact: steady force, Newton's third law on the board
# ---------------------------------------------------------------------------------------


def test_pressing_one_cm_gives_a_steady_contact_force(pressed):
    (t, logs, _, _), _cfg = pressed
    window = (t >= 1.5) & (t <= 3.5)  # 2 s of holding
    fz = logs["contact_wrench"][2, window]  # tcp z points into the board: f_z < 0
    assert np.all(fz < 0.0), "sign flip: the sponge lost contact"
    mean = fz.mean()
    spread = (fz.max() - fz.min()) / abs(mean)
    assert spread < 0.10, f"spread {spread:.3f} of {mean:.3f} N"
    assert 3.0 < -mean < 15.0  # a dish sponge pressed 1 cm: a few newtons
    # the TCP really is ~1 cm into the board's top face (servo + board compliance: < 1 mm)
    depth = logs["board_pose"][2, window] - logs["tcp_pose_world"][2, window]
    np.testing.assert_allclose(depth, 0.01, atol=1e-3)


def test_the_sponge_holds_more_force_the_deeper_it_is_pressed(config):
    # a real sponge on its holder pushes back harder the more it is squeezed, through its
    # whole 3 cm; Drake's box field peaks at half the box's thickness, so a 3 cm collision
    # box held less force beyond 1.5 cm (7.9 N at 1.5 cm, 3.1 N at 2 cm) and passed through
    # the surface: the station's 6 cm box must keep growing
    forces, depths = [], []
    for command in (0.010, 0.015, 0.020, 0.025):
        t, logs, _, _ = _run(config, st.press_configuration(config, command), duration=1.6,
                             ramp=(0.2, 1.2))
        hold = t >= 1.4
        forces.append(-logs["contact_wrench"][2, hold].mean())
        depths.append((logs["board_pose"][2, hold] - logs["tcp_pose_world"][2, hold]).mean())
    assert np.all(np.diff(depths) > 0.003), depths  # each press deeper than the last
    assert np.all(np.diff(forces) > 0.5), forces  # N: and pushing back harder
    assert depths[-1] > 0.02  # past the half thickness, well into the sponge


def test_contact_force_equals_the_board_drive_sag(pressed):
    # the board sits on PD drives (gravity fed forward): at rest the force the tool pushes
    # on it balances the drive, board_kp * (target - position): the force on the board is
    # board_kp * sag, and by Newton's third law
    # that is minus the contact wrench on the tool (expressed in world here).
    (_t, logs, _, _), cfg = pressed
    i = -1
    R_WT = _quat_to_R(logs["tcp_pose_world"][3:, i])
    f_tool_W = R_WT @ logs["contact_wrench"][:3, i]
    sag = logs["board_pose"][:3, i] - np.asarray(cfg.board_top_position)
    np.testing.assert_allclose(-f_tool_W, cfg.board_kp * sag, rtol=0.01, atol=0.01)


def test_board_follows_the_displacement_and_does_not_sag(config):
    d = np.array([0.02, -0.015, 0.01])
    _, logs, _, _ = _run(config, config.initial_joint_positions, duration=0.6,
                         board_displacement=d)
    np.testing.assert_allclose(logs["board_pose"][:3, -1],
                               np.asarray(config.board_top_position) + d, atol=2e-5)
    # no displacement: the board stays where configured (gravity fed forward)
    _t, logs, _, _ = _run(config, config.initial_joint_positions, duration=0.3)
    np.testing.assert_allclose(logs["board_pose"][:3], np.tile(
        np.asarray(config.board_top_position)[:, None], (1, logs["board_pose"].shape[1])),
        atol=1e-6)


def test_config_loads_from_yaml():
    from drake_vic.config_util import load_config

    cfg = load_config(StationConfig, data="friction: 0.3\nbase_position: [0.0, 0.0, 1.8]\n")
    assert cfg.friction == 0.3 and cfg.base_position == [0.0, 0.0, 1.8]
    assert cfg.time_step == 0.002  # the rest stays default
    with pytest.raises(ConfigError, match="friction"):
        load_config(StationConfig, data="friction: -0.3\n")


def test_pose_quaternion_is_continuous_with_the_tool_pointing_down(config):
    # in world the TCP pointing down has a quaternion with w ~ 0: a "w >= 0" sign rule would
    # flip it whenever w crosses 0. Tilt wrist_2 through the initial pose in small steps:
    # successive quaternions must stay in one hemisphere (w does cross 0) and each must give
    # the plant's rotation.
    diagram = st.MakeWipingStation(config)
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm = plant.GetModelInstanceByName("ur5e")
    q0 = np.asarray(config.initial_joint_positions)
    previous = None
    w_world = []
    for s in np.linspace(-0.3, 0.3, 61):
        q = q0 + np.array([0.0, 0.0, 0.0, 0.0, s, 0.0])
        plant.SetPositions(plant_context, arm, q)
        quat = diagram.GetOutputPort("pose_measured").Eval(context)[3:]
        X_BT = plant.CalcRelativeTransform(plant_context, plant.GetFrameByName("base_link"),
                                           plant.GetFrameByName("tcp"))
        np.testing.assert_allclose(_quat_to_R(quat), X_BT.rotation().matrix(), atol=1e-9)
        world = diagram.GetOutputPort("tcp_pose_world").Eval(context)[3:]
        X_WT = plant.CalcRelativeTransform(plant_context, plant.world_frame(),
                                           plant.GetFrameByName("tcp"))
        np.testing.assert_allclose(_quat_to_R(world), X_WT.rotation().matrix(), atol=1e-9)
        w_world.append(world[0])
        if previous is not None:
            assert quat @ previous[0] > 0.99 and world @ previous[1] > 0.99
        previous = (quat, world)
    assert min(w_world) < 0.0 < max(w_world)


def test_surface_faces_are_where_the_frames_say(config):
    # signed distances from SceneGraph: a point 2 mm out of each face along its normal is
    # 2 mm from the surface model, a point 2 mm in is inside; the T-slot chamfer is at 45 deg
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    handles = st.AddWipingStation(builder, config)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = handles.plant
    query = handles.scene_graph.get_query_output_port().Eval(
        handles.scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    plant_context = plant.GetMyContextFromRoot(context)

    def distance(p_W, instance):
        ids = {g for b in plant.GetBodyIndices(instance)
               for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))}
        return min(r.distance for r in query.ComputeSignedDistanceToPoint(p_W)
                   if r.id_G in ids)

    faces = [("board", handles.board, st.surface_top_frame(config, "board")),
             ("table", handles.table, plant.GetFrameByName("edge", handles.table)
              .CalcPoseInWorld(plant_context)),
             ("tslot", handles.tslot, st.surface_top_frame(config, "tslot"))]
    for tag in ("p", "n"):
        X = plant.GetFrameByName(f"chamfer_{tag}_center", handles.tslot).CalcPoseInWorld(
            plant_context)
        assert abs(X.rotation().matrix()[2, 2] - math.cos(math.pi / 4)) < 1e-9
        faces.append((f"chamfer_{tag}", handles.tslot, X))
    for name, instance, X in faces:
        n = X.rotation().matrix()[:, 2]
        p = X.translation()
        if name == "tslot":
            p = p + [0.0, 0.02, 0.0]  # the top face's centre line is a slot opening
        if name == "table":
            p = p + [-0.05, 0.0, 0.0]  # 5 cm in from the edge
        assert distance(p + 0.002 * n, instance) == pytest.approx(0.002, abs=1e-6), name
        assert distance(p - 0.002 * n, instance) < 0.0, name
    del inspector


@pytest.mark.parametrize("from_command", [True, False])
def test_servo_lag_on_a_joint_ramp(from_command):
    # shoulder_pan ramps at 0.2 rad/s in free space. With v_cmd = 0 the PD servo must lag
    # by kd * v / kp (the damping torque balanced by the stiffness); with v_cmd from the
    # command's finite difference that lag is gone. Both add one step of the discrete plant
    # (its state at t comes from the command sampled at t - dt): v * dt.
    cfg = StationConfig(servo_velocity_from_command=from_command)
    q0 = np.asarray(cfg.initial_joint_positions)
    q1 = q0 + np.array([0.2, 0, 0, 0, 0, 0])
    t, logs, _, _ = _run(cfg, q1, duration=0.9, ramp=(0.0, 1.0))
    lag = (q0[0] + 0.2 * t[-1]) - logs["joint_position_measured"][0, -1]
    expected = 0.2 * DT + (0.0 if from_command else cfg.servo_kd[0] * 0.2 / cfg.servo_kp[0])
    assert lag == pytest.approx(expected, abs=1e-4)
