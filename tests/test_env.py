"""SidewalkEnv: Gymnasium/SB3 checkers, bit-for-bit seeding (also in 2 worker processes), honest
observations, 10 Hz / 5 Hz timing, reward bookkeeping, curb falls, pickling, isolation, rendering."""

from __future__ import annotations

import math
import pickle

import gymnasium
import numpy as np
import pytest
from same import same

import wheelenv  # noqa: F401  (registers wheelenv/Sidewalk-v0)
from classic.errors import ConfigError
from classic.types import Command
from wheelenv.env import EnvConf, SidewalkEnv
from wheelenv.observation import AnchoredFrame
from wheelenv.reward import PathTracker
from wheelenv.world.events import FallDetector, detect_collisions
from wheelnav.commands.sim import ManualController


def _rollout(env: SidewalkEnv, seed: int, steps: int, action_seed: int = 99):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for _ in range(steps):
        a = np.array([0.45, 0.0]) + rng.uniform(-0.15, 0.15, 2)
        step = env.step(a.astype(np.float32))
        out.append(step)
        if step[2] or step[3]:
            break
    return out


@pytest.fixture(scope="module")
def city():
    env = SidewalkEnv("city", "train")
    yield env
    env.close()


def test_gymnasium_and_sb3_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gymnasium.make("wheelenv/Sidewalk-v0", scenario="city", user="train")
    check_env(env.unwrapped)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()
    flat = SidewalkEnv("thesis-corridor", conf=EnvConf(obs_mode="flat"))
    check_env(flat)
    assert flat.observation_space.shape == (181 + 9,)
    flat.close()


def test_same_seed_same_episode_bit_for_bit_even_after_another_episode(city):
    ref = _rollout(city, seed=11, steps=60)
    _rollout(city, seed=3, steps=25)  # another episode in between (another city)
    again = _rollout(city, seed=11, steps=60)
    fresh = SidewalkEnv("city", "train")
    try:
        assert same(ref, again) and same(ref, _rollout(fresh, seed=11, steps=60))
    finally:
        fresh.close()
    assert len(ref) > 20


def test_different_seeds_give_different_cities(city):
    city.reset(seed=1)
    a = city.path_xy.copy(), city.layout.conf
    city.reset(seed=2)
    assert a[1] != city.layout.conf or not np.array_equal(a[0], city.path_xy)


def _make_city():
    return SidewalkEnv("city", "train")


def test_two_subprocess_workers_reproduce_in_process_episodes(city):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    steps = 30
    refs = [_rollout(city, seed=s, steps=steps) for s in (21, 22)]
    vec = SubprocVecEnv([_make_city, _make_city])
    try:
        vec.seed(21)  # worker i gets seed 21 + i
        obs = vec.reset()
        for i in range(2):
            assert all(np.array_equal(obs[k][i], refs[i][0][0][k]) for k in obs)
        actions_rng = [np.random.default_rng(99) for _ in range(2)]  # as _rollout draws them
        for t in range(1, steps + 1):
            acts = np.stack(
                [(np.array([0.45, 0.0]) + r.uniform(-0.15, 0.15, 2)).astype(np.float32) for r in actions_rng]
            )
            obs, rew, done, infos = vec.step(acts)
            for i in range(2):
                if t >= len(refs[i]):
                    continue
                ref_obs, ref_r, *_rest, ref_info = refs[i][t]
                if done[i]:  # the worker auto-reset: compare the terminal observation
                    last = infos[i]["terminal_observation"]
                    assert all(np.array_equal(last[k], ref_obs[k]) for k in ref_obs)
                else:
                    assert all(np.array_equal(obs[k][i], ref_obs[k]) for k in ref_obs)
                assert rew[i] == ref_r
                assert infos[i]["x_m"] == ref_info["x_m"]
                assert infos[i]["reward_terms"] == ref_info["reward_terms"]
    finally:
        vec.close()


