"""Latent-space stabilisation (the paper's Table I): activation maximisation drives unstable states to
stable ones, in the latent space of the VAE (latent-AM) or in input space through the baseline classifier
(input-AM). Every step is one sample of a 200 Hz trajectory.

Remedies for what the prototypes found (docs/design-learning.md, "Stabilisation protocol"), each an option (and an
ablation row):
- delta decoding: x_t = x0 + dec(z_t) - dec(z_0), so the trajectory starts exactly at the true state;
- re-encoding after each step: z_t <- mu(dec(z_t));
- a hinge on the stability logit (push to a target logit, then stop) instead of BCE(1, y');
- a term that keeps the contact feet where they are: |feet_t - feet_0|^2 on the decoded feet of the contact
  feet (in the standardised units of x).

Levers of the robust latent space (docs/stabilisation.md):
- the head AM climbs: 'latent' (the paper's head on z), 'pose' (the pose head on the decoded pose's
  kinematics, latentctl.models.pose_head), 'oracle' (no learned head: the C++ oracle's feasible-region
  margin of the decoded pose, with its exact gradient, latentctl.planning.oracle_grad; it cannot be fooled)
  or, for an input classifier, its own;
- contact-consistent decoding (contact='project', latentctl.planning.contact): every decoded pose is corrected
  so that the initial contact feet stay where they are and gravity stays normal to their plane;
- certified stopping: an episode stops moving once the C++ oracle (the dataset's physics), not the head,
  certifies its pose with a support margin of at least `certify` metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F

import latentctl

from latentctl.constants import RATE_HZ
from latentctl.layout import layout_slices, x_layout
from latentctl.planning.am import AMTerm, activation_maximisation
from latentctl.planning.heads import HEADS, Head, Pose, head_name, make_head
from latentctl.models.pose_head import MARGIN_UNIT

if TYPE_CHECKING:
    from latentctl.workspace import States

KEEP_VARIABLES = 16  #: episodes whose AM variables (latents or standardised x) are saved


@dataclass(frozen=True)
class StabiliseConfig:
    """Parameters of one stabilisation experiment. The paper's setting is alpha 1e-3 without delta
    decoding, the latent head and free contacts; the defaults were chosen on unstable training-split states
    (docs/stabilisation.md)."""

    episodes: int = 1000
    steps: int = 300
    alpha: float | None = None      #: step size of the stability term (None: DEFAULT_ALPHA of the head)
    split: str = "test"             #: unstable states drawn from this split ('train' to choose settings)
    seed: int = 0
    delta_decoding: bool = True
    reencode: bool = False
    loss: str = "auto"              #: 'bce' (BCE(1, y')), 'hinge' (max(0, target - logit)), 'margin' or 'auto'
    target_logit: float = 5.0       #: for the hinge
    target_margin: float = 0.03     #: m, for 'margin': a hinge on the pose head's margin output
    foot_weight: float = 0.0        #: step size of the keep-the-feet term (0: off)
    head: str = "auto"              #: 'auto' (the pose head when the model has one), or a name in heads.HEADS
    contact: str = "project"        #: 'project' (contact-consistent decoding) or 'free' (as decoded)
    certify: float | None = None    #: m; stop an episode once the oracle certifies it with this support margin

    def __post_init__(self) -> None:
        if self.episodes <= 0 or self.steps <= 0:
            raise ValueError("episodes and steps must be positive")
        if self.alpha is not None and not (np.isfinite(self.alpha) and self.alpha > 0):
            raise ValueError("alpha must be positive")
        if self.split not in ("train", "test"):
            raise ValueError("split must be 'train' or 'test'")
        if self.loss not in ("auto", "bce", "hinge", "margin"):
            raise ValueError("loss must be 'auto', 'bce', 'hinge' or 'margin'")
        if self.foot_weight < 0:
            raise ValueError("foot_weight must be nonnegative")
        if self.head != "auto" and self.head not in HEADS:
            raise ValueError(f"head must be 'auto' or one of {tuple(HEADS)}, got '{self.head}'")
        if self.contact not in ("project", "free"):
            raise ValueError(f"contact must be 'project' or 'free', got '{self.contact}'")
        if self.certify is not None and not (np.isfinite(self.certify) and self.certify >= 0):
            raise ValueError("certify must be a nonnegative margin in metres (or None)")


def resolve(config: StabiliseConfig, head: Head) -> StabiliseConfig:
    """`config` with the head's defaults filled in: alpha (the head's default_alpha) and loss ('margin' for a
    margin head, 'bce' otherwise)."""
    loss = config.loss if config.loss != "auto" else ("margin" if head.margin else "bce")
    if loss == "margin" and not head.margin:
        raise ValueError("loss 'margin' needs a head with a margin: the pose head or the oracle")
    if head.name == "oracle" and loss != "margin":
        raise ValueError("the oracle head climbs its margin: use loss 'margin' (or 'auto')")
    return dataclasses.replace(config, head=head.name if head.latent else config.head, loss=loss,
                               alpha=config.alpha if config.alpha is not None else head.default_alpha)


def _stability_loss(cfg: StabiliseConfig):
    def loss(_v: torch.Tensor, out: dict[str, torch.Tensor]) -> torch.Tensor:
        logit = out["stability"]
        if cfg.loss == "bce":
            return F.binary_cross_entropy_with_logits(logit, torch.ones_like(logit), reduction="none")
        if cfg.loss == "margin":  # the pose head's or the oracle's margin, in cm
            return torch.clamp(cfg.target_margin / MARGIN_UNIT - out["margin"], min=0.0)
        return torch.clamp(cfg.target_logit - logit, min=0.0)
    return loss


class Episodes:
    """The AM problem of a batch of episodes: variables (latents, or standardised x for an input classifier),
    their decoding to physical x, the executed pose (contact-consistent with `contact` 'project'), and the
    head's outputs. Built by `run_am`."""

    def __init__(self, model: torch.nn.Module, robot: "latentctl.Robot", head: Head, states: "States",
                 config: StabiliseConfig) -> None:
        from latentctl.planning.contact import ContactProjection

        mcfg = model.config
        self.model, self.robot, self.head, self.config = model, robot, head, config
        self.layout = x_layout(mcfg.forces, mcfg.locomotion)
        self.slices = layout_slices(self.layout)
        self.x0 = torch.as_tensor(states.x)
        self.kinematics = head.kinematics or config.contact == "project"
        self.projection = (ContactProjection(robot, states.q, states.g_b, states.contacts)
                           if config.contact == "project" else None)
        with torch.no_grad():
            if head.latent:
                self.v0, _ = model.encode(self.x0)
                self.dec0 = model.decode(self.v0)
            else:
                self.v0 = model.standardizer(self.x0)  # input-AM steps in standardised x (alpha per standard deviation)
        self.feet0_n = model.standardizer(self.x0)[:, self.slices["feet"]].detach()
        self.foot_mask = torch.as_tensor(states.contacts).repeat_interleave(3, dim=1).float()  # (E, 12)

    def decode(self, v: torch.Tensor) -> torch.Tensor:
        """Physical x of variables v, as decoded (with delta decoding when configured)."""
        if not self.head.latent:
            return self.model.standardizer.inverse(v)
        x = self.model.decode(v)
        return self.x0 + x - self.dec0 if self.config.delta_decoding else x

    def forward(self, v: torch.Tensor) -> dict[str, torch.Tensor]:
        x, pose = self.decode(v), None
        if self.kinematics:
            from latentctl.planning.kinematics import feet_and_com

            sl = self.slices
            q, g = x[:, sl["q"]].double(), x[:, sl["g_b"]].double()
            if self.projection is not None:
                q, g = self.projection.project(q, g)
            feet, com = feet_and_com(self.robot, q)
            pose = Pose(q, g, feet, com)
            # x carries what the robot executes: the corrected pose, and the CoM of its joint angles
            blocks = ({"com": com} if self.projection is None else
                      {"q": q, "feet": feet.reshape(len(q), 12), "g_b": g, "com": com})
            x = torch.cat([blocks[name].to(x) if name in blocks else x[:, sl[name]] for name, _ in self.layout], dim=1)
        out = self.head(v, x, pose)
        out["x"] = x
        if self.config.foot_weight > 0:
            out["feet_n"] = self.model.standardizer(x)[:, self.slices["feet"]]
        return out

    def terms(self) -> list[AMTerm]:
        """The stability term, and the keep-the-feet term when it has a weight."""
        terms = [AMTerm("stability", _stability_loss(self.config), self.config.alpha)]
        if self.config.foot_weight > 0:
            terms.append(AMTerm("feet", lambda v, out: ((out["feet_n"] - self.feet0_n) ** 2 * self.foot_mask).sum(1),
                                self.config.foot_weight))
        return terms


