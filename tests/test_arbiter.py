"""classic.arbitration.arbiter (Joymanuel, §B.4-B.5, §C.3, §C.4.4-C.4.6): priorities and the safety envelope."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from classic.arbitration.arbiter import (
    approach_speed_m_s,
    arbitrate,
    braking_distance_m,
    hazards_of,
    near_detour_m,
    near_distance_m,
    nearest_in_corridor,
    stop_distance_m,
)
from classic.arbitration.conf import ArbiterConf
from classic.config import from_mapping
from classic.errors import ConfigError
from classic.perception.conf import CurbConf
from classic.perception.curb_margins import allowed_margin_m
from classic.perception.curbs import CurbObservation, EdgeEstimate, Obstacle
from classic.perception.ground_fit import GroundFit
from classic.perception.scanner import ScannerGeometry
from classic.types import Command, Hazard, Joystick

CONF = ArbiterConf()
CURB = CurbConf()
GEOM = ScannerGeometry()
NAV = Command(0.8, 0.0, "navigator")


def obstacle(kind, x, y_min, y_max, edge=False):
    y = min(max(0.0, y_min), y_max)  # the point nearest the axis
    return Obstacle(kind, 0, 1, x, y, x, -0.1 if kind == "negative" else 0.3, 0.4, y_min, y_max, edge)


def observation(mrdd=0.4, mrdg=0.4, obstacles=()):
    """A curb observation with both edges measured at the given margins (m) and the given obstacles."""
    half = GEOM.half_width_m
    ground = GroundFit(0.0, GEOM.reference_range_m, 0.0, 0.0, GEOM.height_m, 0.0, 61, 0.01, "fit")
    den1 = EdgeEstimate(-(mrdd + half), "measured", 40, 0.1, True)
    den2 = EdgeEstimate(mrdg + half, "measured", 140, 0.1, True)
    return CurbObservation(
        0.0,
        den1,
        den2,
        mrdd,
        mrdg,
        1,
        tuple(o for o in obstacles if o.kind == "negative"),
        tuple(o for o in obstacles if o.kind == "positive"),
        None,
        ground,
    )


def decide(mode="autonomous", stick=(0.0, 0.0), nav=NAV, obs=None, estop=False, **kw):
    joy = Joystick(0.0, *stick)
    return arbitrate(mode, joy, nav, observation() if obs is None else obs, CONF, CURB, GEOM, estop=estop, **kw)


def test_thresholds_follow_the_geometry_and_the_braking_model():
    assert stop_distance_m(CONF) == pytest.approx(0.85 + 0.15)
    ground_ahead = GEOM.forward_m + 1.80 * math.cos(math.asin(0.25))  # §C.2.6: R = 1.80 m, sin α = 0.25
    assert near_distance_m(CONF, GEOM) == pytest.approx(ground_ahead + 0.25)
    for d in (1.0, 1.2, 2.0, 3.5):
        v = approach_speed_m_s(d, CONF)
        # the approach speed is the inverse of the braking distance: v t_l + v²/2b = d - d_stop
        assert braking_distance_m(v, CONF) == pytest.approx(d - stop_distance_m(CONF), abs=1e-12)
    assert approach_speed_m_s(0.9, CONF) == 0.0


def test_manual_mode_stops_when_the_stick_is_released():
    for nav in (NAV, Command(1.0, 0.5), None):
        d = decide("manual", stick=(0.03, -0.02), nav=nav)  # inside the 0.05 deadband
        assert (d.command.v_m_s, d.command.omega_rad_s) == (0.0, 0.0)
        assert d.active == "idle"
    d = decide("manual", stick=(0.5, -0.25))
    assert d.active == "joystick"
    assert (d.command.v_m_s, d.command.omega_rad_s) == pytest.approx((0.5 * 1.0, -0.25 * 1.0))


def test_modes_choose_the_source():
    semi = decide("semi_autonomous", stick=(0.4, 0.3))
    assert semi.active == "joystick" and semi.command.v_m_s == pytest.approx(0.4)
    assert decide("semi_autonomous").active == "navigator"
    auto = decide("autonomous", stick=(1.0, 1.0))
    assert auto.active == "navigator" and auto.command.v_m_s == pytest.approx(0.8)
    with pytest.raises(ConfigError):
        decide("turbo")


@pytest.mark.parametrize("mode", ["manual", "semi_autonomous", "autonomous"])
def test_estop_wins_over_everything(mode):
    pole = obstacle("positive", 1.5, -0.1, 0.1)
    d = decide(mode, stick=(1.0, -1.0), obs=observation(0.01, 0.5, [pole]), estop=True)
    assert (d.command.v_m_s, d.command.omega_rad_s, d.active) == (0.0, 0.0, "estop")
    d = decide(mode, stick=(1.0, -1.0), laser_ok=False)
    assert (d.command.v_m_s, d.command.omega_rad_s, d.active) == (0.0, 0.0, "no_laser")


@pytest.mark.parametrize("mode", ["manual", "semi_autonomous", "autonomous"])
@pytest.mark.parametrize("y", [0.25, -0.25])
def test_near_obstacle_overrides_the_stick_and_turns_away(mode, y):
    pole = obstacle("positive", 1.6, y - 0.05, y + 0.05)
    d = decide(mode, stick=(1.0, math.copysign(1.0, y)), obs=observation(obstacles=[pole]))  # stick toward it
    assert d.active == "obstacle"
    assert d.command.v_m_s <= min(CONF.near_speed_m_s, approach_speed_m_s(1.6, CONF)) + 1e-12
    assert math.copysign(1.0, d.command.omega_rad_s) == -math.copysign(1.0, y)  # §B.4: left obstacle -> right
    assert abs(d.command.omega_rad_s) == pytest.approx(CONF.reflex_omega_rad_s)


def test_obstacle_closer_than_the_stop_distance_stops_the_chair():
    pole = obstacle("positive", 0.95, -0.3, 0.3)
    for stick in ((1.0, 0.0), (0.6, 0.6), (0.0, 0.0)):
        d = decide("semi_autonomous", stick=stick, obs=observation(obstacles=[pole]))
        assert d.active == "obstacle" and d.command.v_m_s == 0.0


def test_obstacle_beside_the_corridor_or_far_does_not_interfere():
    beside = obstacle("positive", 1.5, 0.6, 0.8)  # 0.6 m left: outside 0.35 + 0.10
    far = obstacle("positive", near_distance_m(CONF, GEOM) + 0.5, -0.1, 0.1)
    for o in (beside, far):
        d = decide("autonomous", obs=observation(obstacles=[o]))
        assert d.active == "navigator" and d.command.v_m_s == pytest.approx(0.8)


def test_obstacle_turn_avoids_a_violated_margin():
    # the pole is on the right, so the reflex would turn left, but MRDG (left) is violated
    pole = obstacle("positive", 1.5, -0.3, -0.1)
    d = decide("autonomous", obs=observation(mrdd=0.4, mrdg=0.0, obstacles=[pole]))
    assert d.active == "obstacle" and d.command.omega_rad_s < 0.0
    d = decide("autonomous", obs=observation(mrdd=0.0, mrdg=0.0, obstacles=[pole]))
    assert (d.command.v_m_s, d.command.omega_rad_s) == (0.0, 0.0)


@pytest.mark.parametrize("mode", ["manual", "semi_autonomous", "autonomous"])
def test_violated_mrdd_turns_left_and_mrdg_right(mode):
    """§C.4.6: MRDD below its limit -> turn left, MRDG -> turn right, whatever the stick or navigator ask."""
    lim = allowed_margin_m(observation(0.02, 0.6), CURB)
    assert lim > 0.02
    for stick in ((1.0, -1.0), (0.5, 0.0), (0.5, 1.0)):
        nav = Command(0.8, -0.6)
        d = decide(mode, stick=stick, nav=nav, obs=observation(mrdd=0.02, mrdg=0.6))
        assert d.active == "curb" and d.command.omega_rad_s > 0.0
        assert d.command.v_m_s <= CONF.curb_speed_m_s
        d = decide(mode, stick=(stick[0], -stick[1]), nav=Command(0.8, 0.6), obs=observation(mrdd=0.6, mrdg=0.02))
        assert d.active == "curb" and d.command.omega_rad_s < 0.0


def test_margins_within_limits_leave_the_command_alone():
    d = decide("autonomous", nav=Command(0.7, -0.3), obs=observation(0.5, 0.5))
    assert d.active == "navigator" and (d.command.v_m_s, d.command.omega_rad_s) == (0.7, -0.3)


def test_mixed_command_keeps_the_navigator_speed_under_a_reflex():
    """§C.3: v from NavPointToPoint, ω from the reflex."""
    pole = obstacle("positive", 1.5, 0.1, 0.2)  # within near_detour_m (1.83 m)
    d = decide("autonomous", nav=Command(0.3, 0.2), obs=observation(obstacles=[pole]))
    assert d.active == "obstacle"
    assert d.command.v_m_s == pytest.approx(0.3) and d.command.omega_rad_s == -CONF.reflex_omega_rad_s


def test_drop_ahead_is_never_driven_over():
    """A drop in the corridor (a frontal curb, a hole) bounds v to a stop before it."""
    for x in np.linspace(0.5, 2.4, 20):
        drop = Hazard("negative", float(x), 0.0, -0.5, 0.5, True)
        d = decide("manual", stick=(1.0, 0.0), extra_hazards=(drop,))
        assert d.active == "obstacle"
        assert d.command.v_m_s <= approach_speed_m_s(float(x), CONF) + 1e-12
        # from the commanded speed the chair stops at least stop_distance_m short of the drop
        assert braking_distance_m(d.command.v_m_s, CONF) <= max(x - stop_distance_m(CONF), 0.0) + 1e-9


def test_drop_across_the_corridor_keeps_the_drivers_turn():
    """A frontal drop (an outer corner's street ahead) has no side to turn away from: v is capped to stop
    before it, ω stays the driver's (the user or the navigator turning along the sidewalk), and at the
    stopping distance the chair still turns in place; a violated margin bounds the turn as usual."""
    half = GEOM.half_width_m + CONF.corridor_margin_m
    for x in (2.2, 1.6, 0.9):
        front = Hazard("negative", x, 0.0, -half, half, True)
        for w in (-0.45, 0.0, 0.3):
            d = decide("semi_autonomous", stick=(0.9, w), extra_hazards=(front,))
            assert d.active == "obstacle"
            cap = min(0.9, CONF.near_speed_m_s, approach_speed_m_s(x, CONF))
            assert d.command.v_m_s == pytest.approx(cap)
            assert d.command.omega_rad_s == pytest.approx(w)
    # a right turn toward a violated MRDD is removed
    d = decide(
        "autonomous",
        nav=Command(0.0, -0.5),
        obs=observation(mrdd=0.0, mrdg=0.6),
        extra_hazards=(Hazard("negative", 1.5, 0.0, -half, half, True),),
    )
    assert d.active == "obstacle" and d.command.omega_rad_s == 0.0
    # a drop edge covering only part of the corridor is still turned away from (§B.4)
    d = decide("autonomous", extra_hazards=(Hazard("negative", 1.5, 0.2, 0.2, 1.0, True),))
    assert d.command.omega_rad_s == -CONF.reflex_omega_rad_s


@pytest.mark.parametrize("side", [-1, 1])
def test_an_edge_seen_at_an_angle_is_turned_away_from_its_drop_not_its_centre(side):
    """Cooperative city seed 79: the chair heading obliquely at the right edge; the remembered points of
    that edge lay just left of its axis, and the reflex turned away from them, right, off the curb. A drop
    edge with a known side is turned away from that side, whatever its extent's centre; with the margin
    on the other side violated too, no side is free and the chair stops; across the whole corridor the
    driver's turn toward the drop is removed."""
    away = -side * CONF.reflex_omega_rad_s
    point = Hazard("negative", 1.5, -side * 0.1, -side * 0.1, -side * 0.1, True, side)  # on the safe side
    d = decide("autonomous", extra_hazards=(point,))
    assert d.active == "obstacle" and d.command.omega_rad_s == pytest.approx(away)
    unknown = Hazard("negative", 1.5, -side * 0.1, -side * 0.1, -side * 0.1, True)  # a hole's point
    assert decide("autonomous", extra_hazards=(unknown,)).command.omega_rad_s == pytest.approx(-away)
    scan_edge = obstacle("negative", 1.6, *sorted((-side * 0.06, side * 7.0)), edge=True)
    scan_edge = dataclasses.replace(scan_edge, drop_side=side)
    d = decide("semi_autonomous", stick=(0.9, side * 0.8), obs=observation(obstacles=[scan_edge]))
    assert d.active == "obstacle" and d.command.omega_rad_s == pytest.approx(away)
    far_side = observation(mrdd=0.0, mrdg=0.6) if side > 0 else observation(mrdd=0.6, mrdg=0.0)
    d = decide("autonomous", obs=far_side, extra_hazards=(point,))
    assert d.active == "obstacle" and (d.command.v_m_s, d.command.omega_rad_s) == (0.0, 0.0)
    half = GEOM.half_width_m + CONF.corridor_margin_m
    across = Hazard("negative", 1.5, 0.0, -half - 0.1, half + 0.1, True, side)
    toward = decide("semi_autonomous", stick=(0.9, side * 0.4), extra_hazards=(across,))
    assert toward.active == "obstacle" and toward.command.omega_rad_s == 0.0
    kept = decide("semi_autonomous", stick=(0.9, -side * 0.4), extra_hazards=(across,))
    assert kept.command.omega_rad_s == pytest.approx(-side * 0.4)


finite = st.floats(-5.0, 5.0, allow_nan=False)
wild = st.one_of(finite, st.just(math.nan), st.just(math.inf))


@st.composite
def situations(draw):
    obstacles = []
    for _ in range(draw(st.integers(0, 3))):
        y0 = draw(st.floats(-2.0, 2.0))
        o = obstacle(
            draw(st.sampled_from(["negative", "positive"])),
            draw(st.floats(0.3, 3.0)),
            y0,
            y0 + draw(st.floats(0.0, 1.0)),
            draw(st.booleans()),
        )
        if o.kind == "negative" and o.edge:
            o = dataclasses.replace(o, drop_side=draw(st.sampled_from([-1, 0, 1])))
        obstacles.append(o)
    obs = observation(draw(st.floats(-0.3, 1.5)), draw(st.floats(-0.3, 1.5)), obstacles)
    nav = draw(st.one_of(st.none(), st.builds(Command, wild, wild)))
    return dict(
        mode=draw(st.sampled_from(["manual", "semi_autonomous", "autonomous"])),
        stick=(draw(wild), draw(wild)),
        nav=nav,
        obs=obs,
        estop=draw(st.booleans()),
    )


SEED_79 = dict(
    mode="autonomous",
    stick=(0.0, 0.0),
    nav=NAV,
    estop=False,
    obs=observation(0.4, 0.4, [dataclasses.replace(obstacle("negative", 1.5, 0.1, 0.5, True), drop_side=-1)]),
)
"""A right drop edge whose extent on the scan line lies left of the axis (cooperative city seed 79)."""


@settings(max_examples=400, deadline=None)
@given(situations())
@example(SEED_79)
def test_commands_never_exceed_the_limits(s):
    d = decide(**s)
    v, w = d.command.v_m_s, d.command.omega_rad_s
    assert math.isfinite(v) and math.isfinite(w)
    assert -CONF.v_reverse_max_m_s <= v <= CONF.v_max_m_s
    assert abs(w) <= CONF.omega_max_rad_s
    assert d.command.source == d.active
    if s["estop"]:
        assert (v, w) == (0.0, 0.0)
        return
    obs = s["obs"]
    ahead = [
        h
        for h in (*obs.negative, *obs.positive)
        if h.lateral_min_m <= GEOM.half_width_m + CONF.corridor_margin_m
        and h.lateral_max_m >= -(GEOM.half_width_m + CONF.corridor_margin_m)
    ]
    if ahead and v > 0.0:
        x = min(h.x_m for h in ahead)
        if x <= near_distance_m(CONF, GEOM):
            assert v <= approach_speed_m_s(x, CONF) + 1e-12
        nearest = nearest_in_corridor(hazards_of(obs), GEOM, CONF)
        if d.active == "obstacle" and nearest is not None and nearest.kind == "negative" and nearest.edge:
            assert w * nearest.drop_side <= 0.0  # never toward the side a drop edge's lower level lies on
    if d.active in ("idle", "joystick", "navigator") and (v, w) == (0.0, 0.0):
        return  # nobody asked to move: the reflexes start no motion of their own (a released stick stops)
    lim = allowed_margin_m(obs, CURB)
    if v >= 0.0 and d.active != "obstacle":
        if obs.mrdd_m < lim and obs.mrdg_m >= lim:
            assert w > 0.0  # never toward the right edge
        if obs.mrdg_m < lim and obs.mrdd_m >= lim:
            assert w < 0.0


def test_conf_from_mapping_and_validation():
    conf = from_mapping(ArbiterConf, {"v_full_m_s": 1, "near_distance_m": 3})
    assert conf.v_full_m_s == 1.0 and near_distance_m(conf, GEOM) == 3.0
    with pytest.raises(ConfigError):
        from_mapping(ArbiterConf, {"v_ful_m_s": 1.0})
    with pytest.raises(ConfigError):
        from_mapping(ArbiterConf, {"deadband": 1.5})
    with pytest.raises(ConfigError):
        from_mapping(ArbiterConf, {"v_max_m_s": -1.0})


# ---------------------------------------------------------------------------------- swept-footprint guard
# Oracle: shapely polygons of the footprint and an independent pose formula (the ICR circle, with its
# straight-line branch), checked at 20x finer time steps than the guard's.
import shapely  # noqa: E402

from classic.arbitration.arbiter import footprint_boxes, sweep_duration_s, swept_guard  # noqa: E402
from classic.arbitration.footprint import arc_poses_complex, box_signed_distance  # noqa: E402

OFF = ArbiterConf(swept_guard=False)  # the arbiter before the guard (the thesis' reflexes only)
ROUND = ArbiterConf(round_depth_m=0.3)  # positive non-edge obstacles as half-ellipses
CLEAR, STEP = CONF.sweep_clearance_m, CONF.sweep_step_m


def _polygon(boxes):
    return shapely.union_all([shapely.box(x0, -h, x1, h) for x0, x1, h in boxes])


BODY, GROUND = (_polygon(b) for b in footprint_boxes(CONF))


def _oracle_poses(v, w, duration, n=600):
    t = np.linspace(0.0, duration, n)
    if abs(w) < 1e-6:  # second order in ωt
        return v * t, 0.5 * v * w * t * t, w * t
    r = v / w  # the ICR is at (0, r)
    return r * np.sin(w * t), r * (1.0 - np.cos(w * t)), w * t


def _oracle_distances(point, kind, v, w):
    """(distance at t = 0, smallest distance over the sweep) of a world-fixed point to the footprint,
    signed (< 0 inside: minus the distance to the boundary)."""
    poly = BODY if kind == "positive" else GROUND
    x, y, th = _oracle_poses(v, w, sweep_duration_s(v, CONF))
    dx, dy = point[0] - x, point[1] - y
    bx, by = np.cos(th) * dx + np.sin(th) * dy, -np.sin(th) * dx + np.cos(th) * dy
    pts = shapely.points(bx, by)
    inside = shapely.contains(poly, pts)
    d = np.where(inside, -shapely.distance(poly.exterior, pts), shapely.distance(poly, pts))
    return float(d[0]), float(d.min())


def _flat_points(h):
    """The hazard's points as the default guard models them: its lateral extent at its x."""
    n = max(math.ceil((h.lateral_max_m - h.lateral_min_m) / STEP) + 1, 1)
    return [(h.x_m, y) for y in np.linspace(h.lateral_min_m, h.lateral_max_m, n)]


def _points(h):
    """The hazard's points as the guard with round_depth_m = 0.3 models them: its lateral extent at x,
    or for a positive non-edge hazard the near half of the ellipse with semi-axes (half-width,
    min(half-width, round_depth_m))."""
    n = max(math.ceil((h.lateral_max_m - h.lateral_min_m) / STEP) + 1, 1)
    ys = np.linspace(h.lateral_min_m, h.lateral_max_m, n)
    half, mid = 0.5 * (h.lateral_max_m - h.lateral_min_m), 0.5 * (h.lateral_max_m + h.lateral_min_m)
    if h.kind == "negative" or h.edge or half == 0.0:
        return [(h.x_m, y) for y in ys]
    depth = min(half, ROUND.round_depth_m)
    return [(h.x_m - depth * math.sqrt(max(1.0 - ((y - mid) / half) ** 2, 0.0)), y) for y in ys]


def _assert_sweep_is_clear(cmd, hazards, points=None):
    """No hazard point outside the footprint gets within (clearance - step/2) of it over the sweep of
    ``cmd``, none within the clearance gets closer by more than step/2 (the pose-sampling bound)."""
    for h in hazards:
        for p in (points or _flat_points)(h):
            d0, dmin = _oracle_distances(p, h.kind, cmd.v_m_s, cmd.omega_rad_s)
            if d0 < 0.0:
                continue
            assert dmin >= min(d0, CLEAR) - 0.5 * STEP - 1e-9, (h, p, d0, dmin, cmd)


def _hits(cmd, hazards):
    return any(
        _oracle_distances(p, h.kind, cmd.v_m_s, cmd.omega_rad_s)[1] <= 0.0 for h in hazards for p in _flat_points(h)
    )


def test_box_signed_distance_and_arc_poses_match_the_oracles():
    rng = np.random.default_rng(8)
    pts = rng.uniform(-1.5, 1.5, (400, 2))
    for boxes, poly in zip(footprint_boxes(CONF), (BODY, GROUND), strict=True):
        sd = np.min([box_signed_distance(pts[:, 0], pts[:, 1], b) for b in boxes], axis=0)
        g = shapely.points(pts[:, 0], pts[:, 1])
        inside = shapely.contains(poly, g)
        # exact outside; inside only the sign matters (the guard ignores such points) and the union's
        # depth is at least the deepest box's
        np.testing.assert_allclose(sd[~inside], shapely.distance(poly, g[~inside]), atol=1e-12)
        assert np.all(sd[inside] <= 0.0)
        assert np.all(-sd[inside] <= shapely.distance(poly.exterior, g[inside]) + 1e-12)
    for v, w in ((0.8, 0.0), (0.5, 0.7), (-0.3, -1.0), (0.0, 0.6), (1.0, 1e-9)):
        p, th = arc_poses_complex(np.array([v]), np.array([w]), np.array([1.3]), 27)
        x, y = p.real, p.imag
        rx, ry, rth = _oracle_poses(v, w, 1.3, 27)
        np.testing.assert_allclose(np.vstack([x[0], y[0], th[0]]), np.vstack([rx, ry, rth]), atol=1e-12)


def test_sweep_horizon_is_reaction_plus_braking_and_at_least_the_turn_time():
    for v in (0.0, 0.3, -0.3, 1.0):
        t = sweep_duration_s(v, CONF)
        # the distance swept is the braking model's: v t = v t_l + v²/2b
        assert t == pytest.approx(max(CONF.latency_s + abs(v) / (2 * CONF.decel_m_s2), CONF.sweep_min_s))
        assert abs(v) * t >= braking_distance_m(abs(v), CONF) - 1e-12


def test_obstacle_beside_the_front_left_corner_refuses_a_left_turn_in_place_allows_right():
    """Seeds 0/3/27/35: a bin beside the chassis' front-left corner (outside the straight corridor, so
    no reflex): a left turn in place swings the corner (0.85, 0.22), 0.88 m from the axle, into it."""
    bin_ = Hazard("positive", 0.72, 0.47, 0.47, 0.60)
    left, right = (0.0, 1.0), (0.0, -1.0)
    before = arbitrate("manual", Joystick(0.0, *left), None, None, OFF, CURB, GEOM, extra_hazards=(bin_,))
    assert before.active == "joystick" and _hits(before.command, (bin_,))  # the old arbiter let it hit
    d = arbitrate("manual", Joystick(0.0, *left), None, None, CONF, CURB, GEOM, extra_hazards=(bin_,))
    assert d.active == "obstacle" and "swept footprint" in d.reasons[-1]
    assert 0.0 <= d.command.omega_rad_s < 1.0 and d.command.v_m_s == 0.0
    _assert_sweep_is_clear(d.command, (bin_,))
    d = arbitrate("manual", Joystick(0.0, *right), None, None, CONF, CURB, GEOM, extra_hazards=(bin_,))
    assert d.active == "joystick" and (d.command.v_m_s, d.command.omega_rad_s) == (0.0, -1.0)


def test_held_at_a_pole_reverse_turning_into_it_is_refused_turning_away_allowed():
    """The reflex holds the chair at a pole beside its front-left corner; reversing bypasses the reflex,
    so before the guard a reverse-left (the stick's drift) swung the chassis side into the pole."""
    pole = obstacle("positive", 0.80, 0.25, 0.32)
    obs = observation(obstacles=[pole])
    before = arbitrate("manual", Joystick(0.0, -0.2, 1.0), None, obs, OFF, CURB, GEOM)
    assert (before.command.v_m_s, before.command.omega_rad_s) == (-0.2, 1.0)
    assert _oracle_distances((0.80, 0.25), "positive", -0.2, 1.0)[1] < 0.0  # it would hit
    d = arbitrate("manual", Joystick(0.0, -0.2, 1.0), None, obs, CONF, CURB, GEOM)
    assert d.active == "obstacle" and d.command.omega_rad_s == 0.0  # the turn is refused
    assert d.command.v_m_s == pytest.approx(-0.2)  # backing straight out moves away from it: kept
    _assert_sweep_is_clear(d.command, hazards_of_obs(obs))
    d = arbitrate("manual", Joystick(0.0, -0.2, -1.0), None, obs, CONF, CURB, GEOM)
    assert d.active == "joystick" and (d.command.v_m_s, d.command.omega_rad_s) == (-0.2, -1.0)
    # forward, the reflex turns away (right) in place, and the guard lets it
    d = arbitrate("manual", Joystick(0.0, 1.0, 1.0), None, obs, CONF, CURB, GEOM)
    assert d.active == "obstacle" and d.command.v_m_s == 0.0 and d.command.omega_rad_s < 0.0


def hazards_of_obs(obs):
    return tuple(
        Hazard(o.kind, o.x_m, o.y_m, o.lateral_min_m, o.lateral_max_m, o.edge) for o in (*obs.negative, *obs.positive)
    )


def test_reverse_into_a_remembered_drop_behind_is_refused():
    for x, expect_stop in ((-0.35, False), (-0.28, True)):  # 0.10 m and 0.03 m behind the rear (-0.25 m)
        drop = Hazard("negative", x, 0.1, 0.1, 0.1, True)
        back = Joystick(0.0, -1.0, 0.0)
        before = arbitrate("manual", back, None, None, OFF, CURB, GEOM, extra_hazards=(drop,))
        assert before.command.v_m_s == -CONF.v_reverse_max_m_s  # unchecked before
        d = arbitrate("manual", back, None, None, CONF, CURB, GEOM, extra_hazards=(drop,))
        assert d.active == "obstacle"
        assert -CONF.v_reverse_max_m_s < d.command.v_m_s <= 0.0
        assert (d.command.v_m_s == 0.0) == expect_stop
        _assert_sweep_is_clear(d.command, (drop,))
        fwd = arbitrate("manual", Joystick(0.0, 0.5, 0.0), None, None, CONF, CURB, GEOM, extra_hazards=(drop,))
        assert fwd.active == "joystick" and fwd.command.v_m_s == 0.5  # driving away from it is free


def test_hole_beside_the_drive_wheel_slows_a_full_stick_turn_toward_it():
    """Seed 16: a hole beside the front, outside the corridor, so the reflex releases; full stick forward
    and left would put the left drive wheel / castor into it."""
    hole = tuple(Hazard("negative", x, 0.5, 0.5, 0.5, True) for x in (0.45, 0.5, 0.55))
    before = arbitrate("manual", Joystick(0.0, 1.0, 1.0), None, None, OFF, CURB, GEOM, extra_hazards=hole)
    assert before.active == "joystick" and _hits(before.command, hole)
    d = arbitrate("manual", Joystick(0.0, 1.0, 1.0), None, None, CONF, CURB, GEOM, extra_hazards=hole)
    assert d.active == "obstacle"
    assert d.command.v_m_s < 1.0 and d.command.omega_rad_s < 1.0
    _assert_sweep_is_clear(d.command, hole)
    straight = arbitrate("manual", Joystick(0.0, 1.0, 0.0), None, None, CONF, CURB, GEOM, extra_hazards=hole)
    assert straight.active == "joystick" and straight.command.v_m_s == 1.0  # passing beside it is fine


def test_points_already_under_the_footprint_do_not_freeze_the_chair():
    """A remembered drop under the chair (straddled) or a noise return inside the body is ignored."""
    under = (Hazard("negative", 0.3, 0.0, 0.0, 0.0, True), Hazard("positive", 0.5, 0.1, 0.1, 0.1))
    for stick in ((0.8, 0.0), (0.0, 1.0), (-0.5, -0.5), (0.6, -0.4)):
        d = arbitrate("manual", Joystick(0.0, *stick), None, None, CONF, CURB, GEOM, extra_hazards=under)
        ref = arbitrate("manual", Joystick(0.0, *stick), None, None, OFF, CURB, GEOM, extra_hazards=under)
        assert d == ref


def test_a_released_stick_stops_the_chair_even_beside_an_obstacle_or_over_a_margin():
    """The reflexes act on a motion somebody asked for; they never start one (the hypothesis example that
    found it: stick released, a bin 1.1 m ahead, and the obstacle reflex turned the chair in place)."""
    bin_ahead = observation(obstacles=[obstacle("positive", 1.125, 0.0, 0.7)])
    for mode in ("manual", "semi_autonomous", "autonomous"):
        for obs in (bin_ahead, observation(0.02, 0.8), observation(0.8, 0.02)):
            d = decide(mode, stick=(0.0, 0.0), nav=None, obs=obs)
            assert (d.command.v_m_s, d.command.omega_rad_s) == (0.0, 0.0), (mode, d)
    d = decide("autonomous", nav=Command(0.0, 0.0, "navigator"), obs=bin_ahead)
    assert (d.command.v_m_s, d.command.omega_rad_s) == (0.0, 0.0)


def test_the_guard_screens_a_round_obstacle_by_its_near_surface_not_its_reported_x():
    """round_depth_m: a bin reported at x = 1.125 m whose near surface is 0.3 m nearer must not be dropped
    by the reach screen (hypothesis found a turn in place sweeping into it)."""
    hz = (Hazard("positive", 1.125, 0.0, 0.0, 0.7),)
    assert swept_guard(Command(0.0, 0.5), hz, ROUND) is not None
    assert swept_guard(Command(0.0, 0.5), hz, CONF) is None  # flat face at 1.125 m: out of reach


def test_the_guard_is_deterministic_and_a_stop_is_always_allowed():
    hz = (Hazard("positive", 0.9, 0.2, -0.3, 0.4), Hazard("negative", -0.3, 0.0, -0.2, 0.2, True))
    assert swept_guard(Command(0.0, 0.0), hz, CONF) is None
    a = swept_guard(Command(0.4, 0.8), hz, CONF)
    assert a is not None and a == swept_guard(Command(0.4, 0.8), hz, CONF)


@st.composite
def guard_situations(draw):
    hazards = []
    for _ in range(draw(st.integers(1, 4))):
        x, y = draw(st.floats(-1.2, 1.8)), draw(st.floats(-1.2, 1.2))
        hazards.append(
            Hazard(
                draw(st.sampled_from(["negative", "positive"])),
                x,
                y,
                y,
                y + draw(st.sampled_from([0.0, 0.0, 0.1, 0.4, 0.7])),
                draw(st.booleans()),
            )
        )
    stick = (draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0)))
    return stick, tuple(hazards)


