"""``wheelnav sim``: the summary against the env, GIF/MP4 recording, user mistakes -> one line + exit 2."""

from __future__ import annotations

import json
import math

import imageio.v3 as iio
import numpy as np
import pytest

from wheelenv.env import SidewalkEnv
from wheelnav.cli import main
from wheelnav.commands.sim import CONTROLLERS, ManualController


def _json(capsys, *argv) -> dict:
    assert main(["sim", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_summary_matches_an_episode_run_directly(capsys):
    out = _json(capsys, "--scenario", "thesis-wall", "--seed", "3")
    env = SidewalkEnv("thesis-wall")
    try:
        ctrl = ManualController(env)
        _o, info = env.reset(seed=3)
        last, dist, steps, done = (info["x_m"], info["y_m"]), 0.0, 0, False
        while not done:
            _o, _r, term, trunc, info = env.step_command(ctrl.command(env.frame))
            dist += math.hypot(info["x_m"] - last[0], info["y_m"] - last[1])
            last, steps, done = (info["x_m"], info["y_m"]), steps + 1, term or trunc
    finally:
        env.close()
    assert out["steps"] == steps and out["time_s"] == pytest.approx(0.1 * steps)
    assert out["distance_m"] == pytest.approx(dist, abs=1e-3)
    assert out["reached_goal"] == info["reached_goal"] and out["falls"] == int(info["fall"])
    assert out["reached_goal"] and out["end"] == "goal" and out["falls"] == 0 and out["collisions"] == 0
    assert out["distance_m"] == pytest.approx(out["path_length_m"], abs=1.5)


def test_user_intent_controller_and_table_output(capsys):
    assert set(CONTROLLERS) >= {"manual", "user-intent"}
    assert (
        main(
            [
                "sim",
                "--scenario",
                "thesis-corridor",
                "--controller",
                "user-intent",
                "--user",
                "tremor",
                "--max-steps",
                "40",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "thesis-corridor" in text and "tremor" in text and "user-intent" in text
    assert "40 steps" in text and "falls" in text


def test_gif_and_mp4_recordings_hold_the_frames(tmp_path, capsys):
    gif = tmp_path / "run.gif"
    out = _json(capsys, "--scenario", "thesis-corridor", "--max-steps", "20", "--gif", gif, "--frame-every", "4")
    frames = iio.imread(gif, index=None)
    assert out["frames"] == 1 + 20 // 4 == frames.shape[0]
    assert frames.shape[1:3] == (240, 320) and frames.dtype == np.uint8
    mp4 = tmp_path / "run.mp4"
    out = _json(capsys, "--scenario", "thesis-corridor", "--max-steps", "10", "--video", mp4, "--camera", "top")
    video = _ffmpeg_frames(mp4)
    assert out["frames"] == 1 + 10 // 2 == len(video) and video[0].shape[:2] == (240, 320)


def _ffmpeg_frames(path) -> list:
    import imageio.v2 as imageio

    with imageio.get_reader(path, format="FFMPEG") as reader:
        return [frame for _, frame in zip(range(1000), reader, strict=False)]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenario", "nowhere"], "unknown scenario"),
        (["--user", "nobody", "--scenario", "thesis-corridor"], "user preset"),
        (["--scenario", "thesis-corridor", "--gif", "out.png"], ".gif"),
        (["--scenario", "city.gpx"], "city.gpx"),
    ],
)
def test_user_mistakes_are_one_line_and_exit_2(capsys, argv, message):
    assert main(["sim", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("wheelnav sim: error:") and message in err and "\n" not in err


def test_unknown_controller_is_rejected_by_argparse(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sim", "--controller", "autopilot"])
    assert exc.value.code == 2
