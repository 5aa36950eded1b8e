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
from typing import Any

import numpy as np
import torch

import latentctl
from latentctl.data import Dataset
from latentctl.models.checkpoint import save_checkpoint
from latentctl.runs import open_run, select_unstable
from latentctl.training.trained_heads import (HEAD_DEFAULTS, TRAININGS, GradientMatchedTraining,
                                              InputTraining, LatentTraining, PoseTraining, TrainedHead,
                                              gradient_cosine, physical_targets, trained_head, with_pose_head)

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
    opened.require_static("robustify")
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
