"""Walking by latent trajectory optimisation (the paper's locomotion result; docs/design-walking.md#walking).

A trajectory Z (N, 64) of latents is optimised by gradient descent (the AM API of am.py) in windows of
N = 400 samples at 200 Hz, each window taking the gait from one of the eight stances to the next:

    L = sum_t |dq_t|^2 + |ddq_t|^2 + lambda0 BCE(1, y'_t) + lambda1 BCE(s_t, s'_t)        (the paper's loss)

with dq, ddq forward-Euler differences per sample [rad/sample] of the decoded joint angles and s_t the stance
target, whose next-stance part ramps linearly over the window. Windows chain through full cycles (each starts
where the previous ended, its first latents initialised with the last one repeated); the first starts at the
encoding of the true standing state, which counts as stance 0 (all feet down, LH about to swing).

The paper's loss alone does not give an executable walk (the locomotion prototype, docs/design-walking.md#walking: the
CoM sits outside the support triangle while the stability head says stable, and the stance feet slide). Three
optional terms act on what the robot would execute, the forward kinematics of the decoded joint angles
(planning/kinematics.py), each with its own weight (0 switches it off; docs/walking.md has the ablation):

- support: the CoM projection inside the support polygon of the planned contacts, shrunk by a margin; in the
  first part of each lift-off window the CoM is moved over the coming support triangle while all four feet
  are still down (the weight ramps from 0 to 1 over `shift_fraction` of the window);
- contact: planned contact feet move rigidly together in the base frame (no slip: only the base moves) and at
  one height (the base stays level on flat ground);
- clearance: the swing foot at least h(t) = clearance * sin(pi u) above the contact feet, u the swing phase.

With `contact='project'` the decoding itself is contact-consistent (planning/contact.py, inside the
optimisation): in each constant-contact segment the held feet move rigidly with the segment's anchor (where
the previous segment ended), the base only translating by default (`base_motion`); a foot that lifts off
leaves from where it was held, a foot that lands arrives on the plane of the held feet. The planned drift
of held feet is then zero by construction. With `swing_path='step'` (the default) the swing foot takes the
gait's step through the world instead of its decoded angles (planning/walk/projection.py).

Every planned pose is then checked by the C++ oracle with the planned contacts and gravity normal to the
plane of the planned contact feet (the ground the robot would stand on).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch

import latentctl
from latentctl.constants import G_WORLD, RATE_HZ
from latentctl.judge.physics import SPEED_LIMIT
from latentctl.layout import layout_slices, x_layout
from latentctl.models import LatentModel
from latentctl.models.latent import stance_from_logits
from latentctl.planning.am import AMTerm, activation_maximisation
from latentctl.planning.kinematics import feet_and_com
from latentctl.planning.walk.contacts import Anchor, phase_slip, planned_gravity, project_contacts
from latentctl.planning.walk.plan import WalkConfig, WindowPlan, plan_walk
from latentctl.planning.walk.projection import project_window
from latentctl.planning.walk.terms import TERMS, Window
from latentctl.workspace import Workspace



def standing_state(ws: Workspace) -> np.ndarray:
    """x (d,) of the standing configuration on flat ground, all feet down, in the model's layout."""
    return ws.state_x(ws.robot.standing, G_WORLD, np.ones(4, dtype=bool))


def locomotion_model(ws: Workspace) -> LatentModel:
    """The workspace's model, checked to be a locomotion model (a latent model with the CoM in x and forces
    'star' or 'none') and frozen in eval mode; a clear error for any other."""
    model, where = ws.model, ws.provenance.get("run") or "the model"
    if not isinstance(model, LatentModel):
        raise ValueError(f"{where}: walking needs a latent model, the run holds an input classifier")
    if not model.config.locomotion:
        raise ValueError(f"{where}: walking needs the locomotion variant of the model (CoM in x; train it with "
                         f"`latentctl train --locomotion`)")
    if model.config.forces == "bal":
        raise ValueError(f"{where}: walking supports models with forces 'star' or 'none', this one has 'bal'")
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


