"""The ``latentctl`` command line. Each subcommand is a thin layer over the Python API.

Errors a user can fix (bad arguments, unknown robot, missing files) print one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Callable, Sequence

import numpy as np


def _cmd_info(args: argparse.Namespace) -> int:
    """Print the model facts of a robot: mass, joints and limits, standing pose, feet, CoM, torques."""
    from latentctl import load_robot

    t0 = time.perf_counter()
    robot = load_robot(args.robot)
    t_load = time.perf_counter() - t0
    q = robot.standing
    feet = robot.foot_positions(q)
    com = robot.center_of_mass(q)
    g_b = np.array([0.0, 0.0, -9.81])
    tau = robot.gravity_torques(q, g_b)
    print(f"robot      {args.robot}  ({robot.urdf_path})")
    print(f"mass       {robot.total_mass:.4f} kg (base {robot.base_mass:.4f} kg), {robot.nq} joints, loaded in {t_load * 1e3:.1f} ms")
    print(f"{'joint':8s} {'lower':>8s} {'upper':>8s} {'effort':>8s} {'vel':>7s} {'standing':>9s} {'G(q)':>8s}")
    for j, name in enumerate(robot.joint_names):
        print(f"{name:8s} {robot.lower_limits[j]:8.3f} {robot.upper_limits[j]:8.3f} {robot.effort_limits[j]:8.1f} "
              f"{robot.velocity_limits[j]:7.2f} {q[j]:9.3f} {tau[j]:8.3f}")
    print("feet at standing, base frame [m]:")
    for name, p in zip(robot.foot_names, feet):
        print(f"  {name:8s} {p[0]:+.4f} {p[1]:+.4f} {p[2]:+.4f}")
    print(f"CoM at standing, base frame [m]: {com[0]:+.4f} {com[1]:+.4f} {com[2]:+.4f}")
    print(f"standing base height {-feet[:, 2].mean():.4f} m; self-collision at standing: "
          f"{bool(robot.self_collision(q))} ({robot.collision.num_pairs} pairs checked)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from latentctl import __version__, available_robots

    parser = argparse.ArgumentParser(prog="latentctl", description=__doc__)
    parser.add_argument("--version", action="version", version=f"latentctl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="print a robot's model facts")
    p.add_argument("--robot", default="anymal_b", help=f"one of {', '.join(available_robots())}, or a URDF path")
    p.set_defaults(func=_cmd_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (ValueError, FileNotFoundError) as e:
        print(f"latentctl {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
