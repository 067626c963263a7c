"""What the contact simulator reports: per jaw and for the object, SI units."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .law import YIELD_ONSET

__all__ = ["JawContact", "ContactState", "contact_state", "penetrations", "friction_share"]


def friction_share(normals, tangentials, mu: float) -> float:
    """The largest |T| / (mu N) over the jaws pressing (0 without friction or contact):
    above 1 the grip is past Coulomb's limit."""
    if mu <= 0:
        return 0.0
    return max((abs(t) / (mu * n) for n, t in zip(normals, tangentials) if n > 0),
               default=0.0)


@dataclass(frozen=True)
class JawContact:
    name: str
    state: str                   # apart | touching | sticking | slipping
    normal: float                # [N] on the object, along the jaw's normal
    tangential: float            # [N] on the object, along the jaw's tangent
    penetration: float           # [m] (negative: the gap)
    pressure: float              # peak contact pressure [Pa]
    impact_peak: float           # the largest normal force since it last touched [N]
    point: tuple                 # the contact point at rest [m]
    normal_dir: tuple
    tangent_dir: tuple

    @property
    def force(self) -> tuple:
        """The force on the object from this jaw, (fx, fy) in the frame [N]."""
        return (self.normal * self.normal_dir[0] + self.tangential * self.tangent_dir[0],
                self.normal * self.normal_dir[1] + self.tangential * self.tangent_dir[1])


@dataclass(frozen=True)
class ContactState:
    object: str
    position: tuple              # the object's centre [m]
    velocity: tuple              # [m/s]
    held: bool                   # the holder still holds it
    jaws: tuple                  # JawContact
    touches: int                 # touch events since placement
    slips: int                   # passings of Coulomb's limit (or off a face's end)
    crushed: bool
    compression: float           # (sum of penetrations) / diameter [-]
    pressure_ratio: float        # peak contact pressure / the object's crush pressure
    jaw_yield_ratio: float       # peak contact pressure / (1.6 x the jaws' yield)
    events: int
    friction_used: float         # the largest |T| / (mu N) over the jaws [-]

    @property
    def grip_force(self) -> float:
        """The mean normal force of the jaws [N]."""
        return sum(j.normal for j in self.jaws) / max(1, len(self.jaws))


def penetrations(cs) -> np.ndarray:
    """Each jaw's penetration into the object now [m] (negative: the gap)."""
    cm = cs.cm
    x = cs._x_now(cm)
    u = cs._u(cm, cs.pull, cs.anchors)
    rho = cm.Rx[0::2] @ x + cm.Ru[0::2] @ u + cm.Dl[0::2] @ cs.lam
    return -(cm.gap0 + rho)


def contact_state(cs) -> ContactState | None:
    """What a :class:`~.simulator.ContactSimulator` reports now (None: no object)."""
    if cs.cm is None:
        return None
    cm, obj = cs.cm, cs.cm.obj
    pen = cs.penetrations()
    jaws = []
    for k, (jaw, md) in enumerate(zip(cs.jaws, cs.modes)):
        N, T = float(cs.lam[2 * k]), float(cs.lam[2 * k + 1])
        state = ("apart" if md.normal != "pressed" else
                 {"stick": "sticking", "slip": "slipping"}.get(md.tangential, "touching"))
        jaws.append(JawContact(jaw.name, state, N, T, float(pen[k]),
                               cm.laws[k].pressure(N) if N > 0 else 0.0,
                               float(cs.impact[k]), tuple(cm.points[k]),
                               tuple(jaw.normal), tuple(jaw.tangent)))
    p = max((j.pressure for j in jaws), default=0.0)
    p = 0.0 if math.isnan(p) else p
    comp = float(np.clip(pen, 0.0, None).sum()) / obj.size[0]
    ratio = p / obj.crush_pressure if obj.crush_pressure else 0.0
    return ContactState(obj.name, tuple(cm.position + cs.x_obj[:2]),
                        tuple(cs.x_obj[2:]), cs.holder, tuple(jaws), cs.touches,
                        cs.slips, cs.crushed, comp, ratio,
                        p / (YIELD_ONSET * cs.material.yield_strength), cs.events,
                        friction_share([j.normal for j in jaws], [j.tangential for j in jaws],
                                       obj.friction))
