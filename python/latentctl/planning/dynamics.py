"""The core's inverse dynamics for torch, and the motion head's features (latentctl.models.motion_head): what
decides a moving state's dynamic feasibility, computed from a decoded motion by the C++ core and differentiable
through its Jacobians (planning.kinematics) and its RNEA derivatives."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from latentctl.models.motion_head import LINE_UNIT
from latentctl.models.pose_head import FEATURE_SCALE, pose_features, rotation_between

if TYPE_CHECKING:
    import latentctl

GRAVITY = 9.81


class _InverseDynamics(torch.autograd.Function):
    """RNEA(q, v, a, g_b) (N, 6 + nq) by the core; backward by its exact derivatives (dτ/dg_b = −M[:, :3])."""

    @staticmethod
    def forward(ctx, q, v, a, g_b, robot):  # type: ignore[override]
        arrays = [x.detach().cpu().double().numpy() for x in (q, v, a, g_b)]
        n = len(arrays[0])
        if not any(ctx.needs_input_grad[:4]):   # the derivatives cost 70 times the recursion: only when asked
            return torch.from_numpy(np.stack([robot.rnea(*(x[i] for x in arrays)) for i in range(n)])).to(q)
        rows = [robot.rnea_derivatives(*(x[i] for x in arrays)) for i in range(n)]
        ctx.save_for_backward(*(torch.from_numpy(np.stack([r[k] for r in rows])).to(q) for k in (1, 2, 3)))
        return torch.from_numpy(np.stack([r[0] for r in rows])).to(q)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        dq, dv, da = ctx.saved_tensors
        gq, gv, ga = (torch.einsum("ni,nij->nj", grad, d) for d in (dq, dv, da))
        return gq, gv, ga, -ga[:, :3], None


def inverse_dynamics(robot: "latentctl.Robot", q: torch.Tensor, v: torch.Tensor, a: torch.Tensor,
                     g_b: torch.Tensor) -> torch.Tensor:
    """The core's RNEA of N states (N, 6 + nq): the base wrench the contacts must supply (base frame, at its
    origin) and the joint torques of the motion before the contacts; differentiable in q, v, a and g_b."""
    n = len(q)
    if not (q.shape == (n, robot.nq) and v.shape == a.shape == (n, 6 + robot.nq) and g_b.shape == (n, 3)):
        raise ValueError(f"inverse_dynamics: q (N, {robot.nq}), v and a (N, {6 + robot.nq}), g_b (N, 3) expected, "
                         f"got {tuple(q.shape)}, {tuple(v.shape)}, {tuple(a.shape)}, {tuple(g_b.shape)}")
    return _InverseDynamics.apply(q, v, a, g_b, robot)


def motion_features(robot: "latentctl.Robot", torque_limit: np.ndarray | float, patch_radius: float, q: torch.Tensor,
                    g_b: torch.Tensor, v: torch.Tensor, a: torch.Tensor, contacts: torch.Tensor) -> torch.Tensor:
    """Features (N, models.motion_head.MOTION_FEATURES) of moving states (models.motion_head's docstring): joint angles q (N, nq) [rad], gravity
    g_b (N, 3) [m/s^2], v and a (N, 6 + nq) (the core's convention), contact flags (N, 4); torque_limit [N m]
    scalar or (nq,), patch_radius ρ [m]. Differentiable in q, g_b, v and a."""
    from latentctl.planning.kinematics import feet_and_com

    feet, com = feet_and_com(robot, q)
    pose = pose_features(feet, com, g_b, contacts)
    load = inverse_dynamics(robot, q, v, a, g_b)
    weight = robot.total_mass * GRAVITY
    force, moment_o = load[:, :3], load[:, 3:6]
    moment_c = moment_o - torch.linalg.cross(com, force)
    g_hat = g_b / torch.linalg.norm(g_b, dim=1, keepdim=True).clamp_min(1e-9)
    down = torch.zeros_like(g_hat)
    down[:, 2] = -1.0
    R = rotation_between(g_hat, down)
    limit = torch.as_tensor(np.broadcast_to(torque_limit, (robot.nq,)).copy(), dtype=q.dtype)
    line, _ = line_moment(feet, load, contacts)
    two = contacts.bool().sum(dim=1) == 2
    excess = torch.where(two, line.abs() - patch_radius * torch.linalg.norm(force, dim=1), torch.zeros_like(line))
    return torch.cat([pose, torch.einsum("nij,nj->ni", R, force) / weight,
                      torch.einsum("nij,nj->ni", R, moment_c) / (weight * FEATURE_SCALE),
                      load[:, 6:] / limit, torch.stack([line, excess], dim=1) / (weight * LINE_UNIT)], dim=1)


def line_moment(feet: torch.Tensor, load: torch.Tensor, contacts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The moment m (N,) [N m] about the line of two stance feet of the wrench load[:, :6] (base frame, at its
    origin), and the line's direction (N, 3) (first foot to second); zero for other contact sets. feet (N, 4, 3)
    [m], contacts (N, 4). Differentiable (latentctl.support_line.project_line_motion, in torch)."""
    c = contacts.bool()
    two = c.sum(dim=1) == 2
    moment = torch.zeros(len(feet), dtype=feet.dtype)
    axis = torch.zeros(len(feet), 3, dtype=feet.dtype)
    if two.any():
        rows = torch.nonzero(two).squeeze(1)
        legs = torch.nonzero(c[rows])[:, 1].reshape(-1, 2)              # the two feet of each line
        p0, p1 = feet[rows, legs[:, 0]], feet[rows, legs[:, 1]]
        u = (p1 - p0) / torch.linalg.norm(p1 - p0, dim=1, keepdim=True).clamp_min(1e-9)
        m = ((load[rows, 3:6] - torch.linalg.cross(p0, load[rows, :3])) * u).sum(dim=1)
        moment, axis = moment.index_put((rows,), m), axis.index_put((rows,), u)
    return moment, axis


def dynamic_depth(robot: "latentctl.Robot", oracle: "latentctl.StabilityOracle", patch_radius: float, q: torch.Tensor,
                  g_b: torch.Tensor, v: torch.Tensor, a: torch.Tensor, contacts: torch.Tensor) -> torch.Tensor:
    """The dynamic oracle's depth [N] (N,) of moving states with contact patches (latentctl.support_line
    .check_dynamic), differentiable in q, g_b, v and a: the line moment's couple taken out of the motion (M⁻¹ held at
    its value), the LP's depth of the projected motion by its exact gradient (planning.oracle_grad), on a line of
    support the lower of that and the patch's slack (ρ|F| − |m|) / ρ. -inf where there is no depth."""
    from latentctl.planning.kinematics import feet
    from latentctl.planning.oracle_grad import oracle_quantity

    load = inverse_dynamics(robot, q, v, a, g_b)
    moment, axis = line_moment(feet(robot, q), load, contacts)
    couple = torch.zeros_like(a)
    couple[:, 3:6] = -moment[:, None] * axis
    inverse = torch.as_tensor(np.linalg.inv(robot.mass_matrix(q.detach().numpy())), dtype=a.dtype)
    projected = a + torch.einsum("nij,nj->ni", inverse, couple)
    depth = oracle_quantity(oracle, q, g_b, contacts.numpy(), "depth", v=v, a=projected)
    excess = moment.abs() - patch_radius * torch.linalg.norm(load[:, :3], dim=1)
    on_line = contacts.bool().sum(dim=1) == 2
    patch = torch.where(on_line, -excess / max(patch_radius, 1e-9), torch.full_like(excess, float("inf")))
    return torch.minimum(depth, patch)


__all__ = ["dynamic_depth", "inverse_dynamics", "line_moment", "motion_features"]
