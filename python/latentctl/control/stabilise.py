"""Latent-space stabilisation (the paper's Table I): activation maximisation drives unstable states to
stable ones, in the latent space of the VAE (latent-AM) or in input space through the baseline classifier
(input-AM). Every step is one sample of a 200 Hz trajectory.

Remedies for what the prototypes found (docs/design.md, "Stabilisation protocol"), each an option (and an
ablation row):
- delta decoding: x_t = x0 + dec(z_t) - dec(z_0), so the trajectory starts exactly at the true state;
- re-encoding after each step: z_t <- mu(dec(z_t));
- a hinge on the stability logit (push to a target logit, then stop) instead of BCE(1, y');
- a term that keeps the contact feet where they are: |feet_t - feet_0|^2 on the decoded feet of the contact
  feet (in the standardised units of x).

Levers of the robust latent space (docs/stabilisation.md):
- the head AM climbs: 'latent' (the paper's head on z), 'pose' (the pose head on the decoded pose's
  kinematics, latentctl.models.pose_head), 'oracle' (no learned head: the C++ oracle's feasible-region
  margin of the decoded pose, with its exact gradient, latentctl.control.oracle_grad; it cannot be fooled)
  or, for an input classifier, its own;
- contact-consistent decoding (contact='project', latentctl.control.contact): every decoded pose is corrected
  so that the initial contact feet stay where they are and gravity stays normal to their plane;
- certified stopping: an episode stops moving once the C++ oracle (the dataset's physics), not the head,
  certifies its pose with a support margin of at least `certify` metres.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

import latentctl

from latentctl.constants import RATE_HZ
from latentctl.control.am import AMTerm, activation_maximisation
from latentctl.data import Dataset, layout_slices, x_layout
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.models import LatentModel
from latentctl.models.pose_head import MARGIN_UNIT
from latentctl.runs import open_run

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
    head: str = "auto"              #: 'auto' (the pose head when the model has one), 'latent', 'pose' or 'oracle'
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
        if self.head not in HEADS:
            raise ValueError(f"head must be one of {HEADS}, got '{self.head}'")
        if self.contact not in ("project", "free"):
            raise ValueError(f"contact must be 'project' or 'free', got '{self.contact}'")
        if self.certify is not None and not (np.isfinite(self.certify) and self.certify >= 0):
            raise ValueError("certify must be a nonnegative margin in metres (or None)")


#: Step sizes chosen on unstable training-split states (docs/stabilisation.md), per head: the pose head with
#: the margin hinge, the paper's head on z with delta decoding, the input classifier (the paper's alpha), the
#: oracle's margin hinge.
DEFAULT_ALPHA = {"pose": 3e-3, "latent": 1e-2, "input": 1e-3, "oracle": 3e-3}
HEADS = ("auto", "latent", "pose", "oracle")
#: Heads whose objective is a margin [cm] (the hinge 'margin' loss), not a logit.
MARGIN_HEADS = ("pose", "oracle")


def resolve(config: StabiliseConfig, kind: str) -> StabiliseConfig:
    """`config` with the head's defaults filled in: alpha (DEFAULT_ALPHA) and loss ('margin' for the pose
    head, 'bce' otherwise)."""
    loss = config.loss if config.loss != "auto" else ("margin" if kind in MARGIN_HEADS else "bce")
    if loss == "margin" and kind not in MARGIN_HEADS:
        raise ValueError("loss 'margin' needs a head with a margin: the pose head or the oracle")
    if kind == "oracle" and loss != "margin":
        raise ValueError("the oracle head climbs its margin: use loss 'margin' (or 'auto')")
    return dataclasses.replace(config, head=kind if kind != "input" else config.head, loss=loss,
                               alpha=config.alpha if config.alpha is not None else DEFAULT_ALPHA[kind])


def select_unstable(dataset: Dataset, split: str, episodes: int, seed: int) -> np.ndarray:
    """Positions (within the split's arrays) of `episodes` unstable states, seeded."""
    y = dataset.columns(split)["stable"]
    unstable = np.flatnonzero(~y)
    if len(unstable) < episodes:
        raise ValueError(f"the {split} split has {len(unstable)} unstable states, {episodes} episodes requested")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 6]))
    return np.sort(rng.choice(unstable, size=episodes, replace=False))


def _stability_loss(cfg: StabiliseConfig):
    def loss(_v: torch.Tensor, out: dict[str, torch.Tensor]) -> torch.Tensor:
        logit = out["stability"]
        if cfg.loss == "bce":
            return F.binary_cross_entropy_with_logits(logit, torch.ones_like(logit), reduction="none")
        if cfg.loss == "margin":  # the pose head's or the oracle's margin, in cm
            return torch.clamp(cfg.target_margin / MARGIN_UNIT - out["margin"], min=0.0)
        return torch.clamp(cfg.target_logit - logit, min=0.0)
    return loss


