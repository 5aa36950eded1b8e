"""Measure the table of docs/robots.md: every bundled quadruped through the core, against the independent
references (Pinocchio for kinematics and gravity, the SciPy/HiGHS statics of tests/reference for labels), its
scaled dataset and its standing pose in MuJoCo.

    .venv/bin/python tools/robots_table.py [--states 2000] [--dataset 8000] > table.md

Seeded throughout; prints Markdown (progress on stderr).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import latentctl  # noqa: E402
from helpers import random_static_states  # noqa: E402
from latentctl.data import generate, make_config  # noqa: E402
from latentctl.robots import default_torque_limit, relative_size  # noqa: E402
from reference import statics as ref  # noqa: E402
from reference.pinocchio_ref import PinocchioReference  # noqa: E402


def kinematics_error(robot: latentctl.Robot, n: int) -> float:
    """Largest absolute difference [m, m/rad, N m] of feet, CoM, foot Jacobians and gravity torques."""
    pin = PinocchioReference(robot.urdf_path, tuple(robot.foot_names))
    q, g, _ = random_static_states(robot, n, seed=21, spread=0.5)
    feet, com, J = robot.foot_positions(q), robot.center_of_mass(q), robot.foot_jacobians(q)
    err = 0.0
    for i in range(n):
        err = max(err, np.abs(feet[i] - pin.foot_positions(q[i])).max(), np.abs(com[i] - pin.center_of_mass(q[i])).max(),
                  np.abs(J[i] - pin.foot_jacobians(q[i])).max(),
                  np.abs(robot.gravity_torques(q[i], g[i]) - pin.gravity_torques(q[i], g[i])).max())
    return float(err)


def label_agreement(robot: latentctl.Robot, n: int) -> tuple[int, int, float]:
    """(agreeing labels, states away from the boundary (|depth| > 1e-6 N), stable fraction) on n random states
    at the robot's default torque limit."""
    tau = default_torque_limit(robot)
    pin = PinocchioReference(robot.urdf_path, tuple(robot.foot_names))
    q, g, contacts = random_static_states(robot, n, seed=22)
    got = latentctl.StabilityOracle(robot, torque_limit=tau).check_batch(q, g, contacts, forces=False)["stable"]
    want = np.array([ref.depth_lp(pin.foot_positions(q[i]), contacts[i], pin.center_of_mass(q[i]), pin.total_mass(),
                                  g[i], pin.foot_jacobians(q[i]), pin.gravity_torques(q[i], g[i]), tau_max=tau,
                                  unilateral=False) for i in range(n)])
    clear = np.abs(want) > 1e-6
    return int((got[clear] == (want[clear] > 0)).sum()), int(clear.sum()), float((want > 0).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--states", type=int, default=2000, help="random states per robot for the label check")
    parser.add_argument("--dataset", type=int, default=8000, help="states of each robot's scaled dataset")
    args = parser.parse_args()
    from latentctl.experiments.stand import stand_on_terrain
    from latentctl.sim.terrain import Terrain

    facts, checks, data = [], [], []
    for name in latentctl.available_robots():
        t0 = time.perf_counter()
        robot = latentctl.load_robot(name)
        legs = ", ".join(f"{o}={t}" for o, t in robot.leg_mapping.items())
        f = relative_size(robot)
        c = make_config(robot=name, n=args.dataset, shard_size=2000)
        facts.append(f"| {name} | {robot.total_mass:.2f} | {legs} | {f['x']:.3f} / {f['y']:.3f} / {f['z']:.3f} | "
                     f"{c.step_length * 100:.1f} | {c.com_range_x * 100:.1f} / {c.com_range_y * 100:.1f} | "
                     f"±{c.base_height_range[1] * 100:.1f} | {c.swing_heights[-1] * 100:.1f} | {c.torque_limit:g} |")
        err = kinematics_error(robot, 500)
        agree, clear, stable = label_agreement(robot, args.states)
        stand = stand_on_terrain(robot, Terrain(), seconds=2.0)["simulation"]
        checks.append(f"| {name} | {err:.1e} | {agree} / {clear} (of {args.states}; {100 * stable:.0f} % stable) | "
                      f"{'fell' if stand['fell'] else 'stands'}, feet {'in contact' if stand['all_feet_in_contact'] else 'lost'}"
                      f", drift ≤ {stand['max_foot_drift_m'] * 1e3:.2f} mm |")
        with tempfile.TemporaryDirectory() as tmp:
            t1 = time.perf_counter()
            ds = generate(c, tmp, workers=1, progress=False, log=lambda m: None)
            seconds = time.perf_counter() - t1
            from latentctl.data.summary import summarise

            s = summarise(ds)
        per = " / ".join(f"{100 * r['stable_fraction']:.0f}" for r in s["per_stance"])
        rej = ", ".join(f"{k} {v}" for k, v in s["rejections"].items())
        data.append(f"| {name} | {100 * s['stable_fraction']:.1f} | {per} | {rej} | {seconds:.1f} |")
        print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    print("| robot | mass kg | legs (ours=theirs) | size x / y / z vs ANYmal B | L cm | CoM box ± cm (x / y) | "
          "base height cm | top swing cm | τ limit N m |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(facts))
    print()
    print("| robot | kinematics & gravity vs Pinocchio (max abs error, 500 states) | labels = SciPy/HiGHS reference "
          "(away from the boundary) | MuJoCo, standing 2 s |")
    print("|---|---|---|---|")
    print("\n".join(checks))
    print()
    print(f"| robot | stable % ({args.dataset} states) | stable % per stance 0–7 | rejections | generation s |")
    print("|---|---|---|---|---|")
    print("\n".join(data))


if __name__ == "__main__":
    main()
