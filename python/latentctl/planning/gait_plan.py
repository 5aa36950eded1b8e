"""A dynamic gait's cycle planned in latent space (docs/trot.md): the latent trajectory of a model of motion whose
decoded poses make one periodic cycle of the gait at a commanded velocity, every sample's dynamic feasibility held
by the motion head and checked by the dynamic oracle.

The plan is N = cycle * rate latents Z (N, k), periodic (sample N is sample 0). Each is decoded (x of
`x_layout(..., motion=True)`) into joint angles q, gravity in the base frame g_b and a base velocity (linear and
angular, base frame). The plan's motion is what those make: v = (the decoded base velocity, Δq), a = Δv, with Δ the
periodic central difference over dt = 1 / rate (the core's convention). The decoder's own joint-rate and
acceleration blocks are only held to them: a decoder's v and a need not be the motion its poses make, and with
them in place of the differences a plan checked 100 % feasible whose own motion was 30 % feasible. The feet and
CoM are the forward kinematics of q (planning.kinematics). With up = -g_b / |g_b| and c_i the gait's contact
flags at the sample's time, the loss is the weighted sum of

- command: the cycle's mean base velocity, horizontal (v_b less its part along up), against the command
  (forward, lateral), its mean vertical velocity against 0 (a periodic height), its mean yaw rate (ω·up) against
  the command;
- slip: a stance foot at rest in the world, |v_b + ω_b × p_i + Δp_i|² [m²/s²] (base frame, p_i the foot), where
  it stands at the sample and both its neighbours;
- ground: the stance feet on the ground, (h - (-p_i·up))² [m²], h the base's height over the ground (its vertical
  velocity integrated, averaging the standing pose's);
- clearance: a swing foot at least clearance · sin(π u) above the ground (u its swing phase), hinged [m²];
- joint_rates, accelerations: the decoded joint rates and accelerations against the plan's [rad²/s², ...];
- attitude: gravity's direction against its rotation by ω (Δg_b = -ω × g_b), over |g|²;
- level: the base's tilt, |up_xy|²;
- feasible: the motion head's BCE against feasible on the plan's motion (models.motion_head,
  planning.dynamics.motion_features);
- oracle: the dynamic oracle's own gradient, each sample's depth [N] (planning.dynamics.dynamic_depth, the
  dataset's patches) hinged at DEPTH_TARGET: the head alone left 6-14 % of the samples of three of five plans
  infeasible; with the oracle's pull (and the slip term ten times heavier, without which the oracle's pull slid
  the stance feet) none of four, 3 % of A1's;
- smooth: |z_(k+1) - z_k|² (latent units).

Descended by Adam (the terms' scales differ by orders; plain gradient steps crawled on the slip term while the
consistency terms diverged), in two phases (CyclePlanConfig.kinematic_share): first the cycle's kinematics alone
(KINEMATIC_WEIGHTS), then everything. With `iterations=0` the plan is the starting latents unchanged: the constant-latent
ablation (a robot that trots in place when they encode standing). A horizon (HorizonPlanner, the closed loop) is
the same loss over one cycle's samples from a gait time, not periodic (one-sided differences at its ends), held to
the measured state at its start and to the cycle's latent at its end.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
import torch
import torch.nn.functional as F

from latentctl.constants import G_WORLD
from latentctl.gait import GaitSequence
from latentctl.layout import layout_slices, x_layout
from latentctl.planning.dynamics import dynamic_depth, motion_features
from latentctl.planning.kinematics import feet_and_com

if TYPE_CHECKING:
    import latentctl
    from latentctl.gait import Gait
    from latentctl.models import LatentModel
    from latentctl.models.motion_head import MotionHead

#: the loss terms, in the order they are reported; 'start' and 'end' only of a horizon (HorizonPlanner)
TERMS = ("command", "slip", "ground", "clearance", "joint_rates", "accelerations", "attitude", "level", "feasible",
         "oracle", "smooth", "start", "end")
#: [N] the oracle term climbs each sample's dynamic depth to this (a hinge: a sample deep enough stops)
DEPTH_TARGET = 5.0
#: the kinematic phase's weights (CyclePlanConfig.kinematic_share), over the config's
KINEMATIC_WEIGHTS = {"feasible": 0.0, "oracle": 0.0, "slip": 10.0, "command": 1000.0}


@dataclass(frozen=True)
class CyclePlanConfig:
    """The command and the descent of one planned cycle (module docstring)."""

    speed: float = 0.5            #: [m/s] forward command (the base's heading)
    lateral: float = 0.0          #: [m/s]
    yaw_rate: float = 0.0         #: [rad/s]
    #: [Hz] samples of the plan (at 100 Hz the accelerations' differences were noisier, and 33 % of a plan's
    #: samples ended infeasible)
    rate: float = 50.0
    iterations: int = 1200        #: Adam steps in all (0: the starting latents, the constant-latent ablation)
    lr: float = 0.03              #: Adam's step size [latent units], the kinematic phase's
    #: the share of the steps that plan the cycle's kinematics first (KINEMATIC_WEIGHTS: no feasibility, the slip and
    #: the command lighter); the rest add the feasibility at a third of the step size. In one phase the swing feet
    #: stayed within 1-2 cm of the ground: lifting them in the decoder's latent directions moves the stance legs, and
    #: the feasibility terms and a heavy slip term never let them up
    kinematic_share: float = 0.5
    clearance: float = 0.08       #: [m] the swing foot's least height at mid-swing: ANYmal B's, scaled with the robot
    #: each term's weight (TERMS); weights of the module docstring's units
    weights: dict[str, float] = field(default_factory=lambda: {
        "command": 1e4, "slip": 1000.0, "ground": 100.0, "clearance": 100.0, "joint_rates": 0.01,
        "accelerations": 1e-4, "attitude": 1.0, "level": 1.0, "feasible": 0.1, "oracle": 0.1, "smooth": 0.1,
        "start": 10.0,
        "end": 1.0})
    seed: int = 0                 #: of the starting latents' jitter
    #: the starting latents' seeded noise (latent units); the gait's contacts already break a constant start's symmetry
    jitter: float = 0.0

    def __post_init__(self) -> None:
        numbers = (self.speed, self.lateral, self.yaw_rate, self.rate, self.lr, self.clearance, self.jitter)
        if not np.all(np.isfinite(numbers)):
            raise ValueError(f"CyclePlanConfig: finite numbers expected, got {self}")
        if not (self.rate > 0 and self.iterations >= 0 and self.lr > 0 and self.clearance >= 0 and self.jitter >= 0):
            raise ValueError("CyclePlanConfig: rate > 0, iterations >= 0, lr > 0, clearance >= 0 and jitter >= 0 "
                             "expected")
        if not 0.0 <= self.kinematic_share <= 1.0:
            raise ValueError(f"CyclePlanConfig.kinematic_share in [0, 1] expected, got {self.kinematic_share}")
        unknown = set(self.weights) - set(TERMS)
        if unknown or any(not (np.isfinite(w) and w >= 0) for w in self.weights.values()):
            raise ValueError(f"CyclePlanConfig.weights: nonnegative weights of {TERMS} expected, got {self.weights}")


@dataclass
class CyclePlan:
    """One planned cycle: latents z (N, k) and their decoded motion, q (N, nq) [rad], g_b (N, 3) [m/s²], v and a
    (N, 6 + nq) (the core's convention), the gait's contacts (N, 4) at t = k / rate; the loss terms' final values
    and histories, the descent's time [s], and, when checked, the dynamic oracle's verdict per sample."""

    z: np.ndarray
    q: np.ndarray
    g_b: np.ndarray
    v: np.ndarray
    a: np.ndarray
    contacts: np.ndarray
    rate: float
    losses: dict[str, float]
    history: dict[str, list[float]]
    seconds: float
    head_feasible: np.ndarray | None = None
    oracle_feasible: np.ndarray | None = None

    def summary(self) -> dict[str, Any]:
        """What a report records: the samples, the losses, the motion's mean velocity and the feasibility."""
        up = -self.g_b / np.linalg.norm(self.g_b, axis=1, keepdims=True)
        vb = self.v[:, :3]
        horizontal = vb - up * np.sum(vb * up, axis=1, keepdims=True)
        out: dict[str, Any] = {"samples": int(len(self.z)), "rate_hz": float(self.rate), "seconds": self.seconds,
                               "losses": self.losses, "mean_velocity_m_s": horizontal.mean(axis=0).tolist()}
        if self.head_feasible is not None:
            out["head_feasible"] = float(np.mean(self.head_feasible))
        if self.oracle_feasible is not None:
            out["oracle_feasible"] = float(np.mean(self.oracle_feasible))
        return out


class CycleProblem:
    """The loss of one cycle (module docstring) for a model of motion, its robot and motion head, the gait and the
    command; `torque_limit` [N m] and `patch_radius` [m] are the dataset's (the motion head's features)."""

    def __init__(self, model: "LatentModel", robot: "latentctl.Robot", gait: "Gait | GaitSequence",
                 config: CyclePlanConfig,
                 motion_head: "MotionHead | None", torque_limit: float | np.ndarray, patch_radius: float,
                 clearance_scale: float = 1.0, start: float = 0.0, anchor: "Anchor | None" = None,
                 samples: int | None = None, oracle: "latentctl.StabilityOracle | None" = None) -> None:
        if not model.config.motion:
            raise ValueError("a gait's cycle is planned with a model of motion (x with v and a: train it on a gait "
                             "dataset)")
        if motion_head is None and config.weights.get("feasible", 0.0) > 0:
            raise ValueError("the feasible term needs the run's motion head (latentctl predictor RUN); or weigh it 0")
        self.model, self.robot, self.gait, self.config = model, robot, gait, config
        self.head, self.torque_limit, self.patch = motion_head, torque_limit, float(patch_radius)
        if oracle is None and config.weights.get("oracle", 0.0) > 0:
            raise ValueError("the oracle term needs the dataset's oracle; or weigh it 0")
        self.oracle = oracle
        n = int(round(gait.cycle * config.rate))
        if n < 8 or abs(n / config.rate - gait.cycle) > 1e-9:
            raise ValueError(f"the gait's cycle (a sequence's duration) {gait.cycle:g} s must be a whole number (>= 8) "
                             f"of the plan's samples at {config.rate:g} Hz")
        if samples is not None:   # a horizon shorter (or longer) than a cycle
            if anchor is None or samples < 4:
                raise ValueError(f"a horizon of its own length needs an anchor and >= 4 samples, got {samples}")
            n = int(samples)
        self.n, self.dt = n, 1.0 / config.rate
        # a cycle is periodic; a horizon (an anchor: the measured state at gait time `start`) and a sequence of
        # gaits (from standing, to its end) are not
        sequence = isinstance(gait, GaitSequence)
        self.anchor, self.periodic, self.start = anchor, anchor is None and not sequence, float(start)
        t = self.start + np.arange(n) * self.dt
        self.contacts = gait.contacts_at(t)
        self.swing_phase = torch.as_tensor(np.nan_to_num(gait.swing_progress(t), nan=-1.0))
        # the drive: each segment's mean forward velocity against its speed (a cycle's: the config's)
        segment = gait.segment_at(t) if sequence else np.zeros(n, dtype=int)
        self.segments = [torch.as_tensor(segment == k) for k in np.unique(segment)]
        self.speeds = [float(gait.segments[k].speed) for k in np.unique(segment)] if sequence else [config.speed]
        self.clearance, self.clearance_scale = config.clearance * clearance_scale, float(clearance_scale)
        self.slices = layout_slices(x_layout(model.config.forces, model.config.locomotion, True))
        self.standing_height = float(-robot.foot_positions(robot.standing)[:, 2].mean())

    def standing_latent(self) -> torch.Tensor:
        """The encoding (mean) (k,) of the standing state at rest on flat ground, all feet down."""
        r = self.robot
        x = np.zeros(self.model.config.input_dim)
        blocks = {"q": r.standing, "feet": r.foot_positions(r.standing).ravel(), "g_b": G_WORLD,
                  "com": r.center_of_mass(r.standing)}
        for name, s in self.slices.items():
            if name in blocks:
                x[s] = blocks[name]
        with torch.no_grad():
            return self.model.encode(torch.as_tensor(x, dtype=torch.float32)[None])[0][0]

    def motion(self, z: torch.Tensor) -> dict[str, torch.Tensor]:
        """The decoded q, g_b, v, a (N, ...) of latents z (N, k), float64."""
        x = self.model.decode(z).double()
        return {k: x[:, self.slices[k]] for k in ("q", "g_b", "v", "a")}

    def terms(self, z: torch.Tensor, feasibility: bool = True) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """The loss terms (scalars, unweighted) and the outputs (the motion, the feet, the head's logits); without
        `feasibility`, not the head's and the oracle's (the kinematic phase: they cost most of a step)."""
        cfg, dt = self.config, self.dt
        decoded = self.motion(z)
        q, g_b = decoded["q"], decoded["g_b"]
        feet, _ = feet_and_com(self.robot, q)

        def diff(s: torch.Tensor) -> torch.Tensor:     # the central difference per second (one-sided at a horizon's ends)
            if self.periodic:
                return (torch.roll(s, -1, 0) - torch.roll(s, 1, 0)) / (2 * dt)
            return torch.cat([s[1:2] - s[:1], (s[2:] - s[:-2]) / 2, s[-1:] - s[-2:-1]]) / dt

        # the plan's motion: the decoded base velocity (which integrates to the base's path) and the joints' rates
        # of the decoded angles; its acceleration their difference. The decoded joint rates and accelerations are
        # only held to them (a decoder's v and a blocks need not be the motion its poses make)
        v = torch.cat([decoded["v"][:, :6], diff(q)], dim=1)
        a = diff(v)

        up = -g_b / torch.linalg.norm(g_b, dim=1, keepdim=True)
        vb, wb = v[:, :3], v[:, 3:6]
        c = torch.as_tensor(self.contacts, dtype=q.dtype)
        # the slip is judged where the foot stands at a sample and both its neighbours: the central difference at
        # a lift-off's or touch-down's sample spans the swing (weighed there, it kept the swing feet within 1 cm of
        # the ground)
        held = c * torch.roll(c, 1, 0) * torch.roll(c, -1, 0)
        foot_velocity = vb[:, None] + torch.linalg.cross(wb[:, None].expand_as(feet), feet) + diff(feet)
        vertical = (vb * up).sum(1)
        horizontal = vb - up * vertical[:, None]
        height = torch.cumsum(vertical, 0) * dt
        # a cycle's height averages the standing pose's; a horizon's starts there
        height = height - (height.mean() if self.periodic else height[0]) + self.standing_height
        depth = -(feet * up[:, None]).sum(2)                  # (N, 4) each foot below the base, along up
        lift = height[:, None] - depth
        swinging = self.swing_phase >= 0
        profile = self.clearance * torch.sin(np.pi * self.swing_phase.clamp(min=0)).to(q.dtype)
        command = (sum((horizontal[rows, 0].mean() - speed) ** 2 for rows, speed in zip(self.segments, self.speeds))
                   + (horizontal[:, 1].mean() - cfg.lateral) ** 2 + vertical.mean() ** 2
                   + ((wb * up).sum(1).mean() - cfg.yaw_rate) ** 2)
        out = {"q": q, "g_b": g_b, "v": v, "a": a, "feet": feet, "foot_velocity": foot_velocity, "height": height,
               "lift": lift}
        terms = {
            "command": command,
            "slip": ((foot_velocity ** 2).sum(2) * held).sum(1).mean(),
            "ground": (((depth - height[:, None]) ** 2) * c).sum(1).mean(),
            "clearance": ((torch.relu(profile - lift) ** 2) * swinging).sum(1).mean(),
            "joint_rates": ((decoded["v"][:, 6:] - v[:, 6:]) ** 2).sum(1).mean(),
            "accelerations": ((decoded["a"] - a) ** 2).sum(1).mean(),
            "attitude": ((diff(g_b) + torch.linalg.cross(wb, g_b)) ** 2).sum(1).mean() / float(G_WORLD @ G_WORLD),
            "level": (up[:, :2] ** 2).sum(1).mean(),
            "smooth": (((torch.roll(z, -1, 0) - z) if self.periodic else (z[1:] - z[:-1])) ** 2).sum(1).mean().double(),
        }
        if self.anchor is not None:   # a horizon starts at the measured state and ends on the cycle
            measured = self.anchor
            terms["start"] = (((q[0] - torch.as_tensor(measured.q)) ** 2).sum()
                              + 0.1 * ((v[0] - torch.as_tensor(measured.v)) ** 2).sum()
                              + ((up[0] + torch.as_tensor(measured.g_b / np.linalg.norm(measured.g_b))) ** 2).sum())
            terms["end"] = ((z[-1] - torch.as_tensor(measured.z_end)) ** 2).sum().double()
        if self.head is not None and feasibility:
            logits = self.head(motion_features(self.robot, self.torque_limit, self.patch, q, g_b, v, a,
                                               torch.as_tensor(self.contacts)).float()).double()
            out["logits"] = logits
            terms["feasible"] = F.binary_cross_entropy_with_logits(logits, torch.ones_like(logits))
        if self.oracle is not None and cfg.weights.get("oracle", 0.0) > 0 and feasibility:
            # the oracle's own gradient: each sample's dynamic depth [N] climbed to DEPTH_TARGET (no depth: no pull)
            depth = dynamic_depth(self.robot, self.oracle, self.patch, q, g_b, v, a, torch.as_tensor(self.contacts))
            short = torch.relu(DEPTH_TARGET - depth)
            terms["oracle"] = torch.where(torch.isfinite(depth), short, torch.zeros_like(short)).mean()
        return terms, out

    def loss(self, terms: dict[str, torch.Tensor], kinematic: bool = False) -> torch.Tensor:
        w = {**self.config.weights, **(KINEMATIC_WEIGHTS if kinematic else {})}
        return sum(w.get(k, 0.0) * v for k, v in terms.items() if w.get(k, 0.0) > 0)


@dataclass(frozen=True)
class Anchor:
    """A horizon's ends: the measured state it starts from, q (nq,) [rad], v (6 + nq,) (the core's convention) and
    g_b (3,) [m/s²], and the cycle's latent it ends on, z_end (k,)."""

    q: np.ndarray
    v: np.ndarray
    g_b: np.ndarray
    z_end: np.ndarray


def plan_cycle(problem: CycleProblem, z0: torch.Tensor | None = None, oracle: "latentctl.StabilityOracle | None" = None,
               on_step: Callable[[int, float], None] | None = None, deadline: float | None = None) -> CyclePlan:
    """Descend the cycle's loss from latents z0 (N, k) (default: the standing encoding, repeated, with the seeded
    jitter) and return the plan; with `oracle` (the dataset's), every sample checked by the dynamic oracle
    (latentctl.support_line.check_dynamic, the dataset's patch radius). `deadline`: a time.perf_counter() value at
    which the descent stops (a closed loop's budget)."""
    from latentctl.support_line import check_dynamic

    cfg = problem.config
    if z0 is None:
        if problem.anchor is not None:
            raise ValueError("a horizon starts from given latents (HorizonPlanner)")
        gen = torch.Generator().manual_seed(cfg.seed)
        start = problem.standing_latent()
        z0 = start.repeat(problem.n, 1) + cfg.jitter * torch.randn(problem.n, start.numel(), generator=gen)
    if tuple(z0.shape) != (problem.n, problem.model.config.latent_dim):
        raise ValueError(f"z0: ({problem.n}, {problem.model.config.latent_dim}) expected, got {tuple(z0.shape)}")
    z = z0.detach().clone().float().requires_grad_(True)
    kinematic_steps = int(round(cfg.kinematic_share * cfg.iterations))
    history: dict[str, list[float]] = {k: [] for k in TERMS}
    started = time.perf_counter()
    if not cfg.iterations and deadline is not None:
        raise ValueError("a deadline needs iterations to stop")
    # after a kinematic phase the feasibility's steps are a third as long (they refine a walking cycle)
    for phase, steps, lr in (("kinematic", kinematic_steps, cfg.lr),
                             ("feasible", cfg.iterations - kinematic_steps, cfg.lr / 3 if kinematic_steps else cfg.lr)):
        if steps <= 0:
            continue
        optimiser = torch.optim.Adam([z], lr=lr)
        # the step size decays (cosine) to a tenth: at a constant one the loss oscillated by 10 % at the end
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, steps, eta_min=0.1 * lr)
        for step in range(steps):
            terms, _ = problem.terms(z, feasibility=phase != "kinematic")
            loss = problem.loss(terms, kinematic=phase == "kinematic")
            if not torch.isfinite(loss):
                raise ValueError(f"the cycle's descent diverged in its {phase} phase at step {step} (terms "
                                 f"{_floats(terms)}): lower --lr")
            for k, value in terms.items():
                history[k].append(float(value.detach()))
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            schedule.step()
            if on_step is not None:
                on_step(len(history["command"]) - 1, float(loss.detach()))
            if deadline is not None and time.perf_counter() >= deadline:
                break
        if deadline is not None and time.perf_counter() >= deadline:
            break
    seconds = time.perf_counter() - started
    with torch.no_grad():
        terms, out = problem.terms(z)
    m = {k: out[k].numpy() for k in ("q", "g_b", "v", "a")}
    plan = CyclePlan(z=z.detach().numpy().copy(), contacts=problem.contacts.copy(), rate=cfg.rate,
                     losses=_floats(terms), history={k: h for k, h in history.items() if h}, seconds=seconds, **m)
    if "logits" in out:
        plan.head_feasible = out["logits"].numpy() > 0
    if oracle is not None:
        plan.oracle_feasible = check_dynamic(oracle, problem.robot, m["q"], m["g_b"], problem.contacts, m["v"], m["a"],
                                             problem.patch, forces=False, depth=False)["stable"]
    return plan


