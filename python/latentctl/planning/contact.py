"""Contact-consistent decoding: the initial contact feet stay where they are on the ground, by construction.

A decoded pose (q, g_b) is corrected so that it is one the robot could reach without moving its contact
feet. The feet are rigid in the world, so in the base frame they can only move together, by the inverse of
the base's motion. From the decoded pose:

1. the base's rotation R: the minimal rotation that takes the initial gravity direction to the decoded one
   (roll and pitch), then the yaw about gravity that best aligns the rotated initial contact feet with the
   decoded ones (2-D Procrustes, closed form);
2. its translation t: the least-squares fit of the rotated initial feet to the decoded ones;
3. the contact feet's targets R p_i(0) + t, reached by the core's leg inverse kinematics seeded with the
   decoded angles (so the branch is the decoded one); swing legs keep their decoded angles;
4. gravity R g_b(0): the decoded direction at |g_b(0)|.

Every step is differentiable: the IK solution's derivative is the inverse of each contact leg's 3x3 foot
Jacobian (implicit function theorem), the rest is closed-form torch. The corrected trajectory therefore
satisfies the strict protocol's no-slip (pairwise distances and coplanarity of the contact feet) and gravity
(g_b along the contact plane's normal) conditions exactly, up to the IK tolerance, while AM still moves the
body through the decoder.
"""

from __future__ import annotations

import numpy as np
import torch

import latentctl
from latentctl.planning.kinematics import feet as feet_of
from latentctl.models.pose_head import rotation_between, skew

IK_TOLERANCE = 1e-9      #: m, foot position residual of the core's IK
LEG_IK_DAMPING = 0.01    #: m, the damping of a singular held leg's inverse Jacobian in the IK's gradient


class _LegIK(torch.autograd.Function):
    """Joint angles (N, 12) that put each contact foot at its target (N, 4, 3); other legs keep q_seed."""

    @staticmethod
    def forward(ctx, targets: torch.Tensor, q_seed: torch.Tensor, contacts: torch.Tensor,  # type: ignore[override]
                robot: latentctl.Robot):
        seed = q_seed.detach().cpu().double().numpy()
        feet_seed = robot.foot_positions(seed)   # in double: the legs left at their seed start converged
        c = contacts.cpu().numpy()
        goal = np.where(c[:, :, None], targets.detach().cpu().double().numpy(), feet_seed)
        q, converged, residual = robot.inverse_kinematics(goal, q_seed=seed, tolerance=IK_TOLERANCE)
        # the model's joint order need not follow the legs (a Unitree's is FL, FR, RL, RR): perm lists the
        # joints leg by leg, LF, LH, RF, RH
        perm = torch.as_tensor(np.concatenate([robot.leg_joints(i) for i in range(4)]))
        legs = np.zeros(q.shape, dtype=bool)
        legs[:, perm.numpy()] = np.repeat(c, 3, axis=1)
        q = np.where(legs, q, seed)
        jac = torch.from_numpy(robot.foot_jacobians(q)).to(targets)   # (N, 4, 3, nq)
        blocks = torch.stack([jac[:, i, :, robot.leg_joints(i)] for i in range(4)], dim=1)  # (N, 4, 3, 3)
        ctx.save_for_backward(blocks, torch.as_tensor(c), torch.as_tensor(legs), perm)
        return torch.from_numpy(q).to(targets)

    @staticmethod
    def backward(ctx, grad_q: torch.Tensor):  # type: ignore[override]
        blocks, c, legs, perm = ctx.saved_tensors
        g = grad_q[:, perm].reshape(-1, 4, 3, 1)
        # q_leg = IK(target): dq_leg = J_leg^-1 dtarget, so dL/dtarget = J_leg^-T dL/dq_leg; only the IK legs'
        # blocks are solved (a leg left at its seed may sit at a singular configuration, straight or folded)
        held = c[..., None, None]
        blocks = torch.where(held, blocks, torch.eye(3, dtype=blocks.dtype))
        grad_t = inverse_transpose_times(blocks, g).squeeze(-1) * c[..., None].to(g)
        grad_seed = grad_q * (~legs).to(grad_q)  # swing legs pass through
        return grad_t, grad_seed, None, None


