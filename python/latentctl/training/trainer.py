"""Training of the latent model and the input-space baseline on a generated dataset (CPU by default).

Seeded; the validation part is a seeded fraction of the training split; early stopping on the validation
loss (evaluated with beta at its final value, so annealing does not fake improvement); the best weights are
saved atomically; one metrics line per epoch in metrics.jsonl.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from latentctl.data import Dataset, x_layout
from latentctl.io import write_json_atomic
from latentctl.models import ModelConfig, build_model, loss_terms, stance_from_logits
from latentctl.models.checkpoint import save_checkpoint


@dataclass(frozen=True)
class TrainConfig:
    """Training parameters. Defaults were chosen by measurement (docs/learning.md)."""

    model: str = "latent"          #: 'latent' or 'input'
    forces: str = "star"           #: force source in x: 'star', 'bal', 'none'
    locomotion: bool = False       #: append the CoM to x
    motion: bool | None = None     #: append the motion v, a to x; None: for states along gaits (--preset gait)
    beta: float | None = None      #: KL weight; None: 1e-3 (an accurate decoder), 0.3 for the locomotion variant
    beta_warmup: int = 0           #: epochs of linear beta annealing from 0 (0 = none)
    mu1: float = 1.0               #: stability BCE weight
    mu2: float = 1.0               #: stance BCE weight
    lr: float = 1e-3               #: Adam learning rate
    batch_size: int = 256          #: states per Adam step
    epochs: int = 60               #: at most
    patience: int = 8              #: epochs without validation improvement before stopping
    val_fraction: float = 0.1      #: of the training split
    seed: int = 0                  #: of the weights, the batches and the validation split
    device: str = "cpu"            #: torch device: 'cpu' or 'cuda'
    threads: int = 0               #: torch CPU threads (0 = torch's default)
    max_train_states: int | None = None  #: subsample the training split (quick runs)
    #: fit the pose head after the VAE; None: for latent models without locomotion (never for a model of motion: its
    #: head on the decoded motion is `latentctl predictor`'s)
    pose_head: bool | None = None
    oracle_rounds: int = 3         #: at most this many oracle-in-the-loop rounds (pose head, or input classifier)
    mining_episodes: int = 2000    #: AM episodes per oracle round

    def __post_init__(self) -> None:
        # Defaults by measurement (docs/learning.md, docs/stabilisation.md, docs/walking.md): stabilisation plans
        # on an accurate decoder through the pose head; the walk still needs the smooth beta = 0.3 space.
        if self.beta is None:
            object.__setattr__(self, "beta", 0.3 if self.locomotion else 1e-3)
        if self.pose_head is None:
            object.__setattr__(self, "pose_head", self.model == "latent" and not self.locomotion)
        checks = [
            (self.model in ("latent", "input"), f"model must be 'latent' or 'input', got '{self.model}'"),
            (self.forces in ("star", "bal", "none"), f"forces must be 'star', 'bal' or 'none', got '{self.forces}'"),
            (self.beta >= 0 and self.mu1 >= 0 and self.mu2 >= 0, "beta, mu1, mu2 must be nonnegative"),
            (self.lr > 0 and math.isfinite(self.lr), f"lr must be positive and finite, got {self.lr}"),
            (self.batch_size > 0 and self.epochs > 0 and self.patience > 0, "batch_size, epochs, patience must be positive"),
            (0 < self.val_fraction < 1, "val_fraction must be in (0, 1)"),
            (self.beta_warmup >= 0, "beta_warmup must be nonnegative"),
            (self.oracle_rounds >= 0 and self.mining_episodes > 0,
             "oracle_rounds must be nonnegative and mining_episodes positive"),
            (not (self.pose_head and self.model != "latent"), "a pose head needs the latent model"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(msg)
        try:
            device = torch.device(self.device)
        except (RuntimeError, TypeError):
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got '{self.device}'") from None
        if device.type not in ("cpu", "cuda"):  # 'meta' holds no data; others are untested here
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got '{self.device}'")
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device '{self.device}' requested but CUDA is not available")

    def beta_at(self, epoch: int) -> float:
        return self.beta if self.beta_warmup == 0 else self.beta * min(1.0, (epoch + 1) / self.beta_warmup)


def _weighted_loss(terms: dict[str, torch.Tensor], cfg: TrainConfig, beta: float) -> torch.Tensor:
    loss = cfg.mu1 * terms["bce_stability"] + cfg.mu2 * terms["bce_stance"]
    if "mse" in terms:
        loss = loss + terms["mse"] + beta * terms["kl"]
    return loss


def _train_epoch(model: torch.nn.Module, optimizer: torch.optim.Optimizer, tr: dict[str, torch.Tensor],
                 perm: torch.Tensor, config: TrainConfig, beta: float, epoch: int) -> tuple[dict[str, float], int]:
    """One epoch of Adam over the training tensors `tr` (x, y, s) in the order `perm`; returns the sums of each
    loss term and of the weighted loss over its batches, and the number of batches. A ValueError when the loss
    is not finite (later epochs cannot recover, and no weights would ever be saved)."""
    model.train()
    sums: dict[str, float] = {}
    batches = 0
    for start in range(0, len(perm), config.batch_size):
        b = perm[start:start + config.batch_size]
        x, y, s = tr["x"][b], tr["y"][b], tr["s"][b]
        out_ = model(x)
        terms = loss_terms(model, out_, model.standardizer(x), y, s)
        loss = _weighted_loss(terms, config, beta)
        if not torch.isfinite(loss):
            raise ValueError(f"training diverged at epoch {epoch} (the loss is {loss.item()}): lower --lr "
                             f"(now {config.lr:g}) or check the data")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        for k, v in terms.items():
            sums[k] = sums.get(k, 0.0) + float(v.detach())
        sums["loss"] = sums.get("loss", 0.0) + float(loss.detach())
        batches += 1
    return sums, batches


def train(data: str | os.PathLike | Dataset, out: str | os.PathLike, config: TrainConfig = TrainConfig(),
          progress: bool = True) -> dict[str, Any]:
    """Train a model on `data`'s training split into run directory `out`; returns the run summary."""
    dataset = data if isinstance(data, Dataset) else Dataset(data)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    if config.motion is None:
        config = replace(config, motion=dataset.gaits)
    if config.motion:
        config = replace(config, pose_head=False)
    arrays = dataset.arrays("train", forces=config.forces, locomotion=config.locomotion, motion=config.motion)
    rng = np.random.default_rng(config.seed)
    order = rng.permutation(len(arrays["x"]))
    if config.max_train_states is not None:
        order = order[: config.max_train_states]
    n_val = max(1, int(round(config.val_fraction * len(order))))
    val_idx, train_idx = order[:n_val], order[n_val:]
    dev = torch.device(config.device)
    tensors = {k: torch.as_tensor(arrays[k]) for k in ("x", "y", "s")}
    tr = {k: v[train_idx].to(dev) for k, v in tensors.items()}
    va = {k: v[val_idx].to(dev) for k, v in tensors.items()}

    model_cfg = ModelConfig(kind=config.model, input_dim=arrays["x"].shape[1], forces=config.forces,
                            locomotion=config.locomotion, motion=config.motion)
    patterns = torch.as_tensor(dataset.stance_patterns())
    model = build_model(model_cfg).to(dev)
    mean, std = tr["x"].mean(0), tr["x"].std(0)
    model.standardizer.set(mean, std)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    info = {
        "train": asdict(config),
        "dataset": {"path": str(dataset.path), "fingerprint": dataset.fingerprint, "robot": dataset.config["robot"],
                    "x_layout": [list(b) for b in x_layout(config.forces, config.locomotion, config.motion)],
                    "train_states": int(len(train_idx)), "val_states": int(len(val_idx))},
        "normalisation": {"mean": mean.cpu().tolist(), "std": model.standardizer.std.cpu().tolist()},
    }
    metrics_path = out / "metrics.jsonl"
    metrics_path.write_text("")
    best, best_epoch, stale = float("inf"), -1, 0
    gen = torch.Generator(device="cpu").manual_seed(config.seed)
    from tqdm import tqdm

    bar = tqdm(range(config.epochs), desc=f"train {config.model}", unit="epoch", disable=not progress, file=sys.stderr)
    t0 = time.perf_counter()
    for epoch in bar:
        beta = config.beta_at(epoch)
        perm = torch.randperm(len(train_idx), generator=gen).to(dev)
        try:
            sums, batches = _train_epoch(model, optimizer, tr, perm, config, beta, epoch)
        except ValueError:
            bar.close()
            raise
        val = evaluate_split(model, va, config, patterns)
        record = {"epoch": epoch, "beta": beta, "seconds": round(time.perf_counter() - t0, 3),
                  **{f"train_{k}": v / batches for k, v in sums.items()}, **{f"val_{k}": v for k, v in val.items()}}
        with open(metrics_path, "a") as f:
            f.write(json.dumps(record) + "\n")
        bar.set_postfix(loss=f"{record['train_loss']:.4f}", val=f"{val['loss']:.4f}",
                        acc=f"{val['stability_accuracy']:.4f}", stance=f"{val['stance_accuracy']:.4f}")
        if val["loss"] < best - 1e-6:
            best, best_epoch, stale = val["loss"], epoch, 0
            save_checkpoint(out, model, dict(info, best_epoch=epoch, val=val))
        else:
            stale += 1
            if stale >= config.patience and epoch + 1 >= config.beta_warmup:
                break
    bar.close()
    summary = {"best_epoch": best_epoch, "best_val_loss": best, "epochs_run": epoch + 1,
               "train_seconds": round(time.perf_counter() - t0, 2)}
    meta = json.loads((out / "run.json").read_text())
    meta["summary"] = summary
    write_json_atomic(out / "run.json", meta, sort_keys=True)
    if config.pose_head or (config.model == "input" and config.oracle_rounds > 0):
        _oracle_rounds(dataset, out, config, summary, progress)
    return summary


