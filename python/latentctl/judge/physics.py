"""Judging stabilisation trajectories by physics (the C++ core), not by the network.

A trajectory is x_t (T+1, d) at 200 Hz; from its joint angles the core computes feet and CoM, with its
decoded g_b the support polygon and stability. Two readings (docs/design-learning.md#stabilisation-protocol-strict-judging):

- strict (the headline): the trajectory starts at the true state x0; success = at the final step the CoM
  projection along the decoded g_b lies in the (shrunk) support polygon of the initial contact feet, and at
  every step the contact feet do not slip (pairwise distances within 1 cm of the initial ones, all within
  1 cm of one plane) and the decoded g_b stays within 2 degrees of the contact feet's plane normal (three or
  more contact feet); feasibility = no joint-limit violation or self-collision at any step (kinematic) and
  no joint faster than 12 rad/s, the move from x0 to the first decoded pose included (dynamic).
- loose (the paper's): the trajectory starts at its first decoded pose; success = the final support-polygon
  test only; the speed limit is checked from there on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import latentctl
from latentctl.constants import RATE_HZ
from latentctl.layout import layout_slices

MARGINS = (0.0, 0.07, 0.13, 0.19, 0.25, 0.31)
SPEED_LIMIT = 12.0          # rad/s
SLIP_TOLERANCE = 0.01       # m
GRAVITY_TOLERANCE_DEG = 2.0


@dataclass(frozen=True)
class Trajectories:
    """q (E, T+1, 12) [rad], g_b (E, T+1, 3) [m/s^2], contacts (E, 4), rate [Hz], p_stable (E, T+1)."""

    q: np.ndarray
    g_b: np.ndarray
    contacts: np.ndarray
    p_stable: np.ndarray | None = None
    rate: float = RATE_HZ

    @classmethod
    def from_x(cls, x: np.ndarray, contacts: np.ndarray, layout: list, p_stable: np.ndarray | None = None,
               rate: float = RATE_HZ) -> "Trajectories":
        cols = layout_slices(layout)
        q, g = x[..., cols["q"]], x[..., cols["g_b"]]
        return cls(q=np.ascontiguousarray(q, dtype=np.float64), g_b=np.ascontiguousarray(g, dtype=np.float64),
                   contacts=np.asarray(contacts, dtype=bool), p_stable=p_stable, rate=rate)


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (SciPy's; NaN for n = 0)."""
    if n == 0:
        return (float("nan"), float("nan"))
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def plane_residual_and_normal(points: np.ndarray) -> tuple[float, np.ndarray]:
    """Largest distance of points (k, 3) to their least-squares plane, and its unit normal."""
    residual, normal = plane_residuals_and_normals(points[None])
    return float(residual[0]), normal[0]


