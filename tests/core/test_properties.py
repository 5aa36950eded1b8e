"""Property tests of the core over seeded random cases (the reliability issue's "must show"):

- `check` and `check_batch` give identical results;
- the lp and ipopt (pyramid) backends agree away from the boundary;
- over random shapes, dtypes and values, every binding raises only ValueError or TypeError (never crashes);
- four Python threads on both backends give the serial results.

(Monotonicity in mu and tau_max, over 10,000 states, is in core/test_reliability.py.) The suite runs a sample
where the full size is slow (Ipopt, single calls); ``LATENTCTL_FULL_PROPERTIES=1`` runs each at its full
size: 10,000 cases, and 4 threads x 1,000 checks per backend (docs/reliability.md gives the command and its
result).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import latentctl
from helpers import random_static_states

FULL = os.environ.get("LATENTCTL_FULL_PROPERTIES", "") not in ("", "0")


def cases(sample: int, full: int = 10_000) -> int:
    """The number of cases: `sample` in the suite, `full` with LATENTCTL_FULL_PROPERTIES=1."""
    return full if FULL else sample


def test_check_and_check_batch_are_identical(anymal_b):
    n = cases(10_000)
    q, g, contacts = random_static_states(anymal_b, n, seed=61, spread=0.4, max_tilt=0.5)
    oracle = latentctl.StabilityOracle(anymal_b, torque_limit=30.0)
    batch = oracle.check_batch(q, g, contacts, margin=True)
    stride = max(1, n // cases(600))  # single calls cost ~0.5 ms each: every stride-th state
    for i in range(0, n, stride):
        one = oracle.check(q[i], g[i], contacts[i], margin=True)
        assert set(one) == set(batch), set(one) ^ set(batch)  # the same keys, of the same types
        for key, value in one.items():
            assert np.asarray(value).dtype.kind == batch[key].dtype.kind, key
            np.testing.assert_array_equal(np.asarray(value), batch[key][i], err_msg=f"{key} of state {i}")
    assert 0.2 < batch["stable"].mean() < 0.8


@pytest.mark.slow
def test_lp_and_ipopt_pyramid_agree_away_from_the_boundary(anymal_b):
    n = cases(300)  # Ipopt takes ~5 ms on a stable state, ~100 ms on an unstable one
    q, g, contacts = random_static_states(anymal_b, n, seed=62, spread=0.35, max_tilt=0.4)
    lp = latentctl.StabilityOracle(anymal_b).check_batch(q, g, contacts)
    ip = latentctl.StabilityOracle(anymal_b, backend="ipopt", cone="pyramid").check_batch(q, g, contacts)
    clear = np.abs(lp["depth"]) > 1e-3
    assert clear.mean() > 0.97
    np.testing.assert_array_equal(ip["stable"][clear], lp["stable"][clear])
    assert 0.2 < lp["stable"].mean() < 0.9


def _run(code: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-X", "faulthandler", "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})


@pytest.mark.slow
def test_every_binding_raises_only_value_or_type_errors():
    """Random arguments to every entry point of the core, in a fresh interpreter (a crash fails this test
    instead of ending the run)."""
    out = _run(f"""
        import collections, warnings, numpy as np, latentctl
        from latentctl import _core
        warnings.simplefilter("ignore")  # NumPy's casts of inf and 1e300 to small dtypes
        rng = np.random.default_rng(63)
        robot = latentctl.load_robot("anymal_b")
        oracles = [latentctl.StabilityOracle(robot), latentctl.StabilityOracle(robot, backend="ipopt")]
        net = _core.NetworkOracle([(np.ones((1, 3), np.float32), np.zeros(1, np.float32), False)],
                                  np.zeros(3, np.float32), np.ones(3, np.float32))
        values = [0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300, 3.5]
        dtypes = [np.float64, np.float32, np.int64, np.int8, np.uint8, bool, complex, object, str]

        def rand_array():
            shape = tuple(int(s) for s in rng.choice([0, 1, 2, 3, 4, 5, 12, 13], size=rng.integers(0, 4)))
            if rng.random() < 0.5:
                shape = [(12,), (3,), (4,), (4, 3), (2, 12), (2, 3), (2, 4), (2, 4, 3)][rng.integers(8)]
            base = np.asarray(rng.standard_normal(shape) * 10.0 ** rng.integers(-3, 4))
            if rng.random() < 0.3 and base.size:
                base.flat[rng.integers(base.size)] = values[rng.integers(len(values))]
            dtype = dtypes[rng.integers(len(dtypes))]
            try:
                return base.astype(dtype)
            except (ValueError, OverflowError):
                return base

        def rand_arg():
            r = rng.random()
            if r < 0.6:
                return rand_array()
            if r < 0.7:
                return rand_array().tolist()
            return [None, "LF_FOOT", "", 3, -1, 2 ** 70, 1.5, np.nan, [[1, 2], [3]], b"x", object()][rng.integers(11)]

        calls = {{
            "foot_positions": lambda a, b, c: robot.foot_positions(a),
            "center_of_mass": lambda a, b, c: robot.center_of_mass(a),
            "foot_jacobians": lambda a, b, c: robot.foot_jacobians(a),
            "com_jacobian": lambda a, b, c: robot.com_jacobian(a),
            "gravity_torques": lambda a, b, c: robot.gravity_torques(a, b),
            "inverse_kinematics": lambda a, b, c: robot.inverse_kinematics(a, b),
            "self_collision": lambda a, b, c: robot.self_collision(a),
            "check": lambda a, b, c: oracles[0].check(a, b, c),
            "check_ipopt": lambda a, b, c: oracles[1].check(a, b, c),
            "check_batch": lambda a, b, c: oracles[0].check_batch(a, b, c, margin=True),
            "check_gradient": lambda a, b, c: oracles[0].check(a, b, c, gradient=True, margin=True),
            "balance_forces": lambda a, b, c: oracles[0].balance_forces(a, b, c),
            "check_surfaces": lambda a, b, c: oracles[0].check(q0, g0, c0, normals=a, friction=b, margin=True),
            "check_batch_surfaces": lambda a, b, c: oracles[0].check_batch(np.tile(q0, (2, 1)), g0, c0, normals=a,
                                                                           friction=b),
            "check_ipopt_surfaces": lambda a, b, c: oracles[1].check(q0, g0, c0, normals=a, friction=b),
            "feasible_region_surfaces": lambda a, b, c: oracles[0].feasible_region(q0, g0, c0, normals=a, friction=b),
            "feasible_region": lambda a, b, c: oracles[0].feasible_region(a, b, c),
            "support_margin": lambda a, b, c: latentctl.support_margin(robot, a, b, c),
            "support_polygon": lambda a, b, c: latentctl.support_polygon(robot, a, b, c),
            "signed_distance": lambda a, b, c: latentctl.signed_distance(a, b),
            "ground_frame": lambda a, b, c: latentctl.ground_frame(a),
            "oracle_init": lambda a, b, c: latentctl.StabilityOracle(robot, friction=a, torque_limit=b, cone_edges=c),
            "network_init": lambda a, b, c: _core.NetworkOracle([(a, b, True)], c, c),
            "network_probabilities": lambda a, b, c: net.probabilities(a),
            "set_position_limits": lambda a, b, c: _core.RobotModel.set_position_limits(
                latentctl.load_robot("anymal_b"), a, b),
        }}
        q0, g0, c0 = robot.standing, np.array([0, 0, -9.81]), np.ones(4, bool)
        counts, other = collections.Counter(), []
        n = {cases(10_000)}
        for k in range(n):
            name = list(calls)[k % len(calls)]
            # one random argument among valid ones, or all three random
            args = [q0, g0, c0] if rng.random() < 0.6 else [rand_arg(), rand_arg(), rand_arg()]
            if args[0] is q0:
                args[rng.integers(3)] = rand_arg()
            try:
                calls[name](*args)
                counts["ok"] += 1
            except (ValueError, TypeError):
                counts["error"] += 1
            except Exception as e:  # anything else is a defect
                other.append((name, type(e).__name__, str(e)[:120]))
        assert not other, other[:5]
        print("ok", n, dict(counts))
    """, timeout=1200)
    assert out.returncode == 0 and out.stdout.startswith("ok"), (out.stdout[-1000:], out.stderr[-3000:])


def test_four_threads_on_both_backends_give_the_serial_results():
    n_lp, n_ip = cases(1_000, 1_000), cases(25, 1_000)  # per thread; Ipopt solves are serialised (MUMPS is not thread-safe)
    out = _run(f"""
        import threading, numpy as np, latentctl
        from helpers import random_static_states
        robot = latentctl.load_robot("anymal_b")
        q, g, c = random_static_states(robot, {max(n_lp, n_ip)}, seed=64, spread=0.3)
        sizes = {{"lp": {n_lp}, "ipopt": {n_ip}}}
        def labels(backend):
            o = latentctl.StabilityOracle(robot, backend=backend)
            return [(bool(r["stable"]), float(r["violation"]), r["forces"].tobytes())
                    for r in (o.check(q[i], g[i], c[i]) for i in range(sizes[backend]))]
        serial = {{b: labels(b) for b in sizes}}
        results, errors = {{}}, []
        def work(k, backend):
            try:
                results[k, backend] = labels(backend)
            except Exception as e:
                errors.append(repr(e))
        threads = [threading.Thread(target=work, args=(k, b)) for k in range(4) for b in sizes]
        [t.start() for t in threads]
        [t.join() for t in threads]
        assert not errors, errors
        assert len(results) == 8 and all(v == serial[b] for (k, b), v in results.items())
        print("ok", {{b: sum(s for s, _, _ in serial[b]) for b in sizes}})
    """, timeout=1800)
    assert out.returncode == 0 and out.stdout.startswith("ok"), out.stderr[-3000:]
