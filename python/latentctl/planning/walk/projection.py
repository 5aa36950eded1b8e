"""Contact-consistent decoding of one walking window (`WalkConfig.contact = 'project'`), differentiable.

In each constant-contact segment of a window the held feet move rigidly with the segment's anchor, through the
core's leg IK (planning/contact.py). The swing foot either keeps its decoded angles (`swing_path='decoded'`:
it leaves from where it was held and lands on the plane of the held feet) or takes the gait's step through the
world (`swing_path='step'`, step_path), and then, with `hold_height`, the base's height over the held feet
returns to the standing pose's over the window (_height_hold). The anchors are data, not variables: the first
segment's is where the previous window ended, the second's the window's pose just before the switch.
"""

from __future__ import annotations

import numpy as np
import torch

import latentctl
from latentctl.planning.contact import ContactProjection, leg_ik
from latentctl.planning.kinematics import feet as feet_of
from latentctl.planning.walk.contacts import Anchor, anchor_after, smoothstep
from latentctl.planning.walk.plan import WalkConfig, WindowPlan


def project_window(robot: latentctl.Robot, config: WalkConfig, standing_feet: np.ndarray, q: torch.Tensor,
                   g_b: torch.Tensor, plan: WindowPlan, anchor: Anchor) -> tuple[torch.Tensor, torch.Tensor]:
    """Contact-consistent q (H, nq) [rad] and g_b (H, 3) [m/s^2] of a window's decoded ones; standing_feet
    (4, 3) [m] are the feet at the robot's standing configuration (the origin of the gait's footholds)."""
    tilt, yaw = config.base_motion == "tilt", config.base_motion != "translate"
    g = g_b if tilt else None
    if config.swing_path == "step":
        return _project_stepped(robot, config, standing_feet, q, g, yaw, plan, anchor)
    return _project_decoded(robot, q, g, yaw, plan, anchor)


def _switch_anchor(robot: latentctl.Robot, q0: torch.Tensor, g0: torch.Tensor, plan: WindowPlan) -> Anchor:
    """The second segment's anchor: the first segment's last pose, a landing foot put onto the held feet's plane."""
    s = plan.segments[1]
    with torch.no_grad():
        feet_s = feet_of(robot, q0[-1:])[0].double().numpy()
    return anchor_after(feet_s, g0[-1].detach().double().numpy(), plan.contacts[s - 1], plan.contacts[s])


def _held(robot: latentctl.Robot, anchor: Anchor, contacts: np.ndarray,
          fit_weights: np.ndarray | None = None) -> ContactProjection:
    """The projection holding the anchor's feet for every sample of a segment with these contacts (n, 4)."""
    n = len(contacts)
    return ContactProjection.from_feet(robot, np.repeat(anchor.feet[None], n, 0), np.repeat(anchor.g_b[None], n, 0),
                                       contacts, fit_weights)


def _project_decoded(robot: latentctl.Robot, q: torch.Tensor, g_b: torch.Tensor | None, yaw: bool, plan: WindowPlan,
                     anchor: Anchor) -> tuple[torch.Tensor, torch.Tensor]:
    """swing_path 'decoded': swing legs keep their decoded angles, blended where a foot lifts off or lands."""
    s = plan.segments[1]
    q0, g0 = _held(robot, anchor, plan.contacts[:s]).project(q[:s], None if g_b is None else g_b[:s], yaw)
    landing = np.flatnonzero(plan.contacts[s] & ~plan.contacts[s - 1])
    if len(landing):
        # a foot that lands arrives on the ground: its leg's angles move (smoothstep, from the window's start)
        # to those that put its decoded foothold at the switch onto the plane of the held feet
        feet = feet_of(robot, q0[-1:])
        up = -g0[-1] / torch.linalg.norm(g0[-1])
        ground = feet[0, torch.as_tensor(plan.contacts[s - 1])].mean(0)
        target = feet.clone()
        for f in landing:
            target[0, f] = feet[0, f] - up * ((feet[0, f] - ground) @ up)
        legs = torch.zeros(1, 4, dtype=torch.bool)
        legs[0, torch.as_tensor(landing)] = True
        q_land = leg_ik(target, q0[-1:], legs, robot)[0]
        u = torch.arange(s, dtype=q.dtype) / max(s - 1, 1)
        q0 = q0 + (q_land - q0[-1])[None] * smoothstep(u)[:, None]
    switch = _switch_anchor(robot, q0, g0, plan)
    q1, g1 = _held(robot, switch, plan.contacts[s:]).project(q[s:], None if g_b is None else g_b[s:], yaw)
    lifted = np.flatnonzero(plan.contacts[s - 1] & ~plan.contacts[s])
    if len(lifted):
        # a foot that lifts off leaves from where it was held, not from its decoded place: its leg carries
        # the held-minus-decoded angles at lift-off, fading out (smoothstep) by the window's end
        legs = np.concatenate([robot.leg_joints(int(f)) for f in lifted])
        u = torch.arange(len(q) - s, dtype=q.dtype) / max(len(q) - s - 1, 1)
        offset = torch.zeros_like(q1)
        offset[:, legs] = (q0[-1, legs] - q[s - 1, legs]) * (1 - smoothstep(u))[:, None]
        q1 = q1 + offset
    return torch.cat([q0, q1]), torch.cat([g0, g1])


