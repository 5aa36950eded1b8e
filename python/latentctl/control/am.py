"""Activation maximisation (AM): gradient descent on a batch of network inputs (latents, or x for the
baseline) for any number of differentiable losses, each with its own step size.

Each loss returns one value per episode; the sum over the batch is differentiated, so every episode gets
its own gradient and the step sizes act per trajectory. Every step is recorded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

#: A loss on the network's outputs: (variables (B, D), outputs dict) -> per-episode loss (B,)
Loss = Callable[[torch.Tensor, dict[str, torch.Tensor]], torch.Tensor]


@dataclass
class AMTerm:
    """One loss and its step size alpha (v <- v - alpha * grad)."""

    name: str
    loss: Loss
    alpha: float


def activation_maximisation(v0: torch.Tensor, forward: Callable[[torch.Tensor], dict[str, torch.Tensor]],
                            terms: list[AMTerm], steps: int,
                            record: Callable[[int, torch.Tensor, dict[str, torch.Tensor]], None] | None = None,
                            ) -> dict[str, torch.Tensor]:
    """Run `steps` AM steps from v0 (B, D).

    Returns the trajectory of the variables (steps + 1, B, D) and of each term's loss (steps + 1, B).
    `record(t, v_t, outputs_t)` is called at every step t = 0..steps (outputs without gradient).
    """
    if steps < 0:
        raise ValueError("steps must be nonnegative")
    if not terms:
        raise ValueError("at least one AM term is needed")
    v = v0.detach().clone()
    path = [v.clone()]
    losses: dict[str, list[torch.Tensor]] = {t.name: [] for t in terms}
    for t in range(steps + 1):
        v.requires_grad_(True)
        out = forward(v)
        total = torch.zeros((), dtype=v.dtype)
        grads = torch.zeros_like(v)
        for term in terms:
            per_episode = term.loss(v, out)
            losses[term.name].append(per_episode.detach())
            if t < steps:
                (g,) = torch.autograd.grad(per_episode.sum(), v, retain_graph=True)
                grads = grads + term.alpha * g
            total = total + per_episode.sum().detach()
        if record is not None:
            record(t, v.detach(), {k: o.detach() for k, o in out.items()})
        if t == steps:
            break
        v = (v.detach() - grads).detach()
        path.append(v.clone())
    return {"variables": torch.stack(path), **{f"loss_{k}": torch.stack(l) for k, l in losses.items()}}
