"""deploy.limiter: speed/acceleration/jerk limits hold for every input sequence (hypothesis), the stop
request's documented exception, convergence without overshoot, and the braking distance vs the closed form."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from classic.errors import ConfigError
from classic.types import Command
from deploy.limiter import (
    CommandLimiter,
    LimiterConf,
    _accel_for,
    _tail,
    braking_distance_m,
    continuous_braking_distance_m,
)

CONF = LimiterConf()
EPS = 1e-9

finite = st.floats(-5.0, 5.0, allow_nan=False)
anything = st.one_of(finite, st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300]))
request = st.tuples(anything, anything, st.one_of(st.none(), st.floats(0.0, 2.0)), st.booleans())


def check_sequence(conf: LimiterConf, requests) -> None:
    lim = CommandLimiter(conf)
    dt = conf.dt_s
    axes = [
        (conf.v_reverse_max_m_s, conf.v_max_m_s, conf.a_max_m_s2, conf.jerk_max_m_s3, conf.emergency_decel_m_s2),
        (
            conf.omega_max_rad_s,
            conf.omega_max_rad_s,
            conf.alpha_max_rad_s2,
            conf.jerk_omega_max_rad_s3,
            conf.emergency_alpha_rad_s2,
        ),
    ]
    prev = [0.0, 0.0]
    prev_a = [0.0, 0.0]
    prev_stop = False
    for v, w, cap, stop in requests:
        out = lim.step(Command(v, w), cap, stop)
        for i, value in enumerate((out.v_m_s, out.omega_rad_s)):
            rev, fwd, a_max, j_max, emergency = axes[i]
            assert math.isfinite(value)
            assert -rev - EPS <= value <= fwd + EPS
            a = (value - prev[i]) / dt
            if stop:
                assert abs(a) <= emergency + EPS
                assert abs(value) <= abs(prev[i]) + EPS and value * prev[i] >= 0.0  # brakes, never reverses
            else:
                assert abs(a) <= a_max + EPS
                if not prev_stop:
                    assert abs(a - prev_a[i]) / dt <= j_max + 1e-6
            prev[i], prev_a[i] = value, a
        prev_stop = stop


@settings(max_examples=300, deadline=None)
@given(st.lists(request, min_size=1, max_size=120))
def test_limits_hold_for_any_input_sequence(requests):
    check_sequence(CONF, requests)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(request, min_size=1, max_size=80),
    st.floats(0.2, 3.0),
    st.floats(0.1, 3.0),
    st.floats(0.05, 20.0),
    st.floats(0.02, 0.5),
)
def test_limits_hold_for_any_limits(requests, v_max, a_max, jerk, dt):
    conf = LimiterConf(
        dt_s=dt,
        v_max_m_s=v_max,
        a_max_m_s2=a_max,
        jerk_max_m_s3=jerk,
        alpha_max_rad_s2=a_max,
        jerk_omega_max_rad_s3=jerk,
    )
    check_sequence(conf, requests)


@settings(max_examples=200, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.01, 2.0), st.floats(0.02, 0.5))
def test_closed_form_accel_solves_the_prediction(v, target, step, dt):
    """F(a*) = target, F(a) = v + a dt + tail(a) (module doc), checked against its definition."""
    a = _accel_for(v, target, step, dt)
    brute = dt * sum(max(abs(a) - i * step, 0.0) for i in range(1, 10000)) * (1 if a >= 0 else -1)
    assert _tail(a, step, dt) == pytest.approx(brute, abs=1e-9)
    assert v + a * dt + _tail(a, step, dt) == pytest.approx(target, abs=1e-9)


def test_speed_cap_and_convergence_without_overshoot():
    lim = CommandLimiter(CONF)
    out = [lim.step(Command(2.0, 0.0)).v_m_s for _ in range(40)]
    assert max(out) == pytest.approx(CONF.v_max_m_s)
    assert all(b >= a - EPS for a, b in itertools.pairwise(out))  # monotone: no overshoot
    capped = [lim.step(Command(2.0, 0.0), speed_cap_m_s=0.3).v_m_s for _ in range(40)]
    assert capped[-1] == pytest.approx(0.3)
    assert min(capped) >= 0.3 - EPS  # slows to the cap from above without undershoot


def test_non_finite_request_is_a_zero_request():
    lim = CommandLimiter(CONF)
    for _ in range(30):
        lim.step(Command(1.0, 0.0))
    v0 = lim.output.v_m_s
    out = lim.step(Command(math.nan, 0.0))
    assert lim.non_finite == 1
    assert out.v_m_s < v0 and abs(out.v_m_s - v0) <= CONF.a_max_m_s2 * CONF.dt_s + EPS


def test_stop_request_brakes_at_emergency_decel():
    lim = CommandLimiter(CONF)
    for _ in range(30):
        lim.step(Command(1.0, 0.0))
    ticks = 0
    while lim.output.v_m_s > 1e-9:  # (float steps of 0.2 leave ~1e-16)
        lim.step(Command(1.0, 0.0), stop=True)
        ticks += 1
    assert ticks == math.ceil(1.0 / (CONF.emergency_decel_m_s2 * CONF.dt_s) - 1e-9)  # no jerk ramp


def test_braking_distance_matches_closed_form_within_a_tick():
    for v0 in (0.2, 0.5, 1.0):
        d, t = braking_distance_m(CONF, v0)
        exact = continuous_braking_distance_m(v0, CONF.a_max_m_s2, CONF.jerk_max_m_s3)
        # the discrete profile applies each new speed for the whole tick: within one tick of speed
        assert abs(d - exact) <= v0 * CONF.dt_s + 1e-9
        d_lat, t_lat = braking_distance_m(CONF, v0, latency_ticks=2)
        assert d_lat == pytest.approx(d + 2 * v0 * CONF.dt_s)
        assert t_lat == pytest.approx(t + 2 * CONF.dt_s)
    # triangular profile (v0 < a²/J) and trapezoidal agree at the boundary
    vb = CONF.a_max_m_s2**2 / CONF.jerk_max_m_s3
    lo = continuous_braking_distance_m(vb * (1 - 1e-9), CONF.a_max_m_s2, CONF.jerk_max_m_s3)
    hi = continuous_braking_distance_m(vb, CONF.a_max_m_s2, CONF.jerk_max_m_s3)
    assert lo == pytest.approx(hi, rel=1e-6)


def test_bad_limits_rejected():
    with pytest.raises(ConfigError):
        LimiterConf(a_max_m_s2=0.0)
    with pytest.raises(ConfigError):
        LimiterConf(v_reverse_max_m_s=-1.0)


def reflex_approach(source: str) -> float:
    """Axle-to-hazard distance (m) where the chair comes to rest: it drives at the top speed until the
    hazard is first near (the stopping distance plus the arbiter's braking distance from v_max), then
    each tick gets the arbiter's approach cap for the distance it measured one tick earlier, as
    ``source``, through the limiter (default chair.yaml limits)."""
    from classic.arbitration.arbiter import approach_speed_m_s, braking_distance_m, stop_distance_m
    from classic.arbitration.conf import ArbiterConf

    arb, conf = ArbiterConf(), LimiterConf()
    assert arb.v_max_m_s == conf.v_max_m_s  # the chair's top speed is the limiter's
    lim = CommandLimiter(conf)
    for _ in range(50):
        lim.step(Command(conf.v_max_m_s, 0.0))
    d = stop_distance_m(arb) + braking_distance_m(arb.v_max_m_s, arb)
    cap = arb.v_max_m_s
    for _ in range(200):
        v = lim.step(Command(cap, 0.0, source)).v_m_s
        cap = approach_speed_m_s(d, arb)
        d -= v * conf.dt_s
    assert lim.output.v_m_s == 0.0
    return d


def test_reflex_stops_before_the_hazard_from_top_speed_under_the_limiter():
    """Issue 33: the obstacle / curb reflexes plan their stops with 0.8 m/s² reached at once; under a
    jerk ramp (2 m/s³) the chair would stop 0.10 m past the planned point (the navigator's path below);
    reflex commands brake without the ramp and stop within 1 cm of it, the front 0.14 m short of the hazard."""
    from classic.arbitration.arbiter import stop_distance_m
    from classic.arbitration.conf import ArbiterConf

    arb = ArbiterConf()
    planned = stop_distance_m(arb)  # front overhang + clearance from the axle
    for source in ("obstacle", "curb"):
        d = reflex_approach(source)
        assert planned - 0.01 <= d and d - arb.front_overhang_m >= 0.1, (source, d)
    ramped = reflex_approach("navigator")
    assert ramped < planned - 0.08  # the jerk ramp's cost the exemption removes


def test_reflex_braking_keeps_the_acceleration_bound_and_not_the_jerk_bound():
    lim = CommandLimiter(CONF)
    for _ in range(50):
        lim.step(Command(1.0, 0.0))
    v0 = lim.output.v_m_s
    out = lim.step(Command(0.0, 0.0, "obstacle"))
    assert out.v_m_s == pytest.approx(v0 - CONF.a_max_m_s2 * CONF.dt_s)  # a_max at once (jerk 8 m/s³)
    faster = lim.step(Command(1.0, 0.0, "obstacle"))  # a reflex asking for more speed: the usual ramps
    assert faster.v_m_s - out.v_m_s <= CONF.jerk_max_m_s3 * CONF.dt_s**2 + EPS
