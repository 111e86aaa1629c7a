"""``wheelnav bench localization``: odometry, raw GPS, bias-subtracted GPS (§2.18.2), the thesis EKF
(§3.3-3.6) and the improved EKF on the same simulated samples of a route.

Per seed: the chair parks ``--park-s`` at the known start (the §2.18.2 bias fix), then the kinematic
generator drives the route at ``--speed``; wheel encoders (thesis σ_V, σ_Ω plus calibration errors
and slip) and the GPS error model (``--gps`` preset) sample that motion at 10 Hz (GPS at 5 Hz). Every
method gets the same odometry and fixes. Figures over all ticks of all seeds: RMS, p95 and max of
the horizontal error (m), mean final-point error (m), mean 3-state NEES over (x, y, θ) (None for the
GPS-only baselines, which have no heading covariance of their own), time per 10 Hz filter step
(predict + GPS update, µs; the mean over a drive, best of the seeds as the machine is shared):
``step_us`` with the GPS projection (geodetic -> local), ``filter_us`` without it.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from classic.errors import ConfigError
from classic.localization import LocalizerConf, make_localizer
from classic.localization.sidewalk import SidewalkConf, SidewalkLine
from classic.navigation.gpx import load_gpx
from classic.navigation.route import Route
from classic.types import Pose2D
from wheelenv.sensors.gps import GpsSimulator, gps_preset
from wheelenv.sensors.kinematic import drive_route
from wheelenv.sensors.odometry import OdometryConf, WheelEncoders

log = logging.getLogger(__name__)

DATA = Path(__file__).resolve().parents[2] / "wheelnav" / "data"
ROUTES = {"thesis-square": DATA / "thesis_square.gpx", "thesis-line": DATA / "thesis_line.gpx"}
METHODS = {  # JSON name -> localiser kind
    "improved_ekf": "improved",
    "thesis_ekf": "thesis",
    "raw_gps": "raw_gps",
    "bias_subtracted_gps": "bias_gps",
    "odometry": "odometry",
}
DT_S = 0.1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--route", default="thesis-square", help="thesis-square, thesis-line or a GPX file (default thesis-square)"
    )
    parser.add_argument("--gps", default="gps18-waas", help="GPS error preset (default gps18-waas)")
    parser.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    parser.add_argument("--speed", type=float, default=0.8, help="driving speed, m/s (default 0.8)")
    parser.add_argument("--park-s", type=float, default=10.0, help="parked at the start, s (default 10)")
    parser.add_argument("--plots", metavar="DIR", help="write thesis-style PNG figures (seed 0) here")
    parser.add_argument(
        "--sidewalk-sigma",
        type=float,
        default=0.0,
        metavar="M",
        help="fuse the sidewalk's lateral offset (σ M m, classic.localization.sidewalk) in the improved EKF "
        "(default 0: off)",
    )
    parser.add_argument("--sidewalk-hz", type=float, default=1.0, help="sidewalk measurements per second (default 1)")


def load_route(name: str) -> Route:
    """A bundled route name or a GPX path (RouteError if unreadable)."""
    return load_gpx(ROUTES.get(name, name))


def drive(route: Route, speed_m_s: float, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """True (x, y, θ, v, ω) along the route (densified every 0.5 m), kinematic generator."""
    tr = drive_route(route.densify(0.5), speed_m_s=speed_m_s, dt_s=DT_S, rng=rng)
    if not tr.reached_end:
        raise ConfigError(f"route {route.name!r}: the kinematic driver did not reach its end")
    return tr.x_m, tr.y_m, tr.theta_rad, tr.v_m_s, tr.omega_rad_s


class _TimedFrame:
    """The route frame with a stopwatch on ``to_local`` (the GPS projection), to time the filter alone."""

    def __init__(self, frame) -> None:
        self.frame = frame
        self.spent_s = 0.0

    def to_local(self, lat_deg, lon_deg):
        t0 = time.perf_counter()
        out = self.frame.to_local(lat_deg, lon_deg)
        self.spent_s += time.perf_counter() - t0
        return out


def run_seed(
    route: Route,
    gps_name: str,
    seed: int,
    speed_m_s: float = 0.8,
    park_s: float = 10.0,
    history: bool = False,
    confs: dict[str, LocalizerConf] | None = None,
    sidewalk: SidewalkConf | None = None,
) -> dict:
    """One drive: per method the error (m) and NEES per tick, the step times (s); truth and fixes.

    ``confs`` overrides a method's :class:`LocalizerConf` (default: that kind with default settings).
    ``sidewalk``: the improved EKF also fuses the chair's offset from the route line (the sidewalk's
    reference), the true offset plus white noise of σ ``sidewalk.sigma_m``, at ``sidewalk.rate_hz``.
    """
    kin_rng, gps_rng, odo_rng, side_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    tx, ty, tth, tv, tw = drive(route, speed_m_s, kin_rng)
    n_park = round(park_s / DT_S)
    x = np.concatenate([np.full(n_park, tx[0]), tx])
    y = np.concatenate([np.full(n_park, ty[0]), ty])
    th = np.concatenate([np.full(n_park, tth[0]), tth])
    v = np.concatenate([np.zeros(n_park), tv])
    w = np.concatenate([np.zeros(n_park), tw])
    t = np.arange(len(x)) * DT_S
    frame = route.frame
    gps = GpsSimulator(gps_preset(gps_name), frame, gps_rng)
    enc = WheelEncoders(OdometryConf(), odo_rng)
    confs = confs or {}
    hist = len(x) if history else 0
    frames = {m: _TimedFrame(frame) for m in METHODS}
    locs = {
        m: make_localizer(replace(confs.get(m, LocalizerConf(kind=k)), history_len=hist), frames[m])
        for m, k in METHODS.items()
    }
    start = Pose2D(float(x[0]), float(y[0]), float(th[0]))
    n = len(x)
    err = {m: np.empty(n) for m in METHODS}
    nees = {m: np.empty(n) for m in METHODS}
    est_xy = {m: np.empty((n, 2)) for m in METHODS}
    step_s = {m: 0.0 for m in METHODS}
    fixes = []
    perf = time.perf_counter
    line = None if sidewalk is None else SidewalkLine(route.xy_m, sidewalk.corner_m)
    every = 0 if sidewalk is None else max(round(1.0 / (sidewalk.rate_hz * DT_S)), 1)
    for i in range(n):
        fix = gps.sample(float(t[i]), float(x[i]), float(y[i]))
        if fix is not None and fix.has_fix:
            e = gps.last_error_m
            fixes.append((t[i], x[i] + e[0], y[i] + e[1]))
        odo = enc.measure(float(t[i]), float(v[i - 1]), float(w[i - 1]), DT_S) if i else None
        truth = np.array([x[i], y[i], th[i]])
        for m, loc in locs.items():
            t0 = perf()
            if i == 0:
                loc.reset(start, 0.0)
            else:
                loc.predict(odo)
            if fix is not None:
                loc.update_gps(fix)
            if line is not None and m == "improved_ekf" and i % every == 0 and v[i - 1] > 0.0:
                _sidewalk_update(loc, line, sidewalk, x[i], y[i], side_rng)
            est = loc.estimate()
            step_s[m] += perf() - t0
            p = est.pose
            d = truth - (p.x_m, p.y_m, p.theta_rad)
            d[2] = math.remainder(d[2], 2.0 * math.pi)
            err[m][i] = math.hypot(d[0], d[1])
            est_xy[m][i] = (p.x_m, p.y_m)
            gps_only = m in ("raw_gps", "bias_subtracted_gps")
            nees[m][i] = math.nan if gps_only else float(d @ np.linalg.solve(est.cov, d))
    return {
        "err": err,
        "nees": nees,
        "step_us": {m: 1e6 * s / n for m, s in step_s.items()},
        "filter_us": {m: 1e6 * (s - frames[m].spent_s) / n for m, s in step_s.items()},
        "t": t,
        "truth": np.column_stack([x, y]),
        "est_xy": est_xy,
        "fixes": np.array(fixes),
        "locs": locs,
        "gps_err": None,
    }


def _sidewalk_update(loc, line: SidewalkLine, conf: SidewalkConf, x_m: float, y_m: float, rng) -> None:
    """One simulated sidewalk measurement: the segment nearest the estimate, the true offset + noise."""
    p = loc.estimate().pose
    ref = line.reference(p.x_m, p.y_m)
    if ref is not None:
        z = SidewalkLine.offset(*ref, float(x_m), float(y_m)) + float(rng.normal(0.0, conf.sigma_m))
        loc.update_lateral(*ref, z, conf.sigma_m)


def summarize(runs: list[dict]) -> dict:
    """Figures per method over all ticks of all runs (module doc)."""
    out = {}
    for m in METHODS:
        e = np.concatenate([r["err"][m] for r in runs])
        nees = np.concatenate([r["nees"][m][1:] for r in runs])
        out[m] = {
            "rms_m": float(np.sqrt(np.mean(e**2))),
            "p95_m": float(np.percentile(e, 95)),
            "final_m": float(np.mean([r["err"][m][-1] for r in runs])),
            "max_m": float(np.max(e)),
            "nees": None if np.all(np.isnan(nees)) else float(np.mean(nees)),
            "step_us": float(np.min([r["step_us"][m] for r in runs])),
            "filter_us": float(np.min([r["filter_us"][m] for r in runs])),
        }
    return out


def measure(args: argparse.Namespace) -> dict:
    if args.seeds < 1:
        raise ConfigError("--seeds must be >= 1")
    if not args.speed > 0 or args.park_s < 0:
        raise ConfigError("--speed must be > 0 and --park-s >= 0")
    route = load_route(args.route)
    gps_preset(args.gps)  # ConfigError for an unknown preset, before any work
    sidewalk = None
    sigma = getattr(args, "sidewalk_sigma", 0.0)
    if sigma < 0:
        raise ConfigError("--sidewalk-sigma must be >= 0")
    if sigma > 0:
        sidewalk = SidewalkConf(sigma_m=sigma, rate_hz=getattr(args, "sidewalk_hz", 1.0))
    from tqdm import tqdm

    runs = []
    for seed in tqdm(
        range(args.seeds),
        desc=f"localization {args.route} {args.gps}",
        file=sys.stderr,
        disable=args.seeds < 3 or not sys.stderr.isatty(),
    ):
        plots = bool(args.plots) and seed == 0
        runs.append(run_seed(route, args.gps, seed, args.speed, args.park_s, history=plots, sidewalk=sidewalk))
    if args.plots:
        write_plots(runs[0], route, Path(args.plots), f"{args.route}, {args.gps}")
    out = {"route": args.route, "gps": args.gps, "seeds": args.seeds, "methods": summarize(runs)}
    if sidewalk is not None:
        out["sidewalk"] = {"sigma_m": sidewalk.sigma_m, "rate_hz": sidewalk.rate_hz}
    return out


def format_table(result: dict) -> str:
    lines = [
        f"localization: route {result['route']}, GPS {result['gps']}, {result['seeds']} seeds",
        f"{'method':22s} {'RMS m':>7s} {'p95 m':>7s} {'final m':>8s} {'max m':>7s} {'NEES':>7s} "
        f"{'step us':>8s} {'filter us':>9s}",
    ]
    for m, r in result["methods"].items():
        nees = "-" if r["nees"] is None else f"{r['nees']:.2f}"
        lines.append(
            f"{m:22s} {r['rms_m']:7.3f} {r['p95_m']:7.3f} {r['final_m']:8.3f} {r['max_m']:7.2f} "
            f"{nees:>7s} {r['step_us']:8.1f} {r['filter_us']:9.1f}"
        )
    return "\n".join(lines)


def write_plots(run: dict, route: Route, out_dir: Path, title: str) -> list[Path]:
    """Thesis-style figures of one run: trajectories (Fig 3.6/3.9), diag(P) (3.7/3.10a), K (3.8/3.10b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, ax = plt.subplots(figsize=(7, 7))
    desired = route.xy_m
    ax.plot(desired[:, 0], desired[:, 1], "k--", lw=1, label="desired (GPX)")
    ax.plot(run["truth"][:, 0], run["truth"][:, 1], "k-", lw=1.5, label="true")
    if len(run["fixes"]):
        ax.plot(run["fixes"][:, 1], run["fixes"][:, 2], ".", ms=2, color="tab:orange", label="GPS (raw)")
    styles = {
        "odometry": "tab:green",
        "bias_subtracted_gps": "tab:purple",
        "thesis_ekf": "tab:red",
        "improved_ekf": "tab:blue",
    }
    for m, c in styles.items():
        xy = run["est_xy"][m]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=c, lw=1, label=m.replace("_", " "))
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(f"Trajectories ({title})")
    ax.legend(fontsize=8)
    paths.append(out_dir / "trajectories.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    plt.close(fig)
    for m in ("thesis_ekf", "improved_ekf"):
        h = run["locs"][m].history.arrays()
        fig, ax = plt.subplots(figsize=(8, 4))
        names = ["P_xx (m²)", "P_yy (m²)", "P_θθ (rad²)", "P_bx (m²)", "P_by (m²)", "P_sω", "P_kω (rad²/m²)"]
        for j in range(h["P"].shape[1]):
            ax.semilogy(h["t_s"], h["P"][:, j, j], label=names[j])
        ax.set_xlabel("t (s)")
        ax.set_title(f"Diagonal of P, {m.replace('_', ' ')} ({title})")
        ax.legend(fontsize=8)
        paths.append(out_dir / f"P_{m}.png")
        fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(8, 4))
        K = h["K"]
        for (r, c), lab in {
            (0, 0): "k11",
            (1, 1): "k22",
            (0, 1): "k12",
            (1, 0): "k21",
            (2, 0): "k31 (θ)",
            (2, 1): "k32 (θ)",
        }.items():
            ax.plot(h["upd_t_s"], K[:, r, c], ".-", ms=2, lw=0.6, label=lab)
        rej = ~h["accepted"]
        if rej.any():
            ax.plot(h["upd_t_s"][rej], np.zeros(rej.sum()), "kx", ms=4, label="gated out")
        ax.set_xlabel("t (s)")
        ax.set_title(f"Kalman gain, {m.replace('_', ' ')} ({title})")
        ax.legend(fontsize=8, ncol=3)
        paths.append(out_dir / f"K_{m}.png")
        fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4))
    for m in METHODS:
        ax.plot(run["t"], run["err"][m], lw=0.8, label=m.replace("_", " "))
    ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("position error (m)")
    ax.set_title(f"Position error ({title})")
    ax.legend(fontsize=8)
    paths.append(out_dir / "errors.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    plt.close(fig)
    log.info("wrote %d figures to %s", len(paths), out_dir)
    return paths
