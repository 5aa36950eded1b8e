"""The reliability issue's defects, one regression test each: crashes of the interpreter (items 1-4; each
case runs in a fresh interpreter, so that a crash fails its test instead of ending the test run), wrong
answers in silence (the accepted ranges of mu, tau_max and cone edges; conversions), files and the command
line."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import latentctl
from helpers import random_static_states

G0 = np.array([0.0, 0.0, -9.81])
ALL = np.ones(4, dtype=bool)


def run_python(code: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-X", "faulthandler", "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout)


def test_loaded_after_eigenpy_exports_no_eigen_and_still_checks():
    """A library loaded globally before latentctl (eigenpy, as hpp-centroidal-dynamics loads it) cannot take
    over latentctl's Eigen instances: the module exports none."""
    nm = shutil.which("nm")
    if nm is not None:
        exported = subprocess.run([nm, "-D", "--defined-only", latentctl._core.__file__], capture_output=True,
                                  text=True, check=True).stdout
        assert "Eigen" not in exported, [line for line in exported.splitlines() if "Eigen" in line][:5]
    out = run_python("""
        import ctypes, glob, os, sys
        import eigenpy  # installed with pin, a dependency of latentctl
        libs = glob.glob(os.path.join(os.path.dirname(eigenpy.__file__), "..", "..", "..", "libeigenpy*.so*"))
        libs += glob.glob(os.path.join(sys.prefix, "lib", "**", "libeigenpy*.so*"), recursive=True)
        for lib in libs:
            ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
        import latentctl
        robot = latentctl.load_robot("anymal_b")
        r = latentctl.StabilityOracle(robot).check(robot.standing, [0, 0, -9.81], [1, 1, 1, 1], margin=True)
        assert r["stable"] and r["margin"] > 0.1
        print("ok", len(libs))
    """)
    assert out.returncode == 0 and out.stdout.startswith("ok"), out.stderr[-2000:]


def test_a_deeply_nested_urdf_is_parsed_without_overflowing_the_stack(tmp_path):
    """12,000 fixed links in a chain: the tree is walked with an explicit stack."""
    links = ['<link name="base"><inertial><mass value="10"/>'
             '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>']
    joints, prev = [], "base"
    for i in range(12_000):
        links.append(f'<link name="l{i}"/>')
        joints.append(f'<joint name="f{i}" type="fixed"><parent link="{prev}"/><child link="l{i}"/></joint>')
        prev = f"l{i}"
    links.append('<link name="tip"/>')
    joints.append(f'<joint name="j" type="revolute"><parent link="{prev}"/><child link="tip"/><axis xyz="0 1 0"/>'
                  '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>')
    path = tmp_path / "deep.urdf"
    path.write_text('<robot name="deep">' + "".join(links) + "".join(joints) + "</robot>")
    out = run_python(f"""
        import latentctl
        try:
            latentctl.load_robot({str(path)!r}, feet=("tip", "tip", "tip", "tip"))
        except ValueError as e:
            print("ValueError", e)
    """)
    assert out.returncode == 0, out.stderr[-2000:]   # a stack overflow is SIGSEGV (-11)
    assert out.stdout.startswith("ValueError") or out.stdout == "", out.stdout


