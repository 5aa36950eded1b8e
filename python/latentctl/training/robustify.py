"""The oracle in the loop: heads trained on the states that activation maximisation visits, labelled by the
C++ core with the dataset's physics, for rounds ("Oracle in the loop" in
docs/design.md#stabilisation-protocol-strict-judging).

One round:
1. run AM (latentctl.control.stabilise.run_am, the run's stabilisation settings) on unstable training-split
   states that the ablations and the table never use (their own seeded draw);
2. take the head's inputs and poses at every `collect_every`-th step and the last;
3. label the poses with the dataset's oracle (each with its episode's contact feet and its decoded, or
   contact-consistent, g_b): the stability label and the support-polygon margin;
4. fine-tune the head on the training split and everything mined so far.

The fooled rate of each round's AM run (head p > 0.5 at the final step, support-polygon test unstable) is
recorded: it is the quantity the rounds drive down. Rounds stop when it reaches zero, has not fallen for more
than `patience` rounds, the head's training-split accuracy has dropped, or after `rounds` fine-tunings; the
head of the least-fooled round is kept.

Heads: 'pose' (the pose head, fitted on the dataset first when the run has none), 'latent' (the paper's head
on z: hard-negative mining of the head alone), 'gradient-matched' (the paper's head on z trained to agree
with physics: Sobolev training) and 'input' (the input classifier, the fair baseline).

Gradient matching: the head on z is fitted, on the data and on everything mined, to the oracle's
feasible-region margin m(z) of the decoded pose (its logit read as the margin in cm) and to that margin's
gradient in z, d m(decode(z)) / dz = J_dec^T grad_x m, from the core's exact gradient
(latentctl.control.oracle_grad) through the decoder: loss = BCE(logit, y) + value_weight (logit - m)^2 +
gradient_weight (1 - cos(d logit / dz, d m / dz)). Each round records the median cosine between the head's
gradient and the physical one at the states its own AM run visited.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

import latentctl
from latentctl.data import Dataset
from latentctl.models import LatentModel, ModelConfig, build_model, pose_features
from latentctl.models.pose_head import MARGIN_UNIT
from latentctl.models.checkpoint import save_checkpoint
from latentctl.runs import open_run

MARGIN_CLIP = 0.10       #: m; the margin target is clipped to +-10 cm (far from the boundary its value is moot)
MINING_SEED = 1000       #: mining episodes are drawn with seed MINING_SEED + round (the ablations use seed 0)
HEADS = ("auto", "pose", "latent", "gradient-matched")


@dataclass(frozen=True)
class RobustifyConfig:
    """Oracle-in-the-loop rounds. The stabilisation settings of the mining runs are `stabilise`'s."""

    rounds: int | None = None      #: at most this many fine-tunings (None: the head's default, HEAD_DEFAULTS)
    head: str = "auto"             #: 'auto' (pose for latent models, input for classifiers), 'pose', 'latent',
                                   #: 'gradient-matched'
    episodes: int = 2000           #: mining AM episodes per round (unstable training-split states)
    collect_every: int = 10        #: steps between mined poses
    fit_epochs: int = 60           #: epochs fitting a new pose head on the dataset
    tune_epochs: int = 4           #: epochs of fine-tuning per round
    margin_weight: float = 0.1     #: weight of the margin regression (cm^2) against the BCE (pose head)
    lr: float = 2e-3               #: initial step size fitting a new pose head
    min_steps: int = 2000          #: optimiser steps at least, in any fit (small datasets)
    #: a round whose training-split accuracy falls more than this ends the rounds (None: the head's default;
    #: 'gradient-matched' allows more, its first rounds learn a new function and dip before they recover)
    accuracy_drop: float | None = None
    patience: int | None = None    #: rounds without a lower fooled rate before they stop (None: the head's default)
    tune_lr: float = 3e-4          #: initial step size of each round's fine-tuning
    batch_size: int = 512
    value_weight: float = 0.1      #: 'gradient-matched': weight of (logit - margin in cm)^2
    gradient_weight: float = 3.0   #: 'gradient-matched': weight of 1 - cos(head gradient, physical gradient)
    sobolev_epochs: int = 10       #: 'gradient-matched': epochs per round (it learns a new function, not a patch)
    sobolev_lr: float = 1e-3       #: 'gradient-matched': initial step size per round
    seed: int = 0
    stabilise: dict[str, Any] = dataclasses.field(default_factory=dict)  #: StabiliseConfig overrides

    def __post_init__(self) -> None:
        if (self.rounds is not None and self.rounds < 0) or self.episodes <= 0 or self.collect_every <= 0:
            raise ValueError("rounds must be nonnegative; episodes and collect_every positive")
        if self.patience is not None and self.patience < 0:
            raise ValueError("patience must be nonnegative")
        if self.head not in HEADS:
            raise ValueError(f"head must be one of {HEADS}, got '{self.head}'")
        if self.accuracy_drop is not None and not self.accuracy_drop >= 0:
            raise ValueError("accuracy_drop must be nonnegative (or None for the head's default)")
        if min(self.value_weight, self.gradient_weight) < 0:
            raise ValueError("value_weight and gradient_weight must be nonnegative")
        if min(self.fit_epochs, self.tune_epochs, self.batch_size) <= 0 or min(self.lr, self.tune_lr) <= 0:
            raise ValueError("fit_epochs, tune_epochs, batch_size, lr and tune_lr must be positive")

    def for_head(self, kind: str) -> "RobustifyConfig":
        """This configuration with every field left None set to head `kind`'s default (HEAD_DEFAULTS)."""
        defaults = HEAD_DEFAULTS.get(kind, HEAD_DEFAULTS["default"])
        return dataclasses.replace(self, **{k: v for k, v in defaults.items() if getattr(self, k) is None})


