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


def within_reach(point: np.ndarray, hip: np.ndarray, yaw: float, reach: np.ndarray) -> np.ndarray:
    """`point` (3,) [m, world] moved horizontally onto the ellipse of half-axes `reach` (2,) [m] (forward and
    sideways in the heading frame of `yaw` [rad]) about `hip` (3,), when it lies outside; z unchanged."""
    c, s = np.cos(yaw), np.sin(yaw)
    heading = np.array([[c, s], [-s, c]])                  # world -> heading frame
    out = np.asarray(point, float).copy()
    offset = heading @ (out[:2] - np.asarray(hip, float)[:2])
    size = float(np.hypot(*(offset / np.asarray(reach, float))))
    if size > 1.0:
        out[:2] = np.asarray(hip, float)[:2] + heading.T @ (offset / size)
    return out


def swing_point(start: np.ndarray, end: np.ndarray, s: float, height: float, lift_slope: float = 0.0,
                land_slope: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The swing foot's position (3,) and its first and second derivatives by s (3,) at progress s in [0, 1]
    from `start` to `end` (3,) [m].

    Horizontally (and the line from start to end vertically) a smoothstep 3 s^2 - 2 s^3, at rest at both ends.
    On top, a lift peaking at `height` [m] at mid-swing: two cubic Hermite halves, rising with slope
    `lift_slope` * height per unit s at lift-off and falling with slope `land_slope` * height at touch-down (0:
    at rest; in [0, 6], where each half stays monotonic). A foot that leaves and meets the ground with some
    vertical speed lifts off and lands within a few milliseconds of its schedule despite tracking lag."""
    if not (0.0 <= lift_slope <= 6.0 and 0.0 <= land_slope <= 6.0):
        raise ValueError(f"lift_slope and land_slope in [0, 6] expected, got {lift_slope}, {land_slope}")
    s = float(np.clip(s, 0.0, 1.0))
    start, end = np.asarray(start, float), np.asarray(end, float)
    blend, dblend, ddblend = 3 * s * s - 2 * s ** 3, 6 * s - 6 * s * s, 6 - 12 * s
    # Hermite basis on each half, u in [0, 1] over a half of length 1/2: d/ds = 2 d/du
    if s < 0.5:
        u = 2 * s      # from 0 (slope lift_slope h) to h (slope 0)
        lift = height * ((3 * u * u - 2 * u ** 3) + 0.5 * lift_slope * (u ** 3 - 2 * u * u + u))
        dlift = 2 * height * ((6 * u - 6 * u * u) + 0.5 * lift_slope * (3 * u * u - 4 * u + 1))
        ddlift = 4 * height * ((6 - 12 * u) + 0.5 * lift_slope * (6 * u - 4))
    else:
        u = 2 * s - 1  # from h (slope 0) to 0 (slope -land_slope h)
        lift = height * ((2 * u ** 3 - 3 * u * u + 1) - 0.5 * land_slope * (u ** 3 - u * u))
        dlift = 2 * height * ((6 * u * u - 6 * u) - 0.5 * land_slope * (3 * u * u - 2 * u))
        ddlift = 4 * height * ((12 * u - 6) - 0.5 * land_slope * (6 * u - 2))
    position, velocity, acceleration = start + (end - start) * blend, (end - start) * dblend, (end - start) * ddblend
    position[2] += lift
    velocity[2] += dlift
    acceleration[2] += ddlift
    return position, velocity, acceleration
