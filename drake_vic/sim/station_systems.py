"""The simulated cell's own LeafSystems: the arm's measurements (TCP pose and twist by forward
kinematics), the wrist F/T sensor, the contact wrench and the world poses as ground truth, the
operator's wrench as an applied force, and the board drives' reference.
:func:`drake_vic.sim.station.AddWipingStation` adds and connects them (this module needs
pydrake; the station imports it when it builds the cell)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ContactResults, ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from drake_vic.control.pose_math import rotation_to_quat
from drake_vic.control.quaternion_floats import product, to_rotation_rows
from drake_vic.sim.ft_reading import GRAVITY, ft_reading_matrix, noise_block
from drake_vic.sim.ur5e_kinematics import ur5e_tcp_pose_twist

__all__ = [
    "ArmMeasurements",
    "BoardReference",
    "ContactWrench",
    "FTSensor",
    "GroundTruthPoses",
    "OperatorWrench",
]


class ArmMeasurements(LeafSystem):
    """What a UR controller reports: the TCP pose and twist by FK of the joints.

    .. pydrake_system::

        name: ArmMeasurements
        input_ports:
        - arm_state
        output_ports:
        - tcp_measured

    ``arm_state`` [12] (q [rad], v [rad/s]) of the six arm joints. ``tcp_measured`` [13]:
    the TCP pose in base_link (p [m], q_wxyz) then its twist in base_link (v [m/s],
    w [rad/s]); the station splits it into ``pose_measured`` and ``twist_measured``
    (one FK, one Python callback per step). The quaternion sign is the hemisphere of
    the TCP orientation at the initial joints, so it is continuous for any orientation
    within 180 deg of it (a ``w >= 0`` rule flips it wherever w crosses 0). Direct
    feedthrough of the plant's (discrete) state: no lag, as the robot reports its joints
    at the same tick.
    """

    def __init__(self, quat_reference):
        super().__init__()
        self._quat_reference = np.asarray(quat_reference, dtype=float)
        self._state_input = self.DeclareVectorInputPort("arm_state", 12)
        self.DeclareVectorOutputPort(  # a function of the joints only
            "tcp_measured", 13, self._calc,
            prerequisites_of_calc={self._state_input.ticket()})

    def _calc(self, context, output):
        """TCP pose and twist in base_link."""
        x = self._state_input.Eval(context)
        pose, twist = ur5e_tcp_pose_twist(x[:6], x[6:], self._quat_reference)
        out = output.get_mutable_value()
        out[:7] = pose
        out[7:] = twist


class FTSensor(LeafSystem):
    """Wrist F/T sensor sampled at ``time_step``: the weld reaction, gravity-compensated,
    at the TCP in the TCP frame, plus Gaussian noise and a bias.

    .. pydrake_system::

        name: FTSensor
        input_ports:
        - reaction_forces
        - body_poses
        output_ports:
        - wrench_measured

    ``reaction_forces``: the plant's joint reaction forces (list of SpatialForce by
    JointIndex); ``body_poses``: the plant's body poses in world. ``wrench_measured``
    [6] (f [N], tau [N m]) at the TCP in the TCP frame: what the environment and
    operator apply to the tool. Discrete state: two groups, the wrench (6) and the sample
    count (1), updated every ``time_step``; the output is the wrench group (one-step lag,
    no algebraic loop).
    Noise is a pure function of (seed, sample count); the current noise block is a
    non-semantic cache.
    """

    _BLOCK = 1024

    def __init__(self, *, time_step, weld_index, tool_body_index, X_CJc, tool_mass,
                 p_CScm, p_CT, R_CT, force_std, torque_std, bias, seed):
        super().__init__()
        self._reaction_input = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._poses_input = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        # two groups, so that the output is the wrench group itself (no Python callback)
        self._wrench_index = self.DeclareDiscreteState(6)
        self._count_index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=time_step, offset_sec=0.0,
                                                update=self._update)
        self.DeclareStateOutputPort("wrench_measured", self._wrench_index)
        self._weld = int(weld_index)
        self._tool = int(tool_body_index)
        R_CJc = X_CJc.rotation().matrix()
        p_CJc = X_CJc.translation()
        self._mass = float(tool_mass)
        self._p_JcScm = R_CJc.T @ (np.asarray(p_CScm) - p_CJc)
        self._p_JcT = R_CJc.T @ (np.asarray(p_CT) - p_CJc)
        self._R_JcT = R_CJc.T @ np.asarray(R_CT)
        self._std = np.array([force_std] * 3 + [torque_std] * 3, dtype=float)
        self._bias = np.asarray(bias, dtype=float)
        self._seed = int(seed)
        self._noisy = bool(np.any(self._std > 0.0))
        self._gravity = np.array([0.0, 0.0, -GRAVITY])
        self._block_id = -1
        self._block = None
        # ft_reading_at_tcp is linear in (F_CJc_Jc, R_WJc^T g): its 6 x 9 matrix, with
        # R_CJc^T folded in so that the cycle needs only R_WC^T g (one mat-vec per cycle)
        self._reading_matrix = ft_reading_matrix(
            self._mass, self._p_JcScm, self._p_JcT, self._R_JcT, R_CJc)
        # the cycle's form in floats: g = (0, 0, -g0), so R_WC^T g = -g0 (row 2 of R_WC);
        # rows (M_F (6 floats), -g0 M_g (3 floats), bias)
        M = self._reading_matrix
        self._rows = tuple(
            (tuple(M[i, :6].tolist()), tuple((-GRAVITY * M[i, 6:]).tolist()),
             float(self._bias[i])) for i in range(6))
        self._noise_rows = None

    def _noise_list(self, k: int) -> list:
        """Noise of sample k (deterministic in seed and k), 6 floats."""
        b = k // self._BLOCK
        if b != self._block_id:
            self._block = noise_block(self._seed, b, self._BLOCK)
            self._noise_rows = (self._block * self._std).tolist()
            self._block_id = b
        return self._noise_rows[k % self._BLOCK]

    def _update(self, context, discrete_state):
        """Samples the sensor: :func:`ft_reading_at_tcp` as the 6 x 9 matrix
        ``M (F, R_WC^T g)``, in floats (numpy's per-call cost dominates on 6-vectors)."""
        F = self._reaction_input.Eval(context)[self._weld]
        u0, u1, u2 = F.rotational().tolist()
        u3, u4, u5 = F.translational().tolist()
        g0, g1, g2 = self._poses_input.Eval(context)[self._tool].rotation().row(2).tolist()
        w = [m0 * u0 + m1 * u1 + m2 * u2 + m3 * u3 + m4 * u4 + m5 * u5
             + (n0 * g0 + n1 * g1 + n2 * g2) + bias
             for (m0, m1, m2, m3, m4, m5), (n0, n1, n2), bias in self._rows]
        count = discrete_state.get_mutable_value(self._count_index)
        k = int(count[0])
        if self._noisy:
            w = [a + b for a, b in zip(w, self._noise_list(k))]
        discrete_state.get_mutable_value(self._wrench_index)[:] = w
        count[0] = k + 1


class ContactWrench(LeafSystem):
    """Ground truth: the sponge-surface contact wrench on the tool at the TCP, TCP frame.

    .. pydrake_system::

        name: ContactWrench
        input_ports:
        - contact_results
        - tcp_transform_world
        output_ports:
        - contact_wrench

    Sums the plant's hydroelastic and point contact results involving the tool body;
    ``contact_wrench`` [6] (f [N], tau [N m]) applied on the tool, moment about the TCP,
    both in the TCP frame. Direct feedthrough (the plant's outputs are sampled state).
    """

    def __init__(self, *, tool_body_index, tool_geometry_ids):
        super().__init__()
        self._contact_input = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._tcp_input = self.DeclareVectorInputPort("tcp_transform_world", 12)
        self.DeclareVectorOutputPort(
            "contact_wrench", 6, self._calc,
            prerequisites_of_calc={self._contact_input.ticket(), self._tcp_input.ticket()})
        self._tool = int(tool_body_index)
        self._geometries = set(tool_geometry_ids)

    def _calc(self, context, output):
        """Sum of contact wrenches on the tool, at T in T (scalars: one per cycle)."""
        results = self._contact_input.Eval(context)
        tx, ty, tz, r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            self._tcp_input.Eval(context).tolist())  # p_WT, R_WT row-major
        fx = fy = fz = mx = my = mz = 0.0
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            if surface.id_M() in self._geometries:
                sign = 1.0  # F_Ac_W is on body A, the body of geometry M
            elif surface.id_N() in self._geometries:
                sign = -1.0
            else:
                continue
            ux, uy, uz, gx, gy, gz = info.F_Ac_W().get_coeffs().tolist()  # (tau, f)
            if sign < 0.0:
                ux, uy, uz, gx, gy, gz = -ux, -uy, -uz, -gx, -gy, -gz
            cx, cy, cz = surface.centroid().tolist()
            rx, ry, rz = cx - tx, cy - ty, cz - tz
            fx, fy, fz = fx + gx, fy + gy, fz + gz
            # tau += tau_centroid + (centroid - p_WT) x f
            mx += ux + ry * gz - rz * gy
            my += uy + rz * gx - rx * gz
            mz += uz + rx * gy - ry * gx
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if int(info.bodyB_index()) == self._tool:
                sign = 1.0  # contact_force() is on B
            elif int(info.bodyA_index()) == self._tool:
                sign = -1.0
            else:
                continue
            gx, gy, gz = info.contact_force().tolist()
            if sign < 0.0:
                gx, gy, gz = -gx, -gy, -gz
            cx, cy, cz = info.contact_point().tolist()
            rx, ry, rz = cx - tx, cy - ty, cz - tz
            fx, fy, fz = fx + gx, fy + gy, fz + gz
            mx += ry * gz - rz * gy
            my += rz * gx - rx * gz
            mz += rx * gy - ry * gx
        # R_TW = R_WT^T: component i is column i of R_WT dotted with the vector
        output.SetFromVector(np.array((
            r00 * fx + r10 * fy + r20 * fz, r01 * fx + r11 * fy + r21 * fz,
            r02 * fx + r12 * fy + r22 * fz, r00 * mx + r10 * my + r20 * mz,
            r01 * mx + r11 * my + r21 * mz, r02 * mx + r12 * my + r22 * mz)))


