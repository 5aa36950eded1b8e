"""The dynamic-gait controller in MuJoCo (latentctl.sim.locomotion, `latentctl locomote`): a short trot that
does not fall and moves at its command, a trot in place that stays put, the controller protocol, the command
line and its files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from latentctl.experiments.locomote import locomote
from latentctl.sim.locomotion import GaitController, LocomotionConfig

pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra (scripts/setup.sh installs it)")


@pytest.fixture(scope="module")
def trot(anymal_b):
    return locomote(anymal_b, LocomotionConfig(speed=0.5), seconds=3.0, render=False)


def test_a_short_trot_moves_at_its_command_without_falling(trot):
    m = trot["metrics"]
    assert not m["fell"]
    assert m["speed_m_s"] == pytest.approx(0.5, rel=0.2)
    assert m["contacts_as_scheduled"] > 0.95      # the feet lift off and land within milliseconds of schedule
    assert m["slip_per_contact_phase_m"]["median"] < 0.005
    assert m["mpc"]["solved"] > 0.99 and m["mpc"]["replans"] >= 300   # 100 Hz over 3 s
    assert m["oracle"]["feasible"] > 0.9          # the plans' forces hold by the dynamic oracle
    states = m["oracle"]["simulated_states"]       # and the simulated motion itself, on 5 mm patches
    assert states["states"] > 300 and states["feasible"] > 0.95 and states["two_feet_feasible"] > 0.95
    assert states["impacts"] < 0.1
    assert m["mpc"]["control_step_ms"]["median"] > 0 and m["real_time_factor"] > 0


@pytest.mark.parametrize("gait", ["pace", "bound"])
def test_pace_and_bound_run_at_their_short_cycles(anymal_b, gait):
    """On two lateral (pace) or two end (bound) feet the body cannot resist rolling (pitching): their defaults swing
    0.12 s; at the trot's 0.28 s both fell within 0.5 s."""
    m = locomote(anymal_b, LocomotionConfig(gait=gait, speed=0.3), seconds=1.5, render=False)["metrics"]
    assert not m["fell"] and m["forward_distance_m"] > 0.1


def test_trotting_in_place_stays_put(anymal_b):
    m = locomote(anymal_b, LocomotionConfig(speed=0.0), seconds=2.0, render=False)["metrics"]
    assert not m["fell"] and abs(m["forward_distance_m"]) < 0.05 and abs(m["lateral_drift_m"]) < 0.05


def test_the_controller_keeps_the_protocol(anymal_b):
    """The plant's Controller protocol (reset(sim), torque(sim, sample, q_ref, tau_ff)); the trots above ran
    through Simulation.run."""
    controller = GaitController(anymal_b, LocomotionConfig(gait="pace"))
    assert controller.gait.name == "pace" and callable(controller.reset) and callable(controller.torque)
    with pytest.raises(ValueError, match="gait"):
        GaitController(anymal_b, LocomotionConfig(gait="gallop"))
    for bad, match in ((dict(lift_slope=7.0), "lift_slope"), (dict(speed=float("nan")), "finite"),
                       (dict(swing_control="ik"), "swing_control"), (dict(reach=(0.3, 0.0)), "reach")):
        with pytest.raises(ValueError, match=match):
            LocomotionConfig(**bad)


def test_locomote_command_writes_its_files(tmp_path, capsys):
    from latentctl.cli import main

    out = tmp_path / "w"
    assert main(["locomote", "--seconds", "1", "--speed", "0.3", "--no-render", "--out", str(out)]) == 0
    report = json.loads((out / "locomotion.json").read_text())
    assert report["gait"]["name"] == "trot" and report["config"]["speed"] == 0.3
    with np.load(out / "locomotion.npz") as z:
        assert z["base_position"].shape[1] == 3 and z["mpc_forces"].shape[1:] == (4, 3)
    assert "speed" in capsys.readouterr().out
    with pytest.raises(SystemExit) as bad:
        main(["locomote", "--gait", "gallop"])
    assert bad.value.code == 2


def test_the_ground_plane_follows_the_feet(anymal_b):
    """The plane through the feet's last stance positions (ramps, steps): exact for feet on a plane, flat at their
    mean height when they are collinear."""
    controller = GaitController(anymal_b)
    xy = np.array([[0.35, 0.2], [-0.35, 0.2], [0.35, -0.2], [-0.35, -0.2]])
    controller.touched = np.column_stack([xy, 0.1 + 0.17 * xy[:, 0] - 0.05 * xy[:, 1]])
    np.testing.assert_allclose(controller._ground_plane(), (0.17, -0.05, 0.1), atol=1e-12)
    controller.touched = np.column_stack([np.linspace(0, 1, 4), np.zeros(4), [0.0, 0.1, 0.2, 0.3]])
    assert controller._ground_plane() == (0.0, 0.0, pytest.approx(0.15))


def test_the_ground_under_loaded_feet_is_the_floor(anymal_b):
    """MuJoCo's soft contacts let ANYmal B's loaded feet sink by millimetres; the controller's ground (footholds'
    heights, the body's reference) is the floor's surface under them, not the sunk feet."""
    from latentctl.sim.mujoco_sim import Simulation

    sim, controller = Simulation(anymal_b), GaitController(anymal_b)
    sim.start(anymal_b.standing, controller)       # settles on all four feet
    feet = controller._measure(sim)["feet"]
    assert np.all(feet[:, 2] < -1e-3)              # the spheres' lowest points, sunk into the floor
    np.testing.assert_allclose(controller._ground_points(sim, feet)[:, 2], 0.0, atol=2e-4)


def _straight_reference(robot, speed: float, gait):
    """A reference of the standing pose moving straight at `speed` [m/s] with the gait's contacts (no model)."""
    from latentctl.control.reference import MotionReference
    from latentctl.constants import G_WORLD

    rate = 100.0
    n = int(round(gait.cycle * rate))
    v = np.zeros((n, 6 + robot.nq))
    v[:, 0] = speed
    return MotionReference.from_motion(robot, np.tile(robot.standing, (n, 1)), np.tile(G_WORLD, (n, 1)), v,
                                       gait.contacts_at(np.arange(n) / rate), rate)


def test_a_reference_drives_the_controller_instead_of_its_command(anymal_b):
    """The command says stand still; the reference says 0.3 m/s: the robot follows the reference (its velocity, and
    the footholds it gives, the plan's feet at touch-down relative to the CoM travel until then)."""
    config = LocomotionConfig(speed=0.0)
    reference = _straight_reference(anymal_b, 0.3, config.make_gait())
    report = locomote(anymal_b, config, seconds=3.0, render=False, reference=reference)
    m = report["metrics"]
    assert report["reference"] == "plan" and not m["fell"]
    assert m["forward_distance_m"] / 3.0 == pytest.approx(0.3 * (3.0 - 0.5) / 3.0, rel=0.25)   # the 1 s ramp
    assert m["speed_per_cycle_m_s"][-1] == pytest.approx(0.3, rel=0.1)
    assert m["contacts_as_scheduled"] > 0.95


def test_a_reference_of_another_cycle_or_schedule_is_refused(anymal_b):
    from latentctl import gait as gaits

    with pytest.raises(ValueError, match="cycle"):
        GaitController(anymal_b, LocomotionConfig(), _straight_reference(anymal_b, 0.3, gaits.trot(cycle=0.6)))
    with pytest.raises(ValueError, match="contacts"):
        GaitController(anymal_b, LocomotionConfig(gait="pace", cycle=0.7, duty=0.6),
                       _straight_reference(anymal_b, 0.3, gaits.trot()))
