"""Would a reflex catch a sideways push mid-swing? (docs/walking.md, "Push recovery".)

Tracks a planned walk (`latentctl walk ... --out W`) with the balance controller until `delay` seconds after
a push, then, for the reflexes, replaces the rest of the plan by a pose held on four feet: the swinging foot
put straight down (`down`), or down and `--out-step` metres outward towards the push (a step into it),
the base optionally lowered by `--crouch` metres (a smaller lever for the ground's friction), reached in
0.1 s. `none` keeps the plan. Prints one JSON line per force: survived, largest |roll| after the push.

    python tools/push_reflex.py W --forces 140 160 200 --reflex none down [--out-step 0.1] [--crouch 0.08]

`--standing` pushes the robot standing still on four feet at the walk's first pose instead (the balance
controller holding it; no reflex, there being no swinging foot): the bound of a robot that has every foot
down when the push comes.

An estimate of the impulse that tips the robot over its support edge (printed with --bound): the base's
kinetic energy about the edge, (J h)^2 / (2 m (d^2 + h^2)), against the potential barrier
m g (sqrt(d^2 + h^2) - h), with h the CoM's height over the held feet and d its distance from the edge it
is pushed towards, both at the push.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from latentctl.constants import RATE_HZ
from latentctl.data.config import robot_from
from latentctl.sim.mujoco_sim import Push, Simulation
from latentctl.sim.controllers import TrackingConfig, make_controller
from latentctl.experiments.walk_sim import load_walk


def tipping_impulse(robot, q: np.ndarray, contacts: np.ndarray, direction: float) -> dict[str, float]:
    """The point-mass estimate of the module docstring [N s] for a push along +y (direction 1) or -y (-1)."""
    feet, com = robot.foot_positions(q), robot.center_of_mass(q)
    held = np.flatnonzero(contacts)
    h = float(com[2] - feet[held, 2].mean())
    ring = held[np.argsort(np.arctan2(feet[held, 1] - com[1], feet[held, 0] - com[0]))]
    # the support polygon's edge that the push drives the CoM over: the one its ray along y leaves through
    exit_t, d = np.inf, np.nan
    for a, b in zip(ring, np.roll(ring, -1)):
        pa, pb = feet[a, :2], feet[b, :2]
        normal = np.array([pb[1] - pa[1], pa[0] - pb[0]]) / np.linalg.norm(pb - pa)   # outward (counter-clockwise ring)
        if normal[1] * direction > 0:
            distance = float((pa - com[:2]) @ normal)      # from the CoM to the edge's line
            if distance / (normal[1] * direction) < exit_t:
                exit_t, d = distance / (normal[1] * direction), distance
    m, r = float(robot.total_mass), float(np.hypot(d, h))
    return {"height_m": h, "edge_distance_m": d, "impulse_Ns": float(np.sqrt(2 * m * r * r * m * 9.81 * (r - h)) / h)}


def run(plan: dict, meta: dict, robot, force: float, reflex: str, at: float, duration: float, delay: float,
        out_step: float, crouch: float, seconds_after: float) -> dict:
    """One pushed simulation of the walk (plan, meta: `load_walk`'s) with `reflex` ('none' or 'down')."""
    rate = float(meta.get("rate_hz", RATE_HZ))
    mu = float(meta["oracle"]["friction"])
    tracking = TrackingConfig(controller="balance").for_robot(robot)
    sim = Simulation(robot, friction=mu)
    k_react, k_end = int(round((at + delay) * rate)), min(len(plan["q"]), int(round((at + seconds_after) * rate)))
    whole = {k: plan[k] for k in ("feet", "com", "contacts")}
    sim.start(plan["q"][0], make_controller(tracking, whole, rate, friction=mu), rate,
              pushes=[Push(at, force, "y", duration)])
    if reflex == "none":
        sim.track(plan["q"][1:k_end])
    else:
        sim.track(plan["q"][1:k_react + 1])
        q_now, held = plan["q"][k_react], plan["contacts"][k_react].astype(bool)
        feet = robot.foot_positions(q_now)
        feet[~held, 2] = feet[held, 2].mean()          # the swinging foot straight down, onto the held feet's plane
        feet[~held, 1] += out_step * np.sign(force)    # ... and outward, towards the push
        feet[:, 2] += crouch                           # the base lower by `crouch`
        q_hold = robot.inverse_kinematics(feet, q_now)[0]
        ramp = int(0.1 * rate)
        u = np.arange(1, ramp + 1)[:, None] / ramp
        traj = np.vstack([q_now + (q_hold - q_now) * u, np.repeat(q_hold[None], max(1, k_end - k_react - ramp), 0)])
        piece = np.vstack([q_now[None], traj])
        hold = {"feet": robot.foot_positions(piece), "com": robot.center_of_mass(piece),
                "contacts": np.vstack([held[None], np.ones((len(traj), 4), dtype=bool)])}
        sim.track(traj, controller=make_controller(tracking, hold, rate, friction=mu))
    r = sim.result()
    after = int(round(at * rate))
    return {"force_N": force, "impulse_Ns": force * duration, "reflex": reflex, "out_step_m": out_step,
            "crouch_m": crouch, "survived": not r.fell, "fall_time_s": r.fall_time,
            "max_abs_roll_rad": float(np.abs(r.base_rpy[after:, 0]).max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("walk", help="a walk directory of `latentctl walk`")
    ap.add_argument("--forces", type=float, nargs="+", default=[140.0, 160.0, 200.0], help="[N], sign: direction along y")
    ap.add_argument("--reflex", nargs="+", default=["none", "down"], choices=["none", "down"])
    ap.add_argument("--at", type=float, default=10.0, help="push time [s] (default 10: mid-swing of RH)")
    ap.add_argument("--duration", type=float, default=0.2, help="[s]")
    ap.add_argument("--delay", type=float, default=0.05, help="detection delay before the reflex [s]")
    ap.add_argument("--out-step", type=float, default=0.0, help="[m] the swinging foot put down this far outward")
    ap.add_argument("--crouch", type=float, default=0.0, help="[m] the base lowered by this")
    ap.add_argument("--seconds-after", type=float, default=4.0, help="[s] simulated after the push")
    ap.add_argument("--bound", action="store_true", help="also print the tipping-impulse estimate at the push")
    ap.add_argument("--standing", action="store_true",
                    help="push the robot standing still on four feet at the walk's first pose instead of walking")
    a = ap.parse_args()
    plan, meta = load_walk(a.walk)
    robot = robot_from({"robot": meta["robot"], **meta.get("robot_files", {})})
    if a.standing:  # no foot swings: the reflexes have nothing to put down, so the plan is only kept
        a.reflex = ["none"]
        steps = int(round((a.at + a.seconds_after) * float(meta.get("rate_hz", RATE_HZ)))) + 1
        q = np.repeat(plan["q"][:1], steps, axis=0)
        plan = {"q": q, "feet": robot.foot_positions(q), "com": robot.center_of_mass(q),
                "contacts": np.ones((steps, 4), dtype=bool)}
    if a.bound:
        k = int(round(a.at * float(meta.get("rate_hz", RATE_HZ))))
        for direction in (1.0, -1.0):
            print(json.dumps({"direction": f"{direction:+g}y",
                              **tipping_impulse(robot, plan["q"][k], plan["contacts"][k].astype(bool), direction)}))
    for force in a.forces:
        for reflex in a.reflex:
            print(json.dumps(run(plan, meta, robot, force, reflex, a.at, a.duration, a.delay, a.out_step, a.crouch,
                                 a.seconds_after)), flush=True)


if __name__ == "__main__":
    main()
