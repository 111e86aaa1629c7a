"""Joymanuel (§B.4-B.5, §C.3, §C.4.4-C.4.6): which command reaches the motors, by priority.

Priorities, highest first (§B.5: "la priorité la plus élevée aux réactions induites par les obstacles
les plus proches"; the thesis' diagram has no emergency stop, the project adds it on top):

1. ``estop`` — the emergency-stop input: stop, whatever else is true.
   (``no_laser`` has the same rank in the controller: without a fresh scan there is no curb or
   obstacle detection, so the chair stops.)
2. ``obstacle`` — a near obstacle in the chair's corridor (§C.4.4: closer than the laser's ground contact
   line; a raised obstacle that is not an edge from :func:`near_detour_m`, below that line, so that one
   first seen on the scan line is a far obstacle PlanAlgo's detour passes, §C.4.3; a drop or an edge from
   :func:`near_distance_m`, at once): a direct reactive command, "non discutable" (§C.4.5). The speed is
   capped so the chair can still stop ``stop_distance_m`` from it (the obstacle is at least that far from
   the axle when the chair stops); the chair turns away from it (§B.4: an obstacle on the left -> turn right
   and vice versa; a drop edge: away from the side its lower level lies on, :attr:`Hazard.drop_side`, not
   from its extent's centre, which for an edge seen at an angle lies on the safe side), never toward an edge
   whose margin is violated; with no side free it only stops. Drops (negative obstacles) in the corridor
   count too: no command drives over a detected drop. A drop edge across the whole corridor (a frontal drop:
   the street beyond an outer corner, see :class:`classic.perception.curb_margins.FrontalDropDetector`) has
   no side to turn away from: the speed is capped the same way and the driver's own yaw rate is kept (the
   user or the navigator turns the chair along the sidewalk; at the stopping distance the chair only turns
   in place), less any turn toward a known drop side.
3. ``curb`` — a violated Den1/Den2 margin (§C.4.6): MRDD below the allowed limit turns left, MRDG
   turns right (the yaw rate of :func:`classic.perception.curbs.margin_command`); any turn toward the violated
   edge is removed (the commanded ω is bounded on that side by the correction) and the speed is capped
   at ``curb_speed_m_s`` (the thesis keeps v; set ``curb_speed_m_s = v_max_m_s`` to do the same).
4. ``joystick`` — the user's stick (``v = forward * v_full``, ``ω = turn * ω_full``).
5. ``navigator`` — NavPointToPoint.

Then the swept-footprint guard (the project's, not the thesis': :func:`classic.arbitration.footprint.swept_guard`)
checks every moving command the priorities 2-5 return, reverse and turns in place included: the chair's
footprint (body boxes from the URDF for obstacles, the wheels' and castors' box for drops) swept along the
(v, ω) arc over the reaction time plus braking (>= ``sweep_min_s``) must keep ``sweep_clearance_m`` from
every hazard point (the scan's obstacles, the remembered drops and raised obstacles), and bring none
closer that is already within it; points already under the footprint are ignored. Otherwise the largest
safe fraction of the command is kept (v and ω scaled together, then ω alone, then v alone, else a stop),
``active`` = obstacle.

The mixed command (§C.3): when a reflex (2 or 3) is active, the linear speed still comes from the
source that would drive otherwise (navigator or joystick), capped by the reflex, while the angular
speed comes from the reflex.

Modes: ``manual`` — the joystick alone drives; released stick = stop (``idle``); the safety reflexes
1-3 still apply. ``semi_autonomous`` — a deflected stick drives, the navigator otherwise (the
controller handles the §C.3 advance / rejoin on release). ``autonomous`` — the navigator alone drives;
the stick does not move the chair (the controller reads a touch as "advance 3 points", §C.3).

Each heuristic is one small pure function (the Nav2 Regulated Pure Pursuit style); :func:`arbitrate`
chains them. Body frame: x forward, y left (m); ω + = left (rad/s).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from classic.arbitration.conf import MODES, ArbiterConf, Mode
from classic.arbitration.footprint import footprint_boxes, hazard_points, sweep_duration_s, swept_guard
from classic.errors import ConfigError
from classic.perception.conf import CurbConf
from classic.perception.curb_margins import margin_command
from classic.perception.curbs import CurbObservation
from classic.perception.scanner import ScannerGeometry
from classic.types import Command, Hazard, HazardSet, Joystick

log = logging.getLogger(__name__)


SAFETY_DECISIONS = frozenset({"estop", "no_laser", "obstacle", "curb"})
"""Decisions that are the safety layer's, not the driver's or the navigator's: they override the command
(policies count them as interventions; the chair's limiter brakes for them without its jerk ramp)."""


@dataclass(frozen=True)
class Decision:
    """The arbitration's output: the command, the priority that decided it, and why."""

    command: Command
    active: str
    """``estop``, ``no_laser``, ``obstacle``, ``curb``, ``joystick``, ``navigator`` or ``idle``."""
    reasons: tuple[str, ...] = ()


# ---------------------------------------------------------------------------------- thresholds
def stop_distance_m(conf: ArbiterConf) -> float:
    """Axle-to-obstacle distance (m) at which the chair must stand still."""
    if conf.stop_distance_m is not None:
        return conf.stop_distance_m
    return conf.front_overhang_m + conf.stop_clearance_m


def braking_distance_m(v_m_s: float, conf: ArbiterConf) -> float:
    """Distance (m) covered from ``v_m_s`` until stopped: reaction then constant deceleration."""
    v = max(v_m_s, 0.0)
    return v * conf.latency_s + v * v / (2.0 * conf.decel_m_s2)


def near_distance_m(conf: ArbiterConf, geom: ScannerGeometry) -> float:
    """§C.4.4: obstacles closer than the laser's ground contact line ahead are near (m from the axle)."""
    if conf.near_distance_m is not None:
        return conf.near_distance_m
    ground_ahead = geom.forward_m + geom.reference_range_m * math.cos(geom.tilt_rad)
    return max(ground_ahead + 0.25, stop_distance_m(conf) + braking_distance_m(conf.v_max_m_s, conf))


def near_detour_m(conf: ArbiterConf, geom: ScannerGeometry) -> float:
    """§C.4.3-C.4.4: a raised obstacle PlanAlgo plans detours around (not an edge) is near below this (m from
    the axle): closer than the laser's ground contact line, where the tilted scan first meets it, so that an
    obstacle seen there is a far one the planned detour passes; never nearer than the stopping distance from
    ``v_max_m_s`` (outside it ``approach_speed_m_s`` allows every speed), never beyond :func:`near_distance_m`."""
    if conf.near_detour_m is not None:
        return min(conf.near_detour_m, near_distance_m(conf, geom))
    return min(stop_distance_m(conf) + braking_distance_m(conf.v_max_m_s, conf), near_distance_m(conf, geom))


def near_for(h: Hazard, conf: ArbiterConf, geom: ScannerGeometry) -> float:
    """The near distance (m) of hazard ``h``: :func:`near_detour_m` for a raised obstacle that is not an
    edge (one PlanAlgo plans around), :func:`near_distance_m` for a drop (a hole included: a wheel in it
    is a fall) and for an edge (a curb, a frontal drop, a wall: no detour goes round it)."""
    return near_detour_m(conf, geom) if h.kind == "positive" and not h.edge else near_distance_m(conf, geom)


def approach_speed_m_s(distance_m: float, conf: ArbiterConf) -> float:
    """Largest speed (m/s) from which the chair stops ``stop_distance_m`` short of an obstacle at
    ``distance_m``: the positive root of v·t_l + v²/(2b) = room (0 when there is no room)."""
    room = distance_m - stop_distance_m(conf)
    if room <= 0.0:
        return 0.0
    b, tl = conf.decel_m_s2, conf.latency_s
    return b * (-tl + math.sqrt(tl * tl + 2.0 * room / b))


# ---------------------------------------------------------------------------------- inputs
def joystick_command(joy: Joystick | None, conf: ArbiterConf) -> Command | None:
    """The stick as a command, or None when released (inside the deadband) or unreadable (NaN)."""
    if joy is None:
        return None
    fwd, turn = float(joy.forward), float(joy.turn)
    if not (math.isfinite(fwd) and math.isfinite(turn)):
        log.warning("joystick reads non-finite values (%r, %r): treated as released", fwd, turn)
        return None
    fwd, turn = min(max(fwd, -1.0), 1.0), min(max(turn, -1.0), 1.0)
    if math.hypot(fwd, turn) <= conf.deadband:
        return None
    return Command(fwd * conf.v_full_m_s, turn * conf.omega_full_rad_s, "joystick")


def hazards_of(obs: CurbObservation | None) -> tuple[Hazard, ...]:
    """The obstacles of one curb observation as :class:`Hazard` (edges included, flagged)."""
    if obs is None:
        return ()
    return tuple(
        Hazard(o.kind, o.x_m, o.y_m, o.lateral_min_m, o.lateral_max_m, o.edge, o.drop_side)
        for o in (*obs.negative, *obs.positive)
    )


def in_corridor(h: Hazard, geom: ScannerGeometry, conf: ArbiterConf) -> bool:
    """True when the hazard lies ahead of the axle and overlaps the chair's swept width."""
    half = geom.half_width_m + conf.corridor_margin_m
    return h.x_m > 0.0 and h.lateral_min_m <= half and h.lateral_max_m >= -half


def spans_corridor(h: Hazard, geom: ScannerGeometry, conf: ArbiterConf) -> bool:
    """True for a drop edge across the chair's whole swept width (no side to turn away from)."""
    half = geom.half_width_m + conf.corridor_margin_m
    return h.kind == "negative" and h.edge and h.lateral_min_m <= -half and h.lateral_max_m >= half


def nearest_in_corridor(hazards, geom: ScannerGeometry, conf: ArbiterConf, near_only: bool = False) -> Hazard | None:
    """The nearest hazard in the corridor (``near_only``: among those within their :func:`near_for`);
    the first of equally near ones. ``hazards``: a :class:`classic.types.HazardSet` or Hazards."""
    hz = HazardSet.of(hazards)
    half = geom.half_width_m + conf.corridor_margin_m
    x = hz.x_m
    ahead = (x > 0.0) & (hz.lateral_min_m <= half) & (hz.lateral_max_m >= -half)  # in_corridor
    if near_only:  # near_for of each
        ahead &= x <= np.where(~hz.negative & ~hz.edge, near_detour_m(conf, geom), near_distance_m(conf, geom))
    idx = np.flatnonzero(ahead)
    return hz[int(idx[np.argmin(x[idx])])] if len(idx) else None


def violated_sides(obs: CurbObservation | None, curb_conf: CurbConf) -> tuple[bool, bool, float]:
    """(right violated, left violated, margin yaw rate) of §C.4.6 (MRDD right, MRDG left)."""
    if obs is None:
        return False, False, 0.0
    m = margin_command(obs, curb_conf)
    right = obs.mrdd_m is not None and obs.mrdd_m < m.limit_m
    left = obs.mrdg_m is not None and obs.mrdg_m < m.limit_m
    return right, left, m.omega_rad_s


# ---------------------------------------------------------------------------------- reflexes
def obstacle_reflex(
    hazard: Hazard,
    base: Command,
    right_bad: bool,
    left_bad: bool,
    conf: ArbiterConf,
    geom: ScannerGeometry,
    beside_seen: bool = False,
) -> tuple[Command, str] | None:
    """§C.4.4 / §B.4: the direct command for a near obstacle in the corridor, or None if not near."""
    if hazard.x_m > near_for(hazard, conf, geom):
        return None
    v_cap = min(conf.near_speed_m_s, approach_speed_m_s(hazard.x_m, conf))
    v = min(max(base.v_m_s, 0.0), v_cap)
    drop_side = hazard.drop_side if hazard.kind == "negative" and hazard.edge else 0
    if spans_corridor(hazard, geom, conf):
        w = base.omega_rad_s
        if drop_side and (v > 0.0 or not beside_seen):  # an edge seen at an angle: never drive toward the
            # side its lower level lies on. A turn on the spot does not drive toward it: once the scan line has
            # passed over the ground the turn sweeps (``beside_seen``), the swept guard checks what the
            # castors sweep (cooperative city seed 4047: turned to face the street at a corner, the chair
            # refused every turn back for 330 s). Before that, just after a start beside the curb, the
            # drop memory does not know the edge beside the chair, and the turn swung the castors over it
            # (tests/test_spot_turn_sim.py)
            w = max(w, 0.0) if drop_side < 0 else min(w, 0.0)
        elif not drop_side and v <= 0.0 and not beside_seen:  # which side the street lies on is not known
            w = 0.0  # either; neither is the ground the front would sweep: no turn on the spot
        w = max(w, 0.0) if right_bad and not left_bad else (min(w, 0.0) if left_bad and not right_bad else w)
        return Command(v, w, "obstacle"), f"drop across the corridor {hazard.x_m:.2f} m ahead"
    if drop_side:
        # away from the edge's lower level, whatever its extent's centre says: an edge seen at an angle
        # crosses the chair's axis, and the centre of its extent on the scan line, or a remembered point
        # of it, can lie on the safe side (cooperative city seed 79: "turn right" into the right edge).
        # With the margin on the far side violated too, no side is free: stop.
        turn_left = drop_side < 0
        if (left_bad and turn_left) or (right_bad and not turn_left):
            return Command(0.0, 0.0, "obstacle"), f"drop edge {hazard.x_m:.2f} m ahead, no side free"
    else:
        centre = 0.5 * (hazard.lateral_min_m + hazard.lateral_max_m)
        # away from the obstacle's side; a centred one: toward the side with the more room
        turn_left = centre < 0.0 if abs(centre) > 1e-6 else not left_bad
        if turn_left and left_bad:
            turn_left = False
        elif not turn_left and right_bad:
            turn_left = True
        if left_bad and right_bad:
            why = f"{hazard.kind} obstacle {hazard.x_m:.2f} m ahead, no side free"
            return Command(0.0, 0.0, "obstacle"), why
    w = conf.reflex_omega_rad_s if turn_left else -conf.reflex_omega_rad_s
    side = "left" if turn_left else "right"
    return Command(v, w, "obstacle"), f"{hazard.kind} obstacle {hazard.x_m:.2f} m ahead: turn {side}"


def curb_reflex(
    base: Command, right_bad: bool, left_bad: bool, omega_margin: float, conf: ArbiterConf
) -> tuple[Command, str] | None:
    """§C.4.6: MRDD violated -> turn left (ω >= the correction > 0), MRDG -> right; speed capped."""
    if not (right_bad or left_bad):
        return None
    w = base.omega_rad_s
    if right_bad and left_bad:
        w = omega_margin  # a sidewalk barely wider than the chair: only the correction
    elif right_bad:
        w = max(w, omega_margin, 0.0)
    else:
        w = min(w, omega_margin, 0.0)
    v = min(base.v_m_s, conf.curb_speed_m_s)
    which = "MRDD and MRDG" if right_bad and left_bad else ("MRDD" if right_bad else "MRDG")
    return Command(v, w, "curb"), f"{which} below the allowed margin"


def clip_command(cmd: Command, conf: ArbiterConf) -> Command:
    """Apply the hard speed limits (and turn NaN into 0)."""
    v = cmd.v_m_s if math.isfinite(cmd.v_m_s) else 0.0
    w = cmd.omega_rad_s if math.isfinite(cmd.omega_rad_s) else 0.0
    v = min(max(v, -conf.v_reverse_max_m_s), conf.v_max_m_s)
    w = min(max(w, -conf.omega_max_rad_s), conf.omega_max_rad_s)
    return Command(float(v), float(w), cmd.source)


# ---------------------------------------------------------------------------------- arbitration
def arbitrate(
    mode: Mode,
    joystick: Joystick | None,
    nav: Command | None,
    obs: CurbObservation | None,
    conf: ArbiterConf,
    curb_conf: CurbConf,
    geom: ScannerGeometry,
    estop: bool = False,
    extra_hazards=(),
    laser_ok: bool = True,
    guard_hazards=(),
    beside_seen: bool = False,
) -> Decision:
    """One Joymanuel tick: the highest active priority decides (module docstring), then the swept
    guard (:func:`swept_guard`, unless ``conf.swept_guard`` is False) checks the moving command.

    ``nav`` is the navigator's command (None: no route / navigation paused); ``obs`` the curb
    observation of the current scan; ``extra_hazards`` hazards remembered from earlier scans (body
    frame, e.g. a drop that has passed under the scan line); ``guard_hazards`` hazards for the swept
    guard alone (body frame: the remembered raised obstacles beside and behind the chair, which the
    reflexes of the scan line do not act on); ``laser_ok`` False stops the chair. ``beside_seen``: the
    scan line has passed over the ground a turn on the spot sweeps since the start, so the drop memory
    knows the edges there (False, the default: a turn on the spot toward a drop's lower side is refused
    like a driving one).
    """
    if mode not in MODES:
        raise ConfigError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
    if estop:
        return Decision(Command.stop("estop"), "estop", ("emergency stop input",))
    if not laser_ok:
        return Decision(Command.stop("no_laser"), "no_laser", ("no fresh laser scan: no curb detection",))
    if obs is not None and obs.unknown_roi_beams > curb_conf.max_unknown_roi_fraction * obs.roi_beams:
        why = f"{obs.unknown_roi_beams} of {obs.roi_beams} ROI laser beams unknown (invalid): no curb detection"
        return Decision(Command.stop("no_laser"), "no_laser", (why,))
    hazards = HazardSet.concat(hazards_of(obs), extra_hazards)
    d = _reflexes(mode, joystick, nav, obs, conf, curb_conf, geom, hazards, beside_seen)
    if not conf.swept_guard:
        return d
    out = swept_guard(d.command, HazardSet.concat(hazards, guard_hazards), conf)
    if out is None:
        return d
    cmd, why = out
    return Decision(clip_command(cmd, conf), "obstacle", (*d.reasons, why))


def _reflexes(
    mode: Mode,
    joystick: Joystick | None,
    nav: Command | None,
    obs: CurbObservation | None,
    conf: ArbiterConf,
    curb_conf: CurbConf,
    geom: ScannerGeometry,
    hazards,
    beside_seen: bool = False,
) -> Decision:
    """The priorities 2-5 of the module docstring (estop and no_laser already handled)."""
    reasons: list[str] = []
    stick = joystick_command(joystick, conf)
    if mode == "manual":
        base, base_name = (stick, "joystick") if stick is not None else (None, "idle")
    elif mode == "semi_autonomous" and stick is not None:
        base, base_name = stick, "joystick"
    else:
        base, base_name = (nav, "navigator") if nav is not None else (None, "idle")
        if mode == "autonomous" and stick is not None:
            reasons.append("stick ignored in autonomous mode")
    if base is None:
        base = Command.stop("idle")
        reasons.append("stick released" if mode == "manual" else "no navigation command")
    base = clip_command(Command(base.v_m_s, base.omega_rad_s, base_name), conf)
    if base.v_m_s == 0.0 and base.omega_rad_s == 0.0:
        # nobody asks to move (stick released, navigator at rest): the reflexes never start a motion of
        # their own - a released stick stops the chair (§B.4's reflexes act on a moving robot)
        return Decision(base, base_name, tuple(reasons))
    right_bad, left_bad, w_margin = violated_sides(obs, curb_conf)
    if base.v_m_s < 0.0:
        # reversing: the tilted laser does not look behind; the turn envelope of the curbs applies here,
        # the swept guard (remembered drops, the obstacles beside) after
        cmd = base
        if right_bad or left_bad:
            w = max(cmd.omega_rad_s, 0.0) if right_bad and not left_bad else cmd.omega_rad_s
            w = min(w, 0.0) if left_bad and not right_bad else w
            cmd = Command(cmd.v_m_s, w, "curb")
            return Decision(clip_command(cmd, conf), "curb", (*reasons, "reversing near an edge"))
        return Decision(base, base_name, tuple(reasons))
    hazard = nearest_in_corridor(hazards, geom, conf, near_only=True)
    if hazard is not None:
        out = obstacle_reflex(hazard, base, right_bad, left_bad, conf, geom, beside_seen)
        if out is not None:
            cmd, why = out
            return Decision(clip_command(cmd, conf), "obstacle", (*reasons, why))
    out = curb_reflex(base, right_bad, left_bad, w_margin, conf)
    if out is not None:
        cmd, why = out
        return Decision(clip_command(cmd, conf), "curb", (*reasons, why))
    return Decision(base, base_name, tuple(reasons))


__all__ = [
    "MODES",
    "SAFETY_DECISIONS",
    "ArbiterConf",
    "Decision",
    "Hazard",
    "Mode",
    "approach_speed_m_s",
    "arbitrate",
    "braking_distance_m",
    "clip_command",
    "curb_reflex",
    "footprint_boxes",
    "hazard_points",
    "hazards_of",
    "in_corridor",
    "joystick_command",
    "near_detour_m",
    "near_distance_m",
    "near_for",
    "nearest_in_corridor",
    "obstacle_reflex",
    "spans_corridor",
    "stop_distance_m",
    "sweep_duration_s",
    "swept_guard",
    "violated_sides",
]
