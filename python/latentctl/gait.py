"""Gaits: footfall schedules over a cycle (docs/design.md#gait), one object for the sampler, the stance labels,
the planner and the controllers.

A :class:`Gait` gives each leg (latentctl's order LF, LH, RF, RH) a phase offset in [0, 1), the phase of the
cycle at which its swing begins (lift-off), and shares one duty factor D (the stance fraction) and a cycle time
T [s]. Leg i is in contact at phase phi iff ((phi - offset_i) mod 1) >= 1 - D.

Its **stances** are the distinct contact sets in cycle order: the intervals between consecutive lift-off and
touch-down phases, stance 0 the one that holds phase 0. The paper's crawl (`CRAWL`) has eight: stances 0, 2, 4,
6 with all four feet down, stance 2k+1 while foot FOOTFALL[k] swings (LH, LF, RH, RF), each 1/8 of the cycle
(the walk's 2 s stance transitions at a 16 s cycle).

Stance labels: for a gait whose stances alternate all-feet-down and one group of feet swinging (the crawl), the
paper's encoding: all-feet-down stance 2k is e_k, swing stance 2k+1 is e_k + e_{k+1 mod m}, m = stances / 2
(4 outputs for the crawl); any other gait labels its stances one-hot.

Nominal footholds (x offsets from each foot's standing place, step length L, the body advancing L per cycle):
a foot in contact at its stance's mid-phase sits at L (D/2 - s), s the phase since its touch-down (it lands
L D/2 ahead and lifts L D/2 behind); a foot that swings in a stance is at mid-swing, L/2 ahead of where it
stood in the stance before (base frame). For the crawl this gives the paper's: in all-feet-down stance 2k the
feet at -3L/8, -L/8, +L/8, +3L/8, the foot about to swing rearmost; in swing stance 2k+1 the swing foot at
+L/8 and every other foot halfway between its places in stances 2k and 2k+2 (the body has advanced L/8).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

LEGS = ("LF", "LH", "RF", "RH")            # latentctl's foot order (whatever the robot's own leg names)


@dataclass(frozen=True)
class Gait:
    """A footfall schedule (module docstring).

    name: what it is called; offsets: (4,) lift-off phases in [0, 1), legs LF, LH, RF, RH; duty: the stance
    fraction in (0, 1]; cycle: the cycle time T [s]."""

    name: str
    offsets: tuple[float, float, float, float]
    duty: float
    cycle: float

    def __post_init__(self) -> None:
        offsets = tuple(float(o) for o in self.offsets)
        if len(offsets) != 4 or not all(np.isfinite(o) and 0.0 <= o < 1.0 for o in offsets):
            raise ValueError(f"gait '{self.name}': offsets must be 4 phases in [0, 1) (LF, LH, RF, RH), got "
                             f"{self.offsets}")
        if not (np.isfinite(self.duty) and 0.0 < self.duty <= 1.0):
            raise ValueError(f"gait '{self.name}': duty must be a stance fraction in (0, 1], got {self.duty}")
        if not (np.isfinite(self.cycle) and self.cycle > 0.0):
            raise ValueError(f"gait '{self.name}': cycle must be a positive time [s], got {self.cycle}")
        object.__setattr__(self, "offsets", offsets)
        if self.num_stances < 1:
            raise ValueError(f"gait '{self.name}' has no stance")

    # --- the schedule -------------------------------------------------------------------------------------------
    def contacts_at_phase(self, phase: np.ndarray | float) -> np.ndarray:
        """(..., 4) bool: the legs in contact at cycle phase(s) `phase` (any real; taken mod 1)."""
        phi = np.asarray(phase, dtype=float)[..., None]
        return np.mod(phi - np.asarray(self.offsets), 1.0) >= 1.0 - self.duty

    def contacts_at(self, t: np.ndarray | float) -> np.ndarray:
        """(..., 4) bool: the legs in contact at time(s) t [s] from the cycle's start."""
        return self.contacts_at_phase(np.asarray(t, dtype=float) / self.cycle)

    def schedule(self, seconds: float, rate: float) -> np.ndarray:
        """(round(seconds * rate) + 1, 4) bool: the contact schedule sampled at `rate` [Hz] from t = 0."""
        if not (seconds >= 0 and rate > 0):
            raise ValueError(f"schedule: seconds >= 0 and rate > 0 expected, got {seconds}, {rate}")
        return self.contacts_at(np.arange(int(round(seconds * rate)) + 1) / rate)

    def swing_phase(self, phase: np.ndarray | float) -> np.ndarray:
        """(..., 4): each leg's progress through its swing in [0, 1) at `phase`, NaN while it is in contact."""
        u = np.mod(np.asarray(phase, dtype=float)[..., None] - np.asarray(self.offsets), 1.0) / (1.0 - self.duty) \
            if self.duty < 1.0 else np.full(np.shape(phase) + (4,), np.inf)
        return np.where(u < 1.0, u, np.nan)

    # --- the schedule in time, as a controller reads it (GaitSequence has the same) ---------------------------
    def swing_progress(self, t: np.ndarray | float) -> np.ndarray:
        """(..., 4): each leg's progress through its swing in [0, 1) at time(s) t [s], NaN in contact."""
        return self.swing_phase(np.asarray(t, dtype=float) / self.cycle)

    def stance_time(self, t: float = 0.0) -> float:
        """[s] a stance's duration (at time t: the same throughout)."""
        return self.duty * self.cycle

    def swing_time(self, t: float = 0.0) -> float:
        """[s] a swing's duration."""
        return (1.0 - self.duty) * self.cycle

    def all_down_phase(self) -> float:
        """The middle phase in [0, 1) of the first all-feet-down stance (a clean place to switch gaits: half of it
        on either side); a ValueError for a gait that never has them all down."""
        for a, b in self._intervals:
            if self.contacts_at_phase(0.5 * (a + b)).all():
                return float((0.5 * (a + b)) % 1.0)
        raise ValueError(f"gait '{self.name}' never has all four feet down")

    # --- stances: the distinct contact sets ----------------------------------------------------------------------
    @cached_property
    def _intervals(self) -> tuple[tuple[float, float], ...]:
        """The stances' phase intervals (start, end) in cycle order, stance 0 the one that holds phase 0 (its
        start is negative when it wraps round the cycle's end)."""
        if self.duty == 1.0:
            return ((0.0, 1.0),)
        events = sorted({round(float(e), 12) % 1.0 for o in self.offsets for e in (o, o + 1.0 - self.duty)})
        spans = list(zip(events, events[1:]))
        if events[0] > 0.0:
            return tuple([(events[-1] - 1.0, events[0])] + spans)
        return tuple(spans + [(events[-1], 1.0)])

    @property
    def num_stances(self) -> int:
        return len(self._intervals)

    def stance_phase(self, stance: int) -> float:
        """The mid-phase of `stance` (in [0, 1) or just below 0 for a stance that wraps round phase 0)."""
        a, b = self._intervals[stance % self.num_stances]
        mid = 0.5 * (a + b)
        return mid - 1.0 if mid >= 1.0 else mid

    def contacts(self, stance: int) -> np.ndarray:
        """(4,) bool: the feet carrying load in `stance` (a swing foot never does, even touching the ground)."""
        return self.contacts_at_phase(self.stance_phase(stance))

    def is_swing_stance(self, stance: int) -> bool:
        """Whether some foot swings in `stance`."""
        return not bool(self.contacts(stance).all())

    def swing_feet(self, stance: int) -> np.ndarray:
        """Indices (into LEGS) of the feet that swing in `stance` (empty for all-feet-down stances)."""
        return np.flatnonzero(~self.contacts(stance))

    def swing_foot(self, stance: int) -> int:
        """The one foot (index into LEGS) that swings in `stance`, or -1 when none does; a ValueError when
        several do (a trot's stance: use swing_feet)."""
        feet = self.swing_feet(stance)
        if len(feet) > 1:
            raise ValueError(f"gait '{self.name}': {len(feet)} feet swing in stance {stance}; use swing_feet")
        return int(feet[0]) if len(feet) else -1

    @cached_property
    def footfall(self) -> tuple[int, ...]:
        """The feet (indices into LEGS) in the order they lift off, from phase 0 (crawl: LH, LF, RH, RF)."""
        return tuple(int(i) for i in np.argsort(self.offsets, kind="stable"))

    # --- stance labels ------------------------------------------------------------------------------------------
    @cached_property
    def alternating(self) -> bool:
        """Whether the stances alternate all-feet-down (even) and feet swinging (odd): the paper's encoding."""
        n = self.num_stances
        return n % 2 == 0 and n >= 2 and all(self.is_swing_stance(s) == (s % 2 == 1) for s in range(n))

    @property
    def label_width(self) -> int:
        """The stance label's width: stances / 2 for an alternating gait (the crawl: 4), else the stances."""
        return self.num_stances // 2 if self.alternating else self.num_stances

    def stance_label(self, stance: int) -> np.ndarray:
        """(label_width,) float: e_k for all-feet-down stance 2k, e_k + e_{k+1} for swing stance 2k+1 (an
        alternating gait); e_stance otherwise."""
        label = np.zeros(self.label_width)
        if not self.alternating:
            label[stance % self.num_stances] = 1.0
            return label
        k = (stance % self.num_stances) // 2
        label[k] = 1.0
        if stance % 2 == 1:
            label[(k + 1) % self.label_width] = 1.0
        return label

    def stance_labels(self, stances: np.ndarray) -> np.ndarray:
        """(N, label_width) labels of integer stances (N,)."""
        return np.stack([self.stance_label(int(s)) for s in np.asarray(stances).ravel()]).reshape(
            *np.shape(stances), self.label_width)

    # --- nominal footholds --------------------------------------------------------------------------------------
    def foothold_offsets(self, stance: int, step_length: float) -> np.ndarray:
        """(4,) x offsets [m] of the nominal footholds from the feet's standing places (module docstring)."""
        L, D = step_length, self.duty
        phase = self.stance_phase(stance)
        down = self.contacts_at_phase(phase)
        offsets = np.zeros(4)
        for i in range(4):
            if down[i]:
                since = np.mod(phase - (self.offsets[i] + 1.0 - D), 1.0)   # phase since touch-down
                offsets[i] = L * (D / 2 - since)
            else:   # mid-swing: L/2 ahead of where it stood in the stance before
                before = self.stance_phase(stance - 1)
                since = np.mod(before - (self.offsets[i] + 1.0 - D), 1.0)
                offsets[i] = L * (D / 2 - since) + L / 2
        return offsets

    def __str__(self) -> str:
        return (f"{self.name} (offsets LF {self.offsets[0]:g}, LH {self.offsets[1]:g}, RF {self.offsets[2]:g}, "
                f"RH {self.offsets[3]:g}; duty {self.duty:g}; cycle {self.cycle:g} s; {self.num_stances} stances)")


