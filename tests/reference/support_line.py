"""Independent reference for feasibility on a line of support with contact patches (latentctl.support_line):
the dynamic reference's LP (tests/reference/dynamics.py: Pinocchio's RNEA and foot Jacobians, HiGHS) with one more
variable, a couple μ about the line through the two stance feet, bounded by |μ| <= ρ |F| (F the contacts' total
force, the base force rows of the motion). Nothing is projected: the couple enters the base's moment rows as a
free variable. Shares no code with latentctl."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reference.dynamics import build_dynamic_lp, dynamic_depth

FloatArray = NDArray[np.float64]


def patch_depth(tau: FloatArray, J: FloatArray, feet: FloatArray, contacts: FloatArray, g_b: FloatArray, mu: float,
                tau_max: float | FloatArray, cone_edges: int, rho: float) -> float:
    """The depth (its sign: feasibility) of the motion whose generalised force is tau (6 + nq) on the two stance
    feet `contacts` (4,) at `feet` (4, 3) (base frame), with a patch couple |μ| <= rho |tau[:3]| about their line."""
    lp = build_dynamic_lp(tau, J, contacts, g_b, mu, tau_max, cone_edges)
    i, j = np.flatnonzero(contacts)
    axis = (feet[j] - feet[i]) / np.linalg.norm(feet[j] - feet[i])
    column = np.zeros((6, 1))
    column[3:6, 0] = axis                                      # a couple: no force, a moment along the line
    bound = rho * np.linalg.norm(tau[:3])
    A_ub = np.vstack([np.hstack([lp["A_ub"], np.zeros((len(lp["A_ub"]), 1))]),
                      np.r_[np.zeros(lp["A_ub"].shape[1]), 1.0][None], np.r_[np.zeros(lp["A_ub"].shape[1]), -1.0][None]])
    return dynamic_depth(dict(lp, A_eq=np.hstack([lp["A_eq"], column]), A_ub=A_ub,
                              b_ub=np.r_[lp["b_ub"], bound, bound]))
