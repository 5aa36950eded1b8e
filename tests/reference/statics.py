"""Independent NumPy/SciPy reference for quadruped static stability.

This module is a deliberately small, readable re-implementation of the static
stability definitions of the project, used to cross-check the C++ oracle in
tests.  It shares no code with the C++ core.

Conventions (all quantities expressed in the robot BASE frame):

* ``feet``      (4, 3) foot positions p_i [m], rows ordered LF, LH, RF, RH.
* ``contacts``  (4,)   bool contact mask C.
* ``com``       (3,)   centre of mass c [m].
* ``mass``      scalar total mass m [kg].
* ``g_b``       (3,)   gravity vector [m/s^2], |g_b| = 9.81; the base may be
                tilted, so g_b is not necessarily (0, 0, -9.81).
* ``jacobians`` (4, 3, nq) translational foot Jacobians J_i (nq = 12).
* ``G``         (nq,)  gravity torques [N m] holding the legs' own weight.

Unknowns are the contact forces lambda_i (3,) [N] (ground on foot) of the
feet in contact.  Static equilibrium:

    sum_{i in C} lambda_i + m g_b = 0                        (3 rows, N)
    sum_{i in C} p_i x lambda_i + c x (m g_b) = 0            (3 rows, N m)
    tau = G - sum_{i in C} J_i^T lambda_i                    (joint torques)

Constraints: linearised friction pyramid (see :func:`pyramid_faces`),
lambda_i . n >= 0, and |tau_k| <= tau_max_k for every joint (joints of legs
that are not in contact simply get tau = G there).  The state is *stable*
iff some set of forces satisfies all of the above.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

FloatArray = NDArray[np.float64]

#: Phase-1 total violation at or below which a state counts as stable.
PHASE1_TOL: float = 1e-9

#: HiGHS / linprog status codes.
STATUS_OPTIMAL = 0
STATUS_INFEASIBLE = 2


# --------------------------------------------------------------------------
# Friction pyramid
# --------------------------------------------------------------------------
def surface_frame(normal: ArrayLike, axis: ArrayLike | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(n, t1, t2)`` of a surface with unit normal n (base frame): t1 = base x projected onto the surface
    (base y where the normal is base x), t2 = n x t1; :func:`ground_frame` for n = -g_b/|g_b|. `axis`
    replaces base x (a peer that orients its pyramids otherwise)."""
    if axis is None:
        return ground_frame(-np.asarray(normal, dtype=float).reshape(3))
    n = np.asarray(normal, dtype=float).reshape(3)
    t1 = np.asarray(axis, dtype=float) - (np.asarray(axis, dtype=float) @ n) * n
    t1 /= np.linalg.norm(t1)
    return n, t1, np.cross(n, t1)