@dataclass(frozen=True)
class Segment:
    """One part of a GaitSequence: `cycles` whole cycles of `gait` at a forward `speed` [m/s] (the drive)."""

    gait: Gait
    cycles: int
    speed: float

    def __post_init__(self) -> None:
        if not (int(self.cycles) == self.cycles and self.cycles >= 1 and np.isfinite(self.speed)):
            raise ValueError(f"a segment of {self.gait.name}: a whole number of cycles >= 1 and a finite speed "
                             f"expected, got {self.cycles}, {self.speed}")


@dataclass(frozen=True)
class GaitSequence:
    """Gaits one after another (a drive signal: which gait, at which cadence and speed, when): each segment is
    whole cycles of its gait, started in the middle of the gait's first all-feet-down stance, so every switch
    falls where all four feet stand, in both gaits. Reads like a Gait in time (contacts_at, swing_progress, stance_time,
    swing_time); `cycle` is the whole sequence's duration."""

    segments: tuple[Segment, ...]
    name: str = "sequence"

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("a gait sequence needs at least one segment")
        object.__setattr__(self, "segments", tuple(self.segments))
        for seg in self.segments:
            seg.gait.all_down_phase()   # a clear error for a gait with no all-feet-down phase

    @cached_property
    def starts(self) -> np.ndarray:
        """(S + 1,) [s] each segment's start time, and the sequence's end."""
        return np.concatenate([[0.0], np.cumsum([s.cycles * s.gait.cycle for s in self.segments])])

    @property
    def cycle(self) -> float:
        return float(self.starts[-1])

    def segment_at(self, t: np.ndarray | float) -> np.ndarray:
        """(...) int: the segment at time(s) t (the last one beyond the end, the first before 0)."""
        return np.clip(np.searchsorted(self.starts, np.asarray(t, dtype=float), side="right") - 1, 0,
                       len(self.segments) - 1)

    def _local_phase(self, t: np.ndarray, k: int) -> np.ndarray:
        seg = self.segments[k]
        return (t - self.starts[k]) / seg.gait.cycle + seg.gait.all_down_phase()

    def contacts_at(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        k = self.segment_at(t)
        out = np.zeros(t.shape + (4,), dtype=bool)
        for j in np.unique(k):
            rows = k == j
            out[rows] = self.segments[j].gait.contacts_at_phase(self._local_phase(t[rows], int(j)))
        return out

    def swing_progress(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        k = self.segment_at(t)
        out = np.full(t.shape + (4,), np.nan)
        for j in np.unique(k):
            rows = k == j
            out[rows] = self.segments[j].gait.swing_phase(self._local_phase(t[rows], int(j)))
        return out

    def stance_time(self, t: float = 0.0) -> float:
        return self.segments[int(self.segment_at(t))].gait.stance_time()

    def swing_time(self, t: float = 0.0) -> float:
        return self.segments[int(self.segment_at(t))].gait.swing_time()

    def speed_at(self, t: np.ndarray | float) -> np.ndarray:
        """(...) [m/s] the drive's forward speed at time(s) t."""
        return np.array([s.speed for s in self.segments])[self.segment_at(t)]

    def __str__(self) -> str:
        return " -> ".join(f"{s.gait.name} ({s.gait.cycle:g} s) x{s.cycles} at {s.speed:g} m/s" for s in self.segments)


def parse_sequence(text: str) -> GaitSequence:
    """'crawl:2:0.1:2,trot:0.7:0.5:6,...' (gait:cycle:speed:cycles per segment) -> a GaitSequence; a ValueError
    that names the expected form otherwise."""
    segments = []
    for part in text.split(","):
        fields = part.strip().split(":")
        try:
            name, cycle, speed, cycles = fields[0], float(fields[1]), float(fields[2]), int(fields[3])
        except (IndexError, ValueError):
            raise ValueError(f"a gait sequence reads GAIT:CYCLE:SPEED:CYCLES[,...] (e.g. crawl:2:0.1:2,trot:0.7:0.5:6),"
                             f" got '{part}'") from None
        segments.append(Segment(gait_from_name(name, cycle=cycle), cycles, speed))
    return GaitSequence(tuple(segments))


def crawl(cycle: float = 16.0) -> Gait:
    """The paper's static crawl: footfall LH, LF, RH, RF, each foot swinging 1/8 of the cycle, centred on a
    swing stance 2k+1 (lift-off at (2k + 1/2)/8); all four feet down in between. The paper's pace is 2 s a
    stance transition (cycle 16 s)."""
    return Gait("crawl", (5 / 16, 1 / 16, 13 / 16, 9 / 16), 7 / 8, cycle)


def trot(cycle: float = 0.7, duty: float = 0.6) -> Gait:
    """Diagonal pairs: LF + RH lift off at phase 0, RF + LH at 1/2 (Quadruped-PyMPC: 1.4 Hz, duty 0.65)."""
    return Gait("trot", (0.0, 0.5, 0.5, 0.0), duty, cycle)


def pace(cycle: float = 0.35, duty: float = 0.65) -> Gait:
    """Lateral pairs: the left legs lift off at phase 0, the right at 1/2. A short swing (0.12 s): on one side's
    feet the body cannot resist rolling towards the other, and ANYmal B fell within 0.5 s at 0.5 and 0.7 s
    cycles (docs/gaits.md)."""
    return Gait("pace", (0.0, 0.0, 0.5, 0.5), duty, cycle)


def bound(cycle: float = 0.3, duty: float = 0.6) -> Gait:
    """Front and hind pairs: the front legs lift off at phase 0, the hind at 1/2. A short swing (0.12 s), for
    the pitch as the pace's for the roll (docs/gaits.md)."""
    return Gait("bound", (0.0, 0.5, 0.0, 0.5), duty, cycle)


#: The gaits by name, at their default timing
GAITS = {"crawl": crawl, "trot": trot, "pace": pace, "bound": bound}

#: The paper's crawl: the datasets' stances, the models' stance labels, the quasi-static walk
CRAWL = crawl()


def gait_from_name(name: str, **timing: float) -> Gait:
    """The gait called `name` (GAITS) with `timing` (cycle [s], duty) overriding its defaults."""
    if name not in GAITS:
        raise ValueError(f"unknown gait '{name}'; known: {', '.join(GAITS)}")
    return GAITS[name](**{k: v for k, v in timing.items() if v is not None})