def test_observation_is_honest_sensor_values_and_timing_is_10_hz_with_5_hz_gps():
    env = SidewalkEnv("thesis-square", "cooperative")
    try:
        obs, info = env.reset(seed=4)
        assert set(obs) == {"laser", "odometry", "gps", "joystick"}
        gps_times = []
        for k in range(1, 13):
            obs, _r, _te, _tr, info = env.step(np.array([0.5, 0.0], np.float32))
            f = env.frame
            assert f.t_s == pytest.approx(0.1 * k, abs=1e-12) and f.laser.t_s == f.t_s
            assert f.odometry.dt_s == pytest.approx(0.1) and not f.estop
            assert np.array_equal(obs["laser"], f.laser.ranges_m.astype(np.float32))
            assert np.array_equal(obs["odometry"], np.array([f.odometry.v_m_s, f.odometry.omega_rad_s], np.float32))
            stick = np.array([f.joystick.forward, f.joystick.turn], np.float32)
            assert np.array_equal(obs["joystick"], stick)
            x, y = env.route.frame.to_local(f.gps.lat_deg, f.gps.lon_deg)  # the exact geodesy
            assert obs["gps"][:2] == pytest.approx([x, y], abs=1e-3)
            assert obs["gps"][2] == 1.0 and obs["gps"][3] == pytest.approx(f.t_s - f.gps.t_s, abs=1e-6)
            # the fix is off the truth by exactly the simulated GPS error, never the true pose
            err = math.hypot(x - info["x_m"], y - info["y_m"])
            if f.gps.t_s == f.t_s:
                assert err == pytest.approx(info["gps_error_m"], abs=1e-3) and err > 0.05
            gps_times.append(f.gps.t_s)
        assert sorted(set(gps_times)) == pytest.approx([0.2 * i for i in range(7)], abs=1e-9)  # 5 Hz
    finally:
        env.close()


def test_manual_thesis_square_episode_reaches_the_goal_without_a_fall():
    env = SidewalkEnv("thesis-square", "cooperative")
    try:
        ctrl = ManualController(env)
        _obs, info = env.reset(seed=0)
        d0, progress, done, falls, steps = info["goal_distance_m"], 0.0, False, 0, 0
        while not done:
            _obs, reward, term, trunc, info = env.step_command(ctrl.command(env.frame))
            terms = info["reward_terms"]
            assert reward == pytest.approx(sum(terms.values()), abs=1e-12)
            progress += terms["progress"] / env.conf.reward.w_progress
            falls += info["fall"] + info["collision"]
            done, steps = term or trunc, steps + 1
        assert info["reached_goal"] and term and not trunc and falls == 0
        assert progress == pytest.approx(d0 - info["goal_distance_m"], abs=1e-9)  # the terms telescope
        assert progress > 115.0 and info["cost"] == 0.0
        assert 100.0 < info["t_s"] < 200.0  # ~120 m at the cooperative user's 0.9 m/s
    finally:
        env.close()


def test_driving_off_the_corridor_edge_is_a_curb_fall_with_cost():
    env = SidewalkEnv("thesis-corridor", "cooperative")
    try:
        env.reset(seed=0)
        for _ in range(10):  # turn right on the spot (~1 rad), then straight on over the right edge
            _o, _r, term, _t, info = env.step_command(Command(0.0, -1.0))
        assert not term
        for _ in range(60):
            _o, _r, term, _t, info = env.step_command(Command(0.6, 0.0))
            if term:
                break
        assert term and info["fall"] and any(e.startswith("fall:curb") for e in info["events"])
        assert info["lateral_m"] < 0.0 and info["margin_right_m"] < 0.5  # it went off to the right
        assert info["cost"] >= env.conf.reward.cost_fall > 0.0
        assert info["reward_terms"]["fall"] == -env.conf.reward.w_fall
    finally:
        env.close()


def test_pickle_round_trip_and_two_envs_in_one_process_are_independent():
    a = SidewalkEnv("thesis-wall", "tremor")
    ref = _rollout(a, seed=5, steps=20)
    b = pickle.loads(pickle.dumps(a))
    other = SidewalkEnv("thesis-corridor", "cooperative")
    try:
        assert len({a.client_id, b.client_id, other.client_id}) == 3
        b.reset(seed=5)
        other.reset(seed=0)
        rng = np.random.default_rng(99)
        for t in range(1, 21):
            act = (np.array([0.45, 0.0]) + rng.uniform(-0.15, 0.15, 2)).astype(np.float32)
            other.step(np.array([1.0, 0.3], np.float32))  # interleaved, another world in another client
            step = b.step(act)
            assert same(step, ref[t])
    finally:
        for env in (a, b, other):
            env.close()
    a.close()  # closing twice is harmless


