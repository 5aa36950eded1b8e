"""Independent reference for dynamic feasibility (docs/oracle.md, "Dynamic feasibility"): Pinocchio's RNEA and
frame Jacobians of the free-flyer model at the identity pose, and a HiGHS LP written straight from the
definition

    M(q) a + h(q, v) = S^T tau + sum_i J_i^T lambda_i,   lambda_i in its pyramid,   |tau_k| <= tau_max_k

with J_i the 3 x (6 + nq) point Jacobian of foot i. Nothing here splits gravity from the inertial load, or
eliminates the balance, as the C++ core does: the six base rows are equality constraints on lambda, the joint
rows give tau. Shares no code with the core; the pyramid faces come from the static reference."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from reference.statics import STATUS_INFEASIBLE, STATUS_OPTIMAL, _linprog, surface_faces

FloatArray = NDArray[np.float64]
BASE = np.array([0, 0, 0, 0, 0, 0, 1.0])  # the free flyer at the identity: world frame = base frame


class DynamicReference:
    """The generalised force and foot Jacobians of one robot, from Pinocchio."""

    def __init__(self, urdf_path: str, feet: tuple[str, ...]) -> None:
        self.model = pin.buildModelFromUrdf(str(urdf_path), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self.foot_ids = [self.model.getFrameId(f) for f in feet]

    def generalised_force(self, q: FloatArray, v: FloatArray, a: FloatArray, g_b: FloatArray) -> FloatArray:
        """M(q) a + h(q, v) (6 + nq) with gravity g_b: what the contacts and motors must supply."""
        self.model.gravity.linear = np.asarray(g_b, dtype=float)
        return np.array(pin.rnea(self.model, self.data, np.concatenate([BASE, q]), v, a))

    def foot_jacobians(self, q: FloatArray) -> FloatArray:
        """(4, 3, 6 + nq) point Jacobians of the feet, base frame (the base columns included)."""
        qf = np.concatenate([BASE, q])
        pin.computeJointJacobians(self.model, self.data, qf)
        pin.framesForwardKinematics(self.model, self.data, qf)
        rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        return np.array([pin.getFrameJacobian(self.model, self.data, i, rf)[:3] for i in self.foot_ids])

    def centroidal_rate(self, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        """(m cdd, Ldot_c) (6,): the rate of the centroidal momentum, Pinocchio's dh_g."""
        pin.computeCentroidalMomentumTimeVariation(self.model, self.data, np.concatenate([BASE, q]), v, a)
        return np.concatenate([self.data.dhg.linear, self.data.dhg.angular])


def build_dynamic_lp(tau: FloatArray, J: FloatArray, contacts: FloatArray, g_b: FloatArray, mu: float = 0.5,
                     tau_max: float | FloatArray = 40.0, cone_edges: int = 4) -> dict[str, Any]:
    """Rows over the stacked forces x (3 |C|): A_eq x = b_eq the six base rows (sum J_i,base^T lambda_i =
    tau[:6]); A_ub x <= b_ub the pyramid faces (-F lambda_i <= 0, normal -g_b/|g_b|) and the joint rows
    |tau[6:] - sum J_i,joints^T lambda_i| <= tau_max."""
    idx = np.flatnonzero(np.asarray(contacts, dtype=bool))
    nq = tau.size - 6
    nx = 3 * idx.size
    JT = np.zeros((6 + nq, nx))
    for j, i in enumerate(idx):
        JT[:, 3 * j:3 * j + 3] = J[i].T
    n = -np.asarray(g_b, dtype=float) / np.linalg.norm(g_b)
    faces = surface_faces(n, mu, cone_edges)
    A_fr = np.zeros((cone_edges * idx.size, nx))
    for j in range(idx.size):
        A_fr[cone_edges * j:cone_edges * (j + 1), 3 * j:3 * j + 3] = -faces
    tmax = np.broadcast_to(np.asarray(tau_max, dtype=float), (nq,))
    limited = np.isfinite(tmax)
    joints = JT[6:][limited]
    tau_j = tau[6:][limited]
    A_ub = np.vstack([A_fr, -joints, joints])      # tau_j - J^T x <= tau_max and -(tau_j - J^T x) <= tau_max
    b_ub = np.concatenate([np.zeros(len(A_fr)), tmax[limited] - tau_j, tmax[limited] + tau_j])
    return dict(A_eq=JT[:6], b_eq=tau[:6], A_ub=A_ub, b_ub=b_ub, idx=idx, JT=JT)


def dynamic_depth(lp: dict[str, Any], cap: float = 1e4) -> float:
    """The depth of docs/oracle.md: the largest uniform tightening t of every inequality row (each scaled to
    unit norm in force space) that still admits forces meeting the base rows [N]; rows no force acts on (a
    swing leg's joints) are left out of t and must hold as they are. -inf: no forces meet the base rows, or a
    constant row is broken."""
    A_ub, b_ub, A_eq, b_eq = lp["A_ub"], lp["b_ub"], lp["A_eq"], lp["b_eq"]
    nx = A_ub.shape[1]
    norms = np.linalg.norm(A_ub, axis=1)
    keep = norms > 0
    if np.any(b_ub[~keep] < 0):
        return -np.inf
    if nx == 0:
        return -np.inf
    A, b, s = A_ub[keep], b_ub[keep], norms[keep]
    c = np.zeros(nx + 1)
    c[-1] = -1.0
    res = _linprog(c, A_ub=np.hstack([A / s[:, None], np.ones((len(s), 1))]), b_ub=b / s,
                   A_eq=np.hstack([A_eq, np.zeros((6, 1))]), b_eq=b_eq, bounds=[(None, None)] * nx + [(None, cap)])
    if res.status == STATUS_INFEASIBLE:
        return -np.inf
    if res.status != STATUS_OPTIMAL:
        raise RuntimeError(f"dynamic depth LP failed: {res.message}")
    return float(res.x[-1])


def dynamics_residual(tau: FloatArray, J: FloatArray, forces: FloatArray, torques: FloatArray) -> float:
    """|M a + h - S^T tau_motors - sum J_i^T lambda_i|_inf of an oracle's answer (forces (4, 3), zero rows
    off contact; torques (nq,))."""
    supplied = np.einsum("fkv,fk->v", J, forces)
    supplied[6:] += torques
    return float(np.abs(tau - supplied).max())
