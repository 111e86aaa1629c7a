"""A top-down map view of a sidewalk episode (matplotlib, headless): what the chair sees and who drives.

Each frame is an (H, W, 3) uint8 image (default 800 × 600) of a window centred on the chair, north up,
``MapConf.span_m`` metres wide, showing:

- the world (ground truth): the sidewalk edges (curb drops solid, walls thick, flush dotted), obstacles
  and holes, and the route the navigator follows (the desired path, dashed);
- the chair: its footprint (classic.arbitration.footprint) and the path it drove;
- this tick's laser: every beam's hit point on the ground or an obstacle (from the scan's ranges and
  the tilted mount's geometry, placed with the chair's true pose), the beams the detector of this scan
  calls a drop (red) or a raised obstacle (orange), and the right / left sidewalk edges it measured
  (Den1 / Den2, magenta bars on the scan line);
- a panel: time, the user's stick, the executed command and which source drives it, coloured: the
  stick (blue), the navigator (green) or a safety reflex (red).

The detector here is a fresh :class:`classic.perception.curbs.CurbDetector` on the tick's scan (what that
one scan says, with no memory), so the view does not reach into a controller's internals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from classic.arbitration.conf import ArbiterConf
from classic.arbitration.footprint import footprint_boxes
from classic.errors import ConfigError
from classic.perception.curbs import CurbDetector
from classic.types import Command, Frame, Pose2D

SOURCE_KIND = {
    "joystick": "stick",
    "user": "stick",
    "intent": "stick",
    "navigator": "navigator",
    "wall": "navigator",
    "blend": "blend",
    "obstacle": "reflex",
    "curb": "reflex",
    "estop": "reflex",
    "no_laser": "reflex",
    "stop": "reflex",
}
"""Command.source -> who drives, as the panel says it (an unknown source is shown as itself)."""

KIND_COLOUR = {"stick": "tab:blue", "navigator": "tab:green", "blend": "tab:purple", "reflex": "tab:red"}
EDGE_STYLE = {
    "curb": {"color": "0.15", "lw": 2.0, "ls": "-"},
    "wall": {"color": "0.35", "lw": 4.0, "ls": "-"},
    "flush": {"color": "0.55", "lw": 1.0, "ls": ":"},
}


@dataclass(frozen=True)
class MapConf:
    """Size of the map frames (pixels) and the window they show (m)."""

    width_px: int = 800
    height_px: int = 600
    span_m: float = 16.0
    """Width of the window around the chair (m); its height follows the image's aspect."""
    dpi: int = 100

    def __post_init__(self) -> None:
        if not (160 <= self.width_px <= 1920 and 120 <= self.height_px <= 1080):
            raise ConfigError("MapConf: width_px in [160, 1920] and height_px in [120, 1080]")
        if not 2.0 <= self.span_m <= 500.0:
            raise ConfigError(f"MapConf.span_m must be in [2, 500] m, got {self.span_m}")


def who_drives(cmd: Command) -> str:
    """The panel's name for the source of ``cmd``: stick, navigator, blend, reflex, or the raw source."""
    return SOURCE_KIND.get(cmd.source, cmd.source or "unknown")


