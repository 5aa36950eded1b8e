"""The analytical stability oracle as a differentiable torch function: its forward pass is the C++ core's
depth [N] or feasible-region margin [m] of each state, its backward pass the core's exact gradient
(docs/oracle.md, "Gradients"), like `planning/kinematics.py` does for forward kinematics.

The learned stability head is an approximation of this function; with it, activation maximisation can
climb the physics itself (an upper bound for the learned head, which cannot be fooled).
"""

from __future__ import annotations

import numpy as np
import torch

import latentctl

QUANTITIES = ("depth", "margin")


class _OracleQuantity(torch.autograd.Function):
    @staticmethod
    def forward(ctx, q: torch.Tensor, g_b: torch.Tensor, com: torch.Tensor | None, oracle: latentctl.StabilityOracle,
                contacts: np.ndarray, quantity: str):  # type: ignore[override]
        qn = q.detach().cpu().double().numpy()
        gn = g_b.detach().cpu().double().numpy()
        if com is None:
            r = oracle.check_batch(qn, gn, contacts, margin=quantity == "margin", forces=False, gradient=True)
            grads = [r[f"{quantity}_grad_q"], r[f"{quantity}_grad_g"], None]
        else:  # one call per state: the core takes an explicit CoM in single calls
            cn = com.detach().cpu().double().numpy()
            rows = [oracle.check(qn[i], gn[i], contacts[i], margin=quantity == "margin", com=cn[i], gradient=True)
                    for i in range(len(qn))]
            r = {quantity: np.array([row[quantity] for row in rows])}
            grads = [np.stack([row[f"{quantity}_grad_{k}"] for row in rows]) for k in ("q", "g", "com")]
        # No gradient (depth or margin -inf, a failed solve): zero, so one such state does not poison a batch.
        saved = [torch.from_numpy(np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)).to(q)
                 if a is not None else torch.zeros(0) for a in grads]
        ctx.save_for_backward(*saved)
        ctx.has_com = com is not None
        return torch.from_numpy(r[quantity]).to(q)

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):  # type: ignore[override]
        gq, gg, gc = ctx.saved_tensors
        w = grad_out[:, None]
        return w * gq, w * gg, (w * gc if ctx.has_com else None), None, None, None


def oracle_quantity(oracle: latentctl.StabilityOracle, q: torch.Tensor, g_b: torch.Tensor, contacts: np.ndarray,
                    quantity: str = "margin", com: torch.Tensor | None = None) -> torch.Tensor:
    """The oracle's `quantity` ('depth' [N] or 'margin' [m]) of N states, differentiable with respect to the
    joint angles q (N, nq) [rad], gravity in the base frame g_b (N, 3) [m/s^2] and, when given, the CoM of the
    balance com (N, 3) [m] (otherwise the CoM of q). contacts (N, 4) bool. Returns (N,); -inf where there is no
    depth or margin (fewer than three feet, a swing leg over its torque limit), with a zero gradient there."""
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {QUANTITIES}, got '{quantity}'")
    if q.ndim != 2 or g_b.shape != (len(q), 3):
        raise ValueError(f"q: expected (N, nq) and g_b (N, 3), got {tuple(q.shape)} and {tuple(g_b.shape)}")
    if com is not None and com.shape != (len(q), 3):
        raise ValueError(f"com: expected shape ({len(q)}, 3), got {tuple(com.shape)}")
    contacts = np.asarray(contacts)  # booleans or exact 0/1: the core checks the values
    if contacts.shape != (len(q), 4):
        raise ValueError(f"contacts: expected shape ({len(q)}, 4), got {contacts.shape}")
    return _OracleQuantity.apply(q, g_b, com, oracle, contacts, quantity)


__all__ = ["QUANTITIES", "oracle_quantity"]
