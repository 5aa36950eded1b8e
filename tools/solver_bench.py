"""The dense LP and QP of the core against maintained solvers (Clp, eiquadprog, ProxQP) on the problems of
the same random states (docs/performance.md#maintained-solvers-side-by-side): builds cpp/bench/bench_solvers.cpp and runs it.

    python tools/solver_bench.py [--states 2000] [--build /tmp/latentctl-bench]

Needs Debian's coinor-libclp-dev, libcereal-dev and libsimde-dev, and the PyPI packages eiquadprog and
proxsuite (`pip install eiquadprog proxsuite`) in this environment.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=2000, help="random states (half with one foot lifted)")
    ap.add_argument("--build", default=str(Path(tempfile.gettempdir()) / "latentctl-solver-bench"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    import latentctl
    from helpers import random_static_states

    robot = latentctl.load_robot("anymal_b")
    q, g, c = random_static_states(robot, args.states, seed=0)
    build = Path(args.build)
    build.mkdir(parents=True, exist_ok=True)
    states = build / "states.csv"
    np.savetxt(states, np.hstack([q, g, c.astype(float)]), delimiter=",", fmt="%.17g")
    prefix = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix"
    subprocess.run(["cmake", "-S", str(ROOT), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release", "-DLATENTCTL_BUILD_PYTHON=OFF",
                    "-DLATENTCTL_BUILD_SOLVER_BENCH=ON", f"-DCMAKE_PREFIX_PATH={prefix}"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build), "--target", "bench_solvers", "-j2"], check=True, capture_output=True)
    out = subprocess.run([str(build / "bench_solvers"), str(robot.urdf_path), str(robot.srdf_path), str(states),
                          str(args.repeats)], check=True, capture_output=True, text=True,
                         env={"LD_LIBRARY_PATH": str(prefix / "lib")}).stdout
    rows = [line.split("\t") for line in out.strip().splitlines()[1:]]
    print("| problem | problems | solver | µs per problem | time / core's | largest difference from the core |")
    print("|---|---|---|---|---|---|")
    for problem, count, solver, us, ratio, diff in rows:
        print(f"| {problem} | {count} | {solver} | {float(us):.2f} | {float(ratio):.2f} | {diff} |")


if __name__ == "__main__":
    main()