@settings(max_examples=120, deadline=None)
@given(guard_situations())
def test_the_returned_command_never_sweeps_into_a_hazard(s):
    stick, hazards = s
    d = arbitrate("manual", Joystick(0.0, *stick), None, None, ROUND, CURB, GEOM, extra_hazards=hazards)
    _assert_sweep_is_clear(d.command, hazards, _points)
    d = arbitrate("manual", Joystick(0.0, *stick), None, None, CONF, CURB, GEOM, extra_hazards=hazards)
    _assert_sweep_is_clear(d.command, hazards)
    ref = arbitrate("manual", Joystick(0.0, *stick), None, None, OFF, CURB, GEOM, extra_hazards=hazards)
    if d != ref:  # the guard only keeps a fraction of what the reflexes asked, never adds motion
        v0, w0 = ref.command.v_m_s, ref.command.omega_rad_s
        v, w = d.command.v_m_s, d.command.omega_rad_s
        assert d.active == "obstacle" and "swept footprint" in d.reasons[-1]
        assert v * v0 >= 0.0 and abs(v) <= abs(v0) and w * w0 >= 0.0 and abs(w) <= abs(w0)


def test_swept_guard_conf_validation():
    for bad in (
        {"sweep_step_m": 0.0},
        {"sweep_max_poses": 1},
        {"rear_overhang_m": -0.1},
        {"sweep_clearance_m": math.nan},
    ):
        with pytest.raises(ConfigError):
            from_mapping(ArbiterConf, bad)
    assert from_mapping(ArbiterConf, {"swept_guard": False}).swept_guard is False


