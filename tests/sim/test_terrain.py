"""Per-contact surface normals and friction (slopes, steps, walls): known answers, today's results under the
default surfaces, the independent HiGHS reference on non-coplanar states, and the exact cone against the
pyramid."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl
from helpers import random_static_states
from reference import statics as ref
from reference.pinocchio_ref import PinocchioReference

G0 = np.array([0.0, 0.0, -9.81])
ALL = np.ones(4, dtype=bool)
UP = np.tile([0.0, 0.0, 1.0], (4, 1))


def _slope_gravity(theta: float, downhill: np.ndarray) -> np.ndarray:
    """Gravity in the frame of a base standing on a plane inclined by theta [rad], downhill along `downhill`."""
    return 9.81 * (np.sin(theta) * downhill / np.linalg.norm(downhill) + np.array([0.0, 0.0, -np.cos(theta)]))


def random_terrain(robot: latentctl.Robot, n: int, seed: int, max_tilt: float = np.radians(30)):
    """n non-coplanar states: joint angles spread +-0.35 rad (feet at different heights), each contact's normal
    tilted from the ground normal by up to max_tilt in a random direction, and friction in [0.3, 1]."""
    rng = np.random.default_rng(seed)
    q, g, contacts = random_static_states(robot, n, seed=seed, spread=0.35, max_tilt=0.3)
    up = -g / np.linalg.norm(g, axis=1, keepdims=True)
    axis = np.cross(up[:, None, :], rng.standard_normal((n, 4, 3)))
    axis /= np.linalg.norm(axis, axis=2, keepdims=True)
    tilt = rng.uniform(0, max_tilt, (n, 4, 1))
    normals = np.cos(tilt) * up[:, None, :] + np.sin(tilt) * np.cross(axis, up[:, None, :])
    return q, g, contacts, normals, rng.uniform(0.3, 1.0, (n, 4))


def test_default_surfaces_give_todays_results(robot):
    q, g, contacts = random_static_states(robot, 1000, seed=71)
    oracle = latentctl.StabilityOracle(robot)
    today = oracle.check_batch(q, g, contacts, margin=True)
    up = -g / np.linalg.norm(g, axis=1, keepdims=True)
    given = oracle.check_batch(q, g, contacts, margin=True, normals=np.repeat(up[:, None, :], 4, axis=1),
                               friction=np.full((1000, 4), 0.5))
    np.testing.assert_array_equal(given["stable"], today["stable"])
    for key in ("depth", "margin", "forces", "torques"):
        np.testing.assert_allclose(given[key], today[key], atol=1e-8, err_msg=key)
    ipopt = latentctl.StabilityOracle(robot, backend="ipopt")
    for i in range(0, 1000, 100):
        a = ipopt.check(q[i], g[i], contacts[i])
        b = ipopt.check(q[i], g[i], contacts[i], normals=np.tile(up[i], (4, 1)), friction=[0.5] * 4)
        assert a["stable"] == b["stable"]
        np.testing.assert_allclose(b["forces"], a["forces"], atol=1e-6)


@pytest.mark.parametrize("mu", [0.2, 0.3])
@pytest.mark.parametrize("direction, pyramid_threshold", [
    ("facet", lambda mu: mu / np.sqrt(2)),   # downhill along a face's normal (base x)
    ("edge", lambda mu: mu),                 # downhill along an edge (the diagonal)
])
def test_a_robot_on_an_incline_slides_at_the_cones_threshold(anymal_b, mu, direction, pyramid_threshold):
    """All four feet on a plane inclined by theta, nothing else holding the robot (no torque limit): the
    exact cone is stable iff tan(theta) <= mu; the 4-edge pyramid at mu/sqrt(2) along a facet's normal and
    at mu along an edge."""
    downhill = np.array([1.0, 0.0, 0.0]) if direction == "facet" else np.array([1.0, 1.0, 0.0])
    pyramid = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=np.inf)
    exact = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=np.inf, backend="ipopt")
    for oracle, threshold in ((pyramid, pyramid_threshold(mu)), (exact, mu)):
        for factor, stable in ((0.99, True), (1.01, False)):
            g = _slope_gravity(np.arctan(factor * threshold), downhill)
            assert oracle.check(anymal_b.standing, g, ALL, normals=UP)["stable"] == stable, (oracle.cone, factor)


def test_a_frictionless_foot_on_a_wall_carries_no_vertical_load(anymal_b):
    """On a 15 degree slope whose friction (0.3) cannot hold the robot alone, a wall in front of LF (normal
    -x, friction 0) makes it stable; LF then pushes only along the wall's normal."""
    normals = UP.copy()
    normals[0] = [-1.0, 0.0, 0.0]
    friction = [0.0, 0.3, 0.3, 0.3]
    feet = anymal_b.foot_positions(anymal_b.standing)
    com = np.r_[feet[1:, :2].mean(axis=0), anymal_b.center_of_mass(anymal_b.standing)[2]]  # over the other three
    g = _slope_gravity(np.radians(15), np.array([1.0, 0.0, 0.0]))
    for backend in ("lp", "ipopt"):
        oracle = latentctl.StabilityOracle(anymal_b, torque_limit=np.inf, backend=backend)
        wall = oracle.check(anymal_b.standing, g, ALL, normals=normals, friction=friction, com=com)
        assert wall["stable"], backend
        lf = wall["forces"][0]
        assert lf[0] < -10.0 and abs(lf[1]) < 1e-6 and abs(lf[2]) < 1e-6, (backend, lf)
    no_wall = latentctl.StabilityOracle(anymal_b, torque_limit=np.inf).check(
        anymal_b.standing, g, ALL, normals=UP, friction=friction, com=com)
    assert not no_wall["stable"]