class WalkProblem:
    """The decoder, heads, kinematics and loss terms of one walk (shared by every window)."""

    def __init__(self, model: LatentModel, robot: latentctl.Robot, x_stand: torch.Tensor, z0: torch.Tensor,
                 config: WalkConfig, oracle: latentctl.StabilityOracle | None = None) -> None:
        self.model, self.robot, self.config, self.oracle = model, robot, config.for_robot(robot), oracle
        self.x_stand, self.z0 = x_stand, z0
        self.slices = layout_slices(x_layout(model.config.forces, model.config.locomotion))
        with torch.no_grad():
            self.dec0 = model.decode(z0[None])[0]
        self.standing_feet = robot.foot_positions(robot.standing)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """Physical x (N, d) of latents z (N, 64)."""
        x = self.model.decode(z)
        return self.x_stand + x - self.dec0 if self.config.delta_decoding else x

    def project_window(self, q: torch.Tensor, g_b: torch.Tensor, plan: WindowPlan,
                       anchor: Anchor) -> tuple[torch.Tensor, torch.Tensor]:
        """Contact-consistent q (H, nq) and g_b (H, 3) of a window's decoded ones (walk/projection.py)."""
        return project_window(self.robot, self.config, self.standing_feet, q, g_b, plan, anchor)

    def window_terms(self, plan: WindowPlan, context: torch.Tensor, anchor: Anchor | None = None
                     ) -> tuple[list[AMTerm], Any]:
        """AM terms over the window's new latents v (H, 64), `context` (2, 64) the fixed latents before it;
        with contact 'project', `anchor` is where the previous window ended (its held feet, gravity and last
        two joint-angle vectors). The terms are walk.terms.TERMS with a positive weight."""
        cfg = self.config
        project = cfg.contact == "project"
        g_cols = self.slices["g_b"]
        H = len(plan.target)
        seg_id = torch.zeros(H, dtype=torch.long)
        seg_id[plan.segments[1]:] = 1
        window = Window(cfg, torch.as_tensor(plan.target, dtype=torch.float32), torch.as_tensor(plan.contacts),
                        torch.as_tensor(plan.support_feet), torch.as_tensor(plan.support_weight, dtype=torch.float32),
                        torch.as_tensor(plan.clearance, dtype=torch.float32), plan.swing_foot,
                        torch.as_tensor(plan.segments)[seg_id], project, self.oracle)
        active = [t for t in TERMS.values() if getattr(cfg, t.weight) > 0]
        kinematics = project or any(t.kinematics for t in active)

        def forward(v: torch.Tensor) -> dict[str, torch.Tensor]:
            z = torch.cat([context, v])
            x = self.decode(z)
            q = x[:, : self.robot.nq]
            stab, stance = self.model.predict(v)
            out = {"q": q, "stability": stab, "stance": stance}
            if project:
                q_new, g_new = self.project_window(q[2:], x[2:, g_cols], plan, anchor)
                out["q"] = q = torch.cat([torch.as_tensor(anchor.q, dtype=q.dtype), q_new])
                out["g_b"] = g_new
            if kinematics:
                # from the last fixed sample on: row 0 is where the window starts
                feet, com = feet_and_com(self.robot, q[1:])
                out["feet_all"], out["feet"], out["com"] = feet, feet[1:], com[1:]
            return out

        terms = [AMTerm(t.name, lambda _v, out, fn=t.fn: fn(window, out), cfg.alpha * getattr(cfg, t.weight))
                 for t in active]
        return terms, forward


def config_hash(ws: Workspace, config: WalkConfig) -> str:
    """Fingerprint of what the optimised latents depend on: the model's weights and its data (the workspace's
    fingerprint: they give the standing state's x and so z_0), the oracle, and the optimisation's settings;
    not the settings applied after it (the contact projection, and the clearance when only the post-hoc
    projection uses it)."""
    fields = dataclasses.asdict(config)
    fields.pop("contact_projection")
    if config.clearance_weight == 0 and not config.stepped:   # the stepped swing's path rises to the clearance
        fields.pop("clearance")
    if not config.stepped:  # as before the stepped swing: the same key
        fields.pop("swing_path")
        fields.pop("step_length")
    if not config.hold_height:   # as before the height hold: the same key
        fields.pop("hold_height")
    if config.gait == "crawl":   # as before the gait was a field: the same key
        fields.pop("gait")
    h = hashlib.sha256(json.dumps(fields, sort_keys=True).encode())
    h.update(json.dumps([ws.fingerprint, ws.oracle.friction, ws.oracle.torque_limits.tolist()]).encode())
    return h.hexdigest()[:16]


