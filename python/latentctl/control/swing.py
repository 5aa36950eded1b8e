"""The swing legs of a dynamic gait: where a foot lands (Raibert's heuristic with the capture-point correction)
and how it gets there (a smooth lift, carry and set-down)."""

from __future__ import annotations

import numpy as np


def foothold(hip: np.ndarray, velocity: np.ndarray, command: np.ndarray, stance_time: float, height: float,
             gravity: float = 9.81) -> np.ndarray:
    """The touch-down point (3,) [m, world] of a foot whose hip will be at `hip` (3,) at touch-down: half a stance
    ahead at the commanded velocity (so the hip passes over the foot mid-stance), plus the capture-point term
    sqrt(h / g) (v - v_cmd), which steps into a velocity error. velocity, command (3,) [m/s] (their z ignored);
    stance_time [s]; height [m]: the CoM height. z is the hip's minus the standing height (the caller sets the
    ground)."""
    v, vc = np.asarray(velocity, float), np.asarray(command, float)
    out = np.asarray(hip, float).copy()
    out[:2] += vc[:2] * stance_time / 2.0 + np.sqrt(height / gravity) * (v[:2] - vc[:2])
    return out


def swing_point(start: np.ndarray, end: np.ndarray, s: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """The swing foot's position (3,) and its derivative by s (3,) at progress s in [0, 1] from `start` to
    `end` (3,) [m]: horizontally and vertically a smoothstep (3 s^2 - 2 s^3: zero velocity at both ends), plus a
    lift of `height` [m] at mid-swing, 16 h s^2 (1 - s)^2 (zero velocity at both ends too)."""
    s = float(np.clip(s, 0.0, 1.0))
    start, end = np.asarray(start, float), np.asarray(end, float)
    blend, dblend = 3 * s * s - 2 * s ** 3, 6 * s - 6 * s * s
    lift, dlift = 16.0 * height * s * s * (1 - s) ** 2, 16.0 * height * (2 * s * (1 - s) ** 2 - 2 * s * s * (1 - s))
    position = start + (end - start) * blend
    velocity = (end - start) * dblend
    position[2] += lift
    velocity[2] += dlift
    return position, velocity
