"""Figures of the evaluation: thesis-style trajectory plots (Fig 3.15-3.41) and a comparison chart.

Trajectory figure (one per traced episode): the desired path (dashed), the sidewalk edges (solid for a
drop, hatched grey for a wall, dotted for a flush verge), obstacles and holes, the GPS fixes (dots), the
localiser's estimate and the true path, falls and collisions marked with a red cross. Axes in metres,
ENU about the route's datum, equal aspect. Matplotlib with the Agg backend (files only).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

EDGE_STYLE = {
    "drop": dict(color="k", lw=1.6, ls="-"),
    "wall": dict(color="0.45", lw=4.0, ls="-"),
    "flush": dict(color="0.6", lw=0.8, ls=":"),
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trajectory_figure(result: dict, path: Path) -> Path:
    """Write the trajectory figure of one traced episode result (train.evaluation.evaluate.run_episode)."""
    plt = _plt()
    tr = result["trace"]
    fig, ax = plt.subplots(figsize=(7.0, 6.0))
    for edge, kind in zip(("right_edge", "left_edge"), tr["edge_types"], strict=True):
        xy = tr[edge]
        ax.plot(xy[:, 0], xy[:, 1], **EDGE_STYLE[kind], label=f"sidewalk edge ({kind})")
    for poly in tr["obstacles"]:
        ax.fill(poly[:, 0], poly[:, 1], color="tab:brown", alpha=0.7, lw=0)
    for poly in tr["holes"]:
        ax.fill(poly[:, 0], poly[:, 1], color="k", alpha=0.5, lw=0)
    d = tr["desired"]
    ax.plot(d[:, 0], d[:, 1], "b--", lw=1.2, label="desired path")
    if len(tr["gps"]):
        ax.plot(tr["gps"][:, 0], tr["gps"][:, 1], ".", color="tab:orange", ms=2.5, label="GPS fixes")
    if len(tr["est"]):
        ax.plot(tr["est"][:, 0], tr["est"][:, 1], "-", color="tab:green", lw=1.0, label="estimate (EKF)")
    t = tr["true"]
    if len(t):
        ax.plot(t[:, 0], t[:, 1], "-", color="tab:red", lw=1.4, label="true path")
        ax.plot(*t[0], "o", color="tab:red", ms=5)
    for x, y, kind in tr["falls"]:
        ax.plot(x, y, "x", color="red", ms=14, mew=3, label=kind)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ok = (
        "goal reached"
        if result["success"]
        else ("fall" if result["fell"] else "collision" if result["collided"] else "not reached")
    )
    ax.set_title(
        f"{result['scenario']} — {result['controller']}, user {result['user']}, "
        f"seed {result['seed']}: "
        f"{ok}\ncross-track RMS {result['cross_track_rms_m']:.2f} m, final error "
        f"{result['final_error_m']:.2f} m",
        fontsize=9,
    )
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=True))
    ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


CHART = (
    ("success", "success rate"),
    ("fall_or_collision_rate", "episodes with a fall or collision"),
    ("falls_per_km", "curb/hole falls per km"),
    ("cross_track_rms_m", "cross-track RMS (m)"),
    ("agreement", "agreement with the stick"),
    ("jerk_rms_m_s3", "jerk RMS (m/s³)"),
)


def comparison_chart(report: dict, path: Path) -> Path:
    """Bars per controller with their 95 % bootstrap intervals, one panel per metric."""
    plt = _plt()
    ctls = list(report["controllers"])
    fig, axes = plt.subplots(2, 3, figsize=(11.0, 6.0))
    for ax, (key, title) in zip(axes.flat, CHART, strict=True):
        vals = np.array([report["controllers"][c][key] for c in ctls], dtype=float)
        cis = np.array([report["controllers"][c].get(key + "_ci", [np.nan, np.nan]) for c in ctls], dtype=float)
        err = np.abs(np.stack([vals - cis[:, 0], cis[:, 1] - vals]))
        err = np.where(np.isfinite(err), err, 0.0)
        ax.bar(ctls, np.nan_to_num(vals), yerr=err, capsize=4, color="tab:blue", alpha=0.8)
        ax.set_title(title, fontsize=9)
        ax.tick_params(axis="x", labelsize=8, rotation=20)
    fig.suptitle(
        f"{report['episodes']} episodes per scenario; scenarios {', '.join(report['scenarios'])}; "
        f"users {', '.join(report['users'])}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_plots(report: dict, results: list[dict], out_dir: str | Path) -> list[Path]:
    """Trajectory figures of every traced episode and the comparison chart, into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for r in results:
        if "trace" in r:
            paths.append(trajectory_figure(r, out / f"{r['scenario']}_{r['controller']}_seed{r['seed']}.png"))
    paths.append(comparison_chart(report, out / "comparison.png"))
    log.info("wrote %d figures to %s", len(paths), out)
    return paths