def _floats(terms: dict[str, torch.Tensor]) -> dict[str, float]:
    return {k: float(v.detach()) for k, v in terms.items()}


class HorizonPlanner:
    """The closed loop's planner (receding horizon in latent space): from each measured state, a horizon of one
    cycle's samples from gait time t, warm-started with the last horizon shifted on (its tail from the nominal cycle
    at the same phases), descended `config.iterations` Adam steps or until `budget` seconds have passed, starting
    at the measured state (the 'start' term) and ending on the nominal cycle's latent (the 'end' term). Keeps each
    horizon's samples up to the next re-plan (`executed`), for the oracle's verdict after the run."""

    def __init__(self, problem: CycleProblem, nominal: CyclePlan, config: CyclePlanConfig, budget: float | None,
                 interval: float, samples: int | None = None) -> None:
        self.template, self.nominal, self.config, self.budget = problem, nominal, config, budget
        self.samples = int(samples) if samples is not None else problem.n   #: the horizon's length
        self.interval = float(interval)     #: [s] between re-plans: the samples of a horizon that are executed
        self.previous: tuple[float, np.ndarray] | None = None
        self.executed: list[CyclePlan] = []
        self.steps: list[int] = []

    def _warm_start(self, t: float) -> np.ndarray:
        p, n = self.template, self.samples
        phase = np.round((t + np.arange(n) * p.dt) * self.config.rate).astype(int) % p.n
        z = self.nominal.z[phase].copy()
        if self.previous is not None:
            t_prev, z_prev = self.previous
            shift = int(round((t - t_prev) * self.config.rate))
            if 0 <= shift < n:
                z[: n - shift] = z_prev[shift:]
        return z

    def plan(self, t: float, q: np.ndarray, v: np.ndarray, g_b: np.ndarray) -> CyclePlan:
        """The horizon from the measured q (nq,), v (6 + nq,), g_b (3,) at gait time t [s]."""
        import time as _time

        began = _time.perf_counter()
        p = self.template
        z0 = self._warm_start(t)
        n = self.samples
        end_phase = int(round((t + (n - 1) * p.dt) * self.config.rate)) % p.n
        anchor = Anchor(np.asarray(q, float), np.asarray(v, float), np.asarray(g_b, float), self.nominal.z[end_phase])
        problem = CycleProblem(p.model, p.robot, p.gait, self.config, p.head, p.torque_limit, p.patch,
                               p.clearance_scale, start=t, anchor=anchor, samples=n, oracle=p.oracle)
        horizon = plan_cycle(problem, torch.as_tensor(z0), deadline=None if self.budget is None else began + self.budget)
        self.steps.append(len(next(iter(horizon.history.values()), [])))
        self.previous = (t, horizon.z)
        keep = max(1, int(round(self.interval * self.config.rate)))
        self.executed.append(CyclePlan(z=horizon.z[:keep], q=horizon.q[:keep], g_b=horizon.g_b[:keep],
                                       v=horizon.v[:keep], a=horizon.a[:keep], contacts=horizon.contacts[:keep],
                                       rate=horizon.rate, losses=horizon.losses, history={}, seconds=horizon.seconds))
        return horizon


__all__ = ["TERMS", "Anchor", "CyclePlan", "CyclePlanConfig", "CycleProblem", "HorizonPlanner", "plan_cycle"]
