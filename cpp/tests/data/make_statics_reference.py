"""Generate cpp/tests/data/statics_reference.csv, the independent reference of cpp/tests/test_statics.cpp.

Every number comes from code that shares nothing with the C++ core: Pinocchio for the kinematics (foot
positions, foot Jacobians, CoM, gravity torques; tests/reference/pinocchio_ref.py) and the NumPy/SciPy
statics reference (tests/reference/statics.py: HiGHS LPs, Lawson-Hanson NNLS) for the labels, depths,
minimum total violations and minimum-norm forces. The exact-cone label is bracketed by HiGHS with 64-edge
pyramids: inscribed (edges on the cone) stable => cone stable; circumscribed (faces tangent to the cone)
unstable => cone unstable; otherwise undecided (-1) and not compared.

States near a boundary (|depth| < 0.05 N) are skipped, so the labels do not hang on tolerances.

Run from the repository root, with the package's environment (Pinocchio, SciPy, the installed latentctl
for the robot data directory only):

    .venv/bin/python cpp/tests/data/make_statics_reference.py
"""

from __future__ import annotations

import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tests"))
from reference import statics as st  # noqa: E402
from reference.pinocchio_ref import PinocchioReference  # noqa: E402

FEET = ("LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT")
JOINTS = [f"{leg}_{j}" for leg in ("LF", "LH", "RF", "RH") for j in ("HAA", "HFE", "KFE")]
CONE_EDGES = 4
CASES_PER_ROBOT = 36
MIN_DEPTH = 0.05  # [N]


def standing(srdf: Path) -> np.ndarray:
    values = {}
    for gs in ET.parse(srdf).getroot().iter("group_state"):
        if gs.get("name") == "standing":
            values = {j.get("name"): float(j.get("value")) for j in gs.iter("joint") if j.get("name") in JOINTS}
    return np.array([values[j] for j in JOINTS])


def tilted_gravity(roll: float, pitch: float) -> np.ndarray:
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return (Rx @ Ry).T @ np.array([0.0, 0.0, -9.81])


def robots() -> list[tuple[str, Path, np.ndarray, tuple[float, float]]]:
    toy = ROOT / "cpp/tests/data/toy_quadruped.urdf"
    q_toy = np.zeros(12)
    q_toy[1::3], q_toy[2::3] = 0.6, -1.2  # bent knees, as the kinematics test's IK seed
    out = [("toy", toy, q_toy, (2.0, 12.0))]
    import latentctl

    data = Path(latentctl.robot_data_dir())
    c = data / "anymal_c_simple_description"
    out.append(("anymal_c", c / "urdf/anymal.urdf", standing(c / "srdf/anymal.srdf"), (15.0, 60.0)))
    return out


def main() -> None:
    rng = np.random.default_rng(20240611)
    header = (["robot"] + [f"q{k}" for k in range(12)] + ["gx", "gy", "gz"] + [f"c{i}" for i in range(4)]
              + ["mu", "tau_max", "stable", "depth", "violation"] + [f"f{k}" for k in range(12)] + ["exact_stable"])
    rows = []
    for name, urdf, q0, tau_range in robots():
        ref = PinocchioReference(str(urdf), FEET)
        assert ref.joint_names == JOINTS, ref.joint_names
        mass = ref.total_mass()
        kept = 0
        while kept < CASES_PER_ROBOT:
            q = q0 + rng.uniform(-0.25, 0.25, 12)
            g = tilted_gravity(*rng.uniform(-0.35, 0.35, 2))
            contacts = np.ones(4, bool)
            if rng.random() < 0.35:
                contacts[rng.integers(4)] = False
            mu = float(np.round(rng.uniform(0.2, 1.0), 3))
            tau = float(np.round(rng.uniform(*tau_range), 3))
            feet, com = ref.foot_positions(q), ref.center_of_mass(q)
            J, G = ref.foot_jacobians(q), ref.gravity_torques(q, g)
            args = (feet, contacts, com, mass, g, J, G)
            kw = dict(mu=mu, tau_max=tau, cone_edges=CONE_EDGES, unilateral=False)
            depth = st.depth_lp(*args, **kw)
            if not np.isfinite(depth) or abs(depth) < MIN_DEPTH:
                continue
            # Joints no contact force acts on (a lifted leg's) hold their own weight: |G_k| <= tau or not.
            carried = np.abs(J[contacts]).reshape(-1, 12).max(axis=0) > 0.0
            constant_excess = np.abs(G[~carried]) - tau
            if np.any(np.abs(constant_excess) < 1e-3):
                continue
            lifted_ok = bool(np.all(constant_excess < 0.0))
            label = st.feasibility_lp(*args, mu=mu, tau_max=tau, cone_edges=CONE_EDGES)["stable"]
            violation = st.phase1_violation(*args, **kw)
            # Joints carrying no contact force (a lifted leg) are constant rows: the depth ignores them.
            assert label == (violation <= st.PHASE1_TOL), (label, violation)
            forces = np.full(12, np.nan)
            if label:
                f = st.min_norm_forces(*args, **kw)
                assert f is not None
                forces = f.reshape(12)
            inner = st.depth_lp(*args, mu=mu, tau_max=tau, cone_edges=64, unilateral=False)
            outer = st.depth_lp(*args, mu=mu / np.cos(np.pi / 64), tau_max=tau, cone_edges=64, unilateral=False)
            exact = 0 if (outer < -MIN_DEPTH or not lifted_ok) else 1 if inner > MIN_DEPTH else -1
            rows.append([name, *map(float, q), *map(float, g), *map(int, contacts), mu, tau, int(label), depth, violation,
                         *map(float, forces), exact])
            kept += 1
    out = Path(__file__).with_name("statics_reference.csv")
    with open(out, "w") as fh:
        fh.write("# Independent reference for cpp/tests/test_statics.cpp, written by make_statics_reference.py\n")
        fh.write("# (Pinocchio kinematics + the SciPy/HiGHS statics reference of tests/reference/statics.py).\n")
        fh.write(f"# Pyramid of {CONE_EDGES} edges; q in the order {' '.join(JOINTS)}; f: minimum-norm forces\n")
        fh.write("# (LF, LH, RF, RH; nan when unstable); exact_stable: 1/0 bracketed by 64-edge pyramids, -1 undecided.\n")
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join([r[0]] + [str(x) if isinstance(x, int) else repr(float(x)) for x in r[1:]]) + "\n")
    for name in sorted({r[0] for r in rows}):
        mine = [r for r in rows if r[0] == name]
        labels = np.array([r[header.index("stable")] for r in mine])
        exact = np.array([r[-1] for r in mine])
        lifted = sum(1 for r in mine if sum(r[16:20]) < 4)
        print(f"{name}: {len(mine)} states ({lifted} with a lifted leg), {labels.sum()} stable; exact cone: "
              f"{(exact == 1).sum()} stable, {(exact == 0).sum()} unstable, {(exact == -1).sum()} undecided")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    os.chdir(ROOT)
    main()
