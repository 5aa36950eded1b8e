"""The contacts of a planned walk: where each constant-contact segment is anchored (contact-consistent
decoding), the contact phases of a plan, how far its held feet drift, the post-hoc contact projection, and
the gravity of the ground the plan stands on. Used by the planner (walk.py) and the simulation's report
(sim/walk_sim.py)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import latentctl
from latentctl.judge.physics import plane_residual_and_normal


def smoothstep(u: Any) -> Any:
    """3u^2 - 2u^3 of u in [0, 1] (arrays or tensors): from 0 to 1 with zero slope at both ends."""
    return u * u * (3 - 2 * u)


@dataclass
class Anchor:
    """Where a window starts with contact 'project': the held feet (4, 3) [m] and gravity (3,) [m/s^2] in the
    base frame, and the last two joint-angle vectors q (2, nq) [rad] before the window."""

    feet: np.ndarray
    g_b: np.ndarray
    q: np.ndarray


def anchor_after(feet: np.ndarray, g_b: np.ndarray, before: np.ndarray, after: np.ndarray) -> Anchor:
    """The anchor of a new constant-contact segment: the pose's feet (4, 3), a foot that lands (in `after`,
    not in `before`) moved along gravity onto the plane through the feet held in `before`."""
    feet = feet.copy()
    up = -g_b / np.linalg.norm(g_b)
    ground = feet[before].mean(0)
    for f in np.flatnonzero(after & ~before):
        feet[f] -= up * float(up @ (feet[f] - ground))
    return Anchor(feet, g_b, np.zeros((0, 12)))


def planned_gravity(feet: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """g_b (T, 3) [m/s^2] normal to the least-squares plane of the planned contact feet (T, 4, 3), pointing
    from the base towards them: the flat ground the robot would stand on."""
    g = np.empty((len(feet), 3))
    for t in range(len(feet)):
        _, normal = plane_residual_and_normal(feet[t, contacts[t]])
        g[t] = -9.81 * normal * np.sign(normal[2] if normal[2] != 0 else 1.0)
    return g


def contact_phases(contacts: np.ndarray, value: bool = True) -> list[tuple[int, int, int]]:
    """(foot, first sample, end sample) of every run of `value` in contact flags (T, 4)."""
    phases = []
    for f in range(contacts.shape[1]):
        c = np.concatenate([[False], contacts[:, f] == value, [False]])
        edges = np.flatnonzero(np.diff(c.astype(int)))
        phases += [(f, int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
    return phases


def relative_steps(feet: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """(T-1, 4, 3) [m] each held foot's step between consecutive samples minus the mean step of the other
    feet held through both samples (the base's motion, as they see it); zero for feet not held or held alone."""
    held = contacts[1:] & contacts[:-1]
    step = np.diff(feet, axis=0) * held[..., None]                              # (T-1, 4, 3)
    others = held.sum(1, keepdims=True) - 1                                     # (T-1, 1)
    common = (step.sum(1, keepdims=True) - step) / np.maximum(others, 1)[..., None]
    return np.where((held & (others > 0))[..., None], step - common, 0.0)


def planned_slip(feet: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """(T-1, 4) [m] how far each planned contact foot moves, between consecutive samples, against the mean
    (rigid) motion of the other feet held through both samples: zero for a plan an ideal robot executes
    without sliding; 0 for feet not held."""
    return np.linalg.norm(relative_steps(feet, contacts), axis=2)


def project_contacts(robot: latentctl.Robot, q: np.ndarray, contacts: np.ndarray,
                     clearance: float = 0.0) -> tuple[np.ndarray, dict[str, Any]]:
    """Make a decoded joint trajectory q (T, nq) contact-consistent (what a whole-body controller does on the
    real robot): the base moves by the mean motion of the held feet, every foot in contact stays where it
    touched down in the world, on the ground plane of the first sample; a swing foot moves from where it
    lifted off to the decoder's foothold along a smooth step (at rest at both ends, so that it does not land
    sliding), as high as the decoder lifts it and at least clearance * sin(pi u) [m] (u: swing phase). Joint angles by the core's IK,
    seeded with the decoded ones. Assumes a level base (the base frame only translates).

    Returns (q_projected (T, nq), info with the IK residuals and the largest joint change [rad])."""
    feet = robot.foot_positions(q)                                             # (T, 4, 3) base frame
    T = len(q)
    held = contacts[1:] & contacts[:-1]
    n = np.maximum(held.sum(1, keepdims=True), 1)
    common = (np.diff(feet, axis=0) * held[..., None]).sum(1) / n             # (T-1, 3) held feet's motion
    base = np.zeros((T, 3))
    base[0, 2] = -feet[0, contacts[0], 2].mean()                               # ground at world z = 0
    base[1:] = base[0] - np.cumsum(common, axis=0)
    targets = feet.copy()
    world = base[0] + feet[0]                                                  # (4, 3) world feet
    world[:, 2] = 0.0
    swing = {(f, a): b for f, a, b in contact_phases(contacts, value=False)}
    for t in range(T):
        for f in range(4):
            if contacts[t, f]:
                if t > 0 and not contacts[t - 1, f]:                            # touch-down: stays here
                    world[f] = base[t] + feet[t, f]
                    world[f, 2] = 0.0
                targets[t, f] = world[f] - base[t]
    for (f, a), b in swing.items():
        last = min(b, T - 1)
        u = (np.arange(a, b) - a + 1) / (b - a + 1)                            # swing phase, 0 < u < 1
        ease = smoothstep(u)                                                    # zero velocity at both ends
        # x, y: from where the foot was held to the decoder's foothold (both seen from the base), leaving and
        # landing at rest so that the touch-down does not slide
        held_xy = targets[a - 1, f, :2] + base[a - 1, :2] if a > 0 else base[a, :2] + feet[a, f, :2]
        land_xy = base[last, :2] + feet[last, f, :2]
        targets[a:b, f, :2] = held_xy + ease[:, None] * (land_xy - held_xy) - base[a:b, :2]
        # height: the decoded clearance above the other feet, shifted to leave and reach the ground exactly,
        # and at least clearance * sin(pi u)
        others = np.arange(4) != f
        ground = np.array([feet[t, contacts[t] & others, 2].mean() for t in range(max(a - 1, 0), last + 1)])
        rel = feet[max(a - 1, 0):last + 1, f, 2] - ground
        lift = rel[1:b - a + 1] - ((1 - u) * rel[0] + u * rel[-1])
        targets[a:b, f, 2] = np.maximum(lift, clearance * np.sin(np.pi * u)) - base[a:b, 2]
    q_proj, _, residual = robot.inverse_kinematics(targets, q)
    converged = residual <= 1e-10  # reached (the walk's joint limits are judged with the plan, not here)
    if not converged.all():
        bad = np.argwhere(~converged)
        raise ValueError(f"contact projection: IK failed at {len(bad)} foot-samples (first: sample {bad[0, 0]}, "
                         f"foot {robot.foot_names[bad[0, 1]]}, residual {residual[tuple(bad[0])]:.2e} m); rerun without "
                         f"the projection to keep the decoded trajectory")
    return q_proj, {"max_ik_residual_m": float(residual.max()), "max_joint_change_rad": float(np.abs(q_proj - q).max())}




def phase_slip(feet: np.ndarray, contacts: np.ndarray) -> dict[str, float]:
    """Median and largest planned drift over the contact phases [m]: the farthest a held foot drifts, within
    its phase, from the mean motion of the other held feet."""
    steps = relative_steps(feet, contacts)
    drift = [np.linalg.norm(np.cumsum(steps[a:b - 1, f], axis=0), axis=1).max() if b - a > 1 else 0.0
             for f, a, b in contact_phases(contacts)]
    return {"median": float(np.median(drift)), "max": float(np.max(drift))}
