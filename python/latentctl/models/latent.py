"""The latent model of the paper: a VAE whose 64-d latent space is shaped by a stability head and a stance
head trained jointly with it (docs/design-learning.md#models), and the input-space baseline classifier.

Both take physical x (base frame, SI; layout in latentctl.data.x_layout) and standardise it internally with
the train-split statistics they carry, so callers never handle normalisation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from latentctl import gait
from latentctl.fieldtypes import check_field_types
from latentctl.models.modules import Standardizer, mlp
from latentctl.models.pose_head import PoseHead

NUM_STANCE_OUTPUTS = 4


@dataclass(frozen=True)
class ModelConfig:
    """Architecture. kind: 'latent' (VAE + heads) or 'input' (classifier on x)."""

    kind: str = "latent"
    input_dim: int = 51
    latent_dim: int = 64
    hidden: int = 256          #: encoder/decoder width (two layers each)
    head_hidden: int = 64      #: head width (three layers each)
    forces: str = "star"       #: force source in x: 'star' (lambda*), 'bal' (lambda_bal) or 'none'
    locomotion: bool = False   #: CoM appended to x
    motion: bool = False       #: the velocity v and acceleration a (18 each) appended to x (moving states)
    pose_head: bool = False    #: also a stability head on the decoded pose's kinematics (models.pose_head)

    def __post_init__(self) -> None:
        check_field_types(self, "model parameter")
        if self.kind not in ("latent", "input"):
            raise ValueError(f"model kind must be 'latent' or 'input', got '{self.kind}'")
        if self.forces not in ("star", "bal", "none"):
            raise ValueError(f"forces must be 'star', 'bal' or 'none', got '{self.forces}'")
        for name in ("input_dim", "latent_dim", "hidden", "head_hidden"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")

    def to_dict(self) -> dict:
        return asdict(self)


class LatentModel(nn.Module):
    """VAE (encoder and decoder: two layers of 256, ELU; N(0, I) prior, diagonal Gaussian posterior) with a
    stability head (1 logit) and a stance head (4 logits) on z, three layers of 64 each; optionally a pose
    head (latentctl.models.pose_head) on the kinematics of a pose, fitted after the VAE (training.robustify)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        d, h, k = config.input_dim, config.hidden, config.latent_dim
        self.standardizer = Standardizer(d)
        self.encoder = mlp(d, h, None, 2)
        self.mu = nn.Linear(h, k)
        self.logvar = nn.Linear(h, k)
        self.decoder = mlp(k, h, d, 2)
        self.stability_head = mlp(k, config.head_hidden, 1, 3)
        self.stance_head = mlp(k, config.head_hidden, NUM_STANCE_OUTPUTS, 3)
        self.pose_head = PoseHead(config.head_hidden) if config.pose_head else None

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Physical x (B, d) -> posterior mean and log-variance (B, latent_dim)."""
        hidden = self.encoder(self.standardizer(x))
        return self.mu(hidden), self.logvar(hidden)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, latent_dim) -> physical x' (B, d)."""
        return self.standardizer.inverse(self.decoder(z))

    def predict(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Heads on z: stability logit (B,) and stance logits (B, 4)."""
        return self.stability_head(z).squeeze(-1), self.stance_head(z)

    def stability_probability(self, x: torch.Tensor) -> torch.Tensor:
        """The learned stability oracle: sigmoid of the head on the posterior mean (B,)."""
        mu, _ = self.encode(x)
        return torch.sigmoid(self.predict(mu)[0])

    def forward(self, x: torch.Tensor, sample: bool = True) -> dict[str, torch.Tensor]:
        mu, logvar = self.encode(x)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if sample else mu
        stab, stance = self.predict(z)
        return {"mu": mu, "logvar": logvar, "z": z, "x_rec_n": self.decoder(z), "stability": stab, "stance": stance}


class InputClassifier(nn.Module):
    """The baseline: three layers of 64 with ELU on standardised x, stability (1) and stance (4) outputs."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.standardizer = Standardizer(config.input_dim)
        self.trunk = mlp(config.input_dim, config.head_hidden, None, 3)
        self.stability_out = nn.Linear(config.head_hidden, 1)
        self.stance_out = nn.Linear(config.head_hidden, NUM_STANCE_OUTPUTS)

    def predict_x(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Physical x (B, d) -> stability logit (B,), stance logits (B, 4)."""
        h = self.trunk(self.standardizer(x))
        return self.stability_out(h).squeeze(-1), self.stance_out(h)

    def stability_probability(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.predict_x(x)[0])

    def forward(self, x: torch.Tensor, sample: bool = True) -> dict[str, torch.Tensor]:
        stab, stance = self.predict_x(x)
        return {"stability": stab, "stance": stance}


def build_model(config: ModelConfig) -> nn.Module:
    return LatentModel(config) if config.kind == "latent" else InputClassifier(config)


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(q(z|x) || N(0, I)) summed over latent dimensions, averaged over the batch."""
    return (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(dim=1)).mean()


def loss_terms(model: nn.Module, out: dict[str, torch.Tensor], x_n: torch.Tensor, y: torch.Tensor,
               s: torch.Tensor) -> dict[str, torch.Tensor]:
    """The terms of L = MSE(x, x') + beta KL + mu1 BCE(y, y') + mu2 BCE(s, s') (reductions of docs/design-learning.md#models):
    MSE over standardised entries and batch, KL summed over latent dims and averaged over the batch, BCE
    averaged. The input classifier has only the BCE terms."""
    terms = {
        "bce_stability": F.binary_cross_entropy_with_logits(out["stability"], y),
        "bce_stance": F.binary_cross_entropy_with_logits(out["stance"], s),
    }
    if "x_rec_n" in out:
        terms["mse"] = F.mse_loss(out["x_rec_n"], x_n)
        terms["kl"] = kl_divergence(out["mu"], out["logvar"])
    return terms


def stance_patterns(of: gait.Gait = gait.CRAWL) -> torch.Tensor:
    """(stances, label width) the stance label of each stance of gait `of` (the crawl: (8, 4), one-/two-hot)."""
    return torch.tensor(of.stance_labels(np.arange(of.num_stances)), dtype=torch.float32)


#: (8, 4) the crawl's stance labels: the models' stance head
STANCE_PATTERNS = stance_patterns(gait.CRAWL)


def stance_from_logits(logits: torch.Tensor, of: gait.Gait = gait.CRAWL,
                       patterns: torch.Tensor | None = None) -> torch.Tensor:
    """The stance index (B,) of gait `of` whose label pattern is most likely under independent sigmoids; of the
    rows of `patterns` (K, 4) when given (a dataset's `stance_patterns`)."""
    logp = F.logsigmoid(logits)
    log1mp = F.logsigmoid(-logits)
    if patterns is None:
        patterns = STANCE_PATTERNS if of is gait.CRAWL else stance_patterns(of)
    pattern = torch.as_tensor(patterns, dtype=logits.dtype).to(logits.device)
    score = logp @ pattern.T + log1mp @ (1 - pattern).T
    return score.argmax(dim=1)


#: A latent dimension is active when its mean posterior variance is below this (the prior's is 1).
ACTIVE_VARIANCE = 0.5


@torch.no_grad()
def model_outputs(model: torch.nn.Module, x: np.ndarray, batch: int = 8192) -> dict[str, np.ndarray]:
    """Stability probability, stance logits and (latent model) posterior mean/logvar and reconstruction."""
    out: dict[str, list[np.ndarray]] = {}
    for start in range(0, len(x), batch):
        xb = torch.as_tensor(x[start:start + batch])
        if isinstance(model, LatentModel):
            mu, logvar = model.encode(xb)
            stab, stance = model.predict(mu)
            parts = {"mu": mu, "logvar": logvar, "x_rec": model.decode(mu)}
        else:
            stab, stance = model.predict_x(xb)
            parts = {}
        parts.update(p_stable=torch.sigmoid(stab), stance_logits=stance)
        for k, v in parts.items():
            out.setdefault(k, []).append(v.numpy())
    return {k: np.concatenate(v) for k, v in out.items()}
