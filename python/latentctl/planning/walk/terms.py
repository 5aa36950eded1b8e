"""The loss terms of a walking window, one function each, registered with the WalkConfig field that weighs
it. `WalkProblem.window_terms` (walk.py) adds every registered term whose weight is positive, in registration
order, and the command line derives a `--<field>` flag from each weight field.

Adding a term takes one function here and one field in WalkConfig:

    @term("level", weight="level_weight")
    def level(w: Window, out: Outputs) -> torch.Tensor:   # (H,) per new sample
        ...

A term gets the window's plan as tensors (`Window`) and the forward pass's outputs: q (H + 2, nq) from the
last two fixed samples on, the heads' stability (H,) and stance (H, 4) logits, and, when any registered term
with a positive weight needs kinematics (or the projection is on), feet (H, 4, 3), feet_all (H + 1, 4, 3,
from the last fixed sample), com (H, 3) and, with contact 'project', g_b (H, 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import torch
import torch.nn.functional as F

from latentctl.constants import RATE_HZ
from latentctl.planning.oracle_grad import oracle_quantity
from latentctl.planning.walk.contacts import planned_gravity

if TYPE_CHECKING:
    import latentctl
    from latentctl.planning.walk.plan import WalkConfig

#: the feet (core order LF, LH, RF, RH) counter-clockwise seen from above: LF, LH, RH, RF
CCW = (0, 1, 3, 2)

Outputs = dict[str, torch.Tensor]


@dataclass
class Window:
    """One window's plan as tensors, and the settings the terms read. H new samples; `seg_start` (H,) is the
    row of outputs['feet_all'] where each sample's constant-contact segment begins."""

    config: "WalkConfig"
    target: torch.Tensor             #: (H, 4) stance target
    contacts: torch.Tensor           #: (H, 4) bool, planned contacts
    support: torch.Tensor            #: (H, 4) bool, the support polygon's feet
    support_weight: torch.Tensor     #: (H,) weight of the support term per sample
    clearance: torch.Tensor          #: (H,) [m] swing-foot height profile
    swing_foot: int                  #: index of the window's swing foot
    seg_start: torch.Tensor          #: (H,) long
    project: bool                    #: contact-consistent decoding on
    oracle: "latentctl.StabilityOracle | None" = None  #: the dataset's physics, for the oracle term

    @property
    def swinging(self) -> torch.Tensor:
        """(H,) 1 where the swing foot is off the ground."""
        return (~self.contacts[:, self.swing_foot]).float()


@dataclass(frozen=True)
class Term:
    name: str
    weight: str                      #: the WalkConfig field that weighs it
    fn: Callable[[Window, Outputs], torch.Tensor]
    kinematics: bool                 #: needs feet and CoM by forward kinematics


TERMS: dict[str, Term] = {}


def term(name: str, weight: str, kinematics: bool = False) -> Callable:
    """Register a loss term `fn(window, outputs) -> (H,)` under `name`, weighed by WalkConfig.`weight`."""
    def register(fn: Callable[[Window, Outputs], torch.Tensor]) -> Callable[[Window, Outputs], torch.Tensor]:
        if name in TERMS:
            raise ValueError(f"walk loss term '{name}' is registered twice")
        TERMS[name] = Term(name, weight, fn, kinematics)
        return fn
    return register


def polygon_distances(points: torch.Tensor, feet: torch.Tensor, members: torch.Tensor) -> torch.Tensor:
    """Signed distances [m] (N, 4) of points (N, 2) to the edges of the convex polygons whose vertices are the
    feet (N, 4, 2, core order) selected by members (N, 4) bool (3 or 4 of them), positive inside. Column i is
    the edge that starts at the i-th foot counter-clockwise (LF, LH, RH, RF) and ends at the next selected
    one; the column of an unselected foot is +inf."""
    ccw = list(CCW)
    out = torch.full(points.shape[:1] + (4,), float("inf"), dtype=points.dtype)
    m = members[:, ccw]
    p = feet[:, ccw]                                          # (N, 4, 2) in counter-clockwise order
    for i in range(4):
        # the edge from vertex i to the next selected vertex (i+1, or i+2 when i+1 is not selected)
        nxt1, nxt2 = (i + 1) % 4, (i + 2) % 4
        q = torch.where(m[:, nxt1, None], p[:, nxt1], p[:, nxt2])
        e = q - p[:, i]
        rel = points - p[:, i]
        cross = e[:, 0] * rel[:, 1] - e[:, 1] * rel[:, 0]
        d = cross / torch.linalg.norm(e, dim=1).clamp_min(1e-9)
        out[:, i] = torch.where(m[:, i], d, out[:, i])
    return out