#: Per-head defaults of the rounds. The gradient-matched head learns a new function over its rounds: on the
#: beta = 1e-2 model its training-split fooled rate was still falling at round 10 (docs/stabilisation.md).
HEAD_DEFAULTS: dict[str, dict[str, Any]] = {
    "default": dict(rounds=3, patience=1, accuracy_drop=0.005),
    "gradient-matched": dict(rounds=10, patience=3, accuracy_drop=0.02),
}


class _HeadView:
    """What fine-tuning touches: the head's parameters, its logits (and margin) of inputs, and the training
    split's inputs and targets."""

    def __init__(self, model: torch.nn.Module, kind: str, dataset: Dataset,
                 oracle: "latentctl.StabilityOracle | None" = None) -> None:
        self.model, self.kind, self.oracle = model, kind, oracle
        self.grad: torch.Tensor | None = None
        cols = dataset.columns("train")
        mcfg = model.config
        arrays = dataset.arrays("train", forces=mcfg.forces, locomotion=mcfg.locomotion)
        n = len(arrays["x"])
        self.y = torch.as_tensor(arrays["y"])
        self.s = torch.as_tensor(arrays["s"])
        self.margin = torch.as_tensor(np.clip(cols["support_margin"], -MARGIN_CLIP, MARGIN_CLIP) / MARGIN_UNIT).float()
        with torch.no_grad():
            if kind == "pose":
                self.module = model.pose_head
                self.inputs = pose_features(torch.as_tensor(cols["feet"]).reshape(n, 4, 3), torch.as_tensor(cols["com"]),
                                            torch.as_tensor(cols["g_b"]), torch.as_tensor(cols["contacts"])).float()
            elif kind in ("latent", "gradient-matched"):
                self.module = model.stability_head
                self.inputs = model.encode(torch.as_tensor(arrays["x"]))[0]
            else:
                self.module = model
                self.inputs = torch.as_tensor(arrays["x"])

    def outputs(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """Stability logit, margin [cm] (pose head) and stance logits (input classifier) of inputs."""
        if self.kind == "pose":
            logit, margin = self.model.pose_head(inputs)
            return logit, margin, None
        if self.kind in ("latent", "gradient-matched"):
            return self.model.stability_head(inputs).squeeze(-1), None, None
        logit, stance = self.model.predict_x(inputs)
        return logit, None, stance

    def _loss(self, inputs: torch.Tensor, y: torch.Tensor, margin: torch.Tensor, s: torch.Tensor,
              cfg: RobustifyConfig, grad: torch.Tensor | None = None) -> torch.Tensor:
        if grad is not None:  # Sobolev: the logit is the margin in cm, its gradient in z the physical one
            inputs = inputs.detach().requires_grad_(True)
            logit = self.model.stability_head(inputs).squeeze(-1)
            (g,) = torch.autograd.grad(logit.sum(), inputs, create_graph=True)
            has = grad.abs().sum(1) > 0  # states with no physical gradient (no feasible CoM) match values only
            cos = F.cosine_similarity(g, grad, dim=1)
            return (F.binary_cross_entropy_with_logits(logit, y) + cfg.value_weight * F.mse_loss(logit, margin)
                    + cfg.gradient_weight * ((1 - cos) * has).sum() / has.sum().clamp_min(1))
        logit, m, stance = self.outputs(inputs)
        loss = F.binary_cross_entropy_with_logits(logit, y)
        if m is not None:
            loss = loss + cfg.margin_weight * F.mse_loss(m, margin)
        if stance is not None:
            loss = loss + F.binary_cross_entropy_with_logits(stance, s)
        return loss

    def fit(self, pool: dict[str, torch.Tensor] | None, epochs: int, lr: float, cfg: RobustifyConfig,
            generator: torch.Generator) -> float:
        """Adam on BCE (+ margin MSE, + stance BCE) over the training split, and with `pool` (mined inputs,
        y, margin, s) as much again on mined states in every step, so that however many states are mined the
        head keeps its accuracy on the data; the step size decays from `lr` to lr / 20 on a cosine. Returns
        the last epoch's mean loss."""
        self.module.train()
        opt = torch.optim.Adam(self.module.parameters(), lr=lr)
        n = len(self.inputs)
        batches = -(-n // cfg.batch_size)
        epochs = max(epochs, -(-cfg.min_steps // batches))  # small datasets still get enough steps
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs * batches, eta_min=lr / 20)
        keys = ("inputs", "y", "margin", "s") + (("g",) if self.grad is not None else ())
        data = (self.inputs, self.y, self.margin, self.s) + ((self.grad,) if self.grad is not None else ())
        last = float("nan")
        for _ in range(epochs):
            perm = torch.randperm(n, generator=generator)
            total = 0.0
            for start in range(0, n, cfg.batch_size):
                b = perm[start:start + cfg.batch_size]
                loss = self._loss(*(t[b] for t in data[:4]), cfg, *((data[4][b],) if len(data) > 4 else ()))
                if pool is not None:
                    mb = torch.randint(len(pool["inputs"]), (len(b),), generator=generator)
                    loss = loss + self._loss(*(pool[k][mb] for k in keys[:4]), cfg,
                                             *((pool["g"][mb],) if "g" in keys else ()))
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                sched.step()
                total += float(loss.detach()) * len(b)
            last = total / n
        self.module.eval()
        return last

    @torch.no_grad()
    def accuracy(self, inputs: torch.Tensor, y: torch.Tensor) -> float:
        logit = torch.cat([self.outputs(inputs[i:i + 16384])[0] for i in range(0, len(inputs), 16384)])
        return float(((logit > 0).float() == y).float().mean())


def physical_targets(model: LatentModel, oracle: "latentctl.StabilityOracle", z: torch.Tensor, contacts: np.ndarray,
                     batch: int = 4096) -> tuple[torch.Tensor, torch.Tensor]:
    """The oracle's feasible-region margin [cm] (N,) of decode(z), clipped to +-MARGIN_CLIP, and its gradient in z
    (N, k) through the decoder, for latents z (N, k) with contact flags (N, 4). Where no CoM is feasible the
    margin is -MARGIN_CLIP and the gradient zero."""
    from latentctl.control.oracle_grad import oracle_quantity
    from latentctl.data import layout_slices, x_layout

    sl = layout_slices(x_layout(model.config.forces, model.config.locomotion))
    margins, grads = [], []
    for i in range(0, len(z), batch):
        zb = z[i:i + batch].detach().clone().requires_grad_(True)
        x = model.decode(zb)
        m = oracle_quantity(oracle, x[:, sl["q"]].double(), x[:, sl["g_b"]].double(), contacts[i:i + batch], "margin")
        finite = torch.isfinite(m)
        (g,) = torch.autograd.grad(torch.where(finite, m, torch.zeros_like(m)).sum(), zb)
        margins.append(torch.where(finite, m, torch.full_like(m, -MARGIN_CLIP)).clamp(-MARGIN_CLIP, MARGIN_CLIP).detach())
        grads.append(g.detach())
    return (torch.cat(margins) / MARGIN_UNIT).float(), torch.cat(grads).float()


def gradient_cosine(model: LatentModel, z: torch.Tensor, physical: torch.Tensor) -> float:
    """Median cosine between the head on z's gradient and the physical gradient (N, k) at latents z (N, k), over
    the states that have a physical gradient."""
    zz = z.detach().clone().requires_grad_(True)
    (g,) = torch.autograd.grad(model.stability_head(zz).sum(), zz)
    has = physical.abs().sum(1) > 0
    return float(F.cosine_similarity(g[has], physical[has], dim=1).median()) if has.any() else float("nan")


def with_pose_head(model: LatentModel) -> LatentModel:
    """A copy of a latent model with a new (untrained) pose head and the same VAE and heads."""
    cfg = ModelConfig(**dict(model.config.to_dict(), pose_head=True))
    new = build_model(cfg)
    missing, unexpected = new.load_state_dict(model.state_dict(), strict=False)
    if unexpected or any(not k.startswith("pose_head.") for k in missing):
        raise ValueError(f"cannot extend the model with a pose head (missing {missing}, unexpected {unexpected})")
    return new.eval()


def robustify(run: str | os.PathLike, data: str | os.PathLike | Dataset, out: str | os.PathLike,
              config: RobustifyConfig = RobustifyConfig(), progress: bool = True) -> dict[str, Any]:
    """Oracle-in-the-loop rounds on the model of `run`; writes the robustified run to `out` (weights, run.json
    with a `robustify` record: per round the mined states, the fooled rate and the head's accuracy)."""
    from latentctl.control.judge import judge, Trajectories
    from latentctl.control.stabilise import StabiliseConfig, run_am, select_unstable

    run, out = Path(run), Path(out)
    opened = open_run(run, data)
    model, info, dataset = opened.model, opened.info, opened.dataset
    if info.get("dataset", {}).get("fingerprint") != dataset.fingerprint:
        raise ValueError(f"the run was trained on another dataset (fingerprint {info.get('dataset', {}).get('fingerprint')}, "
                         f"this one {dataset.fingerprint})")
    kind = config.head if config.head != "auto" else ("pose" if isinstance(model, LatentModel) else "input")
    if kind != "input" and not isinstance(model, LatentModel):
        raise ValueError(f"head '{kind}' needs a latent model; '{run}' is an input classifier")
    if kind == "input" and isinstance(model, LatentModel):
        raise ValueError("head 'input' needs an input-classifier run")
    config = config.for_head(kind)
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    cols = dataset.columns("train")
    robot = dataset.robot()
    oracle = dataset.oracle(robot)
    t0 = time.perf_counter()
    if kind == "pose" and model.pose_head is None:
        model = with_pose_head(model)
        fresh = True
    else:
        fresh = False
    view = _HeadView(model, kind, dataset, oracle)
    if kind == "gradient-matched":  # the data's targets: the label, margin and gradient of the decoded poses
        view.margin, view.grad = physical_targets(model, oracle, view.inputs, cols["contacts"])
        view.y = (view.margin > 0).float()
    record: dict[str, Any] = {"config": dataclasses.asdict(config), "head": kind, "source_run": str(run), "rounds": []}
    if fresh:
        loss = view.fit(None, config.fit_epochs, config.lr, config, gen)
        record["fit"] = {"epochs": config.fit_epochs, "loss": loss, "train_accuracy": view.accuracy(view.inputs, view.y)}
    # Mining episodes: as many as asked, or every unstable training-split state of a small dataset.
    episodes = min(config.episodes, int((~dataset.columns("train")["stable"]).sum()))
    if episodes == 0:
        raise ValueError("the training split has no unstable states to mine from")
    stab_cfg = StabiliseConfig(**dict(dict(split="train", head="pose" if kind == "pose" else "latent"),
                                      **config.stabilise, episodes=episodes))
    pool: dict[str, list[torch.Tensor]] = {"inputs": [], "y": [], "margin": [], "s": []}
    from tqdm import tqdm

    bar = tqdm(range(config.rounds + 1), desc=f"robustify {kind}", unit="round", disable=not progress, file=sys.stderr)
    best: tuple[float, int, dict[str, torch.Tensor]] | None = None
    for r in bar:
        # Mine with the current head; the fooled rate of this run measures the head of round r.
        seed = MINING_SEED + r
        pick = select_unstable(dataset, "train", episodes, seed)
        res = run_am(model, dataset, dataclasses.replace(stab_cfg, seed=seed), robot=robot, oracle=oracle, pick=pick,
                     collect_every=config.collect_every)
        traj = Trajectories.from_x(res["x"], res["contacts"], res["meta"]["x_layout"], res["p_stable"])
        verdict = judge(traj, robot, oracle, "strict", collisions=False)
        mined = res["mined"]
        labels = oracle.check_batch(mined["q"], mined["g_b"], mined["contacts"], forces=False)["stable"]
        margin = latentctl.support_margin(robot, mined["q"], mined["g_b"], mined["contacts"])
        stance_label = np.tile(cols["stance_label"][pick], (len(labels) // len(pick), 1))
        fooled = float(verdict["fooled"].mean())
        physical = (physical_targets(model, oracle, mined["inputs"], mined["contacts"])
                    if kind in ("latent", "gradient-matched") else None)
        row = {"round": r, "episodes": episodes, "fooled": fooled,
               "strict": float(verdict["success_and_feasible"].mean()), "mined": int(len(labels)),
               "mined_stable": float(labels.mean()),
               "head_accuracy_on_mined": view.accuracy(mined["inputs"], torch.as_tensor(labels, dtype=torch.float32)),
               "train_accuracy": view.accuracy(view.inputs, view.y)}
        if physical is not None:  # how well the head's gradient along its own trajectories agrees with physics
            row["gradient_cosine"] = gradient_cosine(model, mined["inputs"], physical[1])
        record["rounds"].append(row)
        bar.set_postfix(fooled=f"{fooled:.3f}", strict=f"{row['strict']:.3f}")
        # Rounds go on while the fooled rate falls; the head of the least-fooled round is kept. A head that
        # got worse at its job on the data (it can stop being fooled by never saying stable) ends them.
        if r == 0:
            accuracy0 = row["train_accuracy"]
        if row["train_accuracy"] < accuracy0 - config.accuracy_drop:
            row["seconds"] = round(time.perf_counter() - t0, 2)
            break
        if best is None or fooled < best[0]:
            best, stale = (fooled, r, {k: v.detach().clone() for k, v in view.module.state_dict().items()}), 0
        else:
            stale += 1
        if fooled == 0.0 or r == config.rounds or stale > config.patience:
            row["seconds"] = round(time.perf_counter() - t0, 2)
            break
        pool["inputs"].append(mined["inputs"])
        pool["y"].append(torch.as_tensor(labels, dtype=torch.float32))
        if kind == "gradient-matched":  # labels, margins and gradients of the same function: decode(z)'s
            pool["y"][-1] = (physical[0] > 0).float()
            pool["margin"].append(physical[0])
            pool.setdefault("g", []).append(physical[1])
        else:
            pool["margin"].append(torch.as_tensor(np.clip(margin, -MARGIN_CLIP, MARGIN_CLIP) / MARGIN_UNIT).float())
        pool["s"].append(torch.as_tensor(stance_label, dtype=torch.float32))
        sobolev = kind == "gradient-matched"
        row["tune_loss"] = view.fit({k: torch.cat(v) for k, v in pool.items()},
                                    config.sobolev_epochs if sobolev else config.tune_epochs,
                                    config.sobolev_lr if sobolev else config.tune_lr, config, gen)
        row["seconds"] = round(time.perf_counter() - t0, 2)
    bar.close()
    assert best is not None
    view.module.load_state_dict(best[2])
    record["kept_round"] = best[1]
    record["fooled"] = best[0]
    record["seconds"] = round(time.perf_counter() - t0, 2)
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, model, dict(info, robustify=record))
    if (run / "metrics.jsonl").is_file() and run.resolve() != out.resolve():
        shutil.copyfile(run / "metrics.jsonl", out / "metrics.jsonl")
    return record


__all__ = ["HEADS", "RobustifyConfig", "gradient_cosine", "physical_targets", "robustify", "with_pose_head"]


def format_robustify(record: dict[str, Any]) -> str:
    """The rounds of a `robustify` record as text: what each mined and how often the head was fooled."""
    lines = [f"{record['seconds']:.1f} s; kept round {record['kept_round']} (fooled {100 * record['fooled']:.1f} % "
             "of training-split episodes)"]
    for r in record["rounds"]:
        lines.append(f"  round {r['round']}: fooled {100 * r['fooled']:.1f} %, strict {100 * r['strict']:.1f} %, "
                     f"{r['mined']} states mined ({100 * r['mined_stable']:.1f} % stable), head accuracy on them "
                     f"{100 * r['head_accuracy_on_mined']:.2f} %"
                     + (f", gradient cosine with physics {r['gradient_cosine']:.3f}" if "gradient_cosine" in r else ""))
    return "\n".join(lines)
