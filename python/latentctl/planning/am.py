"""Activation maximisation (AM): gradient descent on a batch of network inputs (latents, or x for the
baseline) for any number of differentiable losses, each with its own step size.

Each loss returns one value per episode; the sum over the batch is differentiated, so every episode gets
its own gradient and the step sizes act per trajectory. Every step is recorded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import torch

DIVERGED = 10.0  #: keep_best: a weighted loss this many times the lowest ends the descent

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
                            record: Callable[[int, torch.Tensor, dict[str, torch.Tensor]], torch.Tensor | None] | None = None,
                            history: str = "full", deadline: float | None = None,
                            keep_best: bool = False, max_step: float | None = None) -> dict[str, torch.Tensor]:
    """Run `steps` AM steps from v0 (B, D): v <- v - sum_k alpha_k grad L_k(v).

    history 'full' returns the trajectory of the variables (steps + 1, B, D) and of each term's per-episode
    loss (steps + 1, B); 'sums' (for long optimisations of large batches, such as a whole trajectory) returns
    only the final variables (1, B, D) and each term's loss summed over the batch (steps + 1,).
    `record(t, v_t, outputs_t)` is called at every step t = 0..steps (outputs without gradient); it may
    return a (B,) bool mask of episodes that stop there (certified stopping): their variables stay fixed from
    then on. `deadline`: a `time.perf_counter()` value [s] (an anytime optimiser for a real-time budget): the
    descent takes no step that would end past it, judged by the last step's duration, and every history is
    as long as the steps taken + 1. `keep_best` (history 'sums'; a controller's descent, which must return a
    plan): the descent stops at the first iterate whose weighted loss sum_k (alpha_k / alpha_0) L_k is
    non-finite or more than DIVERGED times the lowest so far (more than (DIVERGED - 1) |lowest| above it;
    a step too long for the curvature there, growing), and the variables returned are those of the lowest loss, not the last.
    `max_step`: each episode's step is at most this long (Euclidean, in the variables' units), and a non-finite
    gradient takes no step (a trust region for losses whose gradients can blow up, such as inverse dynamics').
    """
    if steps < 0:
        raise ValueError("steps must be nonnegative")
    if not terms:
        raise ValueError("at least one AM term is needed")
    if history not in ("full", "sums"):
        raise ValueError("history must be 'full' or 'sums'")
    if keep_best and history != "sums":
        raise ValueError("keep_best returns one iterate: history must be 'sums'")
    v = v0.detach().clone()
    path = [v.clone()]
    losses: dict[str, list[torch.Tensor]] = {t.name: [] for t in terms}
    # One backward pass of sum_k (alpha_k / alpha_0) L_k, scaled by alpha_0 outside the graph: with a single
    # term this is exactly alpha_0 * grad L_0.
    scale = terms[0].alpha or 1.0
    stopped = torch.zeros(len(v), dtype=torch.bool)
    checked = time.perf_counter() if deadline is not None else 0.0
    best, best_loss = v, float("inf")
    for t in range(steps + 1):
        v.requires_grad_(True)
        out = forward(v)
        weighted = torch.zeros((), dtype=v.dtype)
        for term in terms:
            per_episode = term.loss(v, out)
            losses[term.name].append(per_episode.detach() if history == "full" else per_episode.detach().sum())
            weighted = weighted + (term.alpha / scale) * per_episode.sum()
        if keep_best:
            total = float(weighted.detach())
            # non-finite, or diverging (DIVERGED times the lowest, measured from it so that a loss below zero
            # is judged alike): the best iterate stands
            if not (total <= best_loss + (DIVERGED - 1.0) * abs(best_loss)):
                break
            if total < best_loss:
                best, best_loss = v.detach(), total
        if record is not None:
            stop = record(t, v.detach(), {k: o.detach() for k, o in out.items()})
            if stop is not None:
                stopped |= stop
        if t == steps:
            break
        if deadline is not None:   # the next step would take about as long as the last one
            now = time.perf_counter()
            if now + (now - checked if t else 0.0) >= deadline:
                break
            checked = now
        (g,) = torch.autograd.grad(weighted, v)
        step = scale * g
        if max_step is not None:
            flat = step.reshape(len(step), -1)
            norm = torch.linalg.norm(flat, dim=1)
            factor = torch.where(torch.isfinite(norm), (max_step / norm.clamp_min(1e-30)).clamp(max=1.0),
                                 torch.zeros_like(norm))
            step = torch.nan_to_num(flat * factor[:, None], nan=0.0, posinf=0.0, neginf=0.0).reshape(step.shape)
        v = (v.detach() - step * (~stopped).to(g.dtype).reshape(-1, *([1] * (g.ndim - 1)))).detach()
        if history == "full":
            path.append(v.clone())
    variables = torch.stack(path) if history == "full" else (best if keep_best else v).detach()[None]
    return {"variables": variables, **{f"loss_{k}": torch.stack(values) for k, values in losses.items()}}
