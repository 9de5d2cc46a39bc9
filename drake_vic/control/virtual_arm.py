"""FDCC's virtual arm: the controller-side UR5e model (Drake), with FZI's virtual inertias.

Forward kinematics of the TCP at given joints (for the measured TCP pose and twist, when the
cell does not provide them) and the virtual dynamics ``H_v(q)``, ``J(q)`` that
:class:`~drake_vic.control.fdcc_core.FDCCCore` integrates (the virtual model's inertias and
why: :mod:`drake_vic.control.fdcc_core` and docs/design/fdcc.md).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    JacobianWrtVariable,
    JointIndex,
    RotationalInertia,
    SpatialInertia,
)

from drake_vic.control.fdcc_core import FDCCConfig

__all__ = ["VirtualArm"]

_ROWS_LINEAR_FIRST = np.array([3, 4, 5, 0, 1, 2])  # Drake's spatial rows are (w, v)


class VirtualArm:
    """Controller-side UR5e model: TCP kinematics and the virtual dynamics ``H_v(q)``,
    ``J(q)`` with the FDCC link inertias.

    The plant is our own (built from the model file) or the caller's (used read-only:
    the virtual inertias live in our own context's parameters). It must have exactly six
    positions/velocities and frames ``base_link`` and ``tool0``; the TCP T is
    ``config.tcp_offset_xyz`` / ``tcp_offset_rpy`` from ``tool0``.

    Set the joints with :meth:`set_positions`; :meth:`tcp_pose` (in floats:
    :meth:`tcp_pose_floats`), :meth:`jacobian` and :meth:`mass_matrix` are then at them.
    """

    def __init__(self, model_file_or_plant=None, config: FDCCConfig | None = None):
        config = config or FDCCConfig()
        if model_file_or_plant is None:
            from drake_vic.paths import model_path

            model_file_or_plant = model_path("ur5e.urdf")
        if isinstance(model_file_or_plant, (str, Path)):
            plant = MultibodyPlant(0.0)
            Parser(plant).AddModels(str(model_file_or_plant))
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
            plant.Finalize()
        else:
            plant = model_file_or_plant
            if not plant.is_finalized():
                raise ValueError("FDCC: expected a finalized MultibodyPlant")
        if plant.num_positions() != 6 or plant.num_velocities() != 6:
            raise ValueError(
                "FDCC: expected a plant of the arm alone with 6 positions and velocities, got "
                f"{plant.num_positions()} and {plant.num_velocities()}"
            )
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self._base = plant.GetFrameByName("base_link")
        self._tool0 = plant.GetFrameByName("tool0")
        X_tool0_tcp = RigidTransform(RollPitchYaw(list(config.tcp_offset_rpy)),
                                     list(config.tcp_offset_xyz))
        self._R_tool0_tcp = X_tool0_tcp.rotation().matrix().copy()
        self._p_tool0_tcp = X_tool0_tcp.translation().copy()
        self._p_tool0_tcp_l = self._p_tool0_tcp.tolist()
        self._R_tool0_tcp_l = self._R_tool0_tcp.tolist()
        # the station's TCP: R_0T = I, p_0T = (0, 0, tz) (a shortcut of tcp_pose_floats)
        self._tcp_on_flange_z = bool(
            np.array_equal(self._R_tool0_tcp, np.eye(3)) and self._p_tool0_tcp_l[0] == 0.0
            and self._p_tool0_tcp_l[1] == 0.0)

        # FZI buildGenericModel: moving links link_mass with ip_min, fixed segments
        # massless, the last (tool0) a generic end mass (here centred at the TCP).
        tool0_body = self._tool0.body()
        world = plant.world_body()
        for i in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(i))
            if body.index() == world.index() or body.index() == self._base.body().index():
                continue
            if body.index() == tool0_body.index():
                p_BoTcp_B = self._tool0.GetFixedPoseInBodyFrame().multiply(self._p_tool0_tcp)
                I = config.end_rotational_inertia
                M = SpatialInertia.MakeFromCentralInertia(
                    config.end_mass, p_BoTcp_B, RotationalInertia(I, I, I))
            elif _has_moving_inboard_joint(plant, body):
                i_min = config.link_rotational_inertia
                M = SpatialInertia.MakeFromCentralInertia(
                    config.link_mass, np.zeros(3), RotationalInertia(i_min, i_min, i_min))
            else:
                M = SpatialInertia.Zero()
            body.SetSpatialInertiaInBodyFrame(self.context, M)

        # the per-cycle pybind calls with their fixed arguments bound once
        ctx = self.context
        self._set_q = partial(plant.SetPositions, ctx)
        self._calc_X_B0 = partial(plant.CalcRelativeTransform, ctx, self._base, self._tool0)
        self._calc_J_drake = partial(  # rows (w, v), Drake's order
            plant.CalcJacobianSpatialVelocity, ctx, JacobianWrtVariable.kV, self._tool0,
            self._p_tool0_tcp.reshape(3, 1), self._base, self._base)
        self._calc_H = partial(plant.CalcMassMatrix, ctx)

    def set_positions(self, q: np.ndarray) -> None:
        """Set the model's joint positions, rad, (6,); the calls below use them."""
        self._set_q(q)

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p_BT (3,), R_BT (3, 3))`` of the TCP in base_link."""
        p, R = self.tcp_pose_floats()
        return np.array(p), np.array(R)

    def tcp_pose_floats(self, finite: bool = False) -> tuple[list, list]:
        """:meth:`tcp_pose` in floats (the per-cycle form): ``p_BT`` (3 floats), ``R_BT``
        (3 rows of 3 floats).

        ``finite``: the positions set are finite (a shortcut below relies on it; the
        results are bitwise the same).
        """
        X = self._calc_X_B0()
        # One conversion instead of rotation().matrix(), translation(); then
        # p_BT = p_B0 + R_B0 p_0T and R_BT = R_B0 R_0T in floats (equal to the matrix
        # products to rounding; why floats: docs/design/fdcc.md).
        (a0, a1, a2, px), (b0, b1, b2, py), (c0, c1, c2, pz) = X.GetAsMatrix34().tolist()
        tx, ty, tz = self._p_tool0_tcp_l
        if finite and self._tcp_on_flange_z:
            # R_0T = I and p_0T = (0, 0, tz) (the station's TCP): the products below then
            # add signed zeros (finite entries times 0) to one term, which leaves it
            # unchanged unless that term is itself zero; so when no term is zero they are
            # R_B0 and p_B0 + tz z_B0 exactly (bitwise), cheaper.
            ta, tb, tc = a2 * tz, b2 * tz, c2 * tz
            if a0 and a1 and a2 and b0 and b1 and b2 and c0 and c1 and c2 and ta and tb and tc:
                return [px + ta, py + tb, pz + tc], [[a0, a1, a2], [b0, b1, b2], [c0, c1, c2]]
        (s00, s01, s02), (s10, s11, s12), (s20, s21, s22) = self._R_tool0_tcp_l
        return ([px + (a0 * tx + a1 * ty + a2 * tz), py + (b0 * tx + b1 * ty + b2 * tz),
                 pz + (c0 * tx + c1 * ty + c2 * tz)],
                [[a0 * s00 + a1 * s10 + a2 * s20, a0 * s01 + a1 * s11 + a2 * s21,
                  a0 * s02 + a1 * s12 + a2 * s22],
                 [b0 * s00 + b1 * s10 + b2 * s20, b0 * s01 + b1 * s11 + b2 * s21,
                  b0 * s02 + b1 * s12 + b2 * s22],
                 [c0 * s00 + c1 * s10 + c2 * s20, c0 * s01 + c1 * s11 + c2 * s21,
                  c0 * s02 + c1 * s12 + c2 * s22]])

    def jacobian(self) -> np.ndarray:
        """TCP spatial-velocity Jacobian ``J(q)`` in base_link, translation rows first,
        (6, 6): ``V_BT = J v``. A new C-ordered array each call."""
        return self._calc_J_drake().take(_ROWS_LINEAR_FIRST, 0)

    def mass_matrix(self) -> np.ndarray:
        """Virtual joint-space inertia ``H_v(q)``, kg m^2, (6, 6)."""
        return self._calc_H()


def _has_moving_inboard_joint(plant, body) -> bool:
    for j in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(j))
        if joint.child_body().index() == body.index():
            return joint.num_velocities() > 0
    return False