class _Recorder:
    """What run_am keeps of each step: x, p_stable, the first episodes' variables, mined head inputs, and the
    certified stops (the oracle, not the head, certifies a pose with a support margin of `certify` m)."""

    def __init__(self, problem: Episodes, oracle: "latentctl.StabilityOracle | None", contacts: np.ndarray,
                 collect_every: int) -> None:
        self.problem, self.oracle, self.contacts, self.collect_every = problem, oracle, contacts, collect_every
        self.xs: list[torch.Tensor] = []
        self.ps: list[torch.Tensor] = []
        self.vs: list[torch.Tensor] = []
        self.mined: dict[str, list] = {"inputs": [], "q": [], "g_b": [], "contacts": []}
        self.steps = torch.full((len(contacts),), problem.config.steps, dtype=torch.int64)
        self.stopped = torch.zeros(len(contacts), dtype=torch.bool)

    def __call__(self, t: int, v: torch.Tensor, out: dict[str, torch.Tensor]) -> torch.Tensor | None:
        cfg, sl, x = self.problem.config, self.problem.slices, out["x"]
        self.xs.append(x)
        self.ps.append(torch.sigmoid(out["stability"]))
        self.vs.append(v[:KEEP_VARIABLES].clone())  # variables of the first episodes, for the figures
        if self.collect_every and (t % self.collect_every == 0 or t == cfg.steps) and t > 0:
            self.mined["inputs"].append(out["inputs"].float())
            self.mined["q"].append(x[:, sl["q"]].double().numpy())
            self.mined["g_b"].append(x[:, sl["g_b"]].double().numpy())
            self.mined["contacts"].append(self.contacts)
        if cfg.certify is None:
            return None
        active = np.flatnonzero(~self.stopped.numpy())  # stopped episodes are certified already
        q, g = x[active][:, sl["q"]].double().numpy(), x[active][:, sl["g_b"]].double().numpy()
        c = self.contacts[active]
        robot = self.problem.robot
        ok = self.oracle.check_batch(q, g, c, forces=False)["stable"] & (latentctl.support_margin(robot, q, g, c) >= cfg.certify)
        new = torch.zeros_like(self.stopped)
        new[active[ok]] = True
        self.steps[new] = t
        self.stopped.logical_or_(new)
        return new


