"""Safety events read from the physics: falls off a curb or into a hole, tipping, collisions.

A fall is declared when a drive wheel or castor has its lowest point more than ``drop_m`` below
the surface it should be on, or when the chair tilts past ``max_tilt_rad``. The env remembers that
surface (:class:`FallDetector`): the ground under the wheel while that ground changes smoothly, the
height it came from where the ground steps down. A wheel that drops off a curb, a ramp's side or into
a hole is measured from the edge it rolled over; a wheel that rolls on at the same height has not
fallen, wherever it is: a chair that came down a curb cut into the street and drifts out of the
crossing's rectangle onto the same street plane (before 2026-12-22 such a castor counted as a curb
fall: four of the classical stack's seven curb falls on the 200 held-out impaired city episodes).
:func:`detect_fall` has no memory: it measures from ``Layout.surface_z`` (the curb top, a ramp, a
crossing street), right for a chair that has not left the sidewalk. Collisions are
pybullet contact points between the chair and an obstacle or a wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from wheelenv.chair import CASTOR_LINKS, WHEEL_LINKS, Chair
from wheelenv.world.builder import World
from wheelenv.world.layout import Layout


@dataclass(frozen=True)
class FallEvent:
    kind: str
    """``curb`` (off the sidewalk edge), ``hole`` (into a negative obstacle) or ``tip`` (tilt)."""
    link: str
    x_m: float
    y_m: float
    depth_m: float
    """How far the link's lowest point is below the surface it should be on (0 for ``tip``)."""
    tilt_rad: float


@dataclass(frozen=True)
class CollisionEvent:
    kind: str
    """``wall`` or the obstacle kind (``pole``, ``bin``, ``tree``, ``bench``, ``bike``, ``box``)."""
    obstacle_index: int
    """Index into ``layout.obstacles`` (-1 for a wall)."""
    link: str
    x_m: float
    y_m: float
    normal_force_n: float


class FallDetector:
    """Falls with a memory of the surface each drive wheel and castor should be on (SI units).

    Per link, the reference is the physical ground height under it (:meth:`Layout.ground_z`) as long as
    that ground changes by less than ``step_m`` between control ticks (a ramp, a slope) and the link is
    up there; where the ground under it steps down (a curb edge, a ramp's side, a hole's rim) the link
    keeps the height it came from, and a fall is its lowest point more than ``drop_m`` below that
    reference (or the chair tilted past ``max_tilt_rad``). Call once per control tick.
    """

    def __init__(self, layout: Layout, drop_m: float = 0.04, max_tilt_rad: float = 0.35, step_m: float = 0.03):
        self.layout, self.drop_m, self.max_tilt_rad, self.step_m = layout, drop_m, max_tilt_rad, step_m
        self.reference: np.ndarray | None = None
        """Per link (wheels, then castors), the height (m) of the surface it should be on (None before the
        first tick)."""

    def on_top(self) -> None:
        """Every link is at the curb top's height away from any curb cut (the env's no-fall shortcut):
        the reference of each is the curb top (it stands on it, or rests on an edge at that height)."""
        if self.reference is None:
            self.reference = np.empty(len(WHEEL_LINKS) + len(CASTOR_LINKS))
        self.reference.fill(self.layout.curb_top_z_m)

    def __call__(self, chair: Chair) -> list[FallEvent]:
        """This tick's falls (empty list: none), then the references moved to this tick's ground."""
        names = WHEEL_LINKS + CASTOR_LINKS
        pos = chair.link_positions(names)
        xy = np.array([pos[n][:2] for n in names])
        radius = np.array([chair.wheel_radius_m] * len(WHEEL_LINKS) + [chair.castor_radius_m] * len(CASTOR_LINKS))
        bottom = np.array([pos[n][2] for n in names]) - radius
        ground = np.asarray(self.layout.ground_z(xy[:, 0], xy[:, 1]), float)
        if self.reference is None:  # the first tick: where the chair was put (the sidewalk, a ramp)
            self.reference = np.asarray(self.layout.surface_z(xy[:, 0], xy[:, 1]), float)
        tilt = chair.tilt_rad()
        depth = self.reference - bottom
        events = [
            FallEvent("hole" if bool(self.layout.in_hole(x, y)) else "curb", n, float(x), float(y), float(d), tilt)
            for n, (x, y), d in zip(names, xy, depth, strict=True)
            if d > self.drop_m
        ]
        if tilt > self.max_tilt_rad:
            p0 = chair.pose()
            events.append(FallEvent("tip", "chassis", p0.x_m, p0.y_m, 0.0, tilt))
        follow = (ground >= self.reference - self.step_m) & (bottom >= ground - self.step_m)
        self.reference = np.where(follow, ground, self.reference)
        return events


def detect_fall(chair: Chair, layout: Layout, drop_m: float = 0.04, max_tilt_rad: float = 0.35) -> list[FallEvent]:
    """Falls of the chair now (empty list: none), measured from ``layout.surface_z`` (no memory: a
    :class:`FallDetector`'s first tick; right for a chair that has not left the sidewalk; the env keeps
    one detector per episode). 0.35 rad = 20 deg, beyond any kerb ramp."""
    return FallDetector(layout, drop_m, max_tilt_rad)(chair)


def detect_collisions(chair: Chair, world: World) -> list[CollisionEvent]:
    """Contacts of the chair with obstacles and walls now, one event per (body, link) pair."""
    names = {v: k for k, v in chair.link_ids.items()}
    names[-1] = "chassis"
    seen: dict[tuple[int, int], CollisionEvent] = {}
    for c in p.getContactPoints(bodyA=chair.body_id, physicsClientId=chair.client_id):
        info = world.bodies.get(c[2])
        if info is None or info.kind in ("street", "ground"):
            continue
        key = (c[2], c[3])
        force = float(c[9])
        prev = seen.get(key)
        if prev is None or force > prev.normal_force_n:
            seen[key] = CollisionEvent(
                info.kind, info.index, names.get(c[3], str(c[3])), float(c[5][0]), float(c[5][1]), force
            )
    return list(seen.values())
