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
    def forward(ctx, q: torch.Tensor, g_b: torch.Tensor, com: torch.Tensor | None, v: torch.Tensor | None,  # type: ignore[override]
                a: torch.Tensor | None, oracle: latentctl.StabilityOracle, contacts: np.ndarray, quantity: str):
        qn = q.detach().cpu().double().numpy()
        gn = g_b.detach().cpu().double().numpy()
        moving = v is not None or a is not None
        nv = qn.shape[1] + 6
        motion = {}
        if moving:  # a missing half of the motion is zero
            motion = {k: (x.detach().cpu().double().numpy() if x is not None else np.zeros((len(qn), nv)))
                      for k, x in (("v", v), ("a", a))}
        margin = quantity == "margin"
        if com is None:
            r = oracle.check_batch(qn, gn, contacts, margin=margin, forces=False, gradient=True, **motion)
            grads = [r[f"{quantity}_grad_q"], r[f"{quantity}_grad_g"], None]
        else:  # one call per state: the core takes an explicit CoM in single calls
            cn = com.detach().cpu().double().numpy()
            rows = [oracle.check(qn[i], gn[i], contacts[i], margin=margin, com=cn[i], gradient=True,
                                 **{k: x[i] for k, x in motion.items()}) for i in range(len(qn))]
            r = {quantity: np.array([row[quantity] for row in rows])}
            for k in ("v", "a") if moving else ():
                r[f"{quantity}_grad_{k}"] = np.stack([row[f"{quantity}_grad_{k}"] for row in rows])
            grads = [np.stack([row[f"{quantity}_grad_{k}"] for row in rows]) for k in ("q", "g", "com")]
        grads += [r[f"{quantity}_grad_{k}"] if moving else None for k in ("v", "a")]
        # No gradient (depth or margin -inf, a failed solve): zero, so one such state does not poison a batch.
        saved = [torch.from_numpy(np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)).to(q)
                 if x is not None else torch.zeros(0) for x in grads]
        ctx.save_for_backward(*saved)
        ctx.given = (com is not None, v is not None, a is not None)
        return torch.from_numpy(r[quantity]).to(q)

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):  # type: ignore[override]
        gq, gg, gc, gv, ga = ctx.saved_tensors
        has_com, has_v, has_a = ctx.given
        w = grad_out[:, None]
        return (w * gq, w * gg, w * gc if has_com else None, w * gv if has_v else None, w * ga if has_a else None,
                None, None, None)


def oracle_quantity(oracle: latentctl.StabilityOracle, q: torch.Tensor, g_b: torch.Tensor, contacts: np.ndarray,
                    quantity: str = "margin", com: torch.Tensor | None = None, v: torch.Tensor | None = None,
                    a: torch.Tensor | None = None) -> torch.Tensor:
    """The oracle's `quantity` ('depth' [N] or 'margin' [m]) of N states, differentiable with respect to the
    joint angles q (N, nq) [rad], gravity in the base frame g_b (N, 3) [m/s^2] and, when given, the CoM of the
    balance com (N, 3) [m] (otherwise the CoM of q) and a moving state's generalised velocity v and
    acceleration a (N, 6 + nq) [m/s, rad/s; m/s^2, rad/s^2] (dynamic feasibility; either may be None: zero).
    contacts (N, 4) bool. Returns (N,); -inf where there is no depth or margin (fewer than three feet, a swing
    leg over its torque limit), with a zero gradient there."""
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {QUANTITIES}, got '{quantity}'")
    if q.ndim != 2 or g_b.shape != (len(q), 3):
        raise ValueError(f"q: expected (N, nq) and g_b (N, 3), got {tuple(q.shape)} and {tuple(g_b.shape)}")
    if com is not None and com.shape != (len(q), 3):
        raise ValueError(f"com: expected shape ({len(q)}, 3), got {tuple(com.shape)}")
    for name, x in (("v", v), ("a", a)):
        if x is not None and tuple(x.shape) != (len(q), q.shape[1] + 6):
            raise ValueError(f"{name}: expected shape ({len(q)}, {q.shape[1] + 6}), got {tuple(x.shape)}")
    contacts = np.asarray(contacts)  # booleans or exact 0/1: the core checks the values
    if contacts.shape != (len(q), 4):
        raise ValueError(f"contacts: expected shape ({len(q)}, 4), got {contacts.shape}")
    return _OracleQuantity.apply(q, g_b, com, v, a, oracle, contacts, quantity)


__all__ = ["QUANTITIES", "oracle_quantity"]