def optimise_window(problem: "WalkProblem", plan: WindowPlan, context: torch.Tensor, anchor: Anchor | None,
                    on_step: Any = None, deadline: float | None = None,
                    v0: torch.Tensor | None = None,
                    keep_best: bool = False) -> tuple[torch.Tensor, Any, dict[str, np.ndarray]]:
    """(latents v (H, 64), the window's forward function, loss histories (steps taken + 1,)) of one window by
    gradient descent from v0 (H, 64), by default the last context latent repeated; a clear error if it
    diverges. `deadline`: a `time.perf_counter()` value at which the descent stops early; `keep_best`: a
    diverging descent stops, and the latents of its lowest loss are returned (`activation_maximisation`)."""
    config = problem.config
    terms, forward = problem.window_terms(plan, context, anchor if config.contact == "project" else None)
    H = len(plan.target)
    if v0 is None:
        v0 = context[-1:].repeat(H, 1)
    elif tuple(v0.shape) != (H, context.shape[-1]):
        raise ValueError(f"v0: expected shape ({H}, {context.shape[-1]}), got {tuple(v0.shape)}")
    v0 = v0.to(context.dtype)
    res = activation_maximisation(v0, forward, terms, config.iterations, on_step, history="sums", deadline=deadline,
                                  keep_best=keep_best)
    # (with keep_best the last loss may be the diverged one that ended the descent; the latents are the best)
    if not torch.isfinite(res["variables"]).all() or (not keep_best and any(
            not torch.isfinite(v[-1]) for k, v in res.items() if k.startswith("loss_"))):
        raise ValueError(f"window ({plan.start} -> {plan.end}): the descent diverged (non-finite latents or "
                         f"losses); lower alpha or the term weights")
    return res["variables"][0], forward, {k[5:]: v.numpy() for k, v in res.items() if k.startswith("loss_")}


@dataclass
class WalkPlan:
    """The latents of a walk, window by window, as a planner makes them: z_0 (1, 64) then each window's (H, 64);
    with contact 'project' each window's contact-consistent joint angles (H, nq) and gravity (H, 3); the loss
    histories of the windows descended here (not of those resumed)."""

    latents: list[np.ndarray]
    projected: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    histories: list[dict[str, np.ndarray]] = field(default_factory=list)


def plan_latents(ws: Workspace, config: WalkConfig, resumed: list[np.ndarray] = (),
                 on_window: Callable[[int, WalkPlan], None] | None = None,
                 on_step: Callable[[int, torch.Tensor, dict], Any] | None = None) -> WalkPlan:
    """Optimise a walk's latents window by window from the encoding of the standing state (module docstring).
    `config` must be resolved (WalkConfig.for_robot). `resumed`: latents (H, 64) of the first windows, replayed
    (one forward pass each) instead of descended; `on_window(w, plan)` after each window descended (a runner
    saves there), `on_step` after each descent step (progress)."""
    model, robot = locomotion_model(ws), ws.robot
    torch.manual_seed(config.seed)
    x_stand = torch.as_tensor(standing_state(ws), dtype=torch.float32)
    with torch.no_grad():
        z0 = model.encode(x_stand[None])[0][0]
    problem = WalkProblem(model, robot, x_stand, z0, config, ws.oracle)
    plans = plan_walk(config, ws.step_length)
    plan = WalkPlan([z0[None].numpy()])
    project = config.contact == "project"
    anchor = Anchor(robot.foot_positions(robot.standing), G_WORLD.copy(), np.repeat(robot.standing[None], 2, 0))

    def context() -> torch.Tensor:
        # the last two latents of the previous window (the first window: z_0 twice)
        Z = plan.latents
        return torch.as_tensor(Z[-1][-2:] if len(Z) > 1 else np.repeat(Z[0], 2, 0))

    def finish(forward: Any, v: torch.Tensor) -> None:
        nonlocal anchor
        plan.latents.append(v.numpy())
        if project:
            with torch.no_grad():
                out = forward(v)
            q_w, g_w = out["q"][2:].double().numpy(), out["g_b"].double().numpy()
            plan.projected.append((q_w, g_w))
            anchor = Anchor(robot.foot_positions(q_w[-1]), g_w[-1], q_w[-2:])

    for w, z_w in enumerate(resumed):
        finish(problem.window_terms(plans[w], context(), anchor)[1], torch.as_tensor(z_w))
    for w in range(len(resumed), config.windows):
        v, forward, history = optimise_window(problem, plans[w], context(), anchor, on_step)
        finish(forward, v)
        plan.histories.append(history)
        if on_window is not None:
            on_window(w, plan)
    return plan


