"""Dynamic feasibility on a line of support (two feet down: a trot's, a pace's stance).

On two point contacts the six balance rows of the dynamic oracle (docs/dynamics.md) have rank five: forces at
points of the line through the feet have no moment about it. The body's rotation about that line is not
actuated; physics decides its acceleration, and a motion is feasible only if it matches to the last bit. The
strict oracle therefore calls almost every two-feet state infeasible: on ANYmal B's simulated trot at 1 m/s,
0 of 560 (the motion's moment about the line: 0.2 N m median, against a weight of 510 N).

Real feet are not points: a foot's contact patch of radius ρ resists a moment about the line up to ρ |F| (F
the contacts' total force). `project_line_motion` takes the motion's moment m about the line ℓ out of its load:
a += M⁻¹ (0, −m ℓ, 0), which changes the inverse dynamics M a + h by exactly the couple −m ℓ on the base's
moment rows (its force rows and the joints' are untouched), and reports m. `check_dynamic` labels a state
feasible iff |m| ≤ ρ |F| and the oracle finds the projected motion feasible: the same as forces in the
pyramids plus a couple of at most ρ |F| about the line balancing the motion (tests/reference/support_line.py).
With three or more feet not in a line the balance has full rank and nothing changes. ρ = 0 is the strict
oracle (every two-feet state with a moment about its line infeasible).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import latentctl

#: [m] feet this close to one line (the largest distance of a foot from the line through the farthest two) are a
#: line of support
COLLINEAR = 1e-3


def project_line_motion(robot: "latentctl.Robot", q: np.ndarray, g_b: np.ndarray, contacts: np.ndarray,
                        v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For states (N,) with joint angles q (N, nq), gravity g_b (N, 3) [m/s^2], contacts (N, 4), v and a
    (N, 6 + nq) (base frame, the core's convention): the accelerations (N, 6 + nq) whose load lacks the moment
    about each line of support (module docstring), that moment m (N,) [N m] (0 off a line), the contacts' total
    force |F| (N,) [N] the motion needs, and which states stand on a line (N,) bool."""
    q, g_b, contacts = np.atleast_2d(q), np.atleast_2d(g_b), np.atleast_2d(contacts).astype(bool)
    v, a = np.atleast_2d(v), np.atleast_2d(a)
    n = len(q)
    if not (g_b.shape == (n, 3) and contacts.shape == (n, 4) and v.shape == a.shape == (n, 6 + robot.nq)):
        raise ValueError(f"project_line_motion: q ({n}, {robot.nq}), g_b ({n}, 3), contacts ({n}, 4) and v, a "
                         f"({n}, {6 + robot.nq}) expected, got {q.shape}, {g_b.shape}, {contacts.shape}, {v.shape}, "
                         f"{a.shape}")
    out, moment, force, on_line = a.astype(float).copy(), np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
    feet_all = robot.foot_positions(q)
    for i in range(n):
        wrench = robot.rnea(q[i], v[i], a[i], g_b[i])[:6]   # what the contacts must supply (base frame, at its origin)
        force[i] = float(np.linalg.norm(wrench[:3]))
        feet = feet_all[i][contacts[i]]
        if len(feet) < 2:
            continue
        d = np.linalg.norm(feet[:, None] - feet[None], axis=2)
        j, k = np.unravel_index(np.argmax(d), d.shape)
        axis = (feet[k] - feet[j]) / max(d[j, k], 1e-12)
        off = feet - feet[j]
        if np.linalg.norm(off - np.outer(off @ axis, axis), axis=1).max() > COLLINEAR:
            continue                                          # a support polygon: full rank
        on_line[i] = True
        moment[i] = float((wrench[3:] - np.cross(feet[j], wrench[:3])) @ axis)
        couple = np.zeros(6 + robot.nq)
        couple[3:6] = -moment[i] * axis
        out[i] += np.linalg.solve(robot.mass_matrix(q[i]), couple)
    return out, moment, force, on_line


def check_dynamic(oracle: "latentctl.StabilityOracle", robot: "latentctl.Robot", q: np.ndarray, g_b: np.ndarray,
                  contacts: np.ndarray, v: np.ndarray, a: np.ndarray, patch_radius: float,
                  **options: Any) -> dict[str, np.ndarray]:
    """`oracle.check_batch(q, g_b, contacts, v=v, a=a, **options)` with lines of support resolved by feet of patch
    radius `patch_radius` [m] (module docstring). On a line the depth is the lower of the oracle's and the
    patch's slack (ρ |F| − |m|) / ρ [N] (−inf at ρ = 0 with a moment), so a state beyond the patch's moment is
    infeasible and one within it is no deeper than its slack; such a state's `violation` gains the excess
    |m| − ρ |F| [N m] (its forces and torques stay those of the projected motion). Adds 'line_moment' (N,)
    [N m]."""
    if not (np.isfinite(patch_radius) and patch_radius >= 0):
        raise ValueError(f"patch_radius must be a nonnegative length [m], got {patch_radius}")
    projected, moment, force, on_line = project_line_motion(robot, q, g_b, contacts, v, a)
    res = dict(oracle.check_batch(q, g_b, contacts, v=v, a=projected, **options))
    excess = np.abs(moment) - patch_radius * force
    beyond = on_line & (excess > 0)
    res["stable"] = np.asarray(res["stable"]) & ~beyond
    if "depth" in res:
        if patch_radius > 0:
            slack = -excess / patch_radius
        else:      # point feet: no slack, and none needed without a moment
            slack = np.where(excess > 0, -np.inf, np.inf)
        res["depth"] = np.where(on_line, np.minimum(res["depth"], slack), res["depth"])
    if "violation" in res:
        res["violation"] = np.where(beyond, np.asarray(res["violation"]) + excess, res["violation"])
    res["line_moment"] = moment
    return res