def test_labels_on_non_coplanar_states_match_the_reference(anymal_b):
    n = 600
    q, g, contacts, normals, friction = random_terrain(anymal_b, n, seed=72)
    oracle = latentctl.StabilityOracle(anymal_b)
    got = oracle.check_batch(q, g, contacts, normals=normals, friction=friction)
    pin = PinocchioReference(anymal_b.urdf_path, tuple(anymal_b.foot_names))
    want_stable, want_depth = np.empty(n, dtype=bool), np.empty(n)
    for i in range(n):
        args = (pin.foot_positions(q[i]), contacts[i], pin.center_of_mass(q[i]), pin.total_mass(), g[i],
                pin.foot_jacobians(q[i]), pin.gravity_torques(q[i], g[i]))
        kw = dict(normals=normals[i], friction=friction[i])
        want_stable[i] = ref.feasibility_lp(*args, **kw)["stable"]
        want_depth[i] = ref.depth_lp(*args, unilateral=False, **kw)
    clear = np.abs(want_depth) > 1e-6
    assert clear.mean() > 0.98 and 0.2 < want_stable.mean() < 0.9
    np.testing.assert_array_equal(got["stable"][clear], want_stable[clear])
    np.testing.assert_allclose(got["depth"], want_depth, atol=1e-6)


def test_the_pyramid_is_never_more_permissive_than_the_exact_cone(anymal_b):
    q, g, contacts, normals, friction = random_terrain(anymal_b, 50, seed=73)
    pyramid = latentctl.StabilityOracle(anymal_b).check_batch(q, g, contacts, normals=normals, friction=friction)
    exact = latentctl.StabilityOracle(anymal_b, backend="ipopt").check_batch(q, g, contacts, normals=normals,
                                                                             friction=friction)
    assert pyramid["stable"].sum() > 15
    assert np.all(exact["stable"][pyramid["stable"] & (pyramid["depth"] > 1e-4)])


def test_the_feasible_region_on_a_ramp_holds_exactly_the_stable_com_points(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b, friction=0.6)
    g = _slope_gravity(np.radians(15), np.array([1.0, 0.0, 0.0]))
    q = anymal_b.standing
    region = oracle.feasible_region(q, g, ALL, normals=UP)
    flat = oracle.feasible_region(q, g, ALL)
    assert region["complete"] and len(region["vertices"]) >= 3
    # the plane normal to gravity: points on it, lifted to the CoM's height along gravity
    t1, t2, n = region["t1"], region["t2"], -g / 9.81
    com = anymal_b.center_of_mass(q)
    rng = np.random.default_rng(74)
    lo, hi = region["vertices"].min(axis=0) - 0.05, region["vertices"].max(axis=0) + 0.05
    inside = 0
    for a, b in rng.uniform(lo, hi, size=(150, 2)):
        d = latentctl.signed_distance(region["vertices"], [a, b])
        if abs(d) < 2e-3:
            continue
        point = a * t1 + b * t2 + (com @ n) * n
        assert oracle.check(q, g, ALL, com=point, normals=UP)["stable"] == (d > 0)
        inside += d > 0
    assert 20 < inside < 140
    # on the ramp, friction binds: the region differs from the one of a flat floor under the same gravity
    assert not np.allclose(np.sort(region["vertices"], axis=0)[:3], np.sort(flat["vertices"], axis=0)[:3], atol=1e-3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(normals=np.tile([0, 0, 2.0], (4, 1))), "normals: the normal of foot 0 must be a unit vector, got norm 2"),
    (dict(normals=np.zeros((4, 2))), r"normals: expected shape \(4, 3\) or \(N, 4, 3\)"),
    (dict(normals=np.full((4, 3), np.nan)), "normals: contains NaN"),
    (dict(friction=[0.5, -0.1, 0.5, 0.5]), r"friction: the coefficient of foot 1 must be 0 or in \[1e-06, 1e\+06\]"),
    (dict(friction=[0.5, 1e-9, 0.5, 0.5]), "friction: the coefficient of foot 1"),
    (dict(friction=[0.5] * 3), r"friction: expected shape \(4,\) or \(N, 4\)"),
    (dict(friction=np.full((2, 4), 0.5)), "friction: a batch of 2 needs as many states, got one"),
])
def test_bad_surfaces_are_refused_by_name(anymal_b, kwargs, match):
    oracle = latentctl.StabilityOracle(anymal_b)
    with pytest.raises(ValueError, match=match):
        oracle.check(anymal_b.standing, G0, ALL, **kwargs)
    with pytest.raises(ValueError, match=match):
        oracle.feasible_region(anymal_b.standing, G0, ALL, **kwargs)


