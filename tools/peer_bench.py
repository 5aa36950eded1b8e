"""Our oracle beside a public peer, hpp-centroidal-dynamics (the optional `peers` extra), on the same random
non-coplanar states (docs/performance.md#a-public-peer): label agreement at unlimited torques (friction only,
which is all hpp models) and the time per query, single calls from Python on both sides, and our batch.

    python tools/peer_bench.py [--states 2000]

hpp orients its pyramids otherwise (t1 = n x y_world; ours: base x projected), so with 4 edges a few labels
differ by orientation alone (tests/timing/test_peers.py checks each against the reference under hpp's orientation);
with 16 edges both are within 2 % of the cone and all agree. `latentctl bench` prints the same rows on a
dataset's (flat-ground) test states.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=2000)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))
    import latentctl
    from latentctl.timing.solvers import format_peer, load_hpp, peer_timings
    from test_terrain import random_terrain

    if load_hpp() is None:
        sys.exit("hpp-centroidal-dynamics is not installed: pip install 'latentctl[peers]'")
    robot = latentctl.load_robot("anymal_b")
    mu = 0.5
    q, g, contacts, normals, _ = random_terrain(robot, args.states, seed=75)
    rows = peer_timings(robot, q, g, contacts, mu, normals=normals, edges=(4, 16))
    for r in rows:  # and our batch, per state
        oracle = latentctl.StabilityOracle(robot, friction=mu, torque_limit=np.inf, cone_edges=r["edges"])
        t0 = time.perf_counter()
        oracle.check_batch(q, g, contacts, normals=normals, forces=False)
        r["batch_us"] = 1e6 * (time.perf_counter() - t0) / len(q)
    table = format_peer(rows).splitlines()
    print(table[0] + " ours, batch µs per state |")
    print(table[1] + "---|")
    for line, r in zip(table[2:], rows):
        print(f"{line} {r['batch_us']:.2f} |")


if __name__ == "__main__":
    main()
