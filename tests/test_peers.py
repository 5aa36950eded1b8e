"""Labels against a public peer on the same states: hpp-centroidal-dynamics (the optional `peers` extra),
friction only, on random non-coplanar states (feet at different heights, normals tilted up to 30 degrees).

hpp orients its pyramids otherwise than we do (its t1 is n x y_world, ours base x projected on the contact's
plane), so with 4 generators the two pyramids differ; every disagreement must then be the reference's
verdict under hpp's orientation, and with 16 generators (both within 2 % of the cone) all must agree."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

CMEEL_LIB = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "lib"
HPP = (CMEEL_LIB / "python3.11" / "site-packages" / "hpp_centroidal_dynamics.so").exists() or \
    importlib.util.find_spec("hpp_centroidal_dynamics") is not None

pytestmark = pytest.mark.skipif(not HPP, reason="hpp-centroidal-dynamics is the optional [peers] extra")

N_STATES = 2000


def test_labels_agree_with_hpp_centroidal_dynamics():
    code = textwrap.dedent(f"""
        import numpy as np, latentctl
        import hpp_centroidal_dynamics as hcd
        from reference import statics as ref
        from reference.pinocchio_ref import PinocchioReference
        from test_terrain import random_terrain

        robot = latentctl.load_robot("anymal_b")
        pin = PinocchioReference(robot.urdf_path, tuple(robot.foot_names))
        n, mu = {N_STATES}, 0.5
        q, g, contacts, normals, _ = random_terrain(robot, n, seed=75)
        feet, com = robot.foot_positions(q), robot.center_of_mass(q)

        def world(g_b):  # rows: world axes in base coordinates, world z against gravity (hpp's convention)
            z = -g_b / np.linalg.norm(g_b)
            x = np.array([1.0, 0.0, 0.0]) - z[0] * z
            x /= np.linalg.norm(x)
            return np.vstack([x, np.cross(z, x), z])

        for k in (4, 16):
            ours = latentctl.StabilityOracle(robot, friction=mu, torque_limit=np.inf, cone_edges=k).check_batch(
                q, g, contacts, normals=normals)["stable"]
            eq = hcd.Equilibrium("anymal", robot.total_mass, k, hcd.SOLVER_LP_QPOASES, True, 10, False)
            theirs = np.empty(n, dtype=bool)
            for i in range(n):
                R, idx = world(g[i]), np.flatnonzero(contacts[i])
                eq.setNewContacts(np.ascontiguousarray(feet[i, idx] @ R.T), np.ascontiguousarray(normals[i, idx] @ R.T),
                                  mu, hcd.EquilibriumAlgorithm.EQUILIBRIUM_ALGORITHM_LP)
                status, robustness = eq.computeEquilibriumRobustness(R @ com[i])
                theirs[i] = status == hcd.LP_STATUS_OPTIMAL and robustness >= 0.0
            differ = np.flatnonzero(ours != theirs)
            explained = 0
            for i in differ:  # the reference, with hpp's orientation of the pyramid (t1 along n x y_world)
                axes = np.cross(normals[i], world(g[i])[1])
                args = (pin.foot_positions(q[i]), contacts[i], pin.center_of_mass(q[i]), pin.total_mass(), g[i],
                        pin.foot_jacobians(q[i]), pin.gravity_torques(q[i], g[i]))
                verdict = ref.feasibility_lp(*args, mu=mu, tau_max=np.inf, cone_edges=k, normals=normals[i],
                                             tangent_axes=axes)["stable"]
                explained += verdict == theirs[i]
            print(f"edges {{k}}: agree {{n - len(differ)}} of {{n}}, explained by orientation {{explained}} of "
                  f"{{len(differ)}}, stable {{int(ours.sum())}}")
            assert explained == len(differ) and (k == 4 or len(differ) == 0)
            assert 0.3 < ours.mean() < 0.9
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path),
           "LD_LIBRARY_PATH": os.pathsep.join(filter(None, [str(CMEEL_LIB), os.environ.get("LD_LIBRARY_PATH")]))}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900, env=env)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    print(out.stdout)
    assert out.stdout.count("edges") == 2
