"""Latent-space stabilisation (the paper's Table I): activation maximisation drives unstable states to
stable ones, in the latent space of the VAE (latent-AM) or in input space through the baseline classifier
(input-AM). Every step is one sample of a 200 Hz trajectory.

Remedies of DESIGN.md's prototype, each an option (and an ablation row):
- delta decoding: x_t = x0 + dec(z_t) - dec(z_0), so the trajectory starts exactly at the true state;
- re-encoding after each step: z_t <- mu(dec(z_t));
- a hinge on the stability logit (push to a target logit, then stop) instead of BCE(1, y');
- a term that keeps the contact feet where they are: |feet_t - feet_0|^2 on the decoded feet of the contact
  feet (in the standardised units of x).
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

from latentctl.control.am import AMTerm, activation_maximisation
from latentctl.data import Dataset, layout_slices, x_layout
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.models import LatentModel
from latentctl.training.checkpoint import check_dataset_layout, load_checkpoint

RATE_HZ = 200.0
KEEP_VARIABLES = 16  #: episodes whose AM variables (latents or standardised x) are saved


@dataclass(frozen=True)
class StabiliseConfig:
    """Parameters of one stabilisation experiment. The paper's setting is alpha 1e-3 without delta
    decoding; the defaults (delta decoding, alpha 1e-2) were chosen on unstable training-split states
    (docs/stabilisation.md)."""

    episodes: int = 1000
    steps: int = 300
    alpha: float = 1e-2             #: step size of the stability term
    split: str = "test"             #: unstable states drawn from this split ('train' to choose settings)
    seed: int = 0
    delta_decoding: bool = True
    reencode: bool = False
    loss: str = "bce"               #: 'bce' (BCE(1, y')) or 'hinge' (max(0, target - logit))
    target_logit: float = 5.0       #: for the hinge
    foot_weight: float = 0.0        #: step size of the keep-the-feet term (0: off)

    def __post_init__(self) -> None:
        if self.episodes <= 0 or self.steps <= 0:
            raise ValueError("episodes and steps must be positive")
        if not self.alpha > 0:
            raise ValueError("alpha must be positive")
        if self.split not in ("train", "test"):
            raise ValueError("split must be 'train' or 'test'")
        if self.loss not in ("bce", "hinge"):
            raise ValueError("loss must be 'bce' or 'hinge'")
        if self.foot_weight < 0:
            raise ValueError("foot_weight must be nonnegative")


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
        return torch.clamp(cfg.target_logit - logit, min=0.0)
    return loss


def stabilise(run: str | os.PathLike, data: str | os.PathLike | Dataset, config: StabiliseConfig = StabiliseConfig(),
              out: str | os.PathLike | None = None) -> dict[str, Any]:
    """Run the experiment; returns (and, with `out`, saves to out/trajectories.npz and out/config.json) the
    trajectories: x (E, T+1, d) physical, starting at the true state, p_stable (E, T+1), and the episodes'
    stances and contact flags."""
    model, info = load_checkpoint(run)
    dataset = data if isinstance(data, Dataset) else Dataset(data)
    check_dataset_layout(info, dataset)
    mcfg = info["model"]
    arrays = dataset.arrays(config.split, forces=mcfg["forces"], locomotion=mcfg["locomotion"])
    cols = dataset.columns(config.split)
    pick = select_unstable(dataset, config.split, config.episodes, config.seed)
    x0 = torch.as_tensor(arrays["x"][pick])
    layout = x_layout(mcfg["forces"], mcfg["locomotion"])
    feet_slice = layout_slices(layout)["feet"]
    contacts = torch.as_tensor(cols["contacts"][pick])
    foot_mask = contacts.repeat_interleave(3, dim=1).float()  # (E, 12) over the feet block
    terms = [AMTerm("stability", _stability_loss(config), config.alpha)]
    latent = isinstance(model, LatentModel)
    torch.manual_seed(config.seed)

    with torch.no_grad():
        if latent:
            v0, _ = model.encode(x0)
            dec0 = model.decode(v0)
        else:
            v0 = model.standardizer(x0)  # input-AM steps in standardised x (alpha per standard deviation)
    feet0_n = (model.standardizer(x0)[:, feet_slice]).detach()

    def decode(v: torch.Tensor) -> torch.Tensor:
        """Physical x of variables v (with delta decoding when configured)."""
        if not latent:
            return model.standardizer.inverse(v)
        x = model.decode(v)
        return x0 + x - dec0 if config.delta_decoding else x

    def forward(v: torch.Tensor) -> dict[str, torch.Tensor]:
        if latent:
            stab, stance = model.predict(v)
            out = {"stability": stab, "stance": stance}
            if config.foot_weight > 0:
                out["feet_n"] = model.standardizer(decode(v))[:, feet_slice]
            return out
        stab, stance = model.predict_x(model.standardizer.inverse(v))
        return {"stability": stab, "stance": stance, "feet_n": v[:, feet_slice]}

    if config.foot_weight > 0:
        terms.append(AMTerm("feet", lambda v, out: ((out["feet_n"] - feet0_n) ** 2 * foot_mask).sum(1), config.foot_weight))

    xs, ps, vs = [], [], []

    def record(t: int, v: torch.Tensor, out: dict[str, torch.Tensor]) -> None:
        with torch.no_grad():
            xs.append(decode(v))
            ps.append(torch.sigmoid(out["stability"]))
            vs.append(v[:KEEP_VARIABLES].clone())  # latents of the first episodes, for the figures

    if config.reencode and latent:
        # One step at a time, re-encoding the decoded pose before the next step.
        v = v0
        for t in range(config.steps + 1):
            res = activation_maximisation(v, forward, terms, 1 if t < config.steps else 0, None)
            with torch.no_grad():
                record(t, v, forward(v))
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
        "state_index": cols["index"][pick],
        "stance": cols["stance"][pick],
        "contacts": cols["contacts"][pick],
        "x0": x0.numpy().astype(np.float64),
        "variables": torch.stack(vs, dim=1).numpy(),
    }
    meta = {"config": dataclasses.asdict(config), "run": str(run), "model": mcfg, "method": "latent" if latent else "input",
            "x_layout": [list(b) for b in layout], "dataset": str(dataset.path), "dataset_fingerprint": dataset.fingerprint,
            "rate_hz": RATE_HZ}
    result["meta"] = meta
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_npz_atomic(out / "trajectories.npz", **{k: v for k, v in result.items() if k != "meta"})
        write_json_atomic(out / "config.json", meta)
    return result
