"""The dynamic oracle against the independent Pinocchio + HiGHS reference (tests/reference/dynamics.py) on N
random moving states per bundled robot (issue 37: 10,000): label disagreements away from the boundary (|depth|
> 1e-6 N), the largest depth difference, and the largest residual of the dynamics by the oracle's own forces
and motor torques. Prints a Markdown table (docs/oracle.md) and writes it to --out as JSON.

    .venv/bin/python tools/dynamic_reference.py --states 10000 --out dynamic_reference.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import latentctl  # noqa: E402
from helpers import random_dynamic_states  # noqa: E402
from reference.dynamics import DynamicReference, build_dynamic_lp, dynamic_depth, dynamics_residual  # noqa: E402


def compare(name: str, n: int, seed: int) -> dict:
    robot = latentctl.load_robot(name)
    oracle = latentctl.StabilityOracle(robot)
    ref = DynamicReference(robot.urdf_path, tuple(robot.foot_names))
    q, g, contacts, v, a = random_dynamic_states(robot, n, seed=seed)
    got = oracle.check_batch(q, g, contacts, v=v, a=a)
    depth = np.empty(n)
    residual = np.empty(n)
    start = time.perf_counter()
    for i in range(n):
        tau = ref.generalised_force(q[i], v[i], a[i], g[i])
        J = ref.foot_jacobians(q[i])
        depth[i] = dynamic_depth(build_dynamic_lp(tau, J, contacts[i], g[i], oracle.friction, oracle.torque_limits,
                                                  oracle.cone_edges))
        residual[i] = dynamics_residual(tau, J, got["forces"][i], got["torques"][i]) / max(1.0, np.abs(tau).max())
        if (i + 1) % 1000 == 0:
            rate = (i + 1) / (time.perf_counter() - start)
            print(f"  {name}: {i + 1}/{n} states, {rate:.0f}/s, ETA {(n - i - 1) / rate:.0f} s", file=sys.stderr)
    clear = np.abs(depth) > 1e-6
    finite = np.isfinite(depth)
    return dict(robot=name, states=n, stable=float(got["stable"].mean()), clear=int(clear.sum()),
                disagreements=int((got["stable"][clear] != (depth[clear] > 0)).sum()),
                depth_error=float(np.abs(got["depth"][finite] - depth[finite]).max()),
                residual=float(residual.max()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=37)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    latentctl.set_num_threads(1)
    rows = [compare(name, args.states, args.seed) for name in latentctl.available_robots()]
    print("| robot | states | stable | away from the boundary | disagreements | max depth difference [N] "
          "| max dynamics residual (relative) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['robot']} | {r['states']} | {r['stable']:.1%} | {r['clear']} | {r['disagreements']} "
              f"| {r['depth_error']:.1e} | {r['residual']:.1e} |")
    if args.out is not None:
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(dict(rows=rows, latentctl_version=latentctl.__version__), indent=1))
        tmp.replace(args.out)


if __name__ == "__main__":
    main()