def _oracle_rounds(dataset: Dataset, out: Path, config: TrainConfig, summary: dict[str, Any], progress: bool) -> None:
    """The run's oracle-in-the-loop rounds (training/robustify.py) in place, recorded in its summary."""
    from latentctl.training.robustify import RobustifyConfig, robustify

    t1 = time.perf_counter()
    record = robustify(out, dataset, out, RobustifyConfig(rounds=config.oracle_rounds, episodes=config.mining_episodes,
                                                          seed=config.seed), progress=progress)
    summary["robustify_seconds"] = round(time.perf_counter() - t1, 2)
    summary["fooled"] = record["fooled"]
    meta = json.loads((out / "run.json").read_text())
    meta["summary"] = summary
    write_json_atomic(out / "run.json", meta, sort_keys=True)


@torch.no_grad()
def evaluate_split(model: torch.nn.Module, data: dict[str, torch.Tensor], config: TrainConfig,
                   patterns: torch.Tensor | None = None, batch: int = 8192) -> dict[str, float]:
    """Validation loss (posterior means, final beta) and accuracies; stances among `patterns` (K, 4) (default:
    the crawl's)."""
    model.eval()
    sums: dict[str, float] = {}
    correct_y = correct_s = 0
    n = len(data["x"])
    stance_true = stance_from_labels(data["s"], patterns)
    for start in range(0, n, batch):
        x, y, s = (data[k][start:start + batch] for k in ("x", "y", "s"))
        out = model(x, sample=False)
        terms = loss_terms(model, out, model.standardizer(x), y, s)
        terms["loss"] = _weighted_loss(terms, config, config.beta)
        for k, v in terms.items():
            sums[k] = sums.get(k, 0.0) + float(v) * len(x)
        correct_y += int(((out["stability"] > 0).float() == y).sum())
        correct_s += int((stance_from_logits(out["stance"], patterns=patterns) == stance_true[start:start + batch]).sum())
    res = {k: v / n for k, v in sums.items()}
    res["stability_accuracy"] = correct_y / n
    res["stance_accuracy"] = correct_s / n
    return res


def stance_from_labels(s: torch.Tensor, patterns: torch.Tensor | None = None) -> torch.Tensor:
    """Stance indices (B,) of exact labels (B, 4) among `patterns` (K, 4) (default: the crawl's one-/two-hot)."""
    from latentctl.models.latent import STANCE_PATTERNS

    patterns = STANCE_PATTERNS if patterns is None else patterns
    return (s[:, None, :] == patterns.to(s.device)[None]).all(-1).float().argmax(1)
