"""Our oracle beside a public peer, hpp-centroidal-dynamics (the optional `peers` extra), on the same random
non-coplanar states (docs/performance.md#a-public-peer): label agreement at unlimited torques (friction only,
which is all hpp models) and the time per query, single calls from Python on both sides, and our batch.

    python scripts/peer_bench.py [--states 2000]

hpp orients its pyramids otherwise (t1 = n x y_world; ours: base x projected), so with 4 edges a few labels
differ by orientation alone (tests/test_peers.py checks each against the reference under hpp's orientation);
with 16 edges both are within 2 % of the cone and all agree.
"""

from __future__ import annotations

import argparse
import os
import sys
import sysconfig
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CMEEL_LIB = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "lib"


def world(g_b: np.ndarray) -> np.ndarray:
    """Rows: world axes in base coordinates, world z against gravity (hpp's convention)."""
    z = -g_b / np.linalg.norm(g_b)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    return np.vstack([x, np.cross(z, x), z])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=2000)
    args = ap.parse_args()
    try:
        import hpp_centroidal_dynamics as hcd
    except ImportError:  # its libraries live in cmeel.prefix/lib, which the loader must know before start
        if os.environ.get("_PEER_BENCH_REEXEC"):
            sys.exit("hpp-centroidal-dynamics is not installed: pip install 'latentctl[peers]'")
        env = {**os.environ, "_PEER_BENCH_REEXEC": "1",
               "LD_LIBRARY_PATH": os.pathsep.join(filter(None, [str(CMEEL_LIB), os.environ.get("LD_LIBRARY_PATH")]))}
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    sys.path.insert(0, str(ROOT / "tests"))
    import latentctl
    from test_terrain import random_terrain

    robot = latentctl.load_robot("anymal_b")
    n, mu = args.states, 0.5
    q, g, contacts, normals, _ = random_terrain(robot, n, seed=75)
    feet, com = robot.foot_positions(q), robot.center_of_mass(q)
    frames = [world(g[i]) for i in range(n)]
    print("| pyramid edges | states | labels agree | stable (ours) | ours, single call µs | hpp, single query µs | "
          "hpp / ours | ours, batch µs per state |")
    print("|---|---|---|---|---|---|---|---|")
    for k in (4, 16):
        oracle = latentctl.StabilityOracle(robot, friction=mu, torque_limit=np.inf, cone_edges=k)
        t0 = time.perf_counter()
        ours = np.array([oracle.check(q[i], g[i], contacts[i], normals=normals[i], forces=False)["stable"]
                         for i in range(n)])
        t_ours = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        batch = oracle.check_batch(q, g, contacts, normals=normals, forces=False)["stable"]
        t_batch = (time.perf_counter() - t0) / n
        assert (batch == ours).all()
        eq = hcd.Equilibrium("anymal", robot.total_mass, k, hcd.SOLVER_LP_QPOASES, True, 10, False)
        theirs = np.empty(n, dtype=bool)
        t0 = time.perf_counter()
        for i in range(n):
            R, idx = frames[i], np.flatnonzero(contacts[i])
            eq.setNewContacts(np.ascontiguousarray(feet[i, idx] @ R.T), np.ascontiguousarray(normals[i, idx] @ R.T),
                              mu, hcd.EquilibriumAlgorithm.EQUILIBRIUM_ALGORITHM_LP)
            status, robustness = eq.computeEquilibriumRobustness(R @ com[i])
            theirs[i] = status == hcd.LP_STATUS_OPTIMAL and robustness >= 0.0
        t_hpp = (time.perf_counter() - t0) / n
        print(f"| {k} | {n} | {int((ours == theirs).sum())} | {int(ours.sum())} | {1e6 * t_ours:.1f} | "
              f"{1e6 * t_hpp:.1f} | {t_hpp / t_ours:.1f}x | {1e6 * t_batch:.2f} |")


if __name__ == "__main__":
    main()