def plane_residuals_and_normals(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each set of points (T, k, 3): the largest distance to its least-squares plane (T,) and the plane's
    unit normal (T, 3)."""
    centred = points - points.mean(axis=1, keepdims=True)
    _, _, vt = np.linalg.svd(centred)
    normals = vt[:, -1]
    return np.abs(np.einsum("tki,ti->tk", centred, normals)).max(axis=1), normals


def judge(traj: Trajectories, robot: latentctl.Robot, oracle: latentctl.StabilityOracle | None = None,
          reading: str = "strict", collisions: bool = True) -> dict[str, np.ndarray]:
    """Per-episode verdicts (E,) of the trajectories under `reading` ('strict' or 'loose')."""
    if reading not in ("strict", "loose"):
        raise ValueError("reading must be 'strict' or 'loose'")
    q, g = traj.q, traj.g_b
    if reading == "loose":
        q, g = q[:, 1:], g[:, 1:]
    E, T1, nq = q.shape
    flat_q, flat_g = q.reshape(-1, nq), g.reshape(-1, 3)
    g_norm = np.linalg.norm(flat_g, axis=1, keepdims=True)
    flat_g = np.where(g_norm > 1e-6, flat_g, np.array([0.0, 0.0, -9.81]))  # a decoded zero vector: no gravity
    out: dict[str, np.ndarray] = {}
    final_q, final_g = q[:, -1], np.where(np.linalg.norm(g[:, -1], axis=1, keepdims=True) > 1e-6, g[:, -1], [0, 0, -9.81])
    for k in MARGINS:
        out[f"support_{int(round(100 * k))}"] = latentctl.support_margin(robot, final_q, final_g, traj.contacts, shrink=k) > 0
    if oracle is not None:
        out["oracle_final"] = oracle.check_batch(final_q, final_g, traj.contacts, forces=False)["stable"]
    # kinematic feasibility: limits and self-collision at every step
    within = np.all((q >= robot.lower_limits) & (q <= robot.upper_limits), axis=(1, 2))
    out["joint_limits_ok"] = within
    if collisions:
        hits = robot.self_collision(flat_q).reshape(E, T1)
        out["collision_free"] = ~hits.any(axis=1)
    else:
        out["collision_free"] = np.ones(E, dtype=bool)
    out["kinematic"] = out["joint_limits_ok"] & out["collision_free"]
    # dynamic feasibility: joint speeds
    speed = np.abs(np.diff(q, axis=1)) * traj.rate  # (E, T, nq)
    out["max_speed"] = speed.max(axis=(1, 2))
    acc = np.abs(np.diff(q, n=2, axis=1)) * traj.rate ** 2
    out["max_acceleration"] = acc.max(axis=(1, 2)) if acc.size else np.zeros(E)
    out["dynamic"] = out["max_speed"] <= SPEED_LIMIT
    out["feasible"] = out["kinematic"] & out["dynamic"]
    if reading == "strict":
        feet = robot.foot_positions(flat_q).reshape(E, T1, 4, 3)
        slip_ok = np.ones(E, dtype=bool)
        gravity_ok = np.ones(E, dtype=bool)
        max_slip = np.zeros(E)
        for e in range(E):
            c = traj.contacts[e]
            f = feet[e][:, c]  # (T1, nc, 3)
            iu = np.triu_indices(c.sum(), 1)
            d = np.linalg.norm(f[:, :, None] - f[:, None, :], axis=-1)[:, iu[0], iu[1]]
            drift = np.abs(d - d[0]).max() if d.size else 0.0
            planar = 0.0
            if c.sum() >= 3:
                residuals, normals = plane_residuals_and_normals(f)
                planar = float(residuals.max())
                gn = g[e] / np.maximum(np.linalg.norm(g[e], axis=1, keepdims=True), 1e-12)
                cosines = np.minimum(1.0, np.abs(np.einsum("ti,ti->t", gn, normals)))
                gravity_ok[e] = np.degrees(np.arccos(cosines)).max() <= GRAVITY_TOLERANCE_DEG
            max_slip[e] = max(drift, planar)
            slip_ok[e] = drift <= SLIP_TOLERANCE and planar <= SLIP_TOLERANCE
        out["no_slip"] = slip_ok
        out["gravity_consistent"] = gravity_ok
        out["max_slip"] = max_slip
        physical = slip_ok & gravity_ok
    else:
        physical = np.ones(E, dtype=bool)
    for k in MARGINS:
        key = f"support_{int(round(100 * k))}"
        out[f"success_{int(round(100 * k))}"] = out[key] & physical
    out["success"] = out["success_0"]
    out["success_and_feasible"] = out["success"] & out["feasible"]
    if traj.p_stable is not None:
        out["fooled"] = (traj.p_stable[:, -1] > 0.5) & ~out["support_0"]
    return out


def summarise(verdicts: dict[str, np.ndarray]) -> dict[str, Any]:
    """Rates with 95 % Wilson intervals of every boolean verdict, and speed/acceleration percentiles."""
    n = len(verdicts["success"])
    rates = {}
    for k, v in verdicts.items():
        if v.dtype == bool:
            s = int(v.sum())
            rates[k] = {"rate": s / n, "ci95": wilson_interval(s, n), "count": s}
    dist = {k: {f"p{p}": float(np.percentile(verdicts[k], p)) for p in (50, 90, 99, 100)}
            for k in ("max_speed", "max_acceleration", "max_slip") if k in verdicts}
    return {"episodes": n, "rates": rates, "distributions": dist}


def judge_readings(x: np.ndarray, x_first_decoded: np.ndarray, contacts: np.ndarray, layout: list,
                   robot: latentctl.Robot, oracle: latentctl.StabilityOracle | None = None,
                   p_stable: np.ndarray | None = None, rate: float = RATE_HZ,
                   collisions: bool = True) -> dict[str, dict[str, Any]]:
    """Summaries of a stabilisation result in both readings: strict (x starts at the true state) and loose
    (the first pose replaced by the first decoded one)."""
    loose_x = x.copy()
    loose_x[:, 0] = x_first_decoded
    out = {}
    for reading, xs in (("strict", x), ("loose", loose_x)):
        traj = Trajectories.from_x(xs, contacts, layout, p_stable, rate)
        out[reading] = summarise(judge(traj, robot, oracle, reading, collisions=collisions))
    return out