def head_kind(model: torch.nn.Module, config: StabiliseConfig) -> str:
    """The head AM climbs: 'input' (an input classifier), 'latent' (the head on z), 'pose' or 'oracle'."""
    if not isinstance(model, LatentModel):
        if config.head == "oracle":
            raise ValueError("head 'oracle' steps in a latent space: it needs a latent model")
        return "input"
    has_pose = getattr(model, "pose_head", None) is not None
    if config.head == "pose" and not has_pose:
        raise ValueError("head 'pose' needs a model with a pose head (train with --pose-head, or `latentctl robustify`)")
    if config.head == "auto":
        return "pose" if has_pose else "latent"
    return config.head


def run_am(model: torch.nn.Module, dataset: Dataset, config: StabiliseConfig, robot: "latentctl.Robot | None" = None,
           oracle: "latentctl.StabilityOracle | None" = None, pick: np.ndarray | None = None,
           collect_every: int = 0) -> dict[str, Any]:
    """Activation maximisation of a loaded model on unstable states of `dataset` (positions `pick` of the
    split, default: `config.episodes` drawn by select_unstable). Returns x (E, T+1, d) physical, starting at the
    true state, x_first_decoded (E, d), p_stable (E, T+1), steps (E,) the steps each episode moved (fewer than
    T with certified stopping), and the episodes' stances and contacts. With collect_every = k > 0 it also
    returns `mined`: the head's inputs at every k-th step and the last (n, ...), with their poses q (n, 12),
    g_b (n, 3), contacts (n, 4), for oracle-in-the-loop training."""
    from latentctl.control.contact import ContactProjection
    from latentctl.control.kinematics import feet_and_com
    from latentctl.control.oracle_grad import oracle_quantity
    from latentctl.models.pose_head import pose_features

    mcfg = model.config.to_dict()
    arrays = dataset.arrays(config.split, forces=mcfg["forces"], locomotion=mcfg["locomotion"])
    cols = dataset.columns(config.split)
    if pick is None:
        pick = select_unstable(dataset, config.split, config.episodes, config.seed)
    kind = head_kind(model, config)
    config = resolve(config, kind)
    needs_fk = kind in MARGIN_HEADS or config.contact == "project"
    if (needs_fk or config.certify is not None) and robot is None:
        robot = dataset.robot()
    if (config.certify is not None or kind == "oracle") and oracle is None:
        oracle = dataset.oracle(robot)  # the physics that labelled the dataset
    x0 = torch.as_tensor(arrays["x"][pick])
    layout = x_layout(mcfg["forces"], mcfg["locomotion"])
    sl = layout_slices(layout)
    contacts_np = cols["contacts"][pick]
    contacts = torch.as_tensor(contacts_np)
    foot_mask = contacts.repeat_interleave(3, dim=1).float()  # (E, 12) over the feet block
    terms = [AMTerm("stability", _stability_loss(config), config.alpha)]
    latent = kind != "input"
    torch.manual_seed(config.seed)
    projection = (ContactProjection(robot, cols["q"][pick], cols["g_b"][pick], contacts_np)
                  if config.contact == "project" else None)

    with torch.no_grad():
        if latent:
            v0, _ = model.encode(x0)
            dec0 = model.decode(v0)
        else:
            v0 = model.standardizer(x0)  # input-AM steps in standardised x (alpha per standard deviation)
    feet0_n = (model.standardizer(x0)[:, sl["feet"]]).detach()

    def decode(v: torch.Tensor) -> torch.Tensor:
        """Physical x of variables v, as decoded (with delta decoding when configured)."""
        if not latent:
            return model.standardizer.inverse(v)
        x = model.decode(v)
        return x0 + x - dec0 if config.delta_decoding else x

    def forward(v: torch.Tensor) -> dict[str, torch.Tensor]:
        x = decode(v)
        out: dict[str, torch.Tensor] = {}
        if needs_fk:
            q, g = x[:, sl["q"]].double(), x[:, sl["g_b"]].double()
            if projection is not None:
                q, g = projection.project(q, g)
            feet, com = feet_and_com(robot, q)
            # x carries what the robot executes: the corrected pose, and the CoM of its joint angles
            blocks = {"com": com} if projection is None else {"q": q, "feet": feet.reshape(len(q), 12), "g_b": g, "com": com}
            x = torch.cat([blocks[name].to(x) if name in blocks else x[:, sl[name]] for name, _ in layout], dim=1)
            if kind == "pose":
                out["inputs"] = pose_features(feet, com, g, contacts).to(x)
                out["stability"], out["margin"] = model.pose_head(out["inputs"])
            elif kind == "oracle":
                margin = oracle_quantity(oracle, q, g, contacts_np, "margin") / MARGIN_UNIT
                # No feasible CoM at all (a swing leg over its torque limit): no gradient; the hinge is idle there.
                target = torch.full_like(margin, config.target_margin / MARGIN_UNIT)
                out["margin"] = torch.where(torch.isfinite(margin), margin, target).to(x)
                out["stability"] = torch.where(torch.isfinite(margin), margin, -target).to(x)  # > 0: stable
                out["inputs"] = v
        if kind == "latent":
            out["inputs"] = v
            out["stability"], out["stance"] = model.predict(v)
        elif kind == "input":
            out["inputs"] = x
            out["stability"], out["stance"] = model.predict_x(x)
        out["x"] = x
        if config.foot_weight > 0:
            out["feet_n"] = model.standardizer(x)[:, sl["feet"]]
        return out

    if config.foot_weight > 0:
        terms.append(AMTerm("feet", lambda v, out: ((out["feet_n"] - feet0_n) ** 2 * foot_mask).sum(1), config.foot_weight))

    xs, ps, vs = [], [], []
    mined: dict[str, list] = {"inputs": [], "q": [], "g_b": [], "contacts": []}
    steps_moved = torch.full((len(pick),), config.steps, dtype=torch.int64)
    stopped = torch.zeros(len(pick), dtype=torch.bool)

    def record(t: int, v: torch.Tensor, out: dict[str, torch.Tensor]) -> torch.Tensor | None:
        x = out["x"]
        xs.append(x)
        ps.append(torch.sigmoid(out["stability"]))
        vs.append(v[:KEEP_VARIABLES].clone())  # variables of the first episodes, for the figures
        if collect_every and (t % collect_every == 0 or t == config.steps) and t > 0:
            mined["inputs"].append(out["inputs"].float())
            mined["q"].append(x[:, sl["q"]].double().numpy())
            mined["g_b"].append(x[:, sl["g_b"]].double().numpy())
            mined["contacts"].append(contacts_np)
        if config.certify is None:
            return None
        active = np.flatnonzero(~stopped.numpy())  # stopped episodes are certified already
        q, g, c = x[active][:, sl["q"]].double().numpy(), x[active][:, sl["g_b"]].double().numpy(), contacts_np[active]
        ok = oracle.check_batch(q, g, c, forces=False)["stable"] & (latentctl.support_margin(robot, q, g, c) >= config.certify)
        new = torch.zeros_like(stopped)
        new[active[ok]] = True
        steps_moved[new] = t
        stopped.logical_or_(new)
        return new

    if config.reencode and latent:
        # One step at a time, re-encoding the decoded pose before the next step.
        v = v0
        for t in range(config.steps + 1):
            res = activation_maximisation(v, forward, terms, 1 if t < config.steps else 0, None)
            with torch.no_grad():
                record(t, v, {k: o.detach() for k, o in forward(v).items()})
                v = res["variables"][-1]
                if t < config.steps:
                    v, _ = model.encode(decode(v))
    else:
        activation_maximisation(v0, forward, terms, config.steps, record)

    x = torch.stack(xs, dim=1).numpy()  # (E, T+1, d)
    x_loose = x.copy()
    x[:, 0] = x0.numpy()                # strict: the trajectory starts at the true state
    result = {
        "x": x.astype(np.float64),
        "x_first_decoded": x_loose[:, 0].astype(np.float64),
        "p_stable": torch.stack(ps, dim=1).numpy(),
        "steps": steps_moved.numpy(),
        "state_index": cols["index"][pick],
        "stance": cols["stance"][pick],
        "contacts": contacts_np,
        "x0": x0.numpy().astype(np.float64),
        "variables": torch.stack(vs, dim=1).numpy(),
    }
    if collect_every:
        result["mined"] = {"inputs": torch.cat(mined["inputs"]), "q": np.concatenate(mined["q"]),
                           "g_b": np.concatenate(mined["g_b"]), "contacts": np.concatenate(mined["contacts"])}
    result["meta"] = {"config": dataclasses.asdict(config), "model": mcfg, "head": kind,
                      "method": "latent" if latent else "input", "x_layout": [list(b) for b in layout],
                      "dataset": str(dataset.path), "dataset_fingerprint": dataset.fingerprint, "rate_hz": RATE_HZ}
    return result


def stabilise(run: str | os.PathLike, data: str | os.PathLike | Dataset, config: StabiliseConfig = StabiliseConfig(),
              out: str | os.PathLike | None = None) -> dict[str, Any]:
    """Run the experiment with the model of `run`; returns (and, with `out`, saves to out/trajectories.npz and
    out/config.json) the trajectories of run_am."""
    opened = open_run(run, data)
    result = run_am(opened.model, opened.dataset, config)
    result["meta"]["run"] = str(run)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_npz_atomic(out / "trajectories.npz", **{k: v for k, v in result.items() if k != "meta"})
        write_json_atomic(out / "config.json", result["meta"])
    return result