def test_batch_falls_back_to_fewer_threads_when_none_can_be_started():
    """Thread creation failing (no memory for their stacks here) runs the rest inline, with the same labels."""
    out = run_python("""
        import os, resource, threading, time, numpy as np, latentctl
        robot = latentctl.load_robot("anymal_b")
        oracle = latentctl.StabilityOracle(robot)
        q = robot.standing + 0.05 * np.random.default_rng(0).standard_normal((5000, 12))
        serial = oracle.check_batch(q, [0, 0, -9.81], [1, 1, 1, 0])["stable"]
        latentctl.set_num_threads(512)
        used = int(open("/proc/self/statm").read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        resource.setrlimit(resource.RLIMIT_AS, (used + 256 * 2**20, resource.RLIM_INFINITY))
        try:  # the limit bites: 100 threads of 8 MB stacks cannot all start
            started = [threading.Thread(target=time.sleep, args=(0.5,)) for _ in range(100)]
            [t.start() for t in started]
            bites = False
        except RuntimeError:
            bites = True
        out = oracle.check_batch(q, [0, 0, -9.81], [1, 1, 1, 0])["stable"]
        assert (out == serial).all()
        print("ok", bites)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "True"], out.stdout


def test_signed_distance_checks_its_input_and_takes_either_orientation():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])                 # counter-clockwise
    assert latentctl.signed_distance(square, [0.5, 0.25]) == pytest.approx(0.25)
    assert latentctl.signed_distance(square[::-1], [0.5, 0.25]) == pytest.approx(0.25)   # clockwise: same
    assert latentctl.signed_distance(square[::-1], [2.0, 0.5]) == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="point"):
        latentctl.signed_distance(square, [np.nan, 0.0])
    with pytest.raises(ValueError, match="point"):
        latentctl.signed_distance(square, [np.inf, 0.0])
    with pytest.raises(ValueError, match="polygon"):
        latentctl.signed_distance(np.vstack([square, [np.nan, 0.0]]), [0.5, 0.5])


@pytest.mark.parametrize("contacts, accepted", [
    ([True, True, True, False], True), ([1, 1, 1, 0], True), ([1.0, 1.0, 1.0, 0.0], True),
    (np.array([1, 1, 1, 0], dtype=np.uint8), True),
    (["1", "1", "1", "0"], False), ([1, 1, 1, -1], False), ([1, 1, 1, 2], False), ([1, 1, 1, None], False),
    ([1, 1, 1, 0.5], False), (np.array([1, 1, 1, 0], dtype=complex), False),
])
def test_contacts_are_booleans_or_zero_one_never_truthiness(anymal_b, contacts, accepted):
    oracle = latentctl.StabilityOracle(anymal_b)
    if accepted:  # read as the booleans they stand for: LF, LH, RF down, RH lifted
        got = oracle.check(anymal_b.standing, [0, 0, -9.81], contacts)
        want = oracle.check(anymal_b.standing, [0, 0, -9.81], [True, True, True, False])
        assert got["stable"] == want["stable"] and got["depth"] == want["depth"]
        np.testing.assert_array_equal(got["forces"], want["forces"])
        assert np.all(got["forces"][3] == 0) and np.abs(got["forces"][:3]).sum() > 100.0  # RH carries nothing
    else:
        with pytest.raises(ValueError, match="contacts: expected booleans"):
            oracle.check(anymal_b.standing, [0, 0, -9.81], contacts)


@pytest.mark.parametrize("argv, flag", [
    (["generate", "--out", "x", "--workers", "0"], "--workers"), (["generate", "--out", "x", "--workers", "-3"], "--workers"),
    (["generate", "--out", "", "--n", "5"], "--out"), (["generate", "--out", "x", "--n", "1e20"], "--n"),
    (["bench", "r", "--data", "d", "--states", "-5"], "--states"), (["bench", "r", "--data", "d", "--states", "0"], "--states"),
    (["train", "--data", "d", "--out", "r", "--max-train-states", "0"], "--max-train-states"),
])
def test_cli_rejects_bad_counts_and_empty_paths_up_front(argv, flag, capsys):
    from latentctl.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert f"argument {flag}:" in err[-1]


@pytest.mark.parametrize("argv, message", [
    (["generate", "--n", "10", "--out", "{file}"], "argument --out: '{file}' exists and is not a directory"),
    (["generate", "--n", "10", "--out", "{file}/sub"], "argument --out: '{file}/sub' lies under"),
    (["reproduce", "--quick", "--out", "{file}"], "argument --out: '{file}' exists and is not a directory"),
    (["export", "run", "--out", "{dir}"], "argument --out: '{dir}' is a directory, expected a file name"),
    (["generate", "--n", "10", "--out", "{dir}/d", "--config", "{list}"], "must hold a table of parameters, got a list"),
    (["generate", "--n", "10", "--out", "{dir}/d", "--set", "n=abc"], "generation parameter n must be an integer"),
    (["generate", "--n", "10", "--out", "{dir}/d", "--set", "friction"], "--set expects KEY=VALUE"),
    (["train", "--data", "{dir}", "--out", "{dir}/r", "--device", "meta"], "device must be 'cpu', 'cuda' or 'cuda:N'"),
    (["train", "--data", "{dir}", "--out", "{dir}/r", "--lr", "inf"], "lr must be positive and finite, got inf"),
])
def test_cli_errors_are_one_line_and_exit_code_2(tmp_path, capsys, argv, message):
    """Reliability item 17: these gave tracebacks and exit code 1."""
    from latentctl.cli import main

    (tmp_path / "file").write_text("")
    (tmp_path / "list.json").write_text("[1, 2]")
    names = {"file": str(tmp_path / "file"), "dir": str(tmp_path), "list": str(tmp_path / "list.json")}
    argv = [a.format(**names) for a in argv]
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's usage errors
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and message.format(**names) in err[-1]
    assert not any("Traceback" in line for line in err)


def test_a_diverged_training_says_so(tmp_path, capsys):
    """Reliability item 18: `--lr 1e6` ended in "No such file ... run.json"."""
    from latentctl.cli import main
    from latentctl.data import generate, make_config

    data = generate(make_config(n=120, shard_size=120), tmp_path / "data", workers=1, progress=False)
    code = main(["train", "--data", str(data.path), "--out", str(tmp_path / "run"), "--lr", "1e6", "--epochs", "3",
                 "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "training diverged at epoch" in err and "lower --lr" in err


def test_two_generate_runs_into_one_directory_refuse_instead_of_colliding(tmp_path):
    """The second run would delete the first one's temporary shards: it is refused, naming the directory."""
    import fcntl

    from latentctl.data import generate, make_config
    from latentctl.data.generate import LOCK_NAME

    out = tmp_path / "data"
    out.mkdir()
    with open(out / LOCK_NAME, "w") as held:                 # another generate holds the directory
        fcntl.flock(held, fcntl.LOCK_EX)
        with pytest.raises(ValueError, match="being written by another `latentctl generate`"):
            generate(make_config(n=48, shard_size=48, seed=1), out, progress=False)
    ds = generate(make_config(n=48, shard_size=48, seed=1), out, progress=False)   # free again: it runs
    assert len(ds.columns("train")["q"]) + len(ds.columns("test")["q"]) == 48


def _four_leg_urdf(base_mass: str, leg_mass: str | None = None) -> str:
    leg_inertial = (f'<inertial><mass value="{leg_mass}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>'
                    "</inertial>") if leg_mass is not None else ""
    legs = "".join(
        f'<link name="{leg}_FOOT">{leg_inertial}</link><joint name="{leg}_HAA" type="revolute"><parent link="base"/>'
        f'<child link="{leg}_FOOT"/><origin xyz="0.3 0.2 -0.4"/><axis xyz="1 0 0"/>'
        '<limit lower="-1" upper="1" effort="40" velocity="5"/></joint>' for leg in ("LF", "LH", "RF", "RH"))
    return (f'<robot name="m"><link name="base"><inertial><mass value="{base_mass}"/>'
            '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>' + legs + "</robot>")


def test_degenerate_masses_are_refused_naming_the_link(tmp_path):
    """A URDF without mass would give a NaN CoM and NaN forces; a negative mass is refused with its link."""
    path = tmp_path / "m.urdf"
    path.write_text(_four_leg_urdf("10", "0.5"))
    assert latentctl.load_robot(str(path)).total_mass == pytest.approx(12.0)
    path.write_text(_four_leg_urdf("0"))
    with pytest.raises(ValueError, match="'m' has no mass"):
        latentctl.load_robot(str(path))
    path.write_text(_four_leg_urdf("10", "-1"))
    with pytest.raises(ValueError, match="link 'LF_FOOT' has mass -1"):
        latentctl.load_robot(str(path))
    # urdfdom drops a mass it cannot parse with only a message on stderr: the link would weigh nothing
    for typo in ("nan", "abc", "1O", "", "inf", "1e400"):
        path.write_text(_four_leg_urdf("10", typo))
        with pytest.raises(ValueError, match=f"link 'LF_FOOT' has the mass '{typo}', expected a finite number"):
            latentctl.load_robot(str(path))


# --- Wrong answers in silence: the accepted ranges of mu and tau_max (items 5, 6, 11) -------------------------

def _reference_labels(robot: latentctl.Robot, q, g, contacts, mu: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """HiGHS labels and depths of tests/reference/statics.py, on Pinocchio's kinematics."""
    from reference import statics as ref
    from reference.pinocchio_ref import PinocchioReference

    pin = PinocchioReference(robot.urdf_path, tuple(robot.foot_names))
    stable, depth = np.empty(len(q), dtype=bool), np.empty(len(q))
    for i in range(len(q)):
        args = (pin.foot_positions(q[i]), contacts[i], pin.center_of_mass(q[i]), pin.total_mass(), g[i],
                pin.foot_jacobians(q[i]), pin.gravity_torques(q[i], g[i]))
        stable[i] = ref.feasibility_lp(*args, mu=mu, tau_max=tau)["stable"]
        depth[i] = ref.depth_lp(*args, mu=mu, tau_max=tau, unilateral=False)
    return stable, depth


def test_large_and_infinite_torque_limits_keep_stable_states_stable(anymal_b):
    """Item 5: at 1e6-1e20 N m the lp backend called stable states unstable (a depth of +18.6 N became
    -3896 N, "optimal"), and at 1e20 even standing on four feet. inf now means "no limit"."""
    q, g, contacts = random_static_states(anymal_b, 2000, seed=51)
    at40 = latentctl.StabilityOracle(anymal_b, torque_limit=40.0).check_batch(q, g, contacts, forces=False)
    free = latentctl.StabilityOracle(anymal_b, torque_limit=np.inf).check_batch(q, g, contacts, forces=False)
    assert 0.3 < at40["stable"].mean() < 0.9
    for tau in (1e6, 1e9, 1e14, 1e20):
        got = latentctl.StabilityOracle(anymal_b, torque_limit=tau).check_batch(q, g, contacts, forces=False)
        assert got["stable"][at40["stable"]].all(), tau
        np.testing.assert_array_equal(got["stable"], free["stable"])  # no state needs 1e6 N m
        np.testing.assert_allclose(got["depth"], free["depth"], rtol=1e-9, atol=1e-9)
    standing = latentctl.StabilityOracle(anymal_b, torque_limit=1e20).check(anymal_b.standing, G0, ALL)
    assert standing["stable"] and standing["depth"] > 1.0


@pytest.mark.parametrize("mu, tau", [(1e-6, 40.0), (1e6, 40.0), (0.5, 1e9), (0.5, np.inf), (1e6, np.inf)])
def test_labels_at_the_ends_of_the_accepted_ranges_match_the_reference(anymal_b, mu, tau):
    """Items 5, 6: at mu = 1e-9 the pyramid's faces lost their normal component to rounding, and large
    limits swamped the simplex; both ends of the accepted ranges now agree with HiGHS."""
    q, g, contacts = random_static_states(anymal_b, 150, seed=52, spread=0.35)
    got = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=tau).check_batch(q, g, contacts, margin=True)
    want_stable, want_depth = _reference_labels(anymal_b, q, g, contacts, mu, tau)
    clear = np.abs(want_depth) > 1e-6
    assert clear.mean() > 0.95 and 0.3 < want_stable.mean() <= 1.0
    np.testing.assert_array_equal(got["stable"][clear], want_stable[clear])
    np.testing.assert_allclose(got["depth"], want_depth, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(got["margin"] > 0, got["stable"])  # the region agrees with the label


def test_labels_are_monotone_in_friction_and_torque_limit(anymal_b):
    """Property, over 10,000 seeded states: raising mu or tau_max never turns a stable state unstable."""
    q, g, contacts = random_static_states(anymal_b, 10_000, seed=53, spread=0.35, max_tilt=0.5)
    for name, values in (("friction", (1e-6, 1e-3, 0.1, 0.5, 1.0, 3.0, 10.0, 1e3, 1e6)),
                         ("torque_limit", (0.0, 5.0, 20.0, 40.0, 100.0, 1e3, 1e6, 1e9, 1e14, np.inf))):
        counts, before = [], None
        for v in values:
            stable = latentctl.StabilityOracle(anymal_b, **{name: v}).check_batch(q, g, contacts, forces=False)["stable"]
            if before is not None:
                assert not (before & ~stable).any(), (name, v, int((before & ~stable).sum()))
            before = stable
            counts.append(int(stable.sum()))
        assert counts[-1] - counts[0] > 500, (name, counts)  # the parameter binds on these states


def test_ipopt_pyramid_agrees_with_lp_at_the_ends_of_the_ranges(anymal_b):
    q, g, contacts = random_static_states(anymal_b, 40, seed=54, spread=0.3)
    for mu, tau in ((1e6, 40.0), (0.5, np.inf), (1e-6, 1e9)):
        lp = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=tau).check_batch(q, g, contacts)
        ip = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=tau, backend="ipopt",
                                       cone="pyramid").check_batch(q, g, contacts)
        clear = np.abs(lp["depth"]) > 1e-6
        assert clear.mean() > 0.9
        np.testing.assert_array_equal(ip["stable"][clear], lp["stable"][clear])


