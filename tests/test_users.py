"""Simulated users: closed-loop goal reaching on a kinematic unicycle, and each impairment's statistics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal
from shapely.geometry import LineString, Point

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.types import Pose2D
from wheelenv.users import (
    COMBOS,
    PARAM_RANGES,
    PRESETS,
    DriftConf,
    DropoutConf,
    Goal,
    InattentionConf,
    LagConf,
    LaggyPilotConf,
    NoisyPilotConf,
    SimulatedUser,
    SpasmConf,
    TremorConf,
    UserConf,
    sample_goal,
    sample_user,
    user_params,
)
from wheelenv.users.driver import DriverConf
from wheelenv.users.impairments import LaggyPilot, NoisyPilot, Tremor
from wheelenv.users.intent import Polyline

DT = 0.1
VMAX, WMAX = 1.0, 1.0
ORIGIN = Pose2D(0.0, 0.0, 0.0)
STRAIGHT = np.array([[0.0, 0.0], [20.0, 0.0]])
ELL = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])


def drive(conf: UserConf, path, goal: Goal, seed=0, pose=ORIGIN, steps=600):
    """Integrate a unicycle v = forward * VMAX, ω = turn * WMAX under the user's stick (exact arcs)."""
    user = SimulatedUser(conf, np.random.default_rng(seed), VMAX, WMAX)
    user.reset(path, goal, 0.0)
    x, y, th, v = pose.x_m, pose.y_m, pose.theta_rad, 0.0
    xs, sticks, intents = [], [], []
    for k in range(steps):
        t = k * DT
        js = user.act(t, Pose2D(x, y, th), v)
        sticks.append((js.forward, js.turn))
        intents.append((user.last_intent.forward, user.last_intent.turn))
        v, w = js.forward * VMAX, js.turn * WMAX
        if abs(w) > 1e-9:
            x += v / w * (math.sin(th + w * DT) - math.sin(th))
            y -= v / w * (math.cos(th + w * DT) - math.cos(th))
        else:
            x += v * DT * math.cos(th)
            y += v * DT * math.sin(th)
        th += w * DT
        xs.append((x, y, th))
    return user, np.array(xs), np.array(sticks), np.array(intents)


def test_cooperative_user_drives_straight_to_the_goal():
    user, xs, sticks, _ = drive(PRESETS["cooperative"], STRAIGHT, Goal((20.0, 0.0)), pose=Pose2D(0, 0.5, 0.3))
    final = xs[-1]
    assert math.hypot(final[0] - 20.0, final[1]) <= 0.5
    assert user.arrived and np.allclose(sticks[-1], 0.0)
    after = xs[xs[:, 0] > 5.0]  # started 0.5 m off the path, heading 17° away: converges
    assert np.max(np.abs(after[:, 1])) < 0.05
    assert np.max(sticks[:, 0]) == pytest.approx(0.9)  # the cruise speed 0.9 m/s on a 1.0 m/s stick


def test_cooperative_user_takes_the_l_corner():
    user, xs, _, _ = drive(PRESETS["cooperative"], ELL, Goal((10.0, 10.0)))
    assert math.hypot(xs[-1, 0] - 10.0, xs[-1, 1] - 10.0) <= 0.5 and user.arrived
    line = LineString(ELL)
    dev = [line.distance(Point(px, py)) for px, py, _ in xs]
    assert 0.1 < max(dev) < 0.6  # pure pursuit cuts the corner a little (0.40 m), then rejoins the leg
    late = [line.distance(Point(px, py)) for px, py, _ in xs if py > 6.0]
    assert max(late) < 0.05


def test_impaired_user_still_arrives_and_then_lets_go():
    user, xs, sticks, _ = drive(PRESETS["impaired"], STRAIGHT, Goal((20.0, 0.0)), seed=3, steps=400)
    first = next(k for k in range(len(xs)) if math.hypot(xs[k, 0] - 20.0, xs[k, 1]) <= 0.5)
    assert user.arrived and np.all(sticks[first + 1 :] == 0.0)
    assert np.any(sticks[:first] != sticks[0])  # the impairments did act on the way


def test_user_heads_for_a_door_and_changes_mind():
    door = Goal((8.0, 1.2), kind="door")
    user, xs, _, _ = drive(PRESETS["cooperative"], STRAIGHT, door)
    assert math.hypot(xs[-1, 0] - 8.0, xs[-1, 1] - 1.2) <= 0.5 and user.goal.kind == "door"
    stop = Goal((3.0, 0.0), kind="stop")
    fickle = Goal((20.0, 0.0), change_at_s=8.0, then=stop)
    user, xs, _, _ = drive(PRESETS["cooperative"], STRAIGHT, fickle)
    assert xs[79, 0] > 6.0  # went well past x = 3 first
    assert math.hypot(xs[-1, 0] - 3.0, xs[-1, 1]) <= 0.5 and user.goal is stop and user.arrived


