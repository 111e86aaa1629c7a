"""Where a user's private goal may lie: on the sidewalk, and where the chair fits.

:func:`reachable_goal` takes a goal drawn by :func:`wheelenv.users.intent.sample_goal` and moves it
(no random draw, so every other part of the episode stays as the seed made it):

- a door in a wall or over a curb moves in to where the chair fits on the sidewalk (its centre at
  most the chair's half-width + 0.1 m from the edge): it is reached from the sidewalk;
- a door or a stop (also the one after a change of mind) closer than
  ``clearance_m`` to an obstacle's footprint or a hole moves along the sidewalk, at the same lateral
  offset, to the nearest station where it is not. The chair reaches a goal when its drive axle comes
  within ``Goal.radius_m`` (0.5 m); its body reaches 0.92 m from the axle (0.85 m ahead, 0.36 m to
  each side), so a goal nearer than that to a bench can only be reached through the bench (cooperative
  city seed 4005 had a stop 0.16 m from one: the user drove into it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely

from wheelenv.users import Goal

GOAL_CLEARANCE_M = 1.0
"""Least distance from a goal to any obstacle or hole (the chair's 0.92 m reach from its axle + 0.08)."""

SEARCH_STEP_M = 0.25
SEARCH_RANGE_M = 20.0


def reachable_goal(goal: Goal, layout, clearance_m: float = GOAL_CLEARANCE_M) -> Goal:
    """``goal`` (and the goals after its changes of mind) where the chair can reach it (module docstring)."""
    then = None if goal.then is None else reachable_goal(goal.then, layout, clearance_m)
    goal = _clear_of_hazards(_on_sidewalk(goal, layout), layout, clearance_m)
    return goal if then is goal.then else dataclasses.replace(goal, then=then)


def _on_sidewalk(goal: Goal, layout) -> Goal:
    if goal.kind != "door":
        return goal
    s, d = (float(v) for v in layout.station(*goal.xy_m))
    limit = 0.5 * layout.conf.sidewalk.width_m - 0.45
    if abs(d) <= limit:
        return goal
    x, y, _ = layout.point_at(min(max(s, 0.0), layout.length_m), math.copysign(max(limit, 0.0), d))
    return dataclasses.replace(goal, xy_m=(x, y))


def _hazards(layout):
    shapes = [o.footprint for o in layout.obstacles] + [h.polygon for h in layout.holes]
    return shapely.union_all(shapes) if shapes else None


def _clear_of_hazards(goal: Goal, layout, clearance_m: float) -> Goal:
    if goal.kind == "end":  # the route's own end stays where the route puts it
        return goal
    hazards = _hazards(layout)
    if hazards is None or hazards.distance(shapely.Point(goal.xy_m)) >= clearance_m:
        return goal
    s, d = (float(v) for v in layout.station(*goal.xy_m))
    steps = np.arange(SEARCH_STEP_M, SEARCH_RANGE_M + 1e-9, SEARCH_STEP_M)
    for ds in np.column_stack([steps, -steps]).ravel():  # ahead first, then behind, nearest first
        s_try = s + float(ds)
        if layout.closed:
            s_try %= layout.length_m
        elif not 0.0 <= s_try <= layout.length_m:
            continue
        x, y, _ = layout.point_at(s_try, d)
        if hazards.distance(shapely.Point(x, y)) >= clearance_m:
            return dataclasses.replace(goal, xy_m=(x, y))
    return goal  # nowhere within 20 m: left where it was (the passage check makes this unlikely)


__all__ = ["GOAL_CLEARANCE_M", "reachable_goal"]
