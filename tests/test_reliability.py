"""Crashes of the interpreter that must not happen (reliability issue, items 1-4). Each case runs in a fresh
interpreter, so that a crash fails its test instead of ending the test run."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import latentctl


def run_python(code: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout)


def test_threads_on_both_backends_match_serial_results():
    """MUMPS (under the ipopt backend) is not thread-safe: every solve is serialised across the process."""
    out = run_python("""
        import threading, numpy as np, latentctl
        robot = latentctl.load_robot("anymal_b")
        q = robot.standing + 0.05 * np.random.default_rng(0).standard_normal((12, 12))
        g, contacts = [0.0, 0.0, -9.81], [1, 1, 1, 0]
        def labels(backend):
            o = latentctl.StabilityOracle(robot, backend=backend)
            return [(bool(r["stable"]), round(float(r["violation"]), 9)) for r in (o.check(qi, g, contacts) for qi in q)]
        serial = {b: labels(b) for b in ("lp", "ipopt")}
        results = {}
        def work(k, backend):
            results[k, backend] = labels(backend)
        threads = [threading.Thread(target=work, args=(k, b)) for k in range(4) for b in ("lp", "ipopt")]
        [t.start() for t in threads]
        [t.join() for t in threads]
        assert len(results) == 8 and all(v == serial[b] for (k, b), v in results.items())
        print("ok", sum(s for s, _ in serial["ipopt"]))
    """)
    assert out.returncode == 0 and out.stdout.startswith("ok"), out.stderr[-2000:]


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
    if accepted:
        assert oracle.check(anymal_b.standing, [0, 0, -9.81], contacts)["stable"] in (True, False)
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