def test_rgb_array_render_is_a_small_uint8_frame_showing_the_chair():
    env = gymnasium.make("wheelenv/Sidewalk-v0", scenario="thesis-corridor", render_mode="rgb_array")
    try:
        env.reset(seed=0)
        img = env.render()
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        blue = (img[:, :, 2].astype(int) - img[:, :, 0].astype(int)) > 60  # the seat is blue (URDF)
        assert blue[80:240, 100:220].sum() > 500 and blue.sum() < 0.2 * blue.size
        for _ in range(5):
            env.step(np.array([1.0, 0.0], np.float32))
        assert img.std() > 5.0
    finally:
        env.close()


def test_anchored_frame_matches_the_exact_geodesy():
    env = SidewalkEnv("thesis-square")
    try:
        exact = env.route.frame  # fixed scenarios are loaded at construction
        fast = AnchoredFrame(exact, radius_m=25.0)
        rng = np.random.default_rng(0)
        for x, y in rng.uniform(-300, 300, (40, 2)):
            lat, lon = fast.to_geodetic(x, y)
            ex, ey = exact.to_local(lat, lon)
            assert math.hypot(ex - x, ey - y) < 1e-4
            bx, by = fast.to_local(lat, lon)
            assert math.hypot(bx - x, by - y) < 1e-6
    finally:
        env.close()


def test_bad_arguments_are_typed_errors():
    with pytest.raises(ConfigError, match="user preset"):
        SidewalkEnv("thesis-corridor", "nobody")
    with pytest.raises(ConfigError, match="render_mode"):
        SidewalkEnv("thesis-corridor", render_mode="opengl")
    with pytest.raises(ConfigError, match="unknown key"):
        SidewalkEnv("thesis-corridor", conf={"reward": {"w_speed": 1.0}})
    env = SidewalkEnv("thesis-corridor")
    try:
        with pytest.raises(ConfigError):
            env.step(np.zeros(2, np.float32))  # before reset
        env.reset(seed=0)
        with pytest.raises(ConfigError, match="finite"):
            env.step(np.array([np.nan, 0.0]))
    finally:
        env.close()


def test_path_tracker_update_is_the_nearest_of_the_segment_and_its_neighbours():
    """Oracle: min() over [k, k-1, k+1] (wrapped on a loop) of the segment distance, first of equals."""
    rng = np.random.default_rng(8)
    for closed in (False, True):
        path = np.cumsum(rng.uniform(-2.0, 2.0, (9, 2)), axis=0)
        if closed:
            path = np.vstack([path, path[:1]])
        fast, ref = PathTracker(path, closed), PathTracker(path, closed)
        fast.reset(*path[0]), ref.reset(*path[0])
        n = len(path) - 1
        for q in rng.uniform(-8.0, 8.0, (300, 2)).tolist():
            ks = [ref.k] + [k % n if closed else k for k in (ref.k - 1, ref.k + 1) if closed or 0 <= k < n]
            ref.k = min(ks, key=lambda k, q=q: ref._project(k, *q)[0])
            _, s, lat = ref._project(ref.k, *q)
            assert fast.update(*q) == (s, lat) and fast.k == ref.k


def test_fall_and_collision_shortcuts_agree_with_the_full_detectors(city):
    """Every step of random driving: the env's no-fall / no-collision shortcuts never hide an event (a
    second fall detector beside the env's runs on every step, never skipped)."""
    rng = np.random.default_rng(0)
    city.reset(seed=3)
    full = FallDetector(city.layout, city.conf.fall_drop_m, city.conf.max_tilt_rad)
    seen = {"fall": 0, "collision": 0}
    a = np.zeros(2, np.float32)
    for k in range(3000):
        if k % 15 == 0:
            a = np.array([rng.uniform(0.2, 1.0), rng.uniform(-1.0, 1.0)], np.float32)
        _obs, _r, term, trunc, info = city.step(a)
        falls = full(city.chair)
        hits = detect_collisions(city.chair, city.world)
        assert info["fall"] == bool(falls) and info["collision"] == bool(hits)
        assert info["events"][: len(falls)] == tuple(f"fall:{e.kind}:{e.link}" for e in falls)
        seen["fall"] += info["fall"]
        seen["collision"] += info["collision"]
        if term or trunc:
            if min(seen.values()) >= 3:
                break
            city.reset()
            full = FallDetector(city.layout, city.conf.fall_drop_m, city.conf.max_tilt_rad)
    assert min(seen.values()) >= 3