def inverse_transpose_times(J: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    """J^-T g for a batch of leg Jacobians J (..., 3, 3) [m/rad] and vectors g (..., 3, 1). Where J is
    singular (a held leg that a target out of reach left straight), the damped J (J^T J + d^2 I)^-1 g
    (d = LEG_IK_DAMPING), which vanishes along the direction the leg has lost; elsewhere the exact solve."""
    x, info = torch.linalg.solve_ex(J.transpose(-1, -2), g)
    singular = info != 0
    if singular.any():
        Js = J[singular]
        damped = Js.transpose(-1, -2) @ Js + LEG_IK_DAMPING**2 * torch.eye(3, dtype=J.dtype)
        x[singular] = Js @ torch.linalg.solve(damped, g[singular])
    return x


def leg_ik(targets: torch.Tensor, q_seed: torch.Tensor, legs: torch.Tensor, robot: latentctl.Robot) -> torch.Tensor:
    """Joint angles (N, 12) [rad] that put the feet selected by legs (N, 4) bool at targets (N, 4, 3) [m, base
    frame], the other legs at q_seed (N, 12); differentiable in targets and q_seed (the foot Jacobian's inverse)."""
    return _LegIK.apply(targets, q_seed, legs, robot)


def _rotation_about(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotations (N, 3, 3) by angle (N,) about unit axes (N, 3)."""
    k = skew(axis)
    s, c = torch.sin(angle)[:, None, None], torch.cos(angle)[:, None, None]
    return torch.eye(3, dtype=axis.dtype).expand_as(k) + s * k + (1 - c) * (k @ k)


class ContactProjection:
    """Holds each episode's initial contact feet fixed on the ground while its pose changes.

    Built from the episodes' initial joint angles q0 (E, 12) [rad], gravity g0 (E, 3) [m/s^2] in the base
    frame and contact flags (E, 4); `project(q, g_b)` maps decoded poses (E, 12), (E, 3) to contact-consistent
    ones, differentiably.
    """

    def __init__(self, robot: latentctl.Robot, q0: np.ndarray, g0: np.ndarray, contacts: np.ndarray) -> None:
        q0 = np.asarray(q0, float)
        if q0.ndim != 2 or q0.shape[1] != robot.nq:
            raise ValueError(f"q0: expected shape (E, {robot.nq}), got {q0.shape}")
        if not np.isfinite(q0).all():
            raise ValueError("q0 must be finite")
        self._anchor(robot, robot.foot_positions(q0), g0, contacts)

    @classmethod
    def from_feet(cls, robot: latentctl.Robot, feet0: np.ndarray, g0: np.ndarray, contacts: np.ndarray,
                  fit_weights: np.ndarray | None = None) -> "ContactProjection":
        """The projection that holds given contact feet (E, 4, 3) [m, base frame] under gravity g0 (E, 3).
        fit_weights (E, 4) in [0, 1], zero off the contact feet, weigh the held feet in the base's rigid fit
        (default: the contacts); a foot fading in or out of the fit moves the base smoothly."""
        feet0 = np.asarray(feet0, float)
        if feet0.ndim != 3 or feet0.shape[1:] != (4, 3):
            raise ValueError(f"feet0: expected shape (E, 4, 3), got {feet0.shape}")
        self = cls.__new__(cls)
        self._anchor(robot, feet0, g0, contacts)
        if fit_weights is not None:
            fit_weights = np.asarray(fit_weights, float)
            if fit_weights.shape != feet0.shape[:2] or not np.all((fit_weights >= 0) & (fit_weights <= 1)):
                raise ValueError(f"fit_weights: expected values in [0, 1] of shape {feet0.shape[:2]}")
            if np.any(fit_weights[~np.asarray(contacts, bool)] > 0) or np.any(fit_weights.sum(1) <= 0):
                raise ValueError("fit_weights: only contact feet may be weighed, and each row needs a positive weight")
            self.fit_weights = torch.as_tensor(fit_weights)
        return self

    def _anchor(self, robot: latentctl.Robot, feet0: np.ndarray, g0: np.ndarray, contacts: np.ndarray) -> None:
        g0, contacts = np.asarray(g0, float), np.asarray(contacts, bool)
        if g0.shape != (len(feet0), 3) or contacts.shape != (len(feet0), 4):
            raise ValueError(f"g0 and contacts: expected shapes ({len(feet0)}, 3) and ({len(feet0)}, 4), "
                             f"got {g0.shape} and {contacts.shape}")
        if not (np.isfinite(feet0).all() and np.isfinite(g0).all()):
            raise ValueError("the contact feet and g0 must be finite")
        if (contacts.sum(1) < 1).any():
            raise ValueError("every episode needs at least one contact foot")
        self.robot = robot
        self.contacts = torch.as_tensor(contacts)
        self.fit_weights = self.contacts.double()
        self.feet0 = torch.as_tensor(feet0)                                    # (E, 4, 3)
        self.g_norm = torch.as_tensor(np.linalg.norm(g0, axis=1))              # (E,)
        self.g0_hat = torch.as_tensor(g0) / self.g_norm[:, None]

    def rigid_motion(self, feet: torch.Tensor, g_b: torch.Tensor | None,
                     yaw: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """Base-frame rotation R (E, 3, 3) and translation t (E, 3) of the contact feet that best explain
        decoded feet (E, 4, 3) under decoded gravity g_b (E, 3). g_b None: no tilt (gravity stays g0);
        yaw False: no rotation about gravity either (the base only translates)."""
        if g_b is None:
            g_hat = self.g0_hat.to(feet)
            r_tilt = torch.eye(3, dtype=feet.dtype).expand(len(feet), 3, 3)
        else:
            g_hat = g_b / torch.linalg.norm(g_b, dim=1, keepdim=True)
            r_tilt = rotation_between(self.g0_hat.to(g_b), g_hat)
        a = torch.einsum("eij,efj->efi", r_tilt, self.feet0.to(feet))          # rotated initial feet
        w = self.fit_weights.to(feet)[..., None]                                # (E, 4, 1)
        n = w.sum(1)
        a_mean, b_mean = (a * w).sum(1) / n, (feet * w).sum(1) / n
        ac, bc = (a - a_mean[:, None]) * w, (feet - b_mean[:, None]) * w
        # yaw about g_hat maximising sum <R a_i, b_i>: atan2(sum g.(a x b), sum a_perp.b_perp)
        sin_sum = (torch.linalg.cross(ac, bc, dim=-1) * g_hat[:, None]).sum((1, 2))
        a_perp = ac - (ac * g_hat[:, None]).sum(-1, keepdim=True) * g_hat[:, None]
        cos_sum = (a_perp * bc).sum((1, 2))
        angle = torch.atan2(sin_sum, cos_sum + 1e-12) if yaw else torch.zeros_like(sin_sum)
        r_yaw = _rotation_about(g_hat, angle)
        t = b_mean - torch.einsum("eij,ej->ei", r_yaw, a_mean)
        return r_yaw @ r_tilt, t

    def project(self, q: torch.Tensor, g_b: torch.Tensor | None, yaw: bool = True,
                paths: tuple[np.ndarray, np.ndarray] | None = None,
                rise: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Contact-consistent joint angles (E, 12) [rad] and gravity (E, 3) [m/s^2] of decoded ones; g_b None
        keeps the base level (gravity g0), yaw False keeps its heading (see rigid_motion). `paths`, points
        (E, 4, 3) [m] in the anchor's base frame and flags (E, 4) bool: those feet (not in contact) are put
        there as the base moves, like the held ones (a swing foot on a planned path through the world).
        `rise` (E,) [m]: the base raised by this much against gravity over where the fit puts it (every
        foot target lowered along the projected gravity)."""
        if q.shape != (len(self.contacts), self.robot.nq) or (g_b is not None and g_b.shape != (len(self.contacts), 3)):
            raise ValueError(f"q and g_b: expected shapes ({len(self.contacts)}, {self.robot.nq}) and "
                             f"({len(self.contacts)}, 3), got {tuple(q.shape)} and "
                             f"{None if g_b is None else tuple(g_b.shape)}")
        feet = feet_of(self.robot, q)
        rot, t = self.rigid_motion(feet, g_b, yaw)
        legs, points = self.contacts, self.feet0
        if paths is not None:
            on_path = torch.as_tensor(np.asarray(paths[1], bool))
            if on_path.shape != legs.shape or bool((on_path & legs).any()):
                raise ValueError(f"paths: flags of shape {tuple(legs.shape)}, on feet not in contact")
            legs = legs | on_path
            points = torch.where(on_path[..., None], torch.as_tensor(np.asarray(paths[0], float)), points)
        targets = torch.einsum("eij,efj->efi", rot, points.to(q)) + t[:, None]
        g_hat = torch.einsum("eij,ej->ei", rot, self.g0_hat.to(q))
        if rise is not None:
            targets = targets + torch.as_tensor(np.asarray(rise, float)).to(q)[:, None, None] * g_hat[:, None]
        q_c = leg_ik(targets, q, legs, self.robot)
        return q_c, g_hat * self.g_norm.to(q)[:, None]


__all__ = ["ContactProjection", "leg_ik"]
