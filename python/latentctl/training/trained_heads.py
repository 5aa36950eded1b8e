"""The heads oracle-in-the-loop rounds fine-tune (training/robustify.py), behind one protocol (TrainedHead):
the pose head ('pose'), the stability head on z ('latent'), the same fitted to the oracle's margin and its exact
gradient (Sobolev training, 'gradient-matched'), and an input classifier ('input'). Each builds its training
split's inputs and targets, its outputs and loss, and what it learns from mined states; adding a head is one
class and one line in TRAININGS."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np
import torch
import torch.nn.functional as F

import latentctl
from latentctl.data import Dataset
from latentctl.models import LatentModel, ModelConfig, build_model, pose_features
from latentctl.models.pose_head import MARGIN_UNIT

if TYPE_CHECKING:
    from latentctl.planning.stabilise import Mined
    from latentctl.training.robustify import RobustifyConfig

MARGIN_CLIP = 0.10       #: m; the margin target is clipped to +-10 cm (far from the boundary its value is moot)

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
