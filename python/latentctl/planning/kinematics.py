"""Differentiable kinematics for torch: foot positions and CoM of joint angles, computed by the C++ core,
with gradients from its analytical Jacobians (no torch re-implementation of the kinematic tree).

Lets control losses act on what the robot would actually execute (FK of the decoded joint angles) rather than
on the decoder's own, approximate, foot and CoM blocks.
"""

from __future__ import annotations

import torch

import latentctl


class _Feet(torch.autograd.Function):
    @staticmethod
    def forward(ctx, q: torch.Tensor, robot: latentctl.Robot):  # type: ignore[override]
        qn = q.detach().cpu().double().numpy()
        ctx.save_for_backward(torch.from_numpy(robot.foot_jacobians(qn)).to(q))   # (N, 4, 3, nq)
        return torch.from_numpy(robot.foot_positions(qn)).to(q)

    @staticmethod
    def backward(ctx, grad_feet: torch.Tensor):  # type: ignore[override]
        (jf,) = ctx.saved_tensors
        return torch.einsum("nfk,nfkj->nj", grad_feet, jf), None


class _FeetAndCoM(torch.autograd.Function):
    @staticmethod
    def forward(ctx, q: torch.Tensor, robot: latentctl.Robot):  # type: ignore[override]
        qn = q.detach().cpu().double().numpy()
        feet = robot.foot_positions(qn)            # (N, 4, 3)
        com = robot.center_of_mass(qn)             # (N, 3)
        ctx.save_for_backward(torch.from_numpy(robot.foot_jacobians(qn)).to(q),   # (N, 4, 3, nq)
                              torch.from_numpy(robot.com_jacobian(qn)).to(q))     # (N, 3, nq)
        return torch.from_numpy(feet).to(q), torch.from_numpy(com).to(q)

    @staticmethod
    def backward(ctx, grad_feet: torch.Tensor, grad_com: torch.Tensor):  # type: ignore[override]
        jf, jc = ctx.saved_tensors
        grad_q = torch.einsum("nfk,nfkj->nj", grad_feet, jf) + torch.einsum("nk,nkj->nj", grad_com, jc)
        return grad_q, None


def feet_and_com(robot: latentctl.Robot, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Base-frame foot positions (N, 4, 3) [m] and CoM (N, 3) [m] of joint angles q (N, nq) [rad],
    differentiable with respect to q."""
    if q.ndim != 2 or q.shape[1] != robot.nq:
        raise ValueError(f"q: expected shape (N, {robot.nq}), got {tuple(q.shape)}")
    return _FeetAndCoM.apply(q, robot)


def feet(robot: latentctl.Robot, q: torch.Tensor) -> torch.Tensor:
    """Base-frame foot positions (N, 4, 3) [m] of joint angles q (N, nq) [rad], differentiable (feet_and_com
    without the CoM, whose kinematics cost as much again)."""
    if q.ndim != 2 or q.shape[1] != robot.nq:
        raise ValueError(f"q: expected shape (N, {robot.nq}), got {tuple(q.shape)}")
    return _Feet.apply(q, robot)


__all__ = ["feet", "feet_and_com"]