@pytest.mark.parametrize("kwargs, match", [
    (dict(friction=1e-9), r"friction must be a Coulomb coefficient in \[1e-06, 1e\+06\], got 1e-09"),
    (dict(friction=1e7), "friction must be a Coulomb coefficient in"),
    (dict(friction=1e100), "friction must be a Coulomb coefficient in"),
    (dict(friction=np.inf), "friction must be a Coulomb coefficient in"),
    (dict(friction=0.0), "friction must be a Coulomb coefficient in"),
    (dict(cone_edges=65), r"cone_edges must be in \[3, 64\], got 65"),
    (dict(cone_edges=1000), r"cone_edges must be in \[3, 64\], got 1000"),
    (dict(torque_limit=np.nan), "torque_limit must be nonnegative"),
    (dict(torque_limit=-np.inf), "torque_limit must be nonnegative"),
    (dict(torque_limit="40"), r"torque_limit: expected a real scalar or shape \(12,\)"),
    (dict(torque_limit=np.full((2, 12), 40.0)), r"torque_limit: expected a real scalar or shape \(12,\) \[N m\], got shape \(2, 12\)"),
    (dict(torque_limit=40 + 1j), r"torque_limit: expected a real scalar"),
])
def test_parameters_outside_their_ranges_are_refused_by_name(anymal_b, kwargs, match):
    with pytest.raises(ValueError, match=match):
        latentctl.StabilityOracle(anymal_b, **kwargs)


