"""Self-test of the NumPy/SciPy statics reference against closed-form answers (collected by pytest; also
runnable alone: .venv/bin/python tests/reference/test_statics_reference.py)."""

from __future__ import annotations

import collections
import os
import sys
import time

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # tests/, as conftest.py does
from reference import statics as st  # noqa: E402

RNG = np.random.default_rng(12345)
NQ = 12
FEET = np.array([[0.37, 0.2, -0.48],    # LF
                 [-0.37, 0.2, -0.48],   # LH
                 [0.37, -0.2, -0.48],   # RF
                 [-0.37, -0.2, -0.48]])  # RH
MASS = 30.0
G_FLAT = np.array([0.0, 0.0, -9.81])
J0 = np.zeros((4, 3, NQ))
G0 = np.zeros(NQ)
STATUSES: collections.Counter = collections.Counter()


def check(cond: bool, msg: str) -> None:
    assert cond, msg


def tilted_gravity(roll: float, pitch: float) -> np.ndarray:
    """Gravity in the base frame for a base rotated by R = Rx(roll) Ry(pitch)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return (Rx @ Ry).T @ G_FLAT


def lp(contacts, com, g_b=G_FLAT, J=J0, G=G0, **kw):
    r = st.feasibility_lp(FEET, contacts, com, MASS, g_b, J, G, **kw)
    STATUSES[r["status"]] += 1
    return r


def test_faces() -> None:
    # (a) k = 4 face form == |lambda.t_i| <= mu/sqrt2 lambda_n, lambda_n >= 0
    for trial in range(20):
        g = tilted_gravity(*RNG.uniform(-0.3, 0.3, 2)) if trial else G_FLAT
        mu = RNG.uniform(0.1, 1.5)
        n, t1, t2, F = st.pyramid_faces(g, mu, 4)
        check(np.allclose([n @ n, t1 @ t1, t2 @ t2], 1) and abs(n @ t1) < 1e-12
              and np.allclose(np.cross(n, t1), t2), "orthonormal frame")
        check(np.allclose(n, -g / 9.81), "n = -g/|g|")
        check(abs(t1 @ np.cross([1.0, 0, 0], n)) < 1e-12, "t1 in span(x, n)")
        check(np.allclose(np.linalg.norm(F, axis=1), 1), "unit face normals")
        lam = RNG.normal(size=(2000, 3)) * [1, 1, 1]
        lam += RNG.uniform(-0.5, 2.0, size=(2000, 1)) * n
        s = mu / np.sqrt(2)
        ln, l1, l2 = lam @ n, lam @ t1, lam @ t2
        box = (np.abs(l1) <= s * ln) & (np.abs(l2) <= s * ln) & (ln >= 0)
        faces = np.all(lam @ F.T >= 0, axis=1) & (ln >= 0)
        margin = np.minimum(np.abs(np.abs(l1) - s * ln), np.abs(np.abs(l2) - s * ln))
        ok = margin > 1e-9
        check(np.array_equal(box[ok], faces[ok]), "k=4 face form == box form")
        check(box.any() and (~box).any(), "both classes sampled")
    # general k: edges on the cone, each face contains its two edges, n inside
    for k in (3, 4, 6, 8, 16):
        g = tilted_gravity(0.05, -0.08)
        mu = 0.7
        n, t1, t2, F = st.pyramid_faces(g, mu, k)
        E = st.pyramid_edges(g, mu, k)
        tang = E - (E @ n)[:, None] * n
        check(np.allclose(np.linalg.norm(tang, axis=1), mu * (E @ n)), f"k={k} inscribed")
        M = F @ E.T  # (face, edge)
        for j in range(k):
            check(abs(M[j, j]) < 1e-12 and abs(M[j, (j + 1) % k]) < 1e-12, f"k={k} face {j}")
        check(np.all(M > -1e-12), f"k={k} edges inside all faces")
        check(np.all(F @ n > 0), f"k={k} n strictly inside")
    print("(a) friction pyramid faces: OK")


def residuals(r, contacts, com, g_b) -> float:
    f = r["forces"]
    mg = MASS * g_b
    fb = f[contacts].sum(0) + mg
    mb = np.cross(FEET[contacts], f[contacts]).sum(0) + np.cross(com, mg)
    return float(np.abs(np.concatenate([fb, mb])).max())


def test_box_robot() -> None:
    all4 = np.ones(4, bool)
    r = lp(all4, np.zeros(3))
    check(r["stable"] and r["violation"] == 0.0, "box robot, com at origin: stable")
    check(residuals(r, all4, np.zeros(3), G_FLAT) < 1e-6, "balance residual of returned forces")
    n, _, _, F = st.pyramid_faces(G_FLAT, 0.5, 4)
    check(np.all(r["forces"] @ F.T >= -1e-7), "returned forces inside pyramid")
    r = lp(all4, np.array([0.6, 0, 0]))
    check(not r["stable"] and r["violation"] > 1.0, "box robot, com x=0.6: unstable")
    check(abs(st.phase1_violation(FEET, all4, [0.6, 0, 0], MASS, G_FLAT, J0, G0)
              - r["violation"]) < 1e-9, "phase1_violation matches")
    check(st.phase1_violation(FEET, all4, np.zeros(3), MASS, G_FLAT, J0, G0) <= 1e-9,
          "phase-1 of a stable state is 0")
    # no contact, single contact
    check(not lp(np.zeros(4, bool), np.zeros(3))["stable"], "no contact: unstable")
    check(not lp(np.array([1, 0, 0, 0], bool), np.zeros(3))["stable"], "1 contact: unstable")

    # torque limits: J_i = I on joints 3i..3i+2 -> tau = -lambda_i; each foot ~73.6 N normal
    J = np.zeros((4, 3, NQ))
    for i in range(4):
        J[i, :, 3 * i:3 * i + 3] = np.eye(3)
    check(not lp(all4, np.zeros(3), J=J, tau_max=50.0)["stable"], "tau limit 50 binds")
    check(lp(all4, np.zeros(3), J=J, tau_max=80.0)["stable"], "tau limit 80 ok")
    tm = np.full(NQ, 80.0)
    tm[5] = 60.0  # LH z joint
    check(not lp(all4, np.zeros(3), J=J, tau_max=tm)["stable"], "vector tau_max binds")
    # non-contact leg: tau = G there, constant
    G = np.zeros(NQ)
    G[3] = 45.0  # LH leg, off the ground
    tri = np.array([1, 0, 1, 1], bool)
    com3 = np.array([0.12, -0.05, 0.0])
    check(lp(tri, com3, J=J, G=G, tau_max=200.0)["stable"], "swing-leg G below limit")
    check(not lp(tri, com3, J=J, G=G, tau_max=np.where(np.arange(NQ) == 3, 40.0, 200.0))["stable"],
          "swing-leg G above limit: unstable")
    # shrink_polygon: area scale and centroid preserved
    V = st.support_polygon(FEET, all4, G_FLAT)
    a0, c0 = st.polygon_area_centroid(V)
    a1, c1 = st.polygon_area_centroid(st.shrink_polygon(V, 0.3))
    check(abs(a0 - 0.74 * 0.4) < 1e-12 and abs(a1 - 0.7 * a0) < 1e-12 and np.allclose(c0, c1),
          "shrink_polygon area/centroid")
    check(abs(st.point_in_polygon(V, [0.0, 0.0]) - 0.2) < 1e-12, "signed distance inside")
    check(abs(st.point_in_polygon(V, [0.57, 0.4]) + np.hypot(0.2, 0.2)) < 1e-12,
          "signed distance outside (corner)")
    check(st.com_in_support_polygon(FEET, all4, [0.3, 0, 0], G_FLAT)
          and not st.com_in_support_polygon(FEET, all4, [0.3, 0, 0], G_FLAT, shrink=0.5),
          "shrink in com_in_support_polygon")
    # phase-1 decision (used when HiGHS returns e.g. status 4) agrees with the LP
    worst_stable = 0.0
    for _ in range(60):
        contacts = RNG.random(4) < 0.8
        g = tilted_gravity(*RNG.uniform(-0.1, 0.1, 2))
        com = RNG.uniform([-0.5, -0.3, -0.2], [0.5, 0.3, 0.2])
        d = st.point_in_polygon(st.support_polygon(FEET, contacts, g), st.project_point(com, g))
        if abs(d) < 1e-3:
            continue
        r = lp(contacts, com, g_b=g, J=J, tau_max=60.0)
        v = st.phase1_violation(FEET, contacts, com, MASS, g, J, G0, tau_max=60.0)
        check(r["stable"] == (v <= st.PHASE1_TOL), f"phase-1 label == LP label (v={v}, r={r})")
        check(abs(v - r["violation"]) <= 1e-9 * max(1.0, v), "violation reported")
        if r["stable"]:
            worst_stable = max(worst_stable, v)
    print(f"    phase-1 vs LP on random cases agree; largest phase-1 value "
          f"of a stable case: {worst_stable:.3g}")
    print("(b) box robot fixed cases: OK")


@pytest.mark.slow
def test_random(n_points: int = 120) -> None:
    """(b) random CoM, LP label vs CoM projection in the support polygon.

    With n = -g/|g| and the inscribed pyramid (|lambda_t| <= mu lambda_n), the
    horizontal moment balance gives, for any feasible forces,
        |CoP_normal - proj(c)| <= mu * Delta,
    where CoP_normal (inside the polygon) is the centre of the normal forces
    and Delta = half the spread of the contact feet's heights along n (the
    tangential forces sum to zero, so only their height differences create a
    moment).  Hence, with huge torque limits:
        proj(c) strictly inside the polygon            => stable (any mu);
        dist(proj(c), polygon) > mu * Delta            => unstable.
    Flat base (Delta = 0): exact equivalence, even for mu = 100.  Tilted base
    (Delta up to ~0.045 m here): with mu = 100 feet at different heights can
    "squeeze" with large opposite tangential forces and hold a CoM far
    outside the polygon, so only the first implication is checked there.
    """
    for tilted in (False, True):
        for n_contacts in (4, 3):
            t0 = time.perf_counter()
            stats = {mu: collections.Counter() for mu in (100.0, 0.5, 1e-3)}
            for _ in range(n_points):
                contacts = np.ones(4, bool)
                if n_contacts == 3:
                    contacts[RNG.integers(4)] = False
                g = tilted_gravity(*RNG.uniform(-0.1, 0.1, 2)) if tilted else G_FLAT
                com = RNG.uniform([-0.6, -0.4, -0.2], [0.6, 0.4, 0.2])
                V = st.support_polygon(FEET, contacts, g)
                d = st.point_in_polygon(V, st.project_point(com, g))
                ref = st.com_in_support_polygon(FEET, contacts, com, g)
                check(ref == (d > 0), "com_in_support_polygon == signed distance > 0")
                h = FEET[contacts] @ (-g / np.linalg.norm(g))
                delta = 0.5 * (h.max() - h.min())
                for mu, cnt in stats.items():
                    if abs(d) <= 1e-6:
                        cnt["skipped (|d|<=1e-6)"] += 1
                        continue
                    r = lp(contacts, com, g_b=g, mu=mu, tau_max=1e9)
                    if r["stable"]:
                        _, _, _, F = st.pyramid_faces(g, mu, 4)
                        check(residuals(r, contacts, com, g) < 1e-6, "balance residual")
                        check(np.all(r["forces"][contacts] @ F.T >= -1e-6), "forces in pyramid")
                    if ref:
                        check(r["stable"], f"inside polygon but LP unstable: mu={mu} com={com} d={d}")
                        cnt["inside, stable"] += 1
                    elif -d > mu * delta + 1e-6:
                        check(not r["stable"],
                              f"outside by {-d:.3g} > mu*Delta={mu * delta:.3g} but LP stable: "
                              f"mu={mu} com={com} g={g}")
                        cnt["outside, unstable"] += 1
                    else:
                        cnt["band, stable" if r["stable"] else "band, unstable"] += 1
            print(f"    tilted={tilted!s:5} contacts={n_contacts} "
                  f"({time.perf_counter() - t0:.1f} s)")
            for mu, cnt in stats.items():
                print(f"        mu={mu:<6g} {dict(sorted(cnt.items()))}")
            if not tilted:
                check(all(c["band, stable"] + c["band, unstable"] == 0 for c in stats.values()),
                      "flat base: exact equivalence")
    print("(b) random CoM vs support polygon: OK")


if __name__ == "__main__":
    test_faces()
    test_box_robot()
    test_random()
    print("HiGHS statuses of the main LP:", dict(STATUSES))
    print("ALL OK")
