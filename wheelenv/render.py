"""Rendering of the sidewalk env: pybullet's software renderer (ER_TINY_RENDERER, no GPU, no display).

``rgb_array``: an (H, W, 3) uint8 frame from a chase camera (behind and above the chair, looking along
its heading) or a top-down camera centred on the chair. ``human``: the same frame shown in a matplotlib
window when a display is available (``DISPLAY`` or ``WAYLAND_DISPLAY`` set and an interactive backend);
on a headless machine a warning is logged once and ``render()`` returns None (the episode runs on).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pybullet as p

from classic.errors import ConfigError
from classic.types import Pose2D

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderConf:
    """Camera of the rendered frames (pixels, metres, degrees)."""

    width_px: int = 320
    height_px: int = 240
    camera: Literal["chase", "top"] = "chase"
    chase_distance_m: float = 4.0
    chase_height_m: float = 2.5
    top_height_m: float = 14.0
    fov_deg: float = 60.0

    def __post_init__(self) -> None:
        if not (16 <= self.width_px <= 1920 and 16 <= self.height_px <= 1080):
            raise ConfigError("RenderConf: width_px in [16, 1920] and height_px in [16, 1080]")
        if self.camera not in ("chase", "top"):
            raise ConfigError(f"RenderConf.camera must be chase or top, got {self.camera!r}")


def camera_image(client_id: int, pose: Pose2D, z_m: float, conf: RenderConf) -> np.ndarray:
    """One (H, W, 3) uint8 frame of client ``client_id`` seen from the camera following ``pose``."""
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    if conf.camera == "chase":
        eye = (pose.x_m - conf.chase_distance_m * c, pose.y_m - conf.chase_distance_m * s, z_m + conf.chase_height_m)
        target = (pose.x_m + 2.0 * c, pose.y_m + 2.0 * s, z_m)
        up = (0.0, 0.0, 1.0)
    else:
        eye = (pose.x_m, pose.y_m, z_m + conf.top_height_m)
        target = (pose.x_m, pose.y_m, z_m)
        up = (c, s, 0.0)  # heading up in the image
    view = p.computeViewMatrix(eye, target, up, physicsClientId=client_id)
    proj = p.computeProjectionMatrixFOV(
        conf.fov_deg, conf.width_px / conf.height_px, 0.1, 100.0, physicsClientId=client_id
    )
    _w, _h, rgba, _depth, _seg = p.getCameraImage(
        conf.width_px, conf.height_px, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=client_id
    )
    img = np.asarray(rgba, dtype=np.uint8).reshape(conf.height_px, conf.width_px, 4)
    return np.ascontiguousarray(img[:, :, :3])


def display_available() -> bool:
    """True when a window can be opened (an X or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class HumanViewer:
    """A matplotlib window showing frames; a no-op with one warning when there is no display."""

    def __init__(self) -> None:
        self._fig = None
        self._im = None
        self.enabled = display_available()
        if not self.enabled:
            log.warning(
                "render_mode='human' but no display (DISPLAY/WAYLAND_DISPLAY unset): not showing "
                "frames; use render_mode='rgb_array' or `wheelnav sim --gif/--video` to record"
            )

    def show(self, frame: np.ndarray) -> None:
        if not self.enabled:
            return
        try:
            import matplotlib.pyplot as plt

            if self._fig is None:
                plt.ion()
                self._fig, ax = plt.subplots()
                ax.set_axis_off()
                self._im = ax.imshow(frame)
            else:
                self._im.set_data(frame)
            self._fig.canvas.draw_idle()
            plt.pause(0.001)
        except Exception as exc:  # a broken display backend must not kill the episode
            log.warning("human rendering disabled: %s", exc)
            self.enabled = False

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