class OperatorWrench(LeafSystem):
    """The simulated operator's wrench as an externally applied force on the handle.

    .. pydrake_system::

        name: OperatorWrench
        input_ports:
        - operator_wrench
        output_ports:
        - spatial_forces

    ``operator_wrench`` [6] (f [N], tau [N m]) in world, applied on the tool body at
    the handle origin (zero when the port is not connected); ``spatial_forces``: for
    the plant's applied_spatial_force input.
    """

    def __init__(self, *, tool_body_index, p_CH):
        super().__init__()
        self._wrench_input = self.DeclareVectorInputPort("operator_wrench", 6)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc, prerequisites_of_calc={self._wrench_input.ticket()})
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = tool_body_index
        self._force.p_BoBq_B = np.asarray(p_CH, dtype=float)

    def _calc(self, context, output):
        """Wrench (f, tau) -> SpatialForce (tau, f) at the handle."""
        if self._wrench_input.HasValue(context):
            w = self._wrench_input.Eval(context)
        else:
            w = np.zeros(6)
        self._force.F_Bq_W = SpatialForce(w[3:], w[:3])
        output.set_value([self._force])


class BoardReference(LeafSystem):
    """Desired state of the board's prismatic joints from the world displacement.

    .. pydrake_system::

        name: BoardReference
        input_ports:
        - board_displacement
        output_ports:
        - desired_state

    ``board_displacement`` [3] m, world frame (zero when not connected);
    ``desired_state`` [6] (joint positions [m] in the board base frame, zero velocity).
    """

    def __init__(self, R_W_base):
        super().__init__()
        self._input = self.DeclareVectorInputPort("board_displacement", 3)
        # recomputed only when the displacement changes (constant without board moves)
        self.DeclareVectorOutputPort("desired_state", 6, self._calc,
                                     prerequisites_of_calc={self._input.ticket()})
        self._R_base_W = np.asarray(R_W_base).T

    def _calc(self, context, output):
        """q_d = R_base_W d, v_d = 0."""
        x = np.zeros(6)
        if self._input.HasValue(context):
            x[:3] = self._R_base_W @ self._input.Eval(context)
        output.SetFromVector(x)


