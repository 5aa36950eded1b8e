"""A planned motion as the gait controller's reference (latentctl.sim.locomotion.GaitController, docs/trot.md).

Without a reference the controller follows its command: a constant velocity, the standing height, a level body
and Raibert's footholds. A `MotionReference` replaces all four by a plan's: one periodic cycle of the gait,
sampled at `rate`, of

- the CoM's velocity [m/s] in the heading frame (the base's yaw removed; x forward, z up),
- the yaw rate [rad/s],
- the CoM's height over the stance feet [m] and the body's roll and pitch [rad],
- each foot's position relative to the CoM in the heading frame [m]: where a swing foot lands is the plan's foot
  at its touch-down.

`from_motion` computes them from a motion in the core's convention (q, g_b, v of N states, base frame), by the
robot's kinematics: the CoM's velocity is R (v_b + ω_b × c_b + ċ_b) with R the rotation taking g_b's direction to
-z (the tilt alone) and ċ_b the central difference of the CoM in the base frame. Between samples the reference is
interpolated linearly. A periodic reference (a cycle) repeats; a horizon (`periodic=False`: a closed loop's
re-plan from the measured state) starts at gait time `start` and holds its last sample beyond its end. The yaw
over a horizon is not integrated: the reference is a straight-line gait's (a small yaw rate turns the heading
frame by the measured yaw).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import latentctl


def tilt_rotation(g_b: np.ndarray) -> np.ndarray:
    """(N, 3, 3) the least rotations taking each gravity direction g_b (N, 3) to -z: a base frame's tilt (its roll
    and pitch; yaw is left out). Rodrigues' formula about g_hat × (-z)."""
    g = np.asarray(g_b, float)
    g = g / np.linalg.norm(g, axis=1, keepdims=True)
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(g, down)
    s, c = np.linalg.norm(axis, axis=1), g @ down
    k = np.where(s[:, None] > 1e-12, axis / np.maximum(s, 1e-300)[:, None], 0.0)
    K = np.zeros((len(g), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    return np.eye(3)[None] + s[:, None, None] * K + (1 - c)[:, None, None] * (K @ K)


@dataclass(frozen=True)
class MotionReference:
    """One cycle or horizon (module docstring): velocity (N, 3), yaw_rate (N,), height (N,), attitude (N, 2) roll
    and pitch, feet (N, 4, 3), contacts (N, 4) bool, at gait times start + k / rate [Hz]."""

    velocity: np.ndarray
    yaw_rate: np.ndarray
    height: np.ndarray
    attitude: np.ndarray
    feet: np.ndarray
    contacts: np.ndarray
    rate: float
    periodic: bool = True
    start: float = 0.0      #: [s] the gait time of sample 0

    def __post_init__(self) -> None:
        n = len(self.velocity)
        shapes = {"velocity": (n, 3), "yaw_rate": (n,), "height": (n,), "attitude": (n, 2), "feet": (n, 4, 3),
                  "contacts": (n, 4)}
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape or (name != "contacts" and not np.all(np.isfinite(value))):
                raise ValueError(f"MotionReference.{name}: finite values of shape {shape} expected, got {value.shape}")
        if not (n >= 2 and np.isfinite(self.rate) and self.rate > 0 and np.isfinite(self.start)):
            raise ValueError(f"MotionReference: at least 2 samples, a positive rate and a finite start expected, got "
                             f"{n}, {self.rate}, {self.start}")
        # the CoM's displacement from sample 0 to each sample (trapezoids; a cycle's last step wraps): displacement()
        v = np.asarray(self.velocity, float)
        after = np.roll(v, -1, axis=0) if self.periodic else np.vstack([v[1:], v[-1:]])
        steps = 0.5 * (v + after) / self.rate
        object.__setattr__(self, "_travel", np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]))

    @property
    def cycle(self) -> float:
        """[s] the cycle's length."""
        return len(self.velocity) / self.rate

    @property
    def mean_velocity(self) -> np.ndarray:
        """(3,) [m/s] the CoM's mean velocity over the cycle (heading frame)."""
        return self._travel[-1] / self.cycle

    def _samples(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(k, k + 1, w) of gait times t: the samples either side and the weight of the later one."""
        n = len(self.velocity)
        s = (np.asarray(t, float) - self.start) * self.rate
        s = np.mod(s, n) if self.periodic else np.clip(s, 0.0, n - 1)
        k = np.minimum(np.floor(s).astype(int), n - 1)
        return k, (k + 1) % n if self.periodic else np.minimum(k + 1, n - 1), s - k

    def _at(self, values: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        """values (N, ...) linearly interpolated at gait times t (...,) [s]."""
        k, k1, w = self._samples(t)
        w = w.reshape(np.shape(w) + (1,) * (values.ndim - 1))
        return (1 - w) * values[k] + w * values[k1]

    def velocity_at(self, t: np.ndarray | float) -> np.ndarray:
        """(..., 3) [m/s] the CoM's velocity at times t (heading frame)."""
        return self._at(np.asarray(self.velocity, float), t)

    def yaw_rate_at(self, t: np.ndarray | float) -> np.ndarray:
        return self._at(np.asarray(self.yaw_rate, float), t)

    def height_at(self, t: np.ndarray | float) -> np.ndarray:
        """[m] the CoM's height over the stance feet at times t."""
        return self._at(np.asarray(self.height, float), t)

    def attitude_at(self, t: np.ndarray | float) -> np.ndarray:
        """(..., 2) [rad] roll and pitch at times t."""
        return self._at(np.asarray(self.attitude, float), t)

    def foot_at(self, t: float) -> np.ndarray:
        """(4, 3) [m] the feet relative to the CoM at time t (heading frame)."""
        return self._at(np.asarray(self.feet, float), t)

    def displacement(self, t0: float, t1: float) -> np.ndarray:
        """(3,) [m] the CoM's displacement from t0 to t1 [s] (heading frame): whole cycles of mean velocity plus
        the interpolated travel within them."""
        n = len(self.velocity)

        def travel(t: float) -> np.ndarray:
            t = float(t) - self.start
            outside = np.zeros(3)
            if self.periodic:
                cycles, t = divmod(t, self.cycle)
            else:   # beyond the horizon's ends at its first and last velocities
                end = (n - 1) / self.rate
                clamped = min(max(t, 0.0), end)
                outside = (t - clamped) * self.velocity[0 if t < 0 else -1]
                cycles, t = 0.0, clamped
            s = t * self.rate
            k = min(int(np.floor(s)), n - 1)
            k1 = (k + 1) % n if self.periodic else min(k + 1, n - 1)
            w = s - k
            v0, v1 = self.velocity[k], self.velocity[k1]
            partial = (v0 * w + 0.5 * (v1 - v0) * w * w) / self.rate   # the linear velocity's integral over w
            return cycles * self._travel[-1] + self._travel[k] + partial + outside
        return travel(t1) - travel(t0)

    @classmethod
    def from_motion(cls, robot: "latentctl.Robot", q: np.ndarray, g_b: np.ndarray, v: np.ndarray,
                    contacts: np.ndarray, rate: float, periodic: bool = True, start: float = 0.0) -> "MotionReference":
        """The reference of N states, one periodic cycle or a horizon from gait time `start` [s]: q (N, nq) [rad],
        g_b (N, 3) [m/s²], v (N, 6 + nq) (the core's convention, base frame), contacts (N, 4), sampled at `rate`
        [Hz] (module docstring)."""
        q, g_b, v = (np.asarray(a, float) for a in (q, g_b, v))
        n = len(q)
        if q.shape != (n, robot.nq) or g_b.shape != (n, 3) or v.shape != (n, 6 + robot.nq):
            raise ValueError(f"from_motion: q (N, {robot.nq}), g_b (N, 3), v (N, {6 + robot.nq}) expected, got "
                             f"{q.shape}, {g_b.shape}, {v.shape}")
        R = tilt_rotation(g_b)
        com, feet = robot.center_of_mass(q), robot.foot_positions(q)
        com_rate = (np.roll(com, -1, axis=0) - np.roll(com, 1, axis=0)) * rate / 2 if periodic \
            else np.gradient(com, 1.0 / rate, axis=0)
        velocity = np.einsum("nij,nj->ni", R, v[:, :3] + np.cross(v[:, 3:6], com) + com_rate)
        relative = np.einsum("nij,nfj->nfi", R, feet - com[:, None])
        c = np.asarray(contacts, bool)
        height = -np.array([relative[k, c[k], 2].mean() if c[k].any() else relative[k, :, 2].mean()
                            for k in range(n)])
        up = -g_b / np.linalg.norm(g_b, axis=1, keepdims=True)
        # the base's roll and pitch: R is its frame's attitude in the heading frame (R g_b points down)
        attitude = np.stack([np.arctan2(R[:, 2, 1], R[:, 2, 2]), np.arcsin(-np.clip(R[:, 2, 0], -1, 1))], axis=1)
        return cls(velocity=velocity, yaw_rate=np.sum(v[:, 3:6] * up, axis=1), height=height, attitude=attitude,
                   feet=relative, contacts=c, rate=float(rate), periodic=periodic, start=float(start))


__all__ = ["MotionReference", "tilt_rotation"]