def test_sample_goal_kinds_and_determinism():
    goals = [sample_goal(np.random.default_rng(s), ELL) for s in range(300)]
    kinds = [("change" if g.then else g.kind) for g in goals]
    for kind, prob in (("end", 0.6), ("door", 0.15), ("stop", 0.15), ("change", 0.1)):
        assert abs(kinds.count(kind) / 300 - prob) < 4 * math.sqrt(prob * (1 - prob) / 300)
    line = LineString(STRAIGHT)
    for g in (sample_goal(np.random.default_rng(s), STRAIGHT) for s in range(300)):
        d = line.distance(Point(g.xy_m))
        assert (0.8 - 1e-9 <= d <= 1.5 + 1e-9) if g.kind == "door" else d < 1e-9
    assert sample_goal(np.random.default_rng(5), ELL) == sample_goal(np.random.default_rng(5), ELL)


def open_loop(conf: UserConf, seed=0, n=3000, dt=DT, wobble=False):
    """Sticks at a fixed pose on a straight path (intent: forward 0.9, turn 0) or a slowly turning one.

    The pose never moves: the user's driver must not react to making no headway (it would back off)."""
    conf = dataclasses.replace(conf, driver=DriverConf(stuck_s=1e6))
    user = SimulatedUser(conf, np.random.default_rng(seed), VMAX, WMAX)
    user.reset(STRAIGHT * 50, Goal((1000.0, 0.0)), 0.0)
    out, want = [], []
    for k in range(n):
        th = 0.5 * math.sin(2 * math.pi * 0.1 * k * dt) if wobble else 0.0
        js = user.act(k * dt, Pose2D(10.0, 0.0, th), 0.0)
        out.append((js.forward, js.turn))
        want.append((user.last_intent.forward, user.last_intent.turn))
    return np.array(out), np.array(want), user


def test_tremor_spectrum_peaks_in_its_band():
    conf = UserConf("t", tremor=TremorConf(band_hz=(4.0, 6.0), amplitude=0.1))
    dt = 0.01  # query the stick at 100 Hz to see the tremor unaliased
    out, want, _ = open_loop(conf, n=8000, dt=dt)
    x = out[:, 1] - want[:, 1]
    assert x.std() == pytest.approx(0.1, rel=0.15)
    f = np.fft.rfftfreq(len(x), dt)
    psd = np.abs(np.fft.rfft(x)) ** 2
    in_band = (f >= 4.0) & (f <= 6.0)
    assert 4.0 <= f[np.argmax(psd)] <= 6.0
    assert psd[in_band].sum() / psd.sum() > 0.6
    assert psd[(f > 12.0)].sum() / psd.sum() < 0.05


def test_lag_delays_the_response_by_the_configured_time():
    out, want, _ = open_loop(UserConf("l", lag=LagConf(0.7)), n=600, wobble=True)
    a = want[:, 1] - want[:, 1].mean()
    b = out[:, 1] - out[:, 1].mean()
    lags = np.arange(0, 30)
    xc = [np.dot(a[: len(a) - k], b[k:]) for k in lags]
    assert lags[int(np.argmax(xc))] * DT == pytest.approx(0.7)
    assert np.allclose(out[7:], want[:-7]) and np.allclose(out[:7], 0.0)


def test_drift_biases_the_steady_state_turn():
    out, want, _ = open_loop(UserConf("d", drift=DriftConf(turn_bias=0.15)), n=50)
    assert np.allclose(out[:, 1] - want[:, 1], 0.15)
    # closed loop the user corrects, so the bias shows as a steady offset to the left of the path
    _, xs, _, intents = drive(UserConf("d", drift=DriftConf(0.15)), STRAIGHT * 3, Goal((60.0, 0.0)))
    steady = xs[(xs[:, 0] > 20) & (xs[:, 0] < 40)]
    assert np.all(steady[:, 1] > 0.02)
    assert np.mean(intents[200:300, 1]) == pytest.approx(-0.15, abs=0.02)  # intent opposes the bias