@pytest.mark.parametrize("tau", [40, np.float32(40), np.int64(40), np.array(40.0), [40.0] * 12, np.full(12, 40, np.int32)])
def test_torque_limits_of_any_real_type_are_accepted(anymal_b, tau):
    """Item 11: np.float32(40) was refused with a message about shapes."""
    oracle = latentctl.StabilityOracle(anymal_b, torque_limit=tau)
    np.testing.assert_array_equal(oracle.torque_limits, np.full(12, 40.0))


def test_complex_joint_angles_are_refused(anymal_b):
    """Item 11: complex angles passed with only NumPy's ComplexWarning (the imaginary part dropped)."""
    oracle = latentctl.StabilityOracle(anymal_b)
    with pytest.raises(ValueError, match="q: expected real values, got the complex dtype 'complex128'"):
        oracle.check(anymal_b.standing.astype(complex), G0, ALL)
    with pytest.raises(ValueError, match="g_b: expected real values"):
        anymal_b.gravity_torques(anymal_b.standing, np.array([0, 0, -9.81], dtype=complex))


def test_inverse_kinematics_reports_solutions_outside_the_joint_limits(anymal_b):
    """Reliability item 10: IK returned converged=True with a joint outside the robot's limits."""
    q_out = anymal_b.standing.copy()
    q_out[0] = anymal_b.upper_limits[0] + 0.15          # LF hip abduction past its limit
    inside = anymal_b.standing.copy()
    inside[3] += 0.05                                     # LH within its limits
    targets = anymal_b.foot_positions(np.where(np.arange(12) < 3, q_out, inside))
    q, converged, residual = anymal_b.inverse_kinematics(targets, anymal_b.standing)
    assert residual.max() < 1e-10                          # every foot is reached...
    assert q[0] > anymal_b.upper_limits[0]                 # ...LF only past its limit
    np.testing.assert_array_equal(converged, [False, True, True, True])
