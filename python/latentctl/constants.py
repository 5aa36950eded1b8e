"""Physical and timing constants shared by the whole package, defined once."""

from __future__ import annotations

import numpy as np

#: [m/s^2] gravity in the world frame (z up): flat ground, and the base frame of a level robot
G_WORLD = np.array([0.0, 0.0, -9.81])

#: [Hz] sample rate of planned trajectories (stabilisation episodes, walks) and of their judging
RATE_HZ = 200.0
