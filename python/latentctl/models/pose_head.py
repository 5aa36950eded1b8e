"""The pose head: a stability head that reads the decoded pose through the robot's kinematics.

The paper's stability head reads the latent z, so activation maximisation can find latents the head calls
stable whose decoded pose is not (it is "fooled" off the data manifold:
docs/design-learning.md#stabilisation-protocol-strict-judging). The pose head is the same small network (three layers
of 64, ELU) on features of the pose itself, computed from the joint angles by forward kinematics (the core's,
differentiable through its Jacobians):

- the contact feet relative to the CoM (4 x 3), rotated into the gravity-aligned frame (z along -g_b) and
  divided by FEATURE_SCALE, zero for feet not in contact;
- the gravity direction g_b / |g_b| in the base frame (3);
- the contact flags (4).

These are what decides static stability (the equilibrium of docs/design.md#statics-and-the-stability-lp
depends on q only through the feet, the CoM and the Jacobians), so the decision function the head learns
cannot be moved by latent directions that leave the pose unchanged. Outputs: a stability logit and the
support-polygon margin (cm), which gives the head a target whose gradient points into the polygon even where
the label is saturated.
"""

from __future__ import annotations

import torch
from torch import nn

from latentctl.models.modules import mlp

FEATURE_SCALE = 0.3          #: m, order of ANYmal's feet-to-CoM distances
POSE_FEATURES = 19
MARGIN_UNIT = 0.01           #: m per unit of the head's margin output (cm)


def skew(v: torch.Tensor) -> torch.Tensor:
    """Cross-product matrices (N, 3, 3) of vectors v (N, 3)."""
    z = torch.zeros_like(v[:, 0])
    return torch.stack([torch.stack([z, -v[:, 2], v[:, 1]], -1),
                        torch.stack([v[:, 2], z, -v[:, 0]], -1),
                        torch.stack([-v[:, 1], v[:, 0], z], -1)], dim=1)


def rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Minimal rotations (N, 3, 3) taking unit vectors a (N, 3) to unit vectors b (N, 3) (Rodrigues; a != -b)."""
    vx = skew(torch.linalg.cross(a, b))
    c = (a * b).sum(-1)
    return torch.eye(3, dtype=a.dtype).expand_as(vx) + vx + vx @ vx / (1.0 + c).clamp_min(1e-6)[:, None, None]


def pose_features(feet: torch.Tensor, com: torch.Tensor, g_b: torch.Tensor, contacts: torch.Tensor) -> torch.Tensor:
    """Features (N, 19) of poses: feet (N, 4, 3) [m] and CoM (N, 3) [m] in the base frame (by FK), gravity
    g_b (N, 3) [m/s^2], contact flags (N, 4). Differentiable in feet, com and g_b."""
    if feet.ndim != 3 or feet.shape[1:] != (4, 3):
        raise ValueError(f"feet: expected shape (N, 4, 3), got {tuple(feet.shape)}")
    n = len(feet)
    if com.shape != (n, 3) or g_b.shape != (n, 3) or contacts.shape != (n, 4):
        raise ValueError(f"com, g_b, contacts: expected shapes ({n}, 3), ({n}, 3), ({n}, 4), got "
                         f"{tuple(com.shape)}, {tuple(g_b.shape)}, {tuple(contacts.shape)}")
    g_hat = g_b / torch.linalg.norm(g_b, dim=1, keepdim=True).clamp_min(1e-9)
    c = contacts.to(feet.dtype)
    down = torch.zeros_like(g_hat)
    down[:, 2] = -1.0
    rel = torch.einsum("nij,nfj->nfi", rotation_between(g_hat, down), feet - com[:, None]) / FEATURE_SCALE
    return torch.cat([(rel * c[..., None]).reshape(n, 12), g_hat, c], dim=1)


class PoseHead(nn.Module):
    """Stability logit (B,) and support-polygon margin [cm] (B,) of pose features (B, 19)."""

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        self.net = mlp(POSE_FEATURES, hidden, 2, 3)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(features)
        return out[:, 0], out[:, 1]


__all__ = ["FEATURE_SCALE", "MARGIN_UNIT", "POSE_FEATURES", "PoseHead", "pose_features"]
