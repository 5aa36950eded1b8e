"""The heads activation maximisation climbs, behind one protocol (:class:`Head`): the paper's stability head on
z ('latent'), the pose head on the decoded pose's kinematics ('pose', latentctl.models.pose_head), the C++
oracle's feasible-region margin of the decoded pose with its exact gradient ('oracle', no learned head: it cannot
be fooled), and the input-space classifier's own head ('input', the baseline).

A stabilisation (planning/stabilise.py) asks its head what it reads and how it scores a step; it never asks
which head it holds. Adding a head is one class and one line in HEADS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np
import torch

from latentctl.models import LatentModel
from latentctl.models.pose_head import MARGIN_UNIT, pose_features

if TYPE_CHECKING:
    import latentctl


@dataclass(frozen=True)
class Pose:
    """What the robot would execute at each step of a batch (B,): joint angles q (B, nq) [rad], gravity g_b
    (B, 3) [m/s^2], feet (B, 4, 3) and CoM (B, 3) [m] by the core's forward kinematics (all float64)."""

    q: torch.Tensor
    g_b: torch.Tensor
    feet: torch.Tensor
    com: torch.Tensor


class Head(Protocol):
    """A head AM climbs. `__call__(v, x, pose)` scores the variables v (B, D) whose physical x (B, d) and (with
    `kinematics`) executed pose it is given; it returns 'stability' (B,) (> 0: stable; a logit, or a margin in
    MARGIN_UNIT for a margin head), 'inputs' (what the head read, mined for oracle-in-the-loop training) and,
    where it has them, 'margin' (B,) and 'stance' (B, 4) logits."""

    name: ClassVar[str]
    default_alpha: ClassVar[float]  #: the step size chosen on unstable training-split states (docs/stabilisation.md)
    margin: ClassVar[bool]          #: climbs a margin (the 'margin' hinge), not a logit
    kinematics: ClassVar[bool]      #: reads the decoded pose's kinematics
    latent: ClassVar[bool]          #: AM steps in the latent space (else in standardised x)

    def __call__(self, v: torch.Tensor, x: torch.Tensor, pose: Pose | None) -> dict[str, torch.Tensor]: ...

    @classmethod
    def for_episodes(cls, model: torch.nn.Module, oracle: "latentctl.StabilityOracle | None", contacts: np.ndarray,
                     target_margin: float) -> "Head":
        """The head for a batch of episodes with `contacts` (B, 4); target_margin [m] of a margin hinge."""
        ...


class _ModelHead:
    """A head built from the model alone."""

    def __init__(self, model: torch.nn.Module) -> None:
        self.model = model

    @classmethod
    def for_episodes(cls, model, oracle, contacts, target_margin):
        return cls(model)


class LatentHead(_ModelHead):
    """The paper's stability and stance heads on z."""

    name, default_alpha, margin, kinematics, latent = "latent", 1e-2, False, False, True

    def __call__(self, v: torch.Tensor, x: torch.Tensor, pose: Pose | None) -> dict[str, torch.Tensor]:
        stability, stance = self.model.predict(v)
        return {"inputs": v, "stability": stability, "stance": stance}


class InputHead(_ModelHead):
    """The input-space classifier's stability and stance outputs on x (input-AM, the baseline)."""

    name, default_alpha, margin, kinematics, latent = "input", 1e-3, False, False, False

    def __call__(self, v: torch.Tensor, x: torch.Tensor, pose: Pose | None) -> dict[str, torch.Tensor]:
        stability, stance = self.model.predict_x(x)
        return {"inputs": x, "stability": stability, "stance": stance}


class PoseHead:
    """The pose head: a stability logit and a margin from the executed pose's feet, CoM and gravity."""

    name, default_alpha, margin, kinematics, latent = "pose", 3e-3, True, True, True

    def __init__(self, model: LatentModel, contacts: np.ndarray) -> None:
        if getattr(model, "pose_head", None) is None:
            raise ValueError("head 'pose' needs a model with a pose head (train with --pose-head, or "
                             "`latentctl robustify`)")
        self.model, self.contacts = model, torch.as_tensor(contacts)

    @classmethod
    def for_episodes(cls, model, oracle, contacts, target_margin):
        return cls(model, contacts)

    def __call__(self, v: torch.Tensor, x: torch.Tensor, pose: Pose | None) -> dict[str, torch.Tensor]:
        inputs = pose_features(pose.feet, pose.com, pose.g_b, self.contacts).to(x)
        stability, margin = self.model.pose_head(inputs)
        return {"inputs": inputs, "stability": stability, "margin": margin}


class OracleHead:
    """No learned head: the C++ oracle's feasible-region margin of the executed pose, with its exact gradient."""

    name, default_alpha, margin, kinematics, latent = "oracle", 3e-3, True, True, True

    def __init__(self, oracle: "latentctl.StabilityOracle", contacts: np.ndarray, target_margin: float) -> None:
        self.oracle, self.contacts, self.target = oracle, np.asarray(contacts, dtype=bool), target_margin / MARGIN_UNIT

    @classmethod
    def for_episodes(cls, model, oracle, contacts, target_margin):
        if oracle is None:
            raise ValueError("head 'oracle' needs the oracle with the data's physics")
        return cls(oracle, contacts, target_margin)

    def __call__(self, v: torch.Tensor, x: torch.Tensor, pose: Pose | None) -> dict[str, torch.Tensor]:
        from latentctl.planning.oracle_grad import oracle_quantity

        margin = oracle_quantity(self.oracle, pose.q, pose.g_b, self.contacts, "margin") / MARGIN_UNIT
        # No feasible CoM at all (a swing leg over its torque limit): no gradient; the hinge is idle there.
        target = torch.full_like(margin, self.target)
        finite = torch.isfinite(margin)
        return {"inputs": v, "margin": torch.where(finite, margin, target).to(x),
                "stability": torch.where(finite, margin, -target).to(x)}   # > 0: stable


#: The heads by name: what `--head` names
HEADS: dict[str, type] = {h.name: h for h in (LatentHead, PoseHead, OracleHead, InputHead)}


def head_name(model: torch.nn.Module, asked: str) -> str:
    """The head a model climbs when `asked` ('auto', or a name in HEADS): an input classifier its own ('input');
    a latent model the pose head when it has one ('auto'), else the head asked for. A clear error for a head
    the model cannot have."""
    if asked != "auto" and asked not in HEADS:
        raise ValueError(f"head must be 'auto' or one of {tuple(HEADS)}, got '{asked}'")
    if not isinstance(model, LatentModel):
        if asked not in ("auto", "input", "latent", "pose"):
            raise ValueError(f"head '{asked}' steps in a latent space: it needs a latent model")
        return "input"
    if asked == "input":
        raise ValueError("head 'input' needs an input-classifier run")
    if asked == "auto":
        return "pose" if getattr(model, "pose_head", None) is not None else "latent"
    return asked


def make_head(name: str, model: torch.nn.Module, oracle: "latentctl.StabilityOracle | None", contacts: np.ndarray,
              target_margin: float) -> Head:
    """The head called `name` (head_name's answer) for a batch of episodes with `contacts` (B, 4)."""
    return HEADS[name].for_episodes(model, oracle, contacts, target_margin)
