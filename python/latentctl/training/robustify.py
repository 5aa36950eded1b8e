"""The oracle in the loop: heads trained on the states that activation maximisation visits, labelled by the
C++ core with the dataset's physics, for rounds ("Oracle in the loop" in
docs/design-learning.md#stabilisation-protocol-strict-judging).

One round:
1. run AM (latentctl.planning.stabilise.run_am, the run's stabilisation settings) on unstable training-split
   states that the ablations and the table never use (their own seeded draw);
2. take the head's inputs and poses at every `collect_every`-th step and the last;
3. label the poses with the dataset's oracle (each with its episode's contact feet and its decoded, or
   contact-consistent, g_b): the stability label and the support-polygon margin;
4. fine-tune the head on the training split and everything mined so far.

The fooled rate of each round's AM run (head p > 0.5 at the final step, support-polygon test unstable) is
recorded: it is the quantity the rounds drive down. Rounds stop when it reaches zero, has not fallen for more
than `patience` rounds, the head's training-split accuracy has dropped, or after `rounds` fine-tunings; the
head of the least-fooled round is kept.

Heads, each one class behind the TrainedHead protocol (TRAININGS; robustify() never asks which it holds):
'pose' (PoseTraining: the pose head, fitted on the dataset first when the run has none), 'latent'
(LatentTraining: the paper's head on z, hard-negative mining of the head alone), 'gradient-matched'
(GradientMatchedTraining: the paper's head on z trained to agree with physics, Sobolev training) and 'input'
(InputTraining: the input classifier, the fair baseline; what 'auto' is for an input-classifier run).

Gradient matching: the head on z is fitted, on the data and on everything mined, to the oracle's
feasible-region margin m(z) of the decoded pose (its logit read as the margin in cm) and to that margin's
gradient in z, d m(decode(z)) / dz = J_dec^T grad_x m, from the core's exact gradient
(latentctl.planning.oracle_grad) through the decoder: loss = BCE(logit, y) + value_weight (logit - m)^2 +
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
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np
import torch
import torch.nn.functional as F

import latentctl
from latentctl.data import Dataset
from latentctl.models import LatentModel, ModelConfig, build_model, pose_features
from latentctl.models.pose_head import MARGIN_UNIT
from latentctl.models.checkpoint import save_checkpoint
from latentctl.runs import open_run

if TYPE_CHECKING:
    from latentctl.planning.stabilise import Mined

MARGIN_CLIP = 0.10       #: m; the margin target is clipped to +-10 cm (far from the boundary its value is moot)
MINING_SEED = 1000       #: mining episodes are drawn with seed MINING_SEED + round (the ablations use seed 0)
#: What RobustifyConfig.head names: 'auto' (the pose head of a latent model, the classifier of an input one) or a
#: head on a latent model in TRAININGS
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
        return self.with_defaults(HEAD_DEFAULTS.get(kind, HEAD_DEFAULTS["default"]))

    def with_defaults(self, defaults: dict[str, Any]) -> "RobustifyConfig":
        """This configuration with every field left None set to its value in `defaults` (a head's)."""
        return dataclasses.replace(self, **{k: v for k, v in defaults.items() if getattr(self, k) is None})


#: Per-head defaults of the rounds. The gradient-matched head learns a new function over its rounds: on the
#: beta = 1e-2 model its training-split fooled rate was still falling at round 10 (docs/stabilisation.md).
HEAD_DEFAULTS: dict[str, dict[str, Any]] = {
    "default": dict(rounds=3, patience=1, accuracy_drop=0.005),
    "gradient-matched": dict(rounds=10, patience=3, accuracy_drop=0.02),
}


class TrainedHead(Protocol):
    """A head the rounds fine-tune, built from the run's model, the dataset and its oracle: the parameters
    it tunes (`module`), the training split's inputs and targets (`split()`: inputs, y, margin, s and, for a
    Sobolev head, g), its outputs, its loss on a batch of those, the StabiliseConfig head it mines with, and
    what it learns from a round's mined states. robustify() never asks which head it holds; adding one is one
    class and one line in TRAININGS."""

    name: ClassVar[str]              #: the record's 'head' (RobustifyConfig.head, or what 'auto' resolved to)
    mines_with: ClassVar[str]        #: the StabiliseConfig head of the mining AM runs
    latent_model: ClassVar[bool]     #: it needs a latent model (else an input classifier)
    defaults: ClassVar[dict[str, Any]]  #: its HEAD_DEFAULTS (rounds, patience, accuracy_drop)
    model: torch.nn.Module
    inputs: torch.Tensor             #: the training split's inputs to the head (N, ...)
    y: torch.Tensor                  #: the training split's stability targets (N,)

    @property
    def module(self) -> torch.nn.Module:
        """The parameters fine-tuned."""
        ...

    def split(self) -> dict[str, torch.Tensor]: ...

    def outputs(self, inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        """'stability' logits (B,) of inputs and, where the head has them, 'margin' [cm] (B,) and 'stance' (B, 4)."""
        ...

    def loss(self, batch: dict[str, torch.Tensor], cfg: RobustifyConfig) -> torch.Tensor: ...

    def tuning(self, cfg: RobustifyConfig) -> tuple[int, float]:
        """Epochs and initial step size of one round's fine-tuning."""
        ...

    def initial_fit(self, cfg: RobustifyConfig, generator: torch.Generator) -> dict[str, Any] | None:
        """Fit a new head on the dataset before the rounds; its record (None: the head was trained)."""
        ...

    def physics(self, mined: "Mined") -> tuple[torch.Tensor, torch.Tensor] | None:
        """The oracle's margin and gradient in z (physical_targets) of the mined inputs (None: not a head on z)."""
        ...

    def mined_targets(self, mined: "Mined", labels: np.ndarray, robot: "latentctl.Robot",
                      physical: tuple[torch.Tensor, torch.Tensor] | None) -> dict[str, torch.Tensor]:
        """What the head is fine-tuned to on the mined states: 'y', 'margin' and (Sobolev) 'g'."""
        ...

    def fit(self, pool: dict[str, torch.Tensor] | None, epochs: int, lr: float, cfg: RobustifyConfig,
            generator: torch.Generator) -> float: ...

    def accuracy(self, inputs: torch.Tensor, y: torch.Tensor) -> float: ...


class _Training:
    """What every head shares: the training split's targets (the dataset's labels, clipped support margins and
    stance labels), the fit on the split and the mined pool, and the accuracy."""

    mines_with: ClassVar[str] = "latent"
    latent_model: ClassVar[bool] = True
    defaults: ClassVar[dict[str, Any]] = HEAD_DEFAULTS["default"]

    def __init__(self, model: torch.nn.Module, dataset: Dataset, oracle: "latentctl.StabilityOracle") -> None:
        self.model, self.oracle = model, oracle
        cols = dataset.columns("train")
        mcfg = model.config
        arrays = dataset.arrays("train", forces=mcfg.forces, locomotion=mcfg.locomotion)
        self.y = torch.as_tensor(arrays["y"])
        self.s = torch.as_tensor(arrays["s"])
        self.margin = torch.as_tensor(np.clip(cols["support_margin"], -MARGIN_CLIP, MARGIN_CLIP) / MARGIN_UNIT).float()
        with torch.no_grad():
            self.inputs = self._split_inputs(cols, arrays)

    def _split_inputs(self, cols: dict[str, np.ndarray], arrays: dict[str, np.ndarray]) -> torch.Tensor:
        raise NotImplementedError

    def split(self) -> dict[str, torch.Tensor]:
        return {"inputs": self.inputs, "y": self.y, "margin": self.margin, "s": self.s}

    def tuning(self, cfg: RobustifyConfig) -> tuple[int, float]:
        return cfg.tune_epochs, cfg.tune_lr

    def initial_fit(self, cfg: RobustifyConfig, generator: torch.Generator) -> dict[str, Any] | None:
        return None

    def physics(self, mined: "Mined") -> tuple[torch.Tensor, torch.Tensor] | None:
        return None

    def mined_targets(self, mined: "Mined", labels: np.ndarray, robot: "latentctl.Robot",
                      physical: tuple[torch.Tensor, torch.Tensor] | None) -> dict[str, torch.Tensor]:
        """The oracle's labels and the clipped support-polygon margins [cm] of the mined poses."""
        margin = latentctl.support_margin(robot, mined.q, mined.g_b, mined.contacts)
        return {"y": torch.as_tensor(labels, dtype=torch.float32),
                "margin": torch.as_tensor(np.clip(margin, -MARGIN_CLIP, MARGIN_CLIP) / MARGIN_UNIT).float()}

    def fit(self, pool: dict[str, torch.Tensor] | None, epochs: int, lr: float, cfg: RobustifyConfig,
            generator: torch.Generator) -> float:
        """Adam on the head's loss over the training split, and with `pool` (mined inputs and targets, as
        split()) as much again on mined states in every step, so that however many states are mined the head
        keeps its accuracy on the data; the step size decays from `lr` to lr / 20 on a cosine. Returns the last
        epoch's mean loss."""
        self.module.train()
        opt = torch.optim.Adam(self.module.parameters(), lr=lr)
        n = len(self.inputs)
        batches = -(-n // cfg.batch_size)
        epochs = max(epochs, -(-cfg.min_steps // batches))  # small datasets still get enough steps
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs * batches, eta_min=lr / 20)
        data = self.split()
        last = float("nan")
        for _ in range(epochs):
            perm = torch.randperm(n, generator=generator)
            total = 0.0
            for start in range(0, n, cfg.batch_size):
                b = perm[start:start + cfg.batch_size]
                loss = self.loss({k: t[b] for k, t in data.items()}, cfg)
                if pool is not None:
                    mb = torch.randint(len(pool["inputs"]), (len(b),), generator=generator)
                    loss = loss + self.loss({k: t[mb] for k, t in pool.items()}, cfg)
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
        logit = torch.cat([self.outputs(inputs[i:i + 16384])["stability"] for i in range(0, len(inputs), 16384)])
        return float(((logit > 0).float() == y).float().mean())


class PoseTraining(_Training):
    """The pose head on the pose's kinematics (fitted on the dataset first when the run has none): BCE and
    the support-polygon margin's regression."""

    name, mines_with = "pose", "pose"

    def __init__(self, model: torch.nn.Module, dataset: Dataset, oracle: "latentctl.StabilityOracle") -> None:
        self.fresh = model.pose_head is None  # a new pose head, fitted on the dataset by initial_fit
        super().__init__(with_pose_head(model) if self.fresh else model, dataset, oracle)

    @property
    def module(self) -> torch.nn.Module:
        return self.model.pose_head

    def _split_inputs(self, cols: dict[str, np.ndarray], arrays: dict[str, np.ndarray]) -> torch.Tensor:
        n = len(arrays["x"])
        return pose_features(torch.as_tensor(cols["feet"]).reshape(n, 4, 3), torch.as_tensor(cols["com"]),
                             torch.as_tensor(cols["g_b"]), torch.as_tensor(cols["contacts"])).float()

    def initial_fit(self, cfg: RobustifyConfig, generator: torch.Generator) -> dict[str, Any] | None:
        if not self.fresh:
            return None
        loss = self.fit(None, cfg.fit_epochs, cfg.lr, cfg, generator)
        return {"epochs": cfg.fit_epochs, "loss": loss, "train_accuracy": self.accuracy(self.inputs, self.y)}

    def outputs(self, inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        logit, margin = self.model.pose_head(inputs)
        return {"stability": logit, "margin": margin}

    def loss(self, batch: dict[str, torch.Tensor], cfg: RobustifyConfig) -> torch.Tensor:
        out = self.outputs(batch["inputs"])
        return (F.binary_cross_entropy_with_logits(out["stability"], batch["y"])
                + cfg.margin_weight * F.mse_loss(out["margin"], batch["margin"]))


class LatentTraining(_Training):
    """The paper's head on z: hard-negative mining of the head alone (BCE on the oracle's labels)."""

    name = "latent"

    @property
    def module(self) -> torch.nn.Module:
        return self.model.stability_head

    def _split_inputs(self, cols: dict[str, np.ndarray], arrays: dict[str, np.ndarray]) -> torch.Tensor:
        return self.model.encode(torch.as_tensor(arrays["x"]))[0]

    def outputs(self, inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"stability": self.model.stability_head(inputs).squeeze(-1)}

    def loss(self, batch: dict[str, torch.Tensor], cfg: RobustifyConfig) -> torch.Tensor:
        return F.binary_cross_entropy_with_logits(self.outputs(batch["inputs"])["stability"], batch["y"])

    def physics(self, mined: "Mined") -> tuple[torch.Tensor, torch.Tensor] | None:
        return physical_targets(self.model, self.oracle, mined.inputs, mined.contacts)


class GradientMatchedTraining(LatentTraining):
    """The head on z trained to agree with physics (Sobolev training): on the data and on everything mined its
    targets are the oracle's margin of the decoded pose, that margin's sign and its gradient in z."""

    name = "gradient-matched"
    defaults = HEAD_DEFAULTS["gradient-matched"]

    def __init__(self, model: torch.nn.Module, dataset: Dataset, oracle: "latentctl.StabilityOracle") -> None:
        super().__init__(model, dataset, oracle)
        # the data's targets: the label, margin and gradient of the decoded poses
        self.margin, self.grad = physical_targets(model, oracle, self.inputs, dataset.columns("train")["contacts"])
        self.y = (self.margin > 0).float()

    def split(self) -> dict[str, torch.Tensor]:
        return dict(super().split(), g=self.grad)

    def tuning(self, cfg: RobustifyConfig) -> tuple[int, float]:
        return cfg.sobolev_epochs, cfg.sobolev_lr

    def loss(self, batch: dict[str, torch.Tensor], cfg: RobustifyConfig) -> torch.Tensor:
        """The logit is the margin in cm, its gradient in z the physical one."""
        inputs = batch["inputs"].detach().requires_grad_(True)
        logit = self.outputs(inputs)["stability"]
        (g,) = torch.autograd.grad(logit.sum(), inputs, create_graph=True)
        grad = batch["g"]
        has = grad.abs().sum(1) > 0  # states with no physical gradient (no feasible CoM) match values only
        cos = F.cosine_similarity(g, grad, dim=1)
        return (F.binary_cross_entropy_with_logits(logit, batch["y"]) + cfg.value_weight * F.mse_loss(logit, batch["margin"])
                + cfg.gradient_weight * ((1 - cos) * has).sum() / has.sum().clamp_min(1))

    def mined_targets(self, mined: "Mined", labels: np.ndarray, robot: "latentctl.Robot",
                      physical: tuple[torch.Tensor, torch.Tensor] | None) -> dict[str, torch.Tensor]:
        """Labels, margins and gradients of the same function: decode(z)'s."""
        return {"y": (physical[0] > 0).float(), "margin": physical[0], "g": physical[1]}


class InputTraining(_Training):
    """The input classifier (the fair baseline): BCE on the labels and on the stance labels."""

    name, mines_with, latent_model = "input", "input", False

    @property
    def module(self) -> torch.nn.Module:
        return self.model

    def _split_inputs(self, cols: dict[str, np.ndarray], arrays: dict[str, np.ndarray]) -> torch.Tensor:
        return torch.as_tensor(arrays["x"])

    def outputs(self, inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        logit, stance = self.model.predict_x(inputs)
        return {"stability": logit, "stance": stance}

    def loss(self, batch: dict[str, torch.Tensor], cfg: RobustifyConfig) -> torch.Tensor:
        out = self.outputs(batch["inputs"])
        return (F.binary_cross_entropy_with_logits(out["stability"], batch["y"])
                + F.binary_cross_entropy_with_logits(out["stance"], batch["s"]))


#: The trained heads by name: RobustifyConfig.head's (besides 'auto'), and 'input', what 'auto' is for an input
#: classifier
TRAININGS: dict[str, type[_Training]] = {h.name: h for h in (PoseTraining, LatentTraining, GradientMatchedTraining,
                                                             InputTraining)}


def trained_head(asked: str, model: torch.nn.Module, run: Path) -> type[_Training]:
    """The head `asked` ('auto': the pose head of a latent model, the classifier of an input one); a clear
    error for a head the model cannot have."""
    latent = isinstance(model, LatentModel)
    head = TRAININGS[asked] if asked != "auto" else (PoseTraining if latent else InputTraining)
    if head.latent_model and not latent:
        raise ValueError(f"head '{head.name}' needs a latent model; '{run}' is an input classifier")
    if latent and not head.latent_model:
        raise ValueError(f"head '{head.name}' needs an input-classifier run")
    return head


def physical_targets(model: LatentModel, oracle: "latentctl.StabilityOracle", z: torch.Tensor, contacts: np.ndarray,
                     batch: int = 4096) -> tuple[torch.Tensor, torch.Tensor]:
    """The oracle's feasible-region margin [cm] (N,) of decode(z), clipped to +-MARGIN_CLIP, and its gradient in z
    (N, k) through the decoder, for latents z (N, k) with contact flags (N, 4). Where no CoM is feasible the
    margin is -MARGIN_CLIP and the gradient zero."""
    from latentctl.planning.oracle_grad import oracle_quantity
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


@dataclass
class _Session:
    """What the rounds share: the opened run, its training split's columns, the dataset's robot and oracle, the
    head, the configuration with the head's defaults and the generator of every fit's batches."""

    opened: Any
    columns: dict[str, np.ndarray]
    robot: "latentctl.Robot"
    oracle: "latentctl.StabilityOracle"
    head: TrainedHead
    config: RobustifyConfig
    generator: torch.Generator
    t0: float

    def seconds(self) -> float:
        return round(time.perf_counter() - self.t0, 2)


def _open(run: Path, data: str | os.PathLike | Dataset, config: RobustifyConfig) -> _Session:
    """The run, its dataset (the one it was trained on), and its head, seeded."""
    opened = open_run(run, data)
    info, dataset = opened.info, opened.dataset
    if info.get("dataset", {}).get("fingerprint") != dataset.fingerprint:
        raise ValueError(f"the run was trained on another dataset (fingerprint {info.get('dataset', {}).get('fingerprint')}, "
                         f"this one {dataset.fingerprint})")
    trained = trained_head(config.head, opened.model, run)
    config = config.with_defaults(trained.defaults)
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    cols = dataset.columns("train")
    robot = dataset.robot()
    oracle = dataset.oracle(robot)
    t0 = time.perf_counter()
    return _Session(opened, cols, robot, oracle, trained(opened.model, dataset, oracle), config, gen, t0)


def _mine(s: _Session, r: int, episodes: int, stab_cfg: Any) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Round r: AM with the current head on its own seeded draw of unstable training-split states, judged
    strictly, its visited states labelled by the oracle. Returns the round's row and what the head learns from
    them (inputs and targets, as the head's split())."""
    from latentctl.judge.physics import judge, Trajectories
    from latentctl.planning.stabilise import run_am
    from latentctl.runs import select_unstable

    seed = MINING_SEED + r
    dataset, head = s.opened.dataset, s.head
    pick = select_unstable(dataset, "train", episodes, seed)
    res = run_am(head.model, s.robot, s.oracle, s.opened.states("train", pick), dataclasses.replace(stab_cfg, seed=seed),
                 collect_every=s.config.collect_every)
    traj = Trajectories.from_x(res.x, res.contacts, res.meta["x_layout"], res.p_stable)
    verdict = judge(traj, s.robot, s.oracle, "strict", collisions=False)
    mined = res.mined
    labels = s.oracle.check_batch(mined.q, mined.g_b, mined.contacts, forces=False)["stable"]
    physical = head.physics(mined)
    row = {"round": r, "episodes": episodes, "fooled": float(verdict["fooled"].mean()),
           "strict": float(verdict["success_and_feasible"].mean()), "mined": int(len(labels)),
           "mined_stable": float(labels.mean()),
           "head_accuracy_on_mined": head.accuracy(mined.inputs, torch.as_tensor(labels, dtype=torch.float32)),
           "train_accuracy": head.accuracy(head.inputs, head.y)}
    if physical is not None:  # how well the head's gradient along its own trajectories agrees with physics
        row["gradient_cosine"] = gradient_cosine(head.model, mined.inputs, physical[1])
    stance_label = np.tile(s.columns["stance_label"][pick], (len(labels) // len(pick), 1))
    learned = dict(inputs=mined.inputs, s=torch.as_tensor(stance_label, dtype=torch.float32),
                   **head.mined_targets(mined, labels, s.robot, physical))
    return row, learned


class _Keeper:
    """The stopping rule of the rounds and the head of the least-fooled round. Rounds go on while the fooled
    rate falls; a head that got worse at its job on the data (it can stop being fooled by never saying stable)
    ends them."""

    def __init__(self, config: RobustifyConfig) -> None:
        self.config = config
        self.best: tuple[float, int, dict[str, torch.Tensor]] | None = None
        self.stale = 0
        self.accuracy0 = float("nan")

    def done(self, row: dict[str, Any], module: torch.nn.Module) -> bool:
        """Whether the rounds stop after `row` (the head of its round is kept when it is the least fooled)."""
        r, fooled = row["round"], row["fooled"]
        if r == 0:
            self.accuracy0 = row["train_accuracy"]
        if row["train_accuracy"] < self.accuracy0 - self.config.accuracy_drop:
            return True
        if self.best is None or fooled < self.best[0]:
            self.best, self.stale = (fooled, r, {k: v.detach().clone() for k, v in module.state_dict().items()}), 0
        else:
            self.stale += 1
        return fooled == 0.0 or r == self.config.rounds or self.stale > self.config.patience


def robustify(run: str | os.PathLike, data: str | os.PathLike | Dataset, out: str | os.PathLike,
              config: RobustifyConfig = RobustifyConfig(), progress: bool = True) -> dict[str, Any]:
    """Oracle-in-the-loop rounds on the model of `run`; writes the robustified run to `out` (weights, run.json
    with a `robustify` record: per round the mined states, the fooled rate and the head's accuracy)."""
    from tqdm import tqdm

    from latentctl.planning.stabilise import StabiliseConfig

    run, out = Path(run), Path(out)
    s = _open(run, data, config)
    head, config = s.head, s.config
    record: dict[str, Any] = {"config": dataclasses.asdict(config), "head": head.name, "source_run": str(run),
                              "rounds": []}
    fit = head.initial_fit(config, s.generator)
    if fit is not None:
        record["fit"] = fit
    # Mining episodes: as many as asked, or every unstable training-split state of a small dataset.
    episodes = min(config.episodes, int((~s.columns["stable"]).sum()))
    if episodes == 0:
        raise ValueError("the training split has no unstable states to mine from")
    stab_cfg = StabiliseConfig(**dict(dict(split="train", head=head.mines_with), **config.stabilise, episodes=episodes))
    pool: dict[str, list[torch.Tensor]] = {}
    keeper = _Keeper(config)
    bar = tqdm(range(config.rounds + 1), desc=f"robustify {head.name}", unit="round", disable=not progress,
               file=sys.stderr)
    for r in bar:
        # Mine with the current head; the fooled rate of this run measures the head of round r.
        row, learned = _mine(s, r, episodes, stab_cfg)
        record["rounds"].append(row)
        bar.set_postfix(fooled=f"{row['fooled']:.3f}", strict=f"{row['strict']:.3f}")
        if keeper.done(row, head.module):
            row["seconds"] = s.seconds()
            break
        for k, v in learned.items():
            pool.setdefault(k, []).append(v)
        row["tune_loss"] = head.fit({k: torch.cat(v) for k, v in pool.items()}, *head.tuning(config), config,
                                    s.generator)
        row["seconds"] = s.seconds()
    bar.close()
    assert keeper.best is not None
    head.module.load_state_dict(keeper.best[2])
    record["kept_round"], record["fooled"] = keeper.best[1], keeper.best[0]
    record["seconds"] = s.seconds()
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, head.model, dict(s.opened.info, robustify=record))
    if (run / "metrics.jsonl").is_file() and run.resolve() != out.resolve():
        shutil.copyfile(run / "metrics.jsonl", out / "metrics.jsonl")
    return record


__all__ = ["HEADS", "HEAD_DEFAULTS", "TRAININGS", "GradientMatchedTraining", "InputTraining", "LatentTraining",
           "PoseTraining", "RobustifyConfig", "TrainedHead", "format_robustify", "gradient_cosine",
           "physical_targets", "robustify", "trained_head", "with_pose_head"]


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