def test_dropout_returns_neutral():
    # the pose is held still: a driver who never reacts to making no headway (else it backs off)
    conf = UserConf("x", dropout=DropoutConf(rate_hz=0.2, duration_s=(1.0, 2.0)), driver=DriverConf(stuck_s=1e6))
    user = SimulatedUser(conf, np.random.default_rng(1))
    user.reset(STRAIGHT * 50, Goal((1000.0, 0.0)), 0.0)
    flags, sticks = [], []
    for k in range(3000):
        js = user.act(k * DT, Pose2D(10.0, 0.0, 0.0), 0.0)
        flags.append(user.info()["user/dropout"])
        sticks.append((js.forward, js.turn))
    flags, sticks = np.array(flags), np.array(sticks)
    assert np.all(sticks[flags] == 0.0) and np.all(sticks[~flags, 0] == pytest.approx(0.9))
    onsets = np.sum(flags[1:] & ~flags[:-1])
    mean_len = flags.sum() * DT / onsets
    assert 1.2 <= mean_len <= 1.8  # uniform(1, 2) s, ticks quantise
    assert abs(onsets - 0.2 * (~flags).sum() * DT) < 4 * math.sqrt(0.2 * (~flags).sum() * DT)


def test_spasms_reach_full_deflection():
    conf = UserConf("s", spasm=SpasmConf(rate_hz=0.3, duration_s=(0.3, 0.5)))
    user = SimulatedUser(conf, np.random.default_rng(2))
    user.reset(STRAIGHT * 50, Goal((1000.0, 0.0)), 0.0)
    hits = []
    for k in range(2000):
        js = user.act(k * DT, Pose2D(10.0, 0.0, 0.0), 0.0)
        if user.info()["user/spasm"]:
            hits.append(js.deflection)
    assert len(hits) > 50 and np.allclose(hits, 1.0)


@pytest.mark.parametrize("prob", [0.2, 0.6])
def test_noisy_and_laggy_pilots_have_the_configured_rates(prob):
    rng = np.random.default_rng(11)
    cmds = rng.uniform(-1, 1, size=(4000, 2))  # a command that changes every tick
    noisy = NoisyPilot(NoisyPilotConf(prob), np.random.default_rng(3))
    laggy = LaggyPilot(LaggyPilotConf(prob), np.random.default_rng(4))
    noisy.reset(0.0)
    laggy.reset(0.0)
    n_out = np.array([noisy.apply(k * DT, c) for k, c in enumerate(cmds)])
    l_out = np.array([laggy.apply(k * DT, c) for k, c in enumerate(cmds)])
    tol = 4 * math.sqrt(prob * (1 - prob) / len(cmds))
    assert abs(np.mean(np.any(n_out != cmds, axis=1)) - prob) < tol
    assert np.all(np.abs(n_out) <= 1.0)
    assert abs(np.mean(np.all(l_out[1:] == l_out[:-1], axis=1)) - prob) < tol


def test_inattention_holds_the_stick_in_spells():
    conf = UserConf("i", inattention=InattentionConf(mean_attentive_s=3.0, mean_spell_s=1.0, hold="last"))
    out, want, _ = open_loop(conf, n=3000, wobble=True)
    held = np.all(out[1:] == out[:-1], axis=1) & np.any(want[1:] != want[:-1], axis=1)
    assert abs(held.mean() - 0.25) < 0.06  # fraction of time in spells = 1 / (1 + 3)


def test_each_user_is_deterministic_per_seed():
    for name, conf in PRESETS.items():
        a, _, _ = open_loop(conf, seed=9, n=300, wobble=True)
        b, _, _ = open_loop(conf, seed=9, n=300, wobble=True)
        assert np.array_equal(a, b), name
    a, _, _ = open_loop(PRESETS["impaired"], seed=9, n=300, wobble=True)
    c, _, _ = open_loop(PRESETS["impaired"], seed=10, n=300, wobble=True)
    assert not np.array_equal(a, c)


def test_heldout_pool_is_disjoint_from_train():
    train_combos = {frozenset(c) for c in COMBOS["train"]}
    held_combos = {frozenset(c) for c in COMBOS["heldout"]}
    assert not train_combos & held_combos
    for key, (lo, hi) in PARAM_RANGES["train"].items():
        hlo, hhi = PARAM_RANGES["heldout"][key]
        assert hi < hlo or hhi < lo, key
    rng = np.random.default_rng(0)
    for pool in ("train", "heldout"):
        other = "heldout" if pool == "train" else "train"
        seen = set()
        for _ in range(200):
            conf = sample_user(rng, pool)
            seen.add(frozenset(conf.impairments))
            for key, value in user_params(conf).items():
                lo, hi = PARAM_RANGES[pool][key]
                olo, ohi = PARAM_RANGES[other][key]
                assert lo <= value <= hi and not olo <= value <= ohi, (pool, key, value)
        assert seen == {frozenset(c) for c in COMBOS[pool]}
    same = [sample_user(np.random.default_rng(4), "heldout") for _ in range(2)]
    assert same[0] == same[1]


