"""Pinocchio as the independent reference for every kinematic quantity of the C++ core.

A free-flyer model at the identity base pose makes the world frame the base frame (a fixed-base model
would drop the base link's mass: docs/design.md#build-facts). Gravity torques use a fixed-base model with its gravity
set to g_b.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class PinocchioReference:
    def __init__(self, urdf_path: str, feet: tuple[str, ...]) -> None:
        self.model = pin.buildModelFromUrdf(str(urdf_path), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self.fixed = pin.buildModelFromUrdf(str(urdf_path))
        self.fixed_data = self.fixed.createData()
        self.foot_ids = [self.model.getFrameId(f) for f in feet]
        self.joint_names = list(self.model.names)[2:]

    def _full(self, q: np.ndarray) -> np.ndarray:
        return np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], q])

    def total_mass(self) -> float:
        return float(pin.computeTotalMass(self.model))

    def foot_positions(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, self._full(q))
        return np.array([self.data.oMf[i].translation for i in self.foot_ids])

    def center_of_mass(self, q: np.ndarray) -> np.ndarray:
        return np.array(pin.centerOfMass(self.model, self.data, self._full(q)))

    def foot_jacobians(self, q: np.ndarray) -> np.ndarray:
        qf = self._full(q)
        pin.computeJointJacobians(self.model, self.data, qf)
        pin.framesForwardKinematics(self.model, self.data, qf)
        rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        return np.array([pin.getFrameJacobian(self.model, self.data, i, rf)[:3, 6:] for i in self.foot_ids])

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        return np.array(pin.jacobianCenterOfMass(self.model, self.data, self._full(q)))[:, 6:]

    def gravity_torques(self, q: np.ndarray, g_b: np.ndarray) -> np.ndarray:
        self.fixed.gravity.linear = np.asarray(g_b, dtype=float)
        return np.array(pin.computeGeneralizedGravity(self.fixed, self.fixed_data, q))