def test_a_lifted_foot_needs_no_surface(anymal_b):
    normals = UP.copy()
    normals[3] = 0.0  # no surface under the lifted RH foot: never read
    oracle = latentctl.StabilityOracle(anymal_b)
    r = oracle.check(anymal_b.standing, G0, [1, 1, 1, 0], normals=normals, margin=True)
    want = oracle.check(anymal_b.standing, G0, [1, 1, 1, 0], normals=UP, margin=True)
    for key in ("stable", "depth", "margin", "forces"):
        np.testing.assert_array_equal(r[key], want[key])
    assert np.all(r["forces"][3] == 0)


def test_the_terrain_figure_is_drawn(anymal_b, tmp_path):
    from latentctl.analysis.terrain import terrain_cases, terrain_figure

    oracle = latentctl.StabilityOracle(anymal_b)
    for kw in terrain_cases(anymal_b).values():
        assert oracle.check(kw["q"], kw["g_b"], kw["contacts"], normals=kw.get("normals"))["stable"]
    path = terrain_figure(anymal_b, tmp_path / "regions.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- MuJoCo: standing still on a ramp and a step -------------------------------------------------------------

@pytest.mark.parametrize("terrain, oracle_stable, exact_stable, holds", [
    ("ramp:15", True, True, True),     # below the pyramid's facet threshold atan(0.5 / sqrt 2) = 19.5 degrees
    ("ramp:22", False, True, True),    # between it and atan(0.5) = 26.6: the pyramid is conservative
    ("ramp:30", False, False, False),  # beyond atan(mu): it slides
    ("step:0.1", True, True, True),
])
def test_standing_on_terrain_in_mujoco_agrees_with_the_oracle(anymal_b, terrain, oracle_stable, exact_stable, holds):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.sim.terrain import Terrain
    from latentctl.experiments.stand import stand_on_terrain

    report = stand_on_terrain(anymal_b, Terrain.parse(terrain), seconds=2.0, friction=0.5)
    o, s = report["oracle"], report["simulation"]
    assert (o["stable"], o["exact_cone_stable"]) == (oracle_stable, exact_stable)
    if holds:  # the feet stay within 2 mm for 2 s
        assert not s["fell"] and s["all_feet_in_contact"] and s["max_foot_drift_m"] < 2e-3, s
    else:
        assert s["max_foot_drift_m"] > 0.1, s


@pytest.mark.parametrize("text, match", [
    ("ramp:90", r"the angle must be in \(-60, 60\) degrees"), ("ramp:-61", "-60, 60"), ("step:1", r"the height must be in \(0, 0.3\] m"),
    ("hill:3", "expected flat, ramp:DEG or step:HEIGHT"), ("ramp:steep", "got 'ramp:steep'"),
])
def test_bad_terrain_is_refused(text, match):
    from latentctl.sim.terrain import Terrain

    with pytest.raises(ValueError, match=match):
        Terrain.parse(text)


def test_stand_is_its_own_command(tmp_path, capsys):
    """`latentctl stand` holds the standing pose on a terrain; `simulate` takes a walk and nothing else."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    import json

    from latentctl.cli import main

    assert main(["stand", "--terrain", "ramp:10", "--seconds", "0.5", "--out", str(tmp_path / "s")]) == 0
    report = json.loads((tmp_path / "s" / "stand.json").read_text())
    assert report["terrain"] == "ramp:10" and report["seconds"] == 0.5
    assert "oracle" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--terrain", "ramp:10"])
    assert e.value.code == 2


def test_a_fall_is_measured_from_the_floors_plane(anymal_b):
    """Down a ramp the base goes below the flat floor's fall height without falling: the fall test measures the
    base's distance from the inclined plane (a robot lying on the ramp does fall)."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.sim.controllers import PDController
    from latentctl.sim.mujoco_sim import Simulation
    from latentctl.sim.terrain import Terrain

    angle = np.radians(20.0)
    for drop, falls in ((0.0, False), (0.35, True)):   # standing 0.47 m above the ramp; then 0.12 m above it
        sim = Simulation(anymal_b, terrain=Terrain("ramp", -20.0))
        sim.start(anymal_b.standing, PDController(), settle=0.01)
        # 3 m down the ramp, at the same distance from it (less `drop`): its world height is below 0
        sim.data.qpos[:3] += 3.0 * np.array([np.cos(angle), 0.0, -np.sin(angle)]) - drop * sim._floor_normal
        sim._record()
        assert sim.data.qpos[2] < 0.0 and sim.fell is falls
