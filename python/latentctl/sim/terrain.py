"""The ground of a MuJoCo scene (`--terrain`): flat, a ramp, or a step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Terrain:
    """The ground of a scene: 'flat'; 'ramp' inclined by `value` degrees, rising along world +x (negative: falling
    along +x; the robot is placed on it with its base parallel to it, facing +x, up or down the ramp); or 'step', a box `value` [m] high under the
    front feet, from halfway between the base and its front feet on (the `--terrain` flag: 'flat',
    'ramp:DEG', 'step:HEIGHT')."""

    kind: str = "flat"
    value: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("flat", "ramp", "step"):
            raise ValueError(f"--terrain: expected flat, ramp:DEG or step:HEIGHT, got '{self.kind}'")
        if self.kind == "ramp" and not (np.isfinite(self.value) and abs(self.value) < 60.0):
            raise ValueError(f"--terrain ramp: the angle must be in (-60, 60) degrees, got {self.value}")
        if self.kind == "step" and not (np.isfinite(self.value) and 0.0 < self.value <= 0.3):
            raise ValueError(f"--terrain step: the height must be in (0, 0.3] m, got {self.value}")

    @classmethod
    def parse(cls, text: str) -> "Terrain":
        kind, _, value = text.partition(":")
        if kind == "flat" and not value:
            return cls()
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"--terrain: expected flat, ramp:DEG or step:HEIGHT, got '{text}'") from None
        return cls(kind, number)

    def rotation(self) -> np.ndarray:
        """World-from-base rotation (3, 3) of a robot placed on this ground: about world y by -angle on a
        ramp (base z = the ramp's normal, base x along world +x on the ramp), the identity elsewhere."""
        a = -np.radians(self.value) if self.kind == "ramp" else 0.0
        return np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])

    def quaternion(self) -> np.ndarray:
        """The same rotation as (w, x, y, z), MuJoCo's order."""
        half = -np.radians(self.value) / 2.0 if self.kind == "ramp" else 0.0
        return np.array([np.cos(half), 0.0, np.sin(half), 0.0])

    def __str__(self) -> str:
        return "flat" if self.kind == "flat" else f"{self.kind}:{self.value:g}"
