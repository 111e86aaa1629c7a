"""The demo's top-down map view: its frames show the laser's hits where the scan says, and who drives."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from classic.errors import ConfigError
from classic.types import Command
from wheelenv.env import SidewalkEnv
from wheelenv.shared_control import sim_classical
from wheelenv.topdown import KIND_COLOUR, MapConf, MapView, body_to_world, who_drives


def test_who_drives_names_the_three_sources():
    assert who_drives(Command(0.5, 0.0, "joystick")) == "stick"
    assert who_drives(Command(0.5, 0.0, "navigator")) == "navigator"
    for reflex in ("obstacle", "curb", "estop", "no_laser"):
        assert who_drives(Command(0.0, 0.0, reflex)) == "reflex"
    assert who_drives(Command(0.1, 0.0, "residual")) == "residual"  # unknown: shown as itself


def test_body_to_world_turns_and_shifts():
    from classic.types import Pose2D

    xy = body_to_world(Pose2D(1.0, 2.0, np.pi / 2), [1.0], [0.0])
    np.testing.assert_allclose(xy, [[1.0, 3.0]], atol=1e-12)


def test_map_conf_rejects_nonsense():
    with pytest.raises(ConfigError):
        MapConf(width_px=10)
    with pytest.raises(ConfigError):
        MapConf(span_m=0.0)


def test_frames_are_800x600_with_the_hits_and_the_driver_badge():
    env = SidewalkEnv("thesis-corridor")
    try:
        env.reset(seed=0)
        ctl = sim_classical(env)
        view = MapView(env)
        for _ in range(15):
            frame = env.frame
            cmd = ctl.command(frame)
            img = view.frame(env.chair.pose(), frame, cmd, [(0.0, 0.0)], "test")
            env.step_command(cmd)
        assert img.shape == (600, 800, 3) and img.dtype == np.uint8
        scan = frame.laser
        hits = np.count_nonzero(np.isfinite(scan.ranges_m) & (scan.ranges_m < scan.max_range_m))
        assert hits > 100 and len(view.hits.get_xdata()) == hits
        kind = who_drives(cmd)
        assert view.badge.get_text().strip() == f"{kind} drives"
        assert view.badge.get_bbox_patch().get_facecolor()[:3] == pytest.approx(to_rgb(KIND_COLOUR[kind]))
    finally:
        env.close()
