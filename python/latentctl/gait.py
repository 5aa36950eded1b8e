"""The static walk of docs/design.md#gait: eight stances, footfall order LH, LF, RH, RF.

Stances 0, 2, 4, 6 have all four feet down; stance 2k+1 lies between them while foot FOOTFALL[k] swings.
Stance labels have four outputs: all-feet-down stance 2k is e_k, swing stance 2k+1 is e_k + e_{k+1 mod 4}.

Nominal footholds (offsets along x from each foot's standing place, step length L):
- in all-feet-down stance 2k the feet sit at -3L/8, -L/8, +L/8, +3L/8, the foot about to swing
  (FOOTFALL[k]) rearmost and the one that landed last frontmost;
- in swing stance 2k+1 the swinging foot is at mid-swing, L/2 ahead of where it lifted off (-3L/8 + L/2 =
  +L/8), and every other foot halfway between its places in stances 2k and 2k+2 (the body has advanced
  L/8: the choice latentctl makes where the paper is silent, docs/design.md#gait).
"""

from __future__ import annotations

import numpy as np

LEGS = ("LF", "LH", "RF", "RH")            # latentctl's foot order (whatever the robot's own leg names)
FOOTFALL = (1, 0, 3, 2)                    # LH, LF, RH, RF as indices into LEGS
NUM_STANCES = 8


def is_swing_stance(stance: int) -> bool:
    return stance % 2 == 1


def swing_foot(stance: int) -> int:
    """Index (into LEGS) of the foot that swings in `stance`, or -1 for all-feet-down stances."""
    return FOOTFALL[stance // 2] if is_swing_stance(stance) else -1


def stance_label(stance: int) -> np.ndarray:
    """(4,) float: e_k for all-feet-down stance 2k, e_k + e_{k+1} for swing stance 2k+1."""
    label = np.zeros(4)
    k = stance // 2
    label[k] = 1.0
    if is_swing_stance(stance):
        label[(k + 1) % 4] = 1.0
    return label


def stance_labels(stances: np.ndarray) -> np.ndarray:
    """(N, 4) labels of integer stances (N,)."""
    return np.stack([stance_label(int(s)) for s in np.asarray(stances).ravel()]).reshape(*np.shape(stances), 4)


def contacts(stance: int) -> np.ndarray:
    """(4,) bool: feet carrying load in `stance` (a swing foot never does, even touching the ground)."""
    c = np.ones(4, dtype=bool)
    if is_swing_stance(stance):
        c[swing_foot(stance)] = False
    return c


def _all_down_offsets(k: int, step_length: float) -> np.ndarray:
    offsets = np.zeros(4)
    for j in range(4):  # j = 0: about to swing (rearmost) ... j = 3: landed last (frontmost)
        offsets[FOOTFALL[(k + j) % 4]] = (-3 + 2 * j) * step_length / 8
    return offsets


def foothold_offsets(stance: int, step_length: float) -> np.ndarray:
    """(4,) x offsets [m] of the nominal footholds from the feet's standing places."""
    k = stance // 2
    if not is_swing_stance(stance):
        return _all_down_offsets(k, step_length)
    offsets = 0.5 * (_all_down_offsets(k, step_length) + _all_down_offsets(k + 1, step_length))
    offsets[swing_foot(stance)] = -3 * step_length / 8 + step_length / 2
    return offsets