@term("smooth", weight="smooth_weight")
def smooth(w: Window, out: Outputs) -> torch.Tensor:
    """|dq|^2 + |ddq|^2 per new sample [rad^2/sample^2] (the paper's)."""
    q = out["q"]
    dq = q[1:] - q[:-1]                                   # (H + 1, nq): dq[k] = q[k+1] - q[k]
    ddq = dq[1:] - dq[:-1]                                # (H, nq)
    return (dq[1:] ** 2).sum(1) + (ddq ** 2).sum(1)


@term("stability", weight="lambda_stability")
def stability(w: Window, out: Outputs) -> torch.Tensor:
    """BCE(1, y'): the stability head held high (the paper's lambda0)."""
    return F.binary_cross_entropy_with_logits(out["stability"], torch.ones_like(out["stability"]), reduction="none")


@term("stance", weight="lambda_stance")
def stance(w: Window, out: Outputs) -> torch.Tensor:
    """BCE(s, s'): the stance head follows the planned ramp (the paper's lambda1), mean over its 4 outputs."""
    return F.binary_cross_entropy_with_logits(out["stance"], w.target, reduction="none").mean(1)


@term("speed", weight="speed_weight")
def speed(w: Window, out: Outputs) -> torch.Tensor:
    """Hinge on joint speeds above max_speed [rad/s]."""
    dq = out["q"][2:] - out["q"][1:-1]
    return (torch.relu(dq.abs() - w.config.max_speed / RATE_HZ) ** 2).sum(1)


@term("support", weight="support_weight", kinematics=True)
def support(w: Window, out: Outputs) -> torch.Tensor:
    """The CoM inside the support polygon shrunk by support_margin [m]."""
    d = polygon_distances(out["com"][:, :2], out["feet"][:, :, :2], w.support)
    return w.support_weight * (torch.relu(w.config.support_margin - d) ** 2).sum(1)


@term("contact", weight="contact_weight", kinematics=True)
def contact(w: Window, out: Outputs) -> torch.Tensor:
    """Planned contact feet move rigidly together (only the base moves) and stay level."""
    feet = out["feet"]                                      # (H, 4, 3)
    # displacement since the segment began; the reference is held fixed (no gradient), otherwise the one
    # sample every other one refers to gets a gradient ~H times larger and the descent diverges
    disp = feet - out["feet_all"][w.seg_start].detach()
    c = w.contacts.float()[:, :, None]
    n = c.sum(1, keepdim=True)
    mean_disp = (disp * c).sum(1, keepdim=True) / n
    slip = ((disp - mean_disp) ** 2 * c).sum((1, 2))
    z = feet[:, :, 2:]
    level = ((z - (z * c).sum(1, keepdim=True) / n) ** 2 * c).sum((1, 2))
    return slip + level


def lift(w: Window, out: Outputs) -> torch.Tensor:
    """(H,) height [m] of the swing foot above the held feet: along -g_b with the projection, else along z."""
    feet, c = out["feet"], w.contacts.float()
    ground = (feet * c[..., None]).sum(1) / c.sum(1, keepdim=True)          # (H, 3)
    if w.project:
        up = -out["g_b"] / torch.linalg.norm(out["g_b"], dim=1, keepdim=True)
    else:
        up = torch.tensor([0.0, 0.0, 1.0], dtype=feet.dtype).expand_as(ground)
    return ((feet[:, w.swing_foot] - ground) * up).sum(1)


@term("clearance", weight="clearance_weight", kinematics=True)
def clearance(w: Window, out: Outputs) -> torch.Tensor:
    """The swing foot at least clearance * sin(pi u) above the held feet."""
    return w.swinging * torch.relu(w.clearance - lift(w, out)) ** 2


@term("swing", weight="swing_weight", kinematics=True)
def swing(w: Window, out: Outputs) -> torch.Tensor:
    """The swing foot's height tracks clearance * sin(pi u), both ways."""
    return w.swinging * (lift(w, out) - w.clearance) ** 2


@term("oracle", weight="oracle_weight", kinematics=True)
def oracle(w: Window, out: Outputs) -> torch.Tensor:
    """The C++ oracle's feasible-region margin of each planned pose (planned contacts; gravity the
    projection's, else normal to the planned contact feet's plane, held fixed within a step) at least
    oracle_margin [m], through the core's exact gradient. Poses with no feasible CoM at all give no gradient."""
    if w.oracle is None:
        raise ValueError("the oracle walk term needs the dataset's oracle")
    q = out["q"][2:].double()
    contacts = w.contacts.numpy()
    if w.project:
        g = out["g_b"].double()
    else:
        g = torch.as_tensor(planned_gravity(out["feet"].detach().double().numpy(), contacts))
    margin = oracle_quantity(w.oracle, q, g, contacts, "margin")
    margin = torch.where(torch.isfinite(margin), margin, torch.full_like(margin, w.config.oracle_margin))
    return (torch.relu(w.config.oracle_margin - margin) ** 2).to(out["q"].dtype)