def body_to_world(pose: Pose2D, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """(N, 2) ENU m of body-frame points (x forward, y left) of a chair at ``pose``."""
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    return np.column_stack([pose.x_m + c * x - s * y, pose.y_m + s * x + c * y])


class MapView:
    """Draws :class:`MapConf` frames of one env's episode: ``frame(pose, frame, cmd, trail_xy)``."""

    def __init__(self, env, conf: MapConf | None = None):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.conf = conf or MapConf()
        self.detector = CurbDetector()
        self.boxes = footprint_boxes(ArbiterConf())[0]
        c = self.conf
        self.fig = Figure(figsize=(c.width_px / c.dpi, c.height_px / c.dpi), dpi=c.dpi)
        self.canvas = FigureCanvasAgg(self.fig)  # off-screen: no display, no global pyplot state
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.ax.set_aspect("equal")
        self.ax.set_axis_off()
        self._draw_world(env)
        ax = self.ax
        (self.trail,) = ax.plot([], [], "-", color="tab:red", lw=1.2, alpha=0.8, label="driven")
        (self.hits,) = ax.plot([], [], ".", color="tab:cyan", ms=3, label="laser hits")
        (self.drops,) = ax.plot([], [], "o", color="red", ms=4, label="detected drop")
        (self.raised,) = ax.plot([], [], "o", color="orange", ms=4, label="detected obstacle")
        (self.edges,) = ax.plot([], [], "-", color="magenta", lw=4, label="detected edge (Den1/Den2)")
        self.chair = ax.fill([0], [0], color="tab:red", alpha=0.55, lw=0)[0]
        (self.heading,) = ax.plot([], [], "-", color="darkred", lw=2)
        ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
        self.panel = ax.text(
            0.01,
            0.99,
            "",
            transform=ax.transAxes,
            va="top",
            ha="left",
            family="monospace",
            fontsize=9,
            bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "0.6"},
        )
        self.badge = ax.text(
            0.99, 0.99, "", transform=ax.transAxes, va="top", ha="right", fontsize=14, weight="bold", color="white"
        )
        self.title = ax.text(0.5, 0.005, "", transform=ax.transAxes, va="bottom", ha="center", fontsize=8)

    def _draw_world(self, env) -> None:
        lay, ax = env.layout, self.ax
        for line, kind in ((lay.right_edge, lay.right_edge_type), (lay.left_edge, lay.left_edge_type)):
            xy = np.asarray(line.coords)
            ax.plot(xy[:, 0], xy[:, 1], **EDGE_STYLE.get(kind, EDGE_STYLE["curb"]))
        for o in lay.obstacles:
            xy = np.asarray(o.footprint.exterior.coords)
            ax.fill(xy[:, 0], xy[:, 1], color="tab:brown", alpha=0.8, lw=0)
        for h in lay.holes:
            xy = np.asarray(h.polygon.exterior.coords)
            ax.fill(xy[:, 0], xy[:, 1], color="k", alpha=0.6, lw=0)
        path = np.asarray(env.path_xy, float)
        ax.plot(path[:, 0], path[:, 1], "--", color="tab:blue", lw=1.0, alpha=0.8, label="route")

    def _scan_points(self, pose: Pose2D, frame: Frame) -> None:
        scan = frame.laser
        if scan is None:
            for artist in (self.hits, self.drops, self.raised, self.edges):
                artist.set_data([], [])
            return
        geom = self.detector.geom
        ok = np.isfinite(scan.ranges_m) & (scan.ranges_m < scan.max_range_m)
        pts = geom.points_body(scan.angles_rad[ok], scan.ranges_m[ok])
        xy = body_to_world(pose, pts[:, 0], pts[:, 1])
        self.hits.set_data(xy[:, 0], xy[:, 1])
        obs = self.detector.detect(scan)
        for artist, group in ((self.drops, obs.negative), (self.raised, obs.positive)):
            pts = [body_to_world(pose, [o.x_m], [o.y_m])[0] for o in group]
            artist.set_data([p[0] for p in pts], [p[1] for p in pts])
        x_line = geom.forward_m + geom.height_m / math.tan(geom.tilt_rad)  # where the scan meets the ground
        bx, by = [], []
        for edge in (obs.den1, obs.den2):  # a 0.8 m bar along the heading, NaN-separated
            if edge.y_m is not None:
                bx += [x_line - 0.4, x_line + 0.4, math.nan]
                by += [edge.y_m, edge.y_m, math.nan]
        xy = body_to_world(pose, bx, by)
        self.edges.set_data(xy[:, 0], xy[:, 1])

    def frame(self, pose: Pose2D, frame: Frame, cmd: Command, trail_xy: np.ndarray, caption: str = "") -> np.ndarray:
        """One (H, W, 3) uint8 image of the chair at its true ``pose`` (ENU m, rad) this tick."""
        c = self.conf
        half_w, half_h = 0.5 * c.span_m, 0.5 * c.span_m * c.height_px / c.width_px
        self.ax.set_xlim(pose.x_m - half_w, pose.x_m + half_w)
        self.ax.set_ylim(pose.y_m - half_h, pose.y_m + half_h)
        trail = np.asarray(trail_xy, float).reshape(-1, 2)
        self.trail.set_data(trail[:, 0], trail[:, 1])
        self._scan_points(pose, frame)
        x0, x1, hw = max(self.boxes, key=lambda b: b[2])
        self.chair.set_xy(body_to_world(pose, [x0, x1, x1, x0], [-hw, -hw, hw, hw]))
        tip = body_to_world(pose, [0.0, x1 + 0.5], [0.0, 0.0])  # the heading, 0.5 m past the front
        self.heading.set_data(tip[:, 0], tip[:, 1])
        kind = who_drives(cmd)
        j = frame.joystick
        self.panel.set_text(
            f"t {frame.t_s:6.1f} s\n"
            f"stick  fwd {j.forward:+.2f}  turn {j.turn:+.2f}\n"
            f"command v {cmd.v_m_s:+.2f} m/s  ω {cmd.omega_rad_s:+.2f} rad/s\n"
            f"source {cmd.source or '-'}"
        )
        self.badge.set_text(f" {kind} drives ")
        self.badge.set_bbox({"facecolor": KIND_COLOUR.get(kind, "0.3"), "edgecolor": "none"})
        self.title.set_text(caption)
        self.canvas.draw()
        rgba = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[:, :, :3])


__all__ = ["MapConf", "MapView", "who_drives"]
