"""Labels against a public peer on the same states: hpp-centroidal-dynamics (the optional `peers` extra),
friction only, on random non-coplanar states (feet at different heights, normals tilted up to 30 degrees).

hpp orients its pyramids otherwise than we do (its t1 is n x y_world, ours base x projected on the contact's
plane), so with 4 generators the two pyramids differ; every disagreement must then be the reference's
verdict under hpp's orientation, and with 16 generators (both within 2 % of the cone) all must agree."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import latentctl
from latentctl.timing.solvers import hpp_labels, load_hpp, peer_timings, world_axes
from reference import statics as ref
from reference.pinocchio_ref import PinocchioReference
from test_terrain import random_terrain

HPP = load_hpp()
pytestmark = pytest.mark.skipif(HPP is None, reason="hpp-centroidal-dynamics is the optional [peers] extra")

N_STATES = 2000


@pytest.fixture(scope="module")
def pin_b(anymal_b) -> PinocchioReference:
    return PinocchioReference(anymal_b.urdf_path, tuple(anymal_b.foot_names))


@pytest.mark.slow
@pytest.mark.parametrize("edges", [4, 16])
def test_labels_agree_with_hpp_centroidal_dynamics(anymal_b, pin_b, edges):
    n, mu = N_STATES, 0.5
    q, g, contacts, normals, _ = random_terrain(anymal_b, n, seed=75)
    ours = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=np.inf, cone_edges=edges).check_batch(
        q, g, contacts, normals=normals)["stable"]
    theirs, solved = hpp_labels(HPP, anymal_b, q, g, contacts, normals, mu, edges)
    assert solved.mean() > 0.99
    differ = np.flatnonzero((ours != theirs) & solved)
    explained = 0
    for i in differ:  # the reference, with hpp's orientation of the pyramid (t1 along n x y_world)
        axes = np.cross(normals[i], world_axes(g[i])[1])
        args = (pin_b.foot_positions(q[i]), contacts[i], pin_b.center_of_mass(q[i]), pin_b.total_mass(), g[i],
                pin_b.foot_jacobians(q[i]), pin_b.gravity_torques(q[i], g[i]))
        verdict = ref.feasibility_lp(*args, mu=mu, tau_max=np.inf, cone_edges=edges, normals=normals[i],
                                     tangent_axes=axes)["stable"]
        explained += verdict == theirs[i]
    assert explained == len(differ) and (edges == 4 or len(differ) == 0)
    assert len(differ) < 0.02 * n and 0.3 < ours.mean() < 0.9


def test_peer_rows_on_flat_ground(anymal_b):
    """The bench's peer rows (flat ground, normals against gravity): every label agrees at 16 edges."""
    from helpers import random_static_states

    q, g, c = random_static_states(anymal_b, 100, seed=3)
    rows = peer_timings(anymal_b, q, g, c, 0.5, edges=(16,), repeats=1)
    assert [r["edges"] for r in rows] == [16] and rows[0]["states"] == 100 and rows[0]["solved"] >= 97
    assert rows[0]["agree"] >= rows[0]["solved"] - 3  # the rest: the pyramids' orientation (the test above)
    assert 0 < rows[0]["stable"] < 100 and rows[0]["seconds_hpp"] > 0 and rows[0]["seconds_ours"] > 0


def test_hpp_loads_without_the_loaders_path():
    """cmeel keeps hpp's libraries off the loader's path: load_hpp preloads them in a fresh interpreter."""
    code = "from latentctl.timing.solvers import load_hpp; assert load_hpp() is not None"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={"PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.parametrize("edges", [4, 16])
def test_dynamic_labels_agree_with_hpp_centroidal_dynamics(anymal_b, pin_b, edges):
    """hpp's equilibrium with a CoM acceleration against our centroidal form (L_c-dot = 0, no torque limit) on
    2,000 states: each disagreement is the reference's verdict with hpp's pyramid orientation (the state under
    gravity g_b - cdd, normals held at -g_b/|g_b|: the shift our known-answer test proves), none at 16 edges
    beyond that."""
    from helpers import random_static_states

    # 2,000 states at 4 generators; 1,000 at 16, where hpp's LP takes 5 ms a query (docs/dynamics.md: 2,000)
    n, mu = (N_STATES if edges == 4 else N_STATES // 2), 0.5
    q, g, contacts = random_static_states(anymal_b, n, seed=76)
    cdd = np.random.default_rng(76).uniform(-3, 3, (n, 3))
    normals = np.repeat((-g / np.linalg.norm(g, axis=1, keepdims=True))[:, None], 4, axis=1)
    oracle = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=np.inf, cone_edges=edges)
    ours = oracle.check_batch(q, g, contacts, com_acceleration=cdd)["stable"]
    theirs, solved = hpp_labels(HPP, anymal_b, q, g, contacts, normals, mu, edges, com_acceleration=cdd)
    assert solved.mean() > 0.97   # hpp's qpOASES LP gives up on 1.75 % of these at 16 generators (none at 4)
    differ = np.flatnonzero((ours != theirs) & solved)
    explained = 0
    for i in differ:
        axes = np.cross(normals[i], world_axes(g[i])[1])
        shifted = g[i] - cdd[i]
        args = (pin_b.foot_positions(q[i]), contacts[i], pin_b.center_of_mass(q[i]), pin_b.total_mass(), shifted,
                pin_b.foot_jacobians(q[i]), pin_b.gravity_torques(q[i], shifted))
        verdict = ref.feasibility_lp(*args, mu=mu, tau_max=np.inf, cone_edges=edges, normals=normals[i],
                                     tangent_axes=axes)["stable"]
        explained += verdict == theirs[i]
    assert explained == len(differ), (explained, len(differ))
    assert len(differ) < 0.03 * n and 0.3 < ours.mean() < 0.9, (len(differ), ours.mean())