def assemble_walk(ws: Workspace, config: WalkConfig, plan: WalkPlan) -> dict[str, Any]:
    """The planned trajectory of a walk's latents (T = 1 + windows * H samples at 200 Hz): decoded x, the joint
    angles the robot executes (contact-consistent, or projected post hoc, or as decoded), feet, CoM, gravity
    normal to the planned ground, the planned contacts and stances, every pose checked by the oracle, the heads'
    outputs; and its `summary` (summarise_plan)."""
    model, robot, oracle = ws.model, ws.robot, ws.oracle
    plans = plan_walk(config, ws.step_length)
    x_stand = torch.as_tensor(standing_state(ws), dtype=torch.float32)
    with torch.no_grad():
        z0 = model.encode(x_stand[None])[0][0]
    problem = WalkProblem(model, robot, x_stand, z0, config, oracle)
    z = torch.as_tensor(np.concatenate(plan.latents))            # (T, 64), T = 1 + windows * H
    with torch.no_grad():
        x = problem.decode(z)
        stab, stance_logits = model.predict(z)
    x = x.double().numpy()
    x[0] = x_stand.double().numpy()
    q_decoded = x[:, : robot.nq].copy()
    contacts = np.vstack([np.ones((1, 4), bool)] + [p.contacts for p in plans])
    projection: dict[str, Any] = {}
    project = config.contact == "project"
    if config.contact_projection:
        q, projection = project_contacts(robot, q_decoded, contacts, config.clearance)
    elif project:
        q = np.vstack([robot.standing[None]] + [q_w for q_w, _ in plan.projected])
    else:
        q = q_decoded
    block = {name: x[:, cols] for name, cols in ws.slices.items()}
    planned_stance = np.concatenate([[0]] + [p.stance for p in plans])
    target = np.vstack([config.schedule.stance_label(0)[None]] + [p.target for p in plans])
    feet = robot.foot_positions(q)
    com = robot.center_of_mass(q)
    # gravity normal to the planned ground: the projection's (exactly so by construction), else that plane's
    g_b = np.vstack([G_WORLD[None]] + [g_w for _, g_w in plan.projected]) if project else planned_gravity(feet, contacts)
    verdict = oracle.check_batch(q, g_b, contacts, margin=True)
    result = {
        "time": np.arange(len(q)) / RATE_HZ, "q": q, "q_decoded": q_decoded, "z": z.numpy(), "x": x, "feet": feet,
        "com": com, "feet_decoded": block["feet"].reshape(-1, 4, 3), "com_decoded": block["com"],
        "p_stable": torch.sigmoid(stab).numpy(), "p_stance": torch.sigmoid(stance_logits).numpy(),
        "predicted_stance": stance_from_logits(stance_logits).numpy(),
        "stance_target": target, "planned_stance": planned_stance, "contacts": contacts, "g_b": g_b,
        "oracle_stable": verdict["stable"], "oracle_margin": verdict["margin"], "torques": verdict["torques"],
        "support_margin": latentctl.support_margin(robot, q, g_b, contacts),
    }
    summary = summarise_plan(result, robot)
    summary["decoded_slip_per_contact_phase_m"] = phase_slip(robot.foot_positions(q_decoded), contacts)
    summary["contact_projection"] = projection or None
    return result | {"summary": summary}


def summarise_plan(result: dict[str, np.ndarray], robot: latentctl.Robot) -> dict[str, Any]:
    """Facts of a planned walk: oracle verdicts, support margins, joint speeds, limits, collisions, slip of
    the planned contact feet in the base frame, predicted stance against the plan."""
    q = result["q"]
    speed = np.abs(np.diff(q, axis=0)) * RATE_HZ
    within = (q >= robot.lower_limits) & (q <= robot.upper_limits)
    collisions = robot.self_collision(q)
    com_x = result["com"][:, 0] - result["feet"][:, :, 0].mean(1)
    return {
        "samples": int(len(q)), "seconds": float((len(q) - 1) / RATE_HZ),
        "oracle_stable_fraction": float(result["oracle_stable"].mean()),
        "oracle_unstable_samples": int((~result["oracle_stable"]).sum()),
        "min_oracle_margin_m": float(result["oracle_margin"].min()),
        "min_support_margin_m": float(result["support_margin"].min()),
        "p_stable_min": float(result["p_stable"].min()),
        "max_joint_speed_rad_s": float(speed.max()),
        "speed_limit_rad_s": SPEED_LIMIT,
        "within_joint_limits": bool(within.all()),
        "self_collisions": int(np.sum(collisions)),
        "predicted_stance_agreement": float((result["predicted_stance"] == result["planned_stance"]).mean()),
        "com_forward_of_feet_range_m": [float(com_x.min()), float(com_x.max())],
        "max_abs_torque_nm": float(np.abs(result["torques"]).max()),
        "planned_slip_per_contact_phase_m": phase_slip(result["feet"], result["contacts"]),
    }