class GroundTruthPoses(LeafSystem):
    """World-frame ground truth of the handle, the TCP and the board.

    .. pydrake_system::

        name: GroundTruthPoses
        input_ports:
        - tcp_measured
        - board_state
        output_ports:
        - ground_truth

    ``tcp_measured`` [13]: :class:`ArmMeasurements`' TCP pose and twist in base_link,
    the forward kinematics of the plant's own joint state (the arm's links are the
    DH chain of ``models/ur5e.urdf``, so this is the plant's TCP to rounding; the
    controller's measurements are the same numbers, faults are injected downstream).
    ``board_state`` [6]: the board's prismatic joints (x, y, z in the board base
    frame, then their rates). ``ground_truth`` [39], in world, stacked: the handle
    pose [7] (p [m], q_wxyz), the handle twist [6] (v [m/s] of the handle origin,
    w [rad/s]), the TCP pose [7], the board's top-face pose [7], and the TCP transform
    [12] (``p_WT``, then ``R_WT`` row-major, for the contact wrench). Poses'
    quaternion signs are the hemisphere of the pose at the initial joints (board:
    w >= 0). Scalar maths on the two small vectors: the plant's body lists (each
    converts ~20 bodies to Python) cost ~4x more per step; the station splits the
    output with a C++ Demultiplexer.
    """

    SIZES = (7, 6, 7, 7, 12)  # handle pose, handle twist, tcp pose, board pose, X_WT

    def __init__(self, *, X_WB, X_TH, X_W_boardbase, board_indices, quat_reference):
        super().__init__()
        self._tcp_input = self.DeclareVectorInputPort("tcp_measured", 13)
        self._board_input = self.DeclareVectorInputPort("board_state", 6)
        self.DeclareVectorOutputPort(
            "ground_truth", sum(self.SIZES), self._calc_truth,
            prerequisites_of_calc={self._tcp_input.ticket(), self._board_input.ticket()})
        self._p_WB = X_WB.translation().tolist()
        self._R_WB = X_WB.rotation().matrix().tolist()
        self._q_WB = rotation_to_quat(X_WB.rotation().matrix()).tolist()
        self._p_TH = X_TH.translation().tolist()
        self._q_TH = rotation_to_quat(X_TH.rotation().matrix()).tolist()
        self._p_Wb = X_W_boardbase.translation().tolist()
        self._R_Wb = X_W_boardbase.rotation().matrix().tolist()
        self._q_Wb = tuple(rotation_to_quat(X_W_boardbase.rotation().matrix()).tolist())
        self._board_indices = tuple(int(i) for i in board_indices)  # x, y, z in state
        self._reference = np.asarray(quat_reference, dtype=float).tolist()

    @staticmethod
    def _quat_product(a, b, reference):
        """``a b`` (w, x, y, z), the sign of ``reference``'s hemisphere."""
        w, x, y, z = product(*a, *b)
        rw, rx, ry, rz = reference
        if w * rw + x * rx + y * ry + z * rz < 0.0:
            return -w, -x, -y, -z
        return w, x, y, z

    def _calc_truth(self, context, output):
        """Handle pose, handle twist (v of the handle origin, w), TCP pose, board
        top-face pose, TCP transform, all in world: X_WT = X_WB X_BT, X_WH = X_WT X_TH,
        V_WT = R_WB V_BT, v_WH = v_WT + w x (R_WT p_TH)."""
        (px, py, pz, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz) = (
            self._tcp_input.Eval(context).tolist())
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = to_rotation_rows(
            qw, qx, qy, qz)  # R_BT
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = self._R_WB
        bx, by, bz = self._p_WB
        # R_WT = R_WB R_BT, p_WT = p_WB + R_WB p_BT
        t00 = b00 * r00 + b01 * r10 + b02 * r20
        t01 = b00 * r01 + b01 * r11 + b02 * r21
        t02 = b00 * r02 + b01 * r12 + b02 * r22
        t10 = b10 * r00 + b11 * r10 + b12 * r20
        t11 = b10 * r01 + b11 * r11 + b12 * r21
        t12 = b10 * r02 + b11 * r12 + b12 * r22
        t20 = b20 * r00 + b21 * r10 + b22 * r20
        t21 = b20 * r01 + b21 * r11 + b22 * r21
        t22 = b20 * r02 + b21 * r12 + b22 * r22
        tx = bx + b00 * px + b01 * py + b02 * pz
        ty = by + b10 * px + b11 * py + b12 * pz
        tz = bz + b20 * px + b21 * py + b22 * pz
        q_WT = self._quat_product(self._q_WB, (qw, qx, qy, qz), self._reference)
        # the handle: p_TH in W, the twist at the handle origin
        hx, hy, hz = self._p_TH
        rx = t00 * hx + t01 * hy + t02 * hz
        ry = t10 * hx + t11 * hy + t12 * hz
        rz = t20 * hx + t21 * hy + t22 * hz
        q_WH = self._quat_product(q_WT, self._q_TH, self._reference)
        Vx = b00 * vx + b01 * vy + b02 * vz
        Vy = b10 * vx + b11 * vy + b12 * vz
        Vz = b20 * vx + b21 * vy + b22 * vz
        Wx = b00 * wx + b01 * wy + b02 * wz
        Wy = b10 * wx + b11 * wy + b12 * wz
        Wz = b20 * wx + b21 * wy + b22 * wz
        # the board: p = p_Wb + R_Wb (x, y, z) (three prismatic joints along the
        # board base's axes), its orientation the base's
        board = self._board_input.Eval(context).tolist()
        ix, iy, iz = self._board_indices
        dx, dy, dz = board[ix], board[iy], board[iz]
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = self._R_Wb
        cx, cy, cz = self._p_Wb
        output.get_mutable_value()[:] = (
            (tx + rx, ty + ry, tz + rz) + q_WH
            + (Vx + Wy * rz - Wz * ry, Vy + Wz * rx - Wx * rz, Vz + Wx * ry - Wy * rx,
               Wx, Wy, Wz)
            + (tx, ty, tz) + q_WT
            + (cx + c00 * dx + c01 * dy + c02 * dz, cy + c10 * dx + c11 * dy + c12 * dz,
               cz + c20 * dx + c21 * dy + c22 * dz) + self._q_Wb
            + (tx, ty, tz, t00, t01, t02, t10, t11, t12, t20, t21, t22))