def ground_frame(g_b: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Ground normal and tangent basis from the gravity direction.

    Args:
        g_b: (3,) gravity vector in the base frame [m/s^2].

    Returns:
        ``(n, t1, t2)``, each (3,) unit vector:
        n = -g_b/|g_b|; t1 = base x axis projected onto the plane orthogonal
        to n, normalised; t2 = n x t1.  (If the base x axis is parallel to n,
        which never happens for a standing robot, the base y axis is used.)
    """
    g = np.asarray(g_b, dtype=float).reshape(3)
    n = -g / np.linalg.norm(g)
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        t1 = axis - (axis @ n) * n
        norm = np.linalg.norm(t1)
        if norm > 1e-9:
            t1 = t1 / norm
            break
    t2 = np.cross(n, t1)
    return n, t1, t2


def pyramid_edges(g_b: ArrayLike, mu: float, cone_edges: int) -> FloatArray:
    """Edge directions of the pyramid inscribed in the friction cone.

    e_j = n + mu (cos a_j t1 + sin a_j t2),  a_j = pi/4 + 2 pi j / k.

    Args:
        g_b: (3,) gravity vector in the base frame [m/s^2].
        mu: friction coefficient (> 0).
        cone_edges: number of edges k (>= 3).

    Returns:
        (k, 3) edge directions (not normalised; their normal component is 1).
    """
    n, t1, t2 = ground_frame(g_b)
    k = int(cone_edges)
    a = np.pi / 4.0 + 2.0 * np.pi * np.arange(k) / k
    return n[None, :] + mu * (np.cos(a)[:, None] * t1[None, :] + np.sin(a)[:, None] * t2[None, :])


def surface_faces(normal: ArrayLike, mu: float, cone_edges: int, axis: ArrayLike | None = None) -> FloatArray:
    """(k, 3) unit inward face normals of the pyramid about a surface normal (see :func:`pyramid_faces`),
    its edges at pi/4 + 2 pi j/k from t1 of :func:`surface_frame`; mu = 0 gives the faces of a frictionless
    contact (the normal ray)."""
    n, t1, t2 = surface_frame(normal, axis)
    if mu == 0.0:
        a = np.pi / 4.0 + 2.0 * np.pi * (np.arange(cone_edges) + 0.5) / cone_edges
        return -(np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2)
    a = np.pi / 4.0 + 2.0 * np.pi * np.arange(cone_edges) / cone_edges
    v = np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2  # the edges are n + mu v_j
    v_next = np.roll(v, -1, axis=0)
    F = np.cross(n[None, :], v_next) + np.cross(v, n[None, :]) + mu * np.cross(v, v_next)  # e_j x e_j+1 / mu
    F *= np.sign(F @ n)[:, None]
    return F / np.linalg.norm(F, axis=1, keepdims=True)


def pyramid_faces(
    g_b: ArrayLike, mu: float, cone_edges: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Face (H-representation) form of the inscribed friction pyramid.

    For consecutive edges e_j, e_{j+1} (cyclically) the face normal is
    e_j x e_{j+1}, oriented so that it points into the pyramid (positive dot
    product with n), and normalised.  A force lambda lies in the pyramid iff
    ``F @ lambda >= 0`` (and additionally ``n @ lambda >= 0``, which the faces
    already imply but which is kept as an explicit row by the LP).

    For k = 4 this is |lambda.t1| <= (mu/sqrt2) lambda_n and
    |lambda.t2| <= (mu/sqrt2) lambda_n with lambda_n = lambda.n.

    Args:
        g_b: (3,) gravity vector in the base frame [m/s^2].
        mu: friction coefficient (> 0).
        cone_edges: number of pyramid edges k (>= 3).

    Returns:
        ``(n, t1, t2, F)``: n, t1, t2 (3,) unit vectors of :func:`ground_frame`
        and F (k, 3) unit inward face normals.
    """
    if cone_edges < 3:
        raise ValueError("cone_edges must be >= 3")
    n, t1, t2 = ground_frame(g_b)
    F = surface_faces(n, mu, cone_edges)  # the cross products of its edges, expanded (see there)
    return n, t1, t2, F


# --------------------------------------------------------------------------
# Feasibility LP
# --------------------------------------------------------------------------
def _skew(v: FloatArray) -> FloatArray:
    """(3, 3) matrix S with S @ w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def build_lp(
    feet: ArrayLike,
    contacts: ArrayLike,
    com: ArrayLike,
    mass: float,
    g_b: ArrayLike,
    jacobians: ArrayLike,
    G: ArrayLike,
    mu: float = 0.5,
    tau_max: float | ArrayLike = 40.0,
    cone_edges: int = 4,
    unilateral: bool = True,
    normals: ArrayLike | None = None,
    friction: ArrayLike | None = None,
    tangent_axes: ArrayLike | None = None,
) -> dict[str, Any]:
    """Assemble the static-feasibility LP  ``A_eq x = b_eq, A_ub x <= b_ub``.

    The unknown x (3 |C|,) stacks lambda_i [N] of the contact feet in index
    order.  Rows:

    * A_eq (6, 3|C|): force balance (N) then moment balance about the base
      origin (N m).
    * A_ub: per contact foot k friction-face rows ``-F lambda_i <= 0`` and one
      unilateral row ``-n . lambda_i <= 0`` (N, unit normals); then for every
      joint with a finite limit ``-(J^T x)_k <= tau_max_k - G_k`` and
      ``(J^T x)_k <= tau_max_k + G_k`` (N m), i.e. |G - J^T x| <= tau_max.

    Args: see :func:`feasibility_lp`; ``normals`` (4, 3) unit surface normals and ``friction`` (4,) per
    contact (default: -g_b/|g_b| and ``mu``); ``tangent_axes`` (4, 3): the axis each contact's t1 is
    projected from (default base x).

    Returns:
        dict with ``A_eq, b_eq, A_ub, b_ub`` (float arrays), ``idx`` (indices
        of the contact feet, i.e. the order of the blocks in x) and ``nq``.
    """
    p = np.asarray(feet, dtype=float).reshape(4, 3)
    C = np.asarray(contacts, dtype=bool).reshape(4)
    c = np.asarray(com, dtype=float).reshape(3)
    g = np.asarray(g_b, dtype=float).reshape(3)
    J = np.asarray(jacobians, dtype=float)
    Gv = np.asarray(G, dtype=float).reshape(-1)
    nq = Gv.shape[0]
    J = J.reshape(4, 3, nq)
    tmax = np.broadcast_to(np.asarray(tau_max, dtype=float), (nq,)).astype(float)

    idx = np.flatnonzero(C)
    nc = idx.size
    nx = 3 * nc
    n_ground = -g / np.linalg.norm(g)
    N_surf = np.tile(n_ground, (4, 1)) if normals is None else np.asarray(normals, dtype=float).reshape(4, 3)
    mus = np.full(4, float(mu)) if friction is None else np.asarray(friction, dtype=float).reshape(4)

    mg = mass * g
    A_eq = np.zeros((6, nx))
    for j, i in enumerate(idx):
        A_eq[0:3, 3 * j:3 * j + 3] = np.eye(3)
        A_eq[3:6, 3 * j:3 * j + 3] = _skew(p[i])
    b_eq = np.concatenate([-mg, -np.cross(c, mg)])

    # friction + unilateral rows, about each contact's surface normal
    # (the faces imply n . lambda >= 0; `unilateral=False` drops that row, as the C++ oracle does)
    r = cone_edges + (1 if unilateral else 0)
    A_fr = np.zeros((r * nc, nx))
    for j, i in enumerate(idx):
        F = surface_faces(N_surf[i], mus[i], cone_edges, None if tangent_axes is None else np.asarray(tangent_axes)[i])
        cone = np.vstack([F, N_surf[i][None, :]]) if unilateral else F  # (k+1, 3) or (k, 3)
        A_fr[r * j:r * (j + 1), 3 * j:3 * j + 3] = -cone
    b_fr = np.zeros(r * nc)

    # torque rows: J^T x = sum_i J_i^T lambda_i, shape (nq, nx)
    Jt = np.zeros((nq, nx))
    for j, i in enumerate(idx):
        Jt[:, 3 * j:3 * j + 3] = J[i].T
    limited = np.isfinite(tmax)  # an infinite limit is no limit: no rows
    A_ub = np.vstack([A_fr, -Jt[limited], Jt[limited]])
    b_ub = np.concatenate([b_fr, (tmax - Gv)[limited], (tmax + Gv)[limited]])
    return dict(A_eq=A_eq, b_eq=b_eq, A_ub=A_ub, b_ub=b_ub, idx=idx, nq=nq)


def _linprog(c: FloatArray, **kw: Any):
    """linprog with HiGHS; retries the simplex and IPM variants on failure."""
    res = None
    for method in ("highs", "highs-ds", "highs-ipm"):
        res = linprog(c, method=method, **kw)
        if res.status in (STATUS_OPTIMAL, STATUS_INFEASIBLE):
            return res
    return res


def _phase1(lp: dict[str, Any]) -> tuple[float, FloatArray]:
    """Minimum total inequality violation and a minimiser.

    Solves  min sum s  s.t.  A_ub x - s <= b_ub,  A_eq x = b_eq,  s >= 0.
    If the equalities alone cannot be met, slack pairs are added to them too:
    A_eq x - u + v = b_eq, u, v >= 0, minimising sum s + sum (u + v).

    Returns:
        ``(violation, x)``: violation (float, mixed N / N m units, as the LP
        rows) and x (3|C|,) the minimising stacked forces [N].
    """
    A_eq, b_eq, A_ub, b_ub = lp["A_eq"], lp["b_eq"], lp["A_ub"], lp["b_ub"]
    nx, mu_, me = A_ub.shape[1], A_ub.shape[0], A_eq.shape[0]
    if nx == 0:  # no contact: nothing to choose, evaluate the constants
        viol = float(np.sum(np.maximum(0.0, -b_ub)) + np.sum(np.abs(b_eq)))
        return viol, np.zeros(0)

    free = [(None, None)] * nx
    # 1) exact equalities, slack on the inequalities
    c = np.concatenate([np.zeros(nx), np.ones(mu_)])
    res = _linprog(
        c,
        A_ub=np.hstack([A_ub, -np.eye(mu_)]),
        b_ub=b_ub,
        A_eq=np.hstack([A_eq, np.zeros((me, mu_))]),
        b_eq=b_eq,
        bounds=free + [(0, None)] * mu_,
    )
    if res.status == STATUS_OPTIMAL:
        return max(0.0, float(res.fun)), res.x[:nx]
    # 2) equalities cannot be met exactly: slack them as well
    c = np.concatenate([np.zeros(nx), np.ones(mu_ + 2 * me)])
    res = _linprog(
        c,
        A_ub=np.hstack([A_ub, -np.eye(mu_), np.zeros((mu_, 2 * me))]),
        b_ub=b_ub,
        A_eq=np.hstack([A_eq, np.zeros((me, mu_)), -np.eye(me), np.eye(me)]),
        b_eq=b_eq,
        bounds=free + [(0, None)] * (mu_ + 2 * me),
    )
    if res.status != STATUS_OPTIMAL:
        raise RuntimeError(f"phase-1 LP failed: status {res.status}: {res.message}")
    return max(0.0, float(res.fun)), res.x[:nx]


def phase1_violation(
    feet: ArrayLike,
    contacts: ArrayLike,
    com: ArrayLike,
    mass: float,
    g_b: ArrayLike,
    jacobians: ArrayLike,
    G: ArrayLike,
    mu: float = 0.5,
    tau_max: float | ArrayLike = 40.0,
    cone_edges: int = 4,
    unilateral: bool = True,
) -> float:
    """Minimum total violation of the inequality rows of the stability LP.

    Sum over all inequality rows (unit-normal friction/unilateral rows in N,
    torque rows in N m) of the slack needed, minimised over the forces while
    keeping force/moment balance exact (or, if that is impossible, adding the
    equality residuals to the sum).  0 for a stable state.  Arguments as in
    :func:`feasibility_lp`.
    """
    lp = build_lp(feet, contacts, com, mass, g_b, jacobians, G, mu, tau_max, cone_edges, unilateral)
    return _phase1(lp)[0]


def feasibility_lp(
    feet: ArrayLike,
    contacts: ArrayLike,
    com: ArrayLike,
    mass: float,
    g_b: ArrayLike,
    jacobians: ArrayLike,
    G: ArrayLike,
    mu: float = 0.5,
    tau_max: float | ArrayLike = 40.0,
    cone_edges: int = 4,
    normals: ArrayLike | None = None,
    friction: ArrayLike | None = None,
    tangent_axes: ArrayLike | None = None,
) -> dict[str, Any]:
    """Decide static stability with a HiGHS feasibility LP.

    Args:
        feet: (4, 3) foot positions [m], base frame, rows LF, LH, RF, RH.
        contacts: (4,) bool contact mask.
        com: (3,) centre of mass [m], base frame.
        mass: total mass [kg].
        g_b: (3,) gravity [m/s^2], base frame.
        jacobians: (4, 3, nq) foot Jacobians [m/rad].
        G: (nq,) gravity torques [N m].
        mu: friction coefficient.
        tau_max: scalar or (nq,) torque limits [N m].
        cone_edges: number of friction-pyramid edges k.
        normals: (4, 3) unit surface normals per contact, base frame (default -g_b/|g_b|).
        friction: (4,) friction coefficient per contact (default mu).
        tangent_axes: (4, 3) the axis each contact's t1 is projected from (default base x).

    Returns:
        dict with

        * ``stable`` (bool);
        * ``status`` (int): status of the zero-objective HiGHS LP (0 optimal,
          2 infeasible, others e.g. 4 numerical difficulties; -1 when there is
          no contact and hence no LP);
        * ``forces`` (4, 3) [N]: a feasible set of forces when stable,
          otherwise the phase-1 minimiser (least-violating forces); zero rows
          for feet not in contact;
        * ``violation`` (float): phase-1 minimum total violation (0.0 when the
          LP was feasible);
        * ``decided_by`` (str): ``"lp"`` or ``"phase1"``.
    """
    lp = build_lp(feet, contacts, com, mass, g_b, jacobians, G, mu, tau_max, cone_edges, normals=normals,
                  friction=friction, tangent_axes=tangent_axes)
    idx = lp["idx"]
    nx = 3 * idx.size
    forces = np.zeros((4, 3))

    status = -1
    x = None
    if nx > 0:
        res = linprog(
            np.zeros(nx),
            A_ub=lp["A_ub"], b_ub=lp["b_ub"], A_eq=lp["A_eq"], b_eq=lp["b_eq"],
            bounds=[(None, None)] * nx, method="highs",
        )
        status = int(res.status)
        if status == STATUS_OPTIMAL:
            forces[idx] = res.x.reshape(-1, 3)
            return dict(stable=True, status=status, forces=forces, violation=0.0,
                        decided_by="lp")

    violation, x = _phase1(lp)
    if x.size:
        forces[idx] = x.reshape(-1, 3)
    if status == STATUS_INFEASIBLE:
        stable, decided_by = False, "lp"
    else:  # no LP (no contact) or HiGHS could not decide
        stable, decided_by = violation <= PHASE1_TOL, "phase1"
    return dict(stable=bool(stable), status=status, forces=forces,
                violation=float(violation), decided_by=decided_by)


# --------------------------------------------------------------------------
# Support polygon
# --------------------------------------------------------------------------
def project_point(x: ArrayLike, g_b: ArrayLike) -> FloatArray:
    """Project a point along g_b onto the ground plane, in 2D coordinates.

    Args:
        x: (3,) point [m], base frame.
        g_b: (3,) gravity [m/s^2], base frame.

    Returns:
        (2,) coordinates (x . t1, x . t2) [m] with t1, t2 from
        :func:`ground_frame` (projection along g removes the n component).
    """
    _, t1, t2 = ground_frame(g_b)
    x = np.asarray(x, dtype=float).reshape(3)
    return np.array([x @ t1, x @ t2])


def _convex_hull_ccw(P: FloatArray) -> FloatArray:
    """Andrew's monotone chain: (V, 2) hull vertices, counter-clockwise,
    collinear points dropped."""
    pts = sorted(map(tuple, P))
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list = []
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1], dtype=float).reshape(-1, 2)


def support_polygon(feet: ArrayLike, contacts: ArrayLike, g_b: ArrayLike) -> FloatArray:
    """Support polygon: contact feet projected along g_b, 2D (t1, t2) coords.

    Args:
        feet: (4, 3) foot positions [m], base frame.
        contacts: (4,) bool contact mask.
        g_b: (3,) gravity, base frame.

    Returns:
        (V, 2) [m]: for 3 or 4 contacts the convex-hull vertices in
        counter-clockwise order (about n); for 1 or 2 contacts the projected
        point(s) in contact order; (0, 2) for no contact.
    """
    p = np.asarray(feet, dtype=float).reshape(4, 3)
    C = np.asarray(contacts, dtype=bool).reshape(4)
    P = np.array([project_point(p[i], g_b) for i in np.flatnonzero(C)]).reshape(-1, 2)
    if P.shape[0] <= 2:
        return P
    return _convex_hull_ccw(P)


def polygon_area_centroid(V: ArrayLike) -> tuple[float, FloatArray]:
    """Signed area [m^2] (positive for CCW) and area centroid (2,) [m].

    For fewer than 3 vertices (or zero area) the area is 0 and the centroid
    is the vertex mean.
    """
    V = np.asarray(V, dtype=float).reshape(-1, 2)
    if V.shape[0] < 3:
        return 0.0, V.mean(axis=0)
    x, y = V[:, 0], V[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = 0.5 * cr.sum()
    if abs(area) < 1e-300:
        return 0.0, V.mean(axis=0)
    cx = ((x + xn) * cr).sum() / (6.0 * area)
    cy = ((y + yn) * cr).sum() / (6.0 * area)
    return float(area), np.array([cx, cy])


def shrink_polygon(V: ArrayLike, fraction: float) -> FloatArray:
    """Scale a polygon about its area centroid to (1 - fraction) of its area.

    Args:
        V: (V, 2) polygon vertices [m].
        fraction: area fraction to remove, in [0, 1].

    Returns:
        (V, 2) vertices scaled by sqrt(1 - fraction) about the area centroid
        (vertex mean for degenerate polygons).
    """
    V = np.asarray(V, dtype=float).reshape(-1, 2)
    if not 0.0 <= fraction <= 1.0:
        raise ValueError("fraction must be in [0, 1]")
    if V.shape[0] == 0:
        return V.copy()
    _, ctr = polygon_area_centroid(V)
    return ctr + np.sqrt(1.0 - fraction) * (V - ctr)


def _point_segment_distance(pt: FloatArray, a: FloatArray, b: FloatArray) -> float:
    ab = b - a
    L2 = ab @ ab
    s = 0.0 if L2 == 0.0 else float(np.clip((pt - a) @ ab / L2, 0.0, 1.0))
    return float(np.linalg.norm(pt - (a + s * ab)))


def point_in_polygon(V: ArrayLike, pt: ArrayLike) -> float:
    """Signed distance from a point to a convex CCW polygon [m].

    Positive inside (distance to the nearest edge), negative outside (minus
    the distance to the polygon), 0 on the boundary.  For 1 or 2 vertices
    (no interior) the result is minus the distance to the point/segment;
    -inf for an empty polygon.

    Args:
        V: (V, 2) convex polygon vertices, counter-clockwise.
        pt: (2,) query point.
    """
    V = np.asarray(V, dtype=float).reshape(-1, 2)
    q = np.asarray(pt, dtype=float).reshape(2)
    nv = V.shape[0]
    if nv == 0:
        return -np.inf
    if nv == 1:
        return -float(np.linalg.norm(q - V[0]))
    if nv == 2:
        return -_point_segment_distance(q, V[0], V[1])
    # signed distance to each edge's supporting line, positive on the left
    d_line = np.empty(nv)
    for j in range(nv):
        a, b = V[j], V[(j + 1) % nv]
        e = b - a
        d_line[j] = (e[0] * (q[1] - a[1]) - e[1] * (q[0] - a[0])) / np.linalg.norm(e)
    if np.all(d_line >= 0.0):
        return float(d_line.min())  # convex: nearest edge = nearest line
    return -min(_point_segment_distance(q, V[j], V[(j + 1) % nv]) for j in range(nv))


def com_in_support_polygon(
    feet: ArrayLike, contacts: ArrayLike, com: ArrayLike, g_b: ArrayLike, shrink: float = 0.0
) -> bool:
    """Whether the CoM, projected along g_b, is strictly inside the support
    polygon shrunk by the area fraction ``shrink`` (see :func:`shrink_polygon`).

    Always False for fewer than 3 contacts (no interior).

    Args:
        feet: (4, 3) foot positions [m], base frame.
        contacts: (4,) bool contact mask.
        com: (3,) centre of mass [m], base frame.
        g_b: (3,) gravity, base frame.
        shrink: area fraction removed from the polygon, in [0, 1].
    """
    V = shrink_polygon(support_polygon(feet, contacts, g_b), shrink)
    return point_in_polygon(V, project_point(com, g_b)) > 0.0


# --------------------------------------------------------------------------
# Depth and minimum-norm forces (same definitions as the C++ oracle)
# --------------------------------------------------------------------------
def _balance_nullspace(lp: dict[str, Any]) -> tuple[FloatArray, FloatArray, float]:
    """x = x0 + N y parametrises the balance equations: x0 least-norm (least-squares), N orthonormal."""
    from scipy.linalg import lstsq, null_space

    x0 = lstsq(lp["A_eq"], lp["b_eq"])[0]
    N = null_space(lp["A_eq"], rcond=1e-10)
    return x0, N, float(np.linalg.norm(lp["A_eq"] @ x0 - lp["b_eq"]))


def depth_lp(*args: Any, cap: float = 1e4, **kwargs: Any) -> float:
    """Largest uniform tightening t of every inequality row (rows scaled to unit norm in force space) that
    still admits balanced forces [N]; negative = the smallest uniform violation. Solved with HiGHS over
    (lambda, t) directly (no nullspace), so it shares nothing with the C++ elimination. -inf when balance
    itself is impossible. Arguments as :func:`feasibility_lp`."""
    lp = build_lp(*args, **kwargs)
    A_ub, b_ub, A_eq, b_eq = lp["A_ub"], lp["b_ub"], lp["A_eq"], lp["b_eq"]
    nx = A_ub.shape[1]
    norms = np.linalg.norm(A_ub, axis=1)
    keep = norms > 0  # constant rows (joints carrying no force) are not part of the depth
    A, b, s = A_ub[keep], b_ub[keep], norms[keep]
    c = np.zeros(nx + 1)
    c[-1] = -1.0  # maximise t
    res = _linprog(c, A_ub=np.hstack([A / s[:, None], np.ones((len(s), 1))]), b_ub=b / s,
                   A_eq=np.hstack([A_eq, np.zeros((6, 1))]), b_eq=b_eq,
                   bounds=[(None, None)] * nx + [(None, cap)])
    if res.status == STATUS_INFEASIBLE:
        return -np.inf
    if res.status != STATUS_OPTIMAL:
        raise RuntimeError(f"depth LP failed: {res.message}")
    return float(res.x[-1])


def min_norm_forces(*args: Any, **kwargs: Any) -> FloatArray | None:
    """lambda* = argmin sum |lambda_i|^2 over the feasible set, (4, 3) [N], or None if infeasible.

    Least-distance problem min |y| s.t. G y >= h in the balance nullspace, solved by Lawson-Hanson NNLS
    (scipy.optimize.nnls): an independent QP method from the C++ dual active-set solver."""
    from scipy.optimize import nnls

    lp = build_lp(*args, **kwargs)
    x0, N, residual = _balance_nullspace(lp)
    if residual > 1e-9 * max(1.0, np.linalg.norm(lp["b_eq"])):
        return None
    # A (x0 + N y) <= b  <=>  (-A N) y >= A x0 - b
    G = -lp["A_ub"] @ N
    h = lp["A_ub"] @ x0 - lp["b_ub"]
    if N.shape[1] == 0:
        y = np.zeros(0)
        if np.any(h > 1e-9):
            return None
    else:
        E = np.vstack([G.T, h[None, :]])
        f = np.zeros(E.shape[0])
        f[-1] = 1.0
        u, _ = nnls(E, f, maxiter=50 * E.shape[1])
        r = E @ u - f
        if np.linalg.norm(r) < 1e-12:
            return None
        y = -r[:-1] / r[-1]
    forces = np.zeros((4, 3))
    forces[lp["idx"]] = (x0 + N @ y).reshape(-1, 3)
    return forces