@dataclass(frozen=True)
class Mined:
    """States an AM run visited, for oracle-in-the-loop training: the head's inputs (n, ...) and their poses q
    (n, 12) [rad], g_b (n, 3) [m/s^2] with the episodes' contacts (n, 4)."""

    inputs: torch.Tensor
    q: np.ndarray
    g_b: np.ndarray
    contacts: np.ndarray


@dataclass
class AMTrajectories:
    """What run_am returns: E episodes of T+1 steps at 200 Hz. x (E, T+1, d) physical, starting at the true
    state; x_first_decoded (E, d) the first decoded pose (the paper's reading starts there); p_stable (E, T+1)
    the head's probabilities; steps (E,) the steps each episode moved (fewer than T with certified stopping);
    state_index, stance (E,) and contacts (E, 4) of the episodes; x0 (E, d) the true states; variables (k, T+1,
    D) of the first KEEP_VARIABLES episodes; meta: what made them (config, model, head, method, x_layout,
    rate_hz; a runner adds the run and the dataset); mined: with collect_every."""

    x: np.ndarray
    x_first_decoded: np.ndarray
    p_stable: np.ndarray
    steps: np.ndarray
    state_index: np.ndarray
    stance: np.ndarray
    contacts: np.ndarray
    x0: np.ndarray
    variables: np.ndarray
    meta: dict[str, Any]
    mined: Mined | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays a result directory's trajectories.npz holds."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("meta", "mined")}


def run_am(model: torch.nn.Module, robot: "latentctl.Robot", oracle: "latentctl.StabilityOracle | None",
           states: "States", config: StabiliseConfig, collect_every: int = 0) -> AMTrajectories:
    """Activation maximisation of a loaded model from `states` (E episodes, latentctl.workspace.States; the
    oracle has the data's physics, needed by the oracle head and certified stopping): the episodes'
    AMTrajectories. With collect_every = k > 0 they carry `mined`: the head's inputs at every k-th step and the
    last, with their poses, for oracle-in-the-loop training."""
    head = make_head(head_name(model, config.head), model, oracle, states.contacts, config.target_margin)
    config = resolve(config, head)
    if config.certify is not None and oracle is None:
        raise ValueError("certified stopping needs the oracle with the data's physics")
    torch.manual_seed(config.seed)
    problem = Episodes(model, robot, head, states, config)
    rec = _Recorder(problem, oracle, np.asarray(states.contacts, dtype=bool), collect_every)
    if config.reencode and head.latent:
        # One step at a time, re-encoding the decoded pose before the next step.
        v = problem.v0
        for t in range(config.steps + 1):
            res = activation_maximisation(v, problem.forward, problem.terms(), 1 if t < config.steps else 0, None)
            with torch.no_grad():
                rec(t, v, {k: o.detach() for k, o in problem.forward(v).items()})
                v = res["variables"][-1]
                if t < config.steps:
                    v, _ = model.encode(problem.decode(v))
    else:
        activation_maximisation(problem.v0, problem.forward, problem.terms(), config.steps, rec)

    x = torch.stack(rec.xs, dim=1).numpy()  # (E, T+1, d)
    x_loose = x.copy()
    x[:, 0] = problem.x0.numpy()          # strict: the trajectory starts at the true state
    mined = None
    if collect_every:
        m = rec.mined
        mined = Mined(torch.cat(m["inputs"]), np.concatenate(m["q"]), np.concatenate(m["g_b"]),
                      np.concatenate(m["contacts"]))
    meta = {"config": dataclasses.asdict(config), "model": model.config.to_dict(), "head": head.name,
            "method": "latent" if head.latent else "input", "x_layout": [list(b) for b in problem.layout],
            "rate_hz": RATE_HZ}
    return AMTrajectories(x.astype(np.float64), x_loose[:, 0].astype(np.float64), torch.stack(rec.ps, dim=1).numpy(),
                          rec.steps.numpy(), states.index, states.stance, rec.contacts,
                          problem.x0.numpy().astype(np.float64), torch.stack(rec.vs, dim=1).numpy(), meta, mined)