def test_a_round_bin_nearer_than_its_reported_x_is_not_crept_into():
    """City seeds 27/35: a bin (radius 0.3 m) is reported at the x of its point nearest the chair's axis
    (1.05 m), its real surface reaches 0.77 m. With the obstacle as a flat face at x (the default) the
    reflex's creep (v to stop short of 1.05 m, turn away) grazes it; round_depth_m = 0.3 keeps clear."""
    centre, r = (1.07, -0.42), 0.3
    surface = [(centre[0] - r * math.cos(a), centre[1] + r * math.sin(a)) for a in np.linspace(-1.2, 1.2, 25)]
    obs = observation(obstacles=[obstacle("positive", 1.05, -0.57, -0.14)])

    def closest(conf):
        cmd = arbitrate("manual", Joystick(0.0, 1.0, 0.0), None, obs, conf, CURB, GEOM).command
        return min(_oracle_distances(p, "positive", cmd.v_m_s, cmd.omega_rad_s)[1] for p in surface), cmd

    d0 = min(_oracle_distances(p, "positive", 0.0, 0.0)[0] for p in surface)
    for conf in (OFF, CONF):  # the default guard takes it as a flat face
        dmin, cmd = closest(conf)
        assert cmd.v_m_s > 0.0 and dmin < d0 - 0.004  # creeps toward the real surface
    dmin, cmd = closest(ROUND)
    assert cmd.v_m_s == 0.0 and dmin >= d0 - 1e-9


