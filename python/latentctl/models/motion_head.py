"""The motion head: a dynamic-feasibility head that reads a decoded motion through the robot's kinematics and
dynamics (the paper's "dynamic constraint predictor", in the form that cannot be moved by latent directions that
leave the motion unchanged; docs/predictor.md).

The paper's head reads the latent z. This one is the same small network (three layers of 64, ELU) on features of
the motion itself (latentctl.planning.dynamics.motion_features), computed by the C++ core and differentiable
through its Jacobians and RNEA derivatives:

- the pose head's 19 (models.pose_head: the contact feet relative to the CoM in the gravity-aligned frame,
  gravity's direction, the contact flags);
- the wrench the contacts must supply for the motion, the base rows of the inverse dynamics
  RNEA(q, v, a, g_b) (docs/dynamics.md): its force over the weight m g (3) and its moment about the CoM over
  m g FEATURE_SCALE (3), in the gravity-aligned frame;
- the joint rows of the same inverse dynamics over the torque limit (12): the torques the motion needs before
  the contacts' Jᵀλ;
- on a line of support (two feet down), the motion's moment m about the line, and its excess over what the
  feet's patches resist, |m| − ρ |F| (latentctl.support_line; ρ the dataset's patch radius), each over
  m g LINE_UNIT (2; zero otherwise).

These are what decides dynamic feasibility, so the decision function it learns reads the physics, not z.
"""

from __future__ import annotations

import torch
from torch import nn

from latentctl.models.modules import mlp
from latentctl.models.pose_head import POSE_FEATURES

MOTION_FEATURES = POSE_FEATURES + 3 + 3 + 12 + 2
LINE_UNIT = 0.005     #: m; the line moment's unit over m g: ANYmal B's patch radius (the gait preset's)


class MotionHead(nn.Module):
    """Dynamic-feasibility logit (B,) of motion features (B, MOTION_FEATURES)."""

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        self.net = mlp(MOTION_FEATURES, hidden, 1, 3)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net(features).squeeze(-1)


__all__ = ["LINE_UNIT", "MOTION_FEATURES", "MotionHead"]
