"""The dynamic constraint predictor (`latentctl predictor RUN`): the paper's last sentence, in three forms compared
on one dataset of moving states (docs/predictor.md):

- **latent**: the paper's stability head on z, trained with the VAE on x = [q, feet, g_b, CoM, v, a] labelled by
  the dynamic oracle (`latentctl train` on a dynamic dataset);
- **motion**: the motion head (models.motion_head) on the decoded motion's kinematics and dynamics, fitted here
  after the VAE on the training split's states and on their reconstructions, each labelled by the oracle (the
  head reads decoded motions when it plans);
- **oracle**: the dynamic oracle itself (latentctl.support_line.check_dynamic), the labels' definition: the
  bound, exact and slower; plans climb its depth by its exact gradient (`_Context.depth`).

Measured: accuracy on the held-out test split (on the states, and on their reconstructions labelled by the
oracle), and along plans: activation maximisation in latent space from infeasible test states climbing each
head, every 10th decoded sample of each path judged by the oracle. Fooled: the head calls a sample feasible,
the oracle does not. The step sizes are chosen on the training split.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from latentctl.io import atomic_path, write_json_atomic
from latentctl.layout import layout_slices, x_layout
from latentctl.models.motion_head import MotionHead
from latentctl.planning.dynamics import motion_features
from latentctl.support_line import check_dynamic

HEAD_FILE = "motion_head.pt"
RECORD_FILE = "predictor.json"


@dataclass(frozen=True)
class PredictorConfig:
    """The motion head's fit and the comparison's plans."""

    epochs: int = 30                 #: of Adam over the motion head's training set
    lr: float = 1e-3                 #: Adam's learning rate
    batch_size: int = 512            #: states per Adam step
    seed: int = 0                    #: of the fit's weights and batches, and of the plans' states
    threads: int = 1                 #: torch CPU threads (a shared CPU: docs/performance.md)
    reconstructions: bool = True     #: also fit on the VAE's reconstructions of the training states
    rounds: int = 2                  #: oracle-in-the-loop rounds: fit again with the samples plans visit, labelled
    mining_episodes: int = 500       #: plans per round (training split), at each of the alphas
    episodes: int = 300              #: plans per head (infeasible states of the split)
    steps: int = 100                 #: AM steps per plan
    alphas: tuple[float, ...] = (0.003, 0.01, 0.03, 0.1)   #: the heads' step sizes tried on the training split
    oracle_alphas: tuple[float, ...] = (1e-4, 3e-4, 1e-3)   #: the oracle's (its depth is in N)
    max_train_states: int | None = None   #: fit on a seeded subset of the training split (quick runs)

    def __post_init__(self) -> None:
        if not (self.epochs > 0 and self.lr > 0 and self.batch_size > 0 and self.episodes > 0 and self.steps > 0
                and self.threads >= 0 and len(self.alphas) > 0 and min(self.alphas) > 0 and self.rounds >= 0
                and self.mining_episodes > 0 and len(self.oracle_alphas) > 0 and min(self.oracle_alphas) > 0):
            raise ValueError(f"PredictorConfig: positive epochs, lr, batch_size, episodes, steps and alphas "
                             f"expected, got {self}")


class _Context:
    """The run's model, robot, oracle and x layout, opened once."""

    def __init__(self, run: str | os.PathLike, data: Any) -> None:
        from latentctl.runs import open_run

        self.opened = open_run(run, data)
        cfg = self.opened.config
        if not cfg.get("motion", False) or cfg["kind"] != "latent":
            raise ValueError(f"'{run}' is not a latent model of motion (train it on a dynamic dataset: "
                             "latentctl generate --preset gait, then latentctl train)")
        self.model, self.dataset = self.opened.model, self.opened.dataset
        self.robot = self.dataset.robot()
        self.oracle = self.dataset.oracle(self.robot)
        self.patch = float(self.dataset.config.get("patch_radius", 0.0))
        self.torque_limit = float(self.dataset.config["torque_limit"])
        self.slices = layout_slices(x_layout(cfg["forces"], cfg["locomotion"], True))

    def motion_of(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """q, g_b, v, a of x (N, d), float64 (what the robot would execute)."""
        return {k: x[:, self.slices[k]].double() for k in ("q", "g_b", "v", "a")}

    def features(self, x: torch.Tensor, contacts: torch.Tensor) -> torch.Tensor:
        m = self.motion_of(x)
        return motion_features(self.robot, self.torque_limit, self.patch, m["q"], m["g_b"], m["v"], m["a"], contacts)

    def label(self, x: np.ndarray, contacts: np.ndarray) -> np.ndarray:
        """The oracle's labels (N,) of motions x (N, d) with contacts (N, 4)."""
        m = {k: np.asarray(v, dtype=float) for k, v in self.motion_of(torch.as_tensor(x)).items()}
        return check_dynamic(self.oracle, self.robot, m["q"], m["g_b"], contacts, m["v"], m["a"], self.patch,
                             forces=False, depth=False)["stable"]

    def depth(self, x: torch.Tensor, contacts: torch.Tensor) -> torch.Tensor:
        """The oracle's depth [N] (B,) of motions x (B, d) with contacts (B, 4), patches and all, differentiable in x
        (planning.dynamics.dynamic_depth)."""
        from latentctl.planning.dynamics import dynamic_depth

        m = self.motion_of(x)
        return dynamic_depth(self.robot, self.oracle, self.patch, m["q"], m["g_b"], m["v"], m["a"], contacts)

    @torch.no_grad()
    def reconstruct(self, x: np.ndarray) -> np.ndarray:
        mu, _ = self.model.encode(torch.as_tensor(x))
        return self.model.decode(mu).numpy()


def _batched_features(ctx: _Context, x: np.ndarray, contacts: np.ndarray, batch: int = 4096) -> torch.Tensor:
    with torch.no_grad():
        return torch.cat([ctx.features(torch.as_tensor(x[i:i + batch]), torch.as_tensor(contacts[i:i + batch]))
                          for i in range(0, len(x), batch)]).float()


def _fit(head: MotionHead, features: torch.Tensor, labels: torch.Tensor, config: PredictorConfig, epochs: int,
         progress: bool, desc: str) -> dict[str, float]:
    """Adam on BCE over (features, labels), a seeded tenth held out; the head keeps its best weights on it."""
    from tqdm import tqdm

    n_val = max(1, len(features) // 10)
    perm = torch.randperm(len(features), generator=torch.Generator().manual_seed(config.seed))
    val, train = perm[:n_val], perm[n_val:]
    optimiser = torch.optim.Adam(head.parameters(), lr=config.lr)
    best: dict[str, Any] = {"val_loss": float("inf")}
    gen = torch.Generator().manual_seed(config.seed)
    bar = tqdm(range(epochs), desc=desc, unit="epoch", disable=not progress, file=sys.stderr)
    for _ in bar:
        head.train()
        order = train[torch.randperm(len(train), generator=gen)]
        for i in range(0, len(order), config.batch_size):
            b = order[i:i + config.batch_size]
            loss = F.binary_cross_entropy_with_logits(head(features[b]), labels[b])
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
        head.eval()
        with torch.no_grad():
            logits = head(features[val])
            val_loss = float(F.binary_cross_entropy_with_logits(logits, labels[val]))
            accuracy = float(((logits > 0).float() == labels[val]).float().mean())
        bar.set_postfix(val=f"{val_loss:.4f}", acc=f"{accuracy:.4f}")
        if val_loss < best["val_loss"]:
            best = {"val_loss": val_loss, "val_accuracy": accuracy,
                    "state": {k: v.clone() for k, v in head.state_dict().items()}}
    bar.close()
    if "state" not in best:
        raise ValueError(f"the motion head's fit ({desc}) never reached a finite validation loss: lower --lr "
                         f"(now {config.lr:g})")
    head.load_state_dict(best.pop("state"))
    return {**best, "rows": int(len(features))}


def fit_motion_head(ctx: _Context, out: Path, config: PredictorConfig, progress: bool = True) -> dict[str, Any]:
    """Fit the motion head on the training split (and its reconstructions), then `rounds` oracle-in-the-loop
    rounds (the decoded samples of plans climbing it from infeasible training states, labelled by the oracle, added
    to the fit); save it in `out`; returns its record."""
    arrays, cols = ctx.opened.arrays("train"), ctx.dataset.columns("train")
    rng = np.random.default_rng(config.seed)
    order = rng.permutation(len(arrays["x"]))[: config.max_train_states]
    x, y, contacts = arrays["x"][order], arrays["y"][order], cols["contacts"][order]
    t0 = time.perf_counter()
    inputs, targets = [_batched_features(ctx, x, contacts)], [torch.as_tensor(y)]
    if config.reconstructions:
        x_rec = ctx.reconstruct(x)
        inputs.append(_batched_features(ctx, x_rec, contacts))
        targets.append(torch.as_tensor(ctx.label(x_rec, contacts), dtype=torch.float32))
    torch.manual_seed(config.seed)
    head = MotionHead()
    fits = [_fit(head, torch.cat(inputs), torch.cat(targets), config, config.epochs, progress, "motion head")]
    mined = []
    for k in range(config.rounds):
        x_m, c_m = _infeasible(ctx, "train", config.mining_episodes, config.seed + 1 + k)
        visited = {alpha: plan_episodes(ctx, "motion", head, x_m, c_m, alpha, config.steps, keep=True)
                   for alpha in config.alphas}
        for result in visited.values():
            xs, cs, ok = result.pop("samples")
            inputs.append(_batched_features(ctx, xs, cs))
            targets.append(torch.as_tensor(ok, dtype=torch.float32))
        mined.append({str(a): r for a, r in visited.items()})
        if progress:
            print(f"  round {k + 1}: plans before the fit {mined[-1]}", file=sys.stderr)
        fits.append(_fit(head, torch.cat(inputs), torch.cat(targets), config, max(1, config.epochs // 3), progress,
                         f"motion head, round {k + 1}"))
    with atomic_path(out / HEAD_FILE) as tmp:
        torch.save(head.state_dict(), tmp)
    return {"train_states": int(len(x)), "fits": fits, "rounds_mined": mined,
            "fit_seconds": round(time.perf_counter() - t0, 2),
            "reconstructions_feasible": float(targets[1].mean()) if config.reconstructions else None}


def load_motion_head(run: Path) -> MotionHead:
    path = Path(run) / HEAD_FILE
    if not path.is_file():
        raise ValueError(f"'{run}' has no motion head ({HEAD_FILE}): run `latentctl predictor {run}` first")
    head = MotionHead()
    head.load_state_dict(torch.load(path, weights_only=True))
    return head.eval()


#: the longest step a plan takes in latent space (the prior's scale is 1): the inverse dynamics' gradients grow
#: with the decoded velocities, and an unbounded step at alpha 0.1 diverged
MAX_STEP = 0.2
#: [N] the oracle form climbs the depth to this (a hinge: a plan deep enough stops)
DEPTH_TARGET = 5.0


def _head_logits(ctx: _Context, head_name: str, motion_head: MotionHead, z: torch.Tensor,
                 contacts: torch.Tensor) -> torch.Tensor:
    """The score (B,) of head `head_name` at latents z (B, k), > 0 feasible: the logits of 'latent' and 'motion',
    the oracle's depth [N] for 'oracle' (clamped to ±1e3: a state without a depth scores -1e3)."""
    if head_name == "latent":
        return ctx.model.predict(z)[0]
    if head_name == "oracle":
        depth = ctx.depth(ctx.model.decode(z).double(), contacts)
        return torch.nan_to_num(depth, nan=-1e3, neginf=-1e3).clamp(max=1e3).float()
    return motion_head(ctx.features(ctx.model.decode(z), contacts).float())


def plan_episodes(ctx: _Context, head_name: str, motion_head: MotionHead, x: np.ndarray, contacts: np.ndarray,
                  alpha: float, steps: int, keep: bool = False) -> dict[str, Any]:
    """AM in latent space climbing `head_name` from states x (B, d): every 10th decoded sample judged by the
    oracle. Returns the fractions: feasible at the end (success), fooled at the end and along the paths; with
    `keep`, also 'samples': the judged samples (x (S, d), contacts (S, 4), the oracle's labels (S,))."""
    from latentctl.planning.am import AMTerm, activation_maximisation

    c = torch.as_tensor(contacts)
    with torch.no_grad():
        z0, _ = ctx.model.encode(torch.as_tensor(x))
    samples: list[tuple[np.ndarray, np.ndarray]] = []

    def record(t: int, z: torch.Tensor, out: dict[str, torch.Tensor]) -> None:
        if t % 10 == 0 or t == steps:
            samples.append((ctx.model.decode(z).detach().numpy(), (out["logit"] > 0).numpy()))

    def forward(z: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"logit": _head_logits(ctx, head_name, motion_head, z, c)}

    if head_name == "oracle":   # a hinge on the depth [N]: climb it to DEPTH_TARGET
        term = AMTerm("feasible", lambda z, out: F.relu(DEPTH_TARGET - out["logit"]), alpha)
    else:
        term = AMTerm("feasible", lambda z, out: F.binary_cross_entropy_with_logits(
            out["logit"], torch.ones_like(out["logit"]), reduction="none"), alpha)
    activation_maximisation(z0, forward, [term], steps, record=record, history="sums", max_step=MAX_STEP)
    judged = [(ctx.label(xs, contacts), says) for xs, says in samples]
    final_ok, final_says = judged[-1]
    along = np.concatenate([says & ~ok for ok, says in judged])
    result: dict[str, Any] = {"success": float(final_ok.mean()), "fooled": float((final_says & ~final_ok).mean()),
                              "fooled_along": float(along.mean()), "head_says_feasible": float(final_says.mean()),
                              "by_step": {"step": [min(10 * k, steps) for k in range(len(judged))],
                                          "feasible": [float(ok.mean()) for ok, _ in judged],
                                          "fooled": [float((says & ~ok).mean()) for ok, says in judged]}}
    if keep:
        result["samples"] = (np.concatenate([xs for xs, _ in samples]), np.tile(contacts, (len(samples), 1)),
                             np.concatenate([ok for ok, _ in judged]))
    return result


def _infeasible(ctx: _Context, split: str, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    from latentctl.runs import select_unstable

    pos = select_unstable(ctx.dataset, split, episodes, seed)
    return ctx.opened.arrays(split)["x"][pos], ctx.dataset.columns(split)["contacts"][pos]


def evaluate_predictor(run: str | os.PathLike, data: Any = None, config: PredictorConfig = PredictorConfig(),
                       progress: bool = True, refit: bool = False) -> dict[str, Any]:
    """Fit the motion head of `run` (unless fitted; `refit` fits again), compare the three forms; writes
    RUN/predictor.json and returns it."""
    if config.threads:
        torch.set_num_threads(config.threads)
    run = Path(run)
    ctx = _Context(run, data)
    record: dict[str, Any] = {"config": asdict(config), "run": str(run), "dataset": str(ctx.dataset.path),
                              "dataset_fingerprint": ctx.dataset.fingerprint, "patch_radius": ctx.patch}
    if not refit and (run / HEAD_FILE).is_file():   # the fitted head, if it was fitted on this dataset
        before = json.loads((run / RECORD_FILE).read_text()) if (run / RECORD_FILE).is_file() else {}
        if before.get("dataset_fingerprint") != ctx.dataset.fingerprint or before.get("patch_radius") != ctx.patch:
            raise ValueError(f"'{run / HEAD_FILE}' was fitted on another dataset (or its record is missing): give "
                             "--refit to fit the motion head on this one")
        record["fit"] = before.get("fit")
    else:
        record["fit"] = fit_motion_head(ctx, run, config, progress)
    motion_head = load_motion_head(run)
    # accuracy on the held-out split: the states, and their reconstructions labelled by the oracle
    arrays, cols = ctx.opened.arrays("test"), ctx.dataset.columns("test")
    x, y, contacts = arrays["x"], arrays["y"].astype(bool), cols["contacts"]
    x_rec = ctx.reconstruct(x)
    y_rec = ctx.label(x_rec, contacts)
    with torch.no_grad():
        z_mu = ctx.model.encode(torch.as_tensor(x))[0]
        latent = ctx.model.predict(z_mu)[0].numpy() > 0
        motion = motion_head(_batched_features(ctx, x, contacts)).numpy() > 0
        motion_rec = motion_head(_batched_features(ctx, x_rec, contacts)).numpy() > 0
    two = contacts.sum(axis=1) == 2

    def accuracy(pred: np.ndarray, truth: np.ndarray) -> dict[str, float | None]:
        right = pred == truth
        return {"all": float(right.mean()), "two_feet": float(right[two].mean()) if two.any() else None,
                "three_or_four_feet": float(right[~two].mean()) if (~two).any() else None}

    record["test"] = {"states": int(len(y)), "feasible": float(y.mean()),
                      "reconstructions_feasible": float(y_rec.mean()),
                      "reconstructions_label_agreement": float((y_rec == y).mean()),
                      "accuracy": {"latent": accuracy(latent, y), "motion": accuracy(motion, y)},
                      "accuracy_on_reconstructions": {"latent": accuracy(latent, y_rec),
                                                      "motion": accuracy(motion_rec, y_rec)}}
    # plans: step sizes chosen on the training split, then the test split once
    record["plans"] = {}
    x_tr, c_tr = _infeasible(ctx, "train", config.episodes, config.seed)
    x_te, c_te = _infeasible(ctx, "test", config.episodes, config.seed)
    for head_name in ("latent", "motion", "oracle"):
        tried = {}
        for alpha in (config.oracle_alphas if head_name == "oracle" else config.alphas):
            tried[alpha] = plan_episodes(ctx, head_name, motion_head, x_tr, c_tr, alpha, config.steps)
            if progress:
                print(f"  {head_name} alpha {alpha:g} (train): {tried[alpha]}", file=sys.stderr)
        # the most feasible plans by the oracle, the least fooled among equals
        alpha = max(tried, key=lambda a: (round(tried[a]["success"], 3), -tried[a]["fooled"]))
        record["plans"][head_name] = {"alpha": alpha, "train": {str(a): r for a, r in tried.items()},
                                      "test": {**plan_episodes(ctx, head_name, motion_head, x_te, c_te, alpha,
                                                               config.steps), "episodes": int(len(x_te))}}
    write_json_atomic(run / RECORD_FILE, record)
    return record


def format_predictor(record: dict[str, Any]) -> str:
    t = record["test"]
    lines = [f"dynamic constraint predictor of {record['run']} on {t['states']} held-out states "
             f"({100 * t['feasible']:.1f} % feasible)"]
    for name in ("latent", "motion", "oracle"):
        p = record["plans"][name]
        if name == "oracle":
            lines.append(f"  oracle: exact (the labels); plans (alpha "
                         f"{p['alpha']:g}): feasible {100 * p['test']['success']:.1f} %")
            continue
        a, r = t["accuracy"][name], t["accuracy_on_reconstructions"][name]
        parts = ", ".join(f"{label} {100 * a[k]:.2f}" for k, label in (("two_feet", "two feet"),
                                                                       ("three_or_four_feet", "three or four"))
                          if a[k] is not None)
        lines.append(f"  {name:6s}: accuracy {100 * a['all']:.2f} % ({parts}); on reconstructions {100 * r['all']:.2f} %; plans (alpha "
                     f"{p['alpha']:g}): feasible {100 * p['test']['success']:.1f} %, fooled {100 * p['test']['fooled']:.1f} "
                     f"% at the end, {100 * p['test']['fooled_along']:.1f} % along")
    return "\n".join(lines)