def test_planned_obstacles_are_near_below_the_scan_line_and_edges_at_once():
    """§C.4.3-C.4.4: a raised obstacle that is not an edge (PlanAlgo's) seen on the scan line is far (the
    detour passes it); it is near from the stopping distance at v_max on, where the reflex still stops the
    chair in time; a hole and a drop edge are near at once."""
    contact = GEOM.forward_m + GEOM.reference_range_m * math.cos(GEOM.tilt_rad)
    near = near_detour_m(CONF, GEOM)
    assert near == pytest.approx(stop_distance_m(CONF) + braking_distance_m(CONF.v_max_m_s, CONF))
    assert near < contact < near_distance_m(CONF, GEOM)
    assert approach_speed_m_s(near, CONF) == pytest.approx(CONF.v_max_m_s)  # beyond it any speed stops in time
    seen = obstacle("positive", contact, -0.1, 0.1)
    assert decide("autonomous", nav=Command(0.8, 0.0), obs=observation(obstacles=[seen])).active == "navigator"
    closer = obstacle("positive", near - 0.05, -0.1, 0.1)
    assert decide("autonomous", nav=Command(0.8, 0.0), obs=observation(obstacles=[closer])).active == "obstacle"
    hole = obstacle("negative", contact, -0.1, 0.1)  # a hole is near at once: a wheel in it is a fall
    assert decide("autonomous", nav=Command(0.8, 0.0), obs=observation(obstacles=[hole])).active == "obstacle"
    edge = Hazard("negative", contact, 0.0, -0.5, 0.5, True)
    assert decide("autonomous", nav=Command(0.8, 0.0), extra_hazards=(edge,)).active == "obstacle"
    # a far planned obstacle does not hide a nearer-than-near drop edge behind it from the reflex
    far_box = obstacle("positive", 2.0, -0.1, 0.1)
    d = decide("autonomous", nav=Command(0.8, 0.0), obs=observation(obstacles=[far_box]), extra_hazards=(edge,))
    assert d.active == "obstacle"


def test_a_turn_on_the_spot_is_allowed_before_a_drop_across_the_corridor():
    # a curb across the chair's path 1.5 m ahead, its street on the right (cooperative city seed 4047: the
    # chair faced the street at a corner and refused every turn back)
    curb = dataclasses.replace(obstacle("negative", 1.5, -1.0, 1.0, True), drop_side=-1)
    obs = observation(obstacles=[curb])
    d = decide("semi_autonomous", stick=(0.0, -1.0), obs=obs)
    assert d.active == "obstacle" and d.command.v_m_s == 0.0 and d.command.omega_rad_s < 0.0
    # driving on while turning toward the street stays forbidden
    d = decide("semi_autonomous", stick=(0.6, -1.0), obs=obs)
    assert d.command.omega_rad_s >= 0.0