def test_bad_input_raises_typed_errors():
    with pytest.raises(ConfigError):
        sample_user(np.random.default_rng(0), "test")
    user = SimulatedUser(PRESETS["cooperative"], np.random.default_rng(0))
    with pytest.raises(ConfigError):
        user.act(0.0, Pose2D(0, 0, 0), 0.0)
    with pytest.raises(ConfigError):
        user.reset(np.array([[0.0, 0.0]]), Goal((1.0, 0.0)), 0.0)
    with pytest.raises(ConfigError):
        from_mapping(UserConf, {"tremor": {"band_hz": [9.0, 3.0]}})
    conf = from_mapping(UserConf, {"name": "y", "lag": {"delay_s": 1.2}, "tremor": None})
    assert conf.lag == LagConf(1.2) and conf.impairments == ("lag",)


def _project_oracle(line: Polyline, q, s_lo: float, s_hi: float) -> tuple[float, float]:
    """The array form of the windowed projection (every segment at once, numpy)."""
    a, seg_len = line.cum[:-1], line.seg_len
    lo, hi = max(s_lo, 0.0), min(s_hi, line.length)
    if lo > hi:
        lo = hi = min(max(s_lo, 0.0), line.length)
    use = (a <= hi) & (a + seg_len >= lo)
    a, seg_len, p0, seg = a[use], seg_len[use], line.pts[:-1][use], line.seg[use]
    u = ((q[0] - p0[:, 0]) * seg[:, 0] + (q[1] - p0[:, 1]) * seg[:, 1]) / seg_len**2
    u = np.clip(u, np.clip((lo - a) / seg_len, 0.0, 1.0), np.clip((hi - a) / seg_len, 0.0, 1.0))
    e = p0 + u[:, None] * seg - np.asarray(q)
    d = np.sqrt(e[:, 0] ** 2 + e[:, 1] ** 2)
    k = int(np.argmin(d))
    return float(a[k] + u[k] * seg_len[k]), float(d[k])


def test_polyline_queries_equal_the_array_forms_on_random_paths():
    rng = np.random.default_rng(5)
    for _ in range(40):
        line = Polyline(np.cumsum(rng.uniform(-3.0, 3.0, (int(rng.integers(2, 12)), 2)), axis=0))
        for _ in range(20):
            q = rng.uniform(-10.0, 10.0, 2)
            lo = float(rng.uniform(-2.0, line.length + 2.0))
            window = (lo, lo + float(rng.uniform(-0.5, 4.0)))
            for s_lo, s_hi in (window, (-math.inf, math.inf)):
                assert line.project(q, s_lo, s_hi) == _project_oracle(line, q, s_lo, s_hi)
            s = float(rng.uniform(-1.0, line.length + 1.0))
            k = min(int(np.searchsorted(line.cum, min(max(s, 0.0), line.length), side="right")) - 1, len(line.seg) - 1)
            sc = min(max(s, 0.0), line.length)
            want = line.pts[k] + (sc - line.cum[k]) / line.seg_len[k] * line.seg[k]
            assert line.point(s).tolist() == want.tolist()


class _TremorOracle(Tremor):
    """Tremor drawing and filtering each tick's own samples at that tick (the unbuffered model)."""

    def reset(self, t_s: float) -> None:
        Tremor.__base__.reset(self, t_s)
        self._z = np.zeros((self._sos.shape[0], 2, 2))
        self._value = np.zeros(2)
        self._advance(int(2.0 * self.conf.internal_hz))
        self._carry = 0.0

    def _advance(self, n: int) -> None:
        if n > 0:
            w = self.rng.normal(0.0, self._scale, size=(n, 2))
            y, self._z = signal.sosfilt(self._sos, w, axis=0, zi=self._z)
            self._value = y[-1]


def test_buffered_tremor_equals_per_tick_filtering_bit_for_bit_across_resets():
    conf = TremorConf(band_hz=(3.5, 7.0), amplitude=0.2, axis_gains=(0.5, 1.0))
    rng = np.random.default_rng(2)
    fast, slow = Tremor(conf, np.random.default_rng(11)), _TremorOracle(conf, np.random.default_rng(11))
    for episode in range(4):
        t = float(episode)
        fast.reset(t)
        slow.reset(t)
        for _ in range(150):
            t += float(rng.choice([0.1, 0.1, 0.05, 0.237, 0.0, 3.0]))
            stick = rng.uniform(-1.0, 1.0, 2)
            assert fast.apply(t, stick).tolist() == slow.apply(t, stick).tolist()