def _project_stepped(robot: latentctl.Robot, config: WalkConfig, standing_feet: np.ndarray, q: torch.Tensor,
                     g_b: torch.Tensor | None, yaw: bool, plan: WindowPlan, anchor: Anchor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """swing_path 'step': the swing foot follows step_path instead of its decoded angles, and a foot fades out
    of the base's rigid fit before it lifts and into it after it lands (smoothstep over the half window), so
    the base moves smoothly while the stepped feet differ from the decoded ones. The decoded held feet still
    move the base."""
    H, s, f = len(q), plan.segments[1], plan.swing_foot
    rise = _height_hold(config, standing_feet, anchor, plan.contacts[0], H)
    lift_off = plan.lift_off      # the foot lifts at the switch; else it lands there
    weights = plan.contacts.astype(float)
    if lift_off:
        weights[:s, f] = 1 - smoothstep(np.linspace(0, 1, s))
    else:
        weights[s:, f] = smoothstep(np.linspace(0, 1, H - s))

    def on_step(start: Anchor, rows: slice, phase: np.ndarray, phase0: float) -> tuple[np.ndarray, np.ndarray]:
        """The `paths` of a segment in which the foot swings: its step from `start`, the held feet as they are."""
        points = np.repeat(start.feet[None], len(phase), 0)
        points[:, f] = step_path(start.feet, start.g_b, f, phase, phase0, plan.step_length, config.clearance,
                                 standing_feet)
        return points, ~plan.contacts[rows]

    # swing phases: the lift-off window's swing samples end at mid-swing (0.5), the touch-down window's at
    # touch-down (1), so the foot lands on the step's end
    first_rows, second_rows = slice(0, s), slice(s, H)
    paths = None if lift_off else on_step(anchor, first_rows, 0.5 + 0.5 * np.arange(1, s + 1) / s, 0.5)
    q0, g0 = _held(robot, anchor, plan.contacts[first_rows], weights[first_rows]).project(
        q[first_rows], None if g_b is None else g_b[first_rows], yaw, paths, None if rise is None else rise[first_rows])
    switch = _switch_anchor(robot, q0, g0, plan)
    paths = on_step(switch, second_rows, 0.5 * np.arange(1, H - s + 1) / (H - s), 0.0) if lift_off else None
    q1, g1 = _held(robot, switch, plan.contacts[second_rows], weights[second_rows]).project(
        q[second_rows], None if g_b is None else g_b[second_rows], yaw, paths, None if rise is None else rise[second_rows])
    return torch.cat([q0, q1]), torch.cat([g0, g1])


def _height_hold(config: WalkConfig, standing_feet: np.ndarray, anchor: Anchor, held: np.ndarray, H: int
                 ) -> np.ndarray | None:
    """With config.hold_height, the rise (H,) [m] of the base over the rigid fit that takes its height over the
    held feet from the window's start (the anchor, held feet `held` (4,)) to the standing pose's by the window's
    end, by a smoothstep over the window; else None. The fit follows the decoded feet, so the base's height
    over the held feet is the decoded one plus this rise: the decoding's own changes stay, the start's offset
    from the standing height is taken back once (a closed-loop window starts at the measured robot)."""
    if not config.hold_height:
        return None
    up = -anchor.g_b / np.linalg.norm(anchor.g_b)
    offset = -float(standing_feet[:, 2].mean()) + float((anchor.feet[held] @ up).mean())   # standing - start [m]
    return offset * smoothstep(np.arange(1, H + 1) / H)


def step_path(feet0: np.ndarray, g_b: np.ndarray, foot: int, phase: np.ndarray, phase0: float, step_length: float,
              clearance: float, standing_feet: np.ndarray) -> np.ndarray:
    """(len(phase), 3) [m] the swing foot's path in the base frame of a pose with feet (4, 3) and gravity g_b
    (3,), at swing phases (0: lift-off, 1: touch-down) from `phase0`, where the foot is at feet0[foot].

    The step ends where the gait puts a foot that has just landed: L/2 ahead of the other three feet's mean,
    along the base's heading on the ground, each foot counted from its standing place (docs/design.md#gait).
    The foot moves there by a smoothstep in time (at rest at both ends) and rises clearance * sin(pi phase)
    along -g_b, so a step from a short or long previous one restores the nominal spacing."""
    up = -np.asarray(g_b, float) / np.linalg.norm(g_b)
    fwd = np.array([1.0, 0.0, 0.0]) - up[0] * up
    fwd /= np.linalg.norm(fwd)
    ahead = (feet0 - standing_feet) @ fwd                                  # (4,) each foot from its standing place
    others = [i for i in range(4) if i != foot]
    remaining = step_length / 2 - (ahead[foot] - ahead[others].mean())
    ground = feet0[foot] - up * clearance * np.sin(np.pi * phase0)
    frac = (smoothstep(phase) - smoothstep(phase0)) / (1 - smoothstep(phase0))
    return ground + np.outer(frac * remaining, fwd) + np.outer(clearance * np.sin(np.pi * phase), up)


__all__ = ["project_window", "step_path"]
