"""The layout of x, the models' input (docs/design-learning.md#dataset): x = [q (12), foot positions (12), tau (12),
lambda (12), g_b (3)], the forces and torques dropped for force source 'none', the CoM (3) appended for the
locomotion variant, the motion v, a (18 each: base linear and angular, then the joints; base frame) for moving
states. One definition shared by the datasets, the models, the planners and the judges."""

from __future__ import annotations


def x_layout(forces: str = "star", locomotion: bool = False, motion: bool = False) -> list[tuple[str, int]]:
    """Blocks of x in order: (name, width)."""
    blocks = [("q", 12), ("feet", 12)]
    if forces != "none":
        blocks += [("tau", 12), ("forces", 12)]
    blocks.append(("g_b", 3))
    if locomotion:
        blocks.append(("com", 3))
    if motion:
        blocks += [("v", 18), ("a", 18)]
    return blocks


def layout_slices(layout: list) -> dict[str, slice]:
    """The column slice of each block of x in `layout` ((name, width) pairs, as x_layout returns)."""
    slices, start = {}, 0
    for name, width in layout:
        slices[name] = slice(start, start + int(width))
        start += int(width)
    return slices
