"""Per-episode shared-control metrics and their aggregation with seeded bootstrap intervals.

:class:`EpisodeMeter` is fed every step (the env's ``info``, the stick, the policy's command and its
``step_info``) and returns one flat dict per episode (:func:`EpisodeMeter.result`, SI units):

* ``success`` — the user's goal was reached; ``fell`` / ``collided`` — the episode ended that way;
  ``falls`` / ``collisions`` — counts (0 or 1: the episode ends);
* ``distance_m`` — true distance driven; ``time_s`` — episode length;
* ``min_clearance_m`` — smallest true distance between a side of the chair and a drop or wall edge
  (edges that are flush with a verge do not count; < 0 when over an edge);
* ``margin_violation_s`` — time that clearance was below ``violation_margin_m`` (0.10 m, §C.4.6's
  5-10 cm allowed margin on narrow sidewalks);
* ``cross_track_rms_m`` — RMS of the true lateral offset from the desired path (the sidewalk path);
* ``final_error_m`` — distance from the final true position to the user's goal (the episode ends when
  the goal is within the user's 0.5 m arrival radius); ``rest_error_m`` (added by train.evaluation.evaluate) —
  the same where the chair comes to rest after that; ``rest_to_route_end_m`` — from there to the
  route's last point (the start of a closed or out-and-back route: the thesis' return-to-start);
* ``agreement`` — share of steps the command followed the stick within ``agree_tol`` (0.1 of full
  stick, Euclidean over (v/v_full, ω/ω_full)); ``overridden`` — share of steps it differed by more than
  ``override_tol`` (0.25); ``follow_rms`` — RMS of that difference;
* ``jerk_rms_m_s3`` — RMS of the second difference of the true speed (comfort);
* ``end_reason`` — goal, fall, collision, blocked (the simulated user gave up) or timeout;
  ``held_by`` — for a timeout, what held the chair at the last step it stood still: ``user`` (stick
  released), ``shield`` (a safety reflex overrode the stick), ``controller`` (the command differed from
  the stick otherwise), ``stuck`` (the stick's command was executed and the chair did not move) or
  ``none`` (it never stood still);
* ``interventions`` — onsets of a safety reflex overriding the driver (policy ``step_info()["shield"]``);
  ``intervention_spells`` — the same onsets, with those that come less than ``spell_gap_s`` (1.0 s)
  after the shield last acted joined into one spell: a shield flag that toggles every tick or two while
  the executed command stays the same (a residual that copies a holding reflex, which the shield then
  re-decides) counts once, as the driver feels it; a reflex that lets go for 1 s and acts again counts
  twice. The chair's 1 m/s² ramp needs about that long to hand a perceptible change back to the driver.

:func:`aggregate` turns a list of them into per-controller figures with 95 % percentile-bootstrap
intervals (seeded; rates per km are ratio estimators resampled by episode). ``falls_collisions_per_km``
(the safety target) counts both kinds of event: (falls + collisions) / km, = falls_per_km +
collisions_per_km, with its own interval (drawn after every other one, so theirs do not change);
``intervention_spells_per_km`` draws after it, for the same reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from classic.errors import ConfigError


@dataclass(frozen=True)
class MetricConf:
    violation_margin_m: float = 0.10
    agree_tol: float = 0.10
    override_tol: float = 0.25
    chair_half_width_m: float = 0.35
    v_full_m_s: float = 1.0
    omega_full_rad_s: float = 1.0
    dt_s: float = 0.1
    spell_gap_s: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise ConfigError(f"MetricConf.dt_s must be > 0, got {self.dt_s!r}")
        if not (math.isfinite(self.spell_gap_s) and self.spell_gap_s >= 0.0):
            raise ConfigError(f"MetricConf.spell_gap_s must be finite and >= 0, got {self.spell_gap_s!r}")

    @property
    def spell_gap_steps(self) -> int:
        """Steps without the shield after which its next onset starts a new spell."""
        return max(1, round(self.spell_gap_s / self.dt_s))


class EpisodeMeter:
    """Accumulates one episode's metrics step by step (module docstring)."""

    def __init__(self, conf: MetricConf, edge_kinds: tuple[str, str], half_width_m: float):
        self.conf = conf
        self.edges = edge_kinds  # (right, left): drop / wall / flush
        self.half = half_width_m
        self.n = 0
        self.lat2 = 0.0
        self.min_clear = math.inf
        self.violation_steps = 0
        self.agree = self.overridden = 0
        self.follow2 = 0.0
        self.v: list[float] = []
        self.interventions = 0
        self.spells = 0
        self._last_shield_step: int | None = None  # the last step the shield acted on
        self.distance = 0.0
        self._xy: tuple[float, float] | None = None
        self.held_by = "none"

    def start(self, info: dict) -> None:
        self._xy = (info["x_m"], info["y_m"])
        self.v.append(info["v_m_s"])

    def step(self, info: dict, stick: tuple[float, float], command: tuple[float, float], step_info: dict) -> None:
        c = self.conf
        self.n += 1
        x, y = info["x_m"], info["y_m"]
        self.distance += math.hypot(x - self._xy[0], y - self._xy[1])
        self._xy = (x, y)
        lat = info["lateral_m"]
        self.lat2 += lat * lat
        clear = math.inf
        if self.edges[0] != "flush":
            clear = min(clear, self.half + lat - c.chair_half_width_m)
        if self.edges[1] != "flush":
            clear = min(clear, self.half - lat - c.chair_half_width_m)
        self.min_clear = min(self.min_clear, clear)
        self.violation_steps += clear < c.violation_margin_m
        ev = (
            (command[0] - stick[0] * c.v_full_m_s) / c.v_full_m_s,
            (command[1] - stick[1] * c.omega_full_rad_s) / c.omega_full_rad_s,
        )
        e = math.hypot(*ev)
        self.follow2 += e * e
        self.agree += e <= c.agree_tol
        self.overridden += e > c.override_tol
        self.v.append(info["v_m_s"])
        if abs(info["v_m_s"]) < 0.05 and abs(info.get("omega_rad_s", 0.0)) < 0.05:
            self.held_by = self._holder(stick, e, step_info)
        if step_info.get("shield", False):
            last = self._last_shield_step
            gap = math.inf if last is None else self.n - last - 1  # steps without the shield before this
            self.interventions += gap >= 1
            self.spells += gap >= c.spell_gap_steps
            self._last_shield_step = self.n

    def _holder(self, stick: tuple[float, float], follow_error: float, step_info: dict) -> str:
        """What holds the chair still this step (see ``held_by``)."""
        if abs(stick[0]) < 0.05 and abs(stick[1]) < 0.05:
            return "user"
        if follow_error > self.conf.override_tol:
            return "shield" if step_info.get("shield", False) else "controller"
        return "stuck"

    def result(self, info: dict) -> dict:
        c, n = self.conf, max(self.n, 1)
        gx, gy = info["goal_xy_m"]
        v = np.asarray(self.v)
        jerk = np.diff(v, 2) / c.dt_s**2 if len(v) >= 3 else np.zeros(1)
        return {
            "success": bool(info["reached_goal"]),
            "fell": bool(info["fall"]),
            "collided": bool(info["collision"]),
            "falls": int(info["fall"]),
            "collisions": int(info["collision"]),
            "distance_m": self.distance,
            "time_s": info["t_s"],
            "min_clearance_m": self.min_clear if math.isfinite(self.min_clear) else None,
            "margin_violation_s": self.violation_steps * c.dt_s,
            "cross_track_rms_m": math.sqrt(self.lat2 / n),
            "final_error_m": math.hypot(info["x_m"] - gx, info["y_m"] - gy),
            "agreement": self.agree / n,
            "overridden": self.overridden / n,
            "follow_rms": math.sqrt(self.follow2 / n),
            "jerk_rms_m_s3": float(np.sqrt(np.mean(jerk * jerk))),
            "interventions": self.interventions,
            "intervention_spells": self.spells,
            "events": list(info.get("events", ())),  # what ended it: "fall:hole:right_wheel", ...
            "end_reason": info.get("end_reason") or "timeout",
            "held_by": self.held_by if (info.get("end_reason") or "timeout") == "timeout" else None,
        }


# ------------------------------------------------------------------------------------------ bootstrap
def bootstrap_ci(
    data: np.ndarray,
    stat: Callable[[np.ndarray], float],
    rng: np.random.Generator,
    n_boot: int = 2000,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``stat`` over the rows of ``data`` (resampled with replacement)."""
    data = np.asarray(data, dtype=float)
    n = len(data)
    if n == 0:
        return (math.nan, math.nan)
    idx = rng.integers(0, n, size=(n_boot, n))
    stats = np.array([stat(data[i]) for i in idx])
    stats = stats[np.isfinite(stats)]
    if len(stats) == 0:
        return (math.nan, math.nan)
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def _mean(rows: np.ndarray) -> float:
    return float(np.mean(rows[:, 0])) if len(rows) else math.nan


def per_km(rows: np.ndarray) -> float:
    """Σ column 0 per km of Σ column 1 (m): a ratio estimator; NaN with no distance."""
    km = rows[:, 1].sum() / 1000.0
    return float(rows[:, 0].sum() / km) if km > 0 else math.nan


MEANS = (
    "success",
    "min_clearance_m",
    "margin_violation_s",
    "cross_track_rms_m",
    "final_error_m",
    "rest_error_m",
    "rest_to_route_end_m",
    "agreement",
    "overridden",
    "follow_rms",
    "jerk_rms_m_s3",
)
RATES = (("falls_per_km", "falls"), ("collisions_per_km", "collisions"), ("interventions_per_km", "interventions"))


def aggregate(episodes: Sequence[dict], seed: int = 0, n_boot: int = 2000) -> dict:
    """Figures of one controller's episodes, each with its 95 % bootstrap interval (``NAME_ci``)."""
    rng = np.random.default_rng(seed)
    out: dict = {"episodes": len(episodes)}
    for key in MEANS:
        vals = np.array([[e[key]] for e in episodes if e.get(key) is not None], dtype=float).reshape(-1, 1)
        out[key] = _mean(vals)
        out[f"{key}_ci"] = list(bootstrap_ci(vals, _mean, rng, n_boot))
    dist = np.array([e["distance_m"] for e in episodes], dtype=float)
    for name, key in RATES:
        rows = np.stack([np.array([e[key] for e in episodes], dtype=float), dist], axis=1)
        out[name] = per_km(rows)
        out[f"{name}_ci"] = list(bootstrap_ci(rows, per_km, rng, n_boot))
    bad = np.array([[e["fell"] or e["collided"]] for e in episodes], dtype=float).reshape(-1, 1)
    out["fall_or_collision_rate"] = _mean(bad)
    out["fall_or_collision_rate_ci"] = list(bootstrap_ci(bad, _mean, rng, n_boot))
    times = np.array([[e["time_s"]] for e in episodes if e["success"]], dtype=float).reshape(-1, 1)
    out["time_to_goal_s"] = _mean(times)
    out["time_to_goal_s_ci"] = list(bootstrap_ci(times, _mean, rng, n_boot))
    clear = [e["min_clearance_m"] for e in episodes if e["min_clearance_m"] is not None]
    out["min_clearance_worst_m"] = min(clear) if clear else None
    events = np.array([e["falls"] + e["collisions"] for e in episodes], dtype=float)
    rows = np.stack([events, dist], axis=1)
    out["falls_collisions_per_km"] = per_km(rows)
    out["falls_collisions_per_km_ci"] = list(bootstrap_ci(rows, per_km, rng, n_boot))
    # drawn last, so that no interval above changes from the reports made before it existed; None for
    # records from before it (their spells were not counted)
    out["intervention_spells_per_km"], out["intervention_spells_per_km_ci"] = None, [None, None]
    if all("intervention_spells" in e for e in episodes):
        rows = np.stack([np.array([e["intervention_spells"] for e in episodes], dtype=float), dist], axis=1)
        out["intervention_spells_per_km"] = per_km(rows)
        out["intervention_spells_per_km_ci"] = list(bootstrap_ci(rows, per_km, rng, n_boot))
    out["distance_km"] = float(dist.sum() / 1000.0)
    out["errors"] = int(sum(1 for e in episodes if e.get("error")))
    out["falls"] = int(sum(e["falls"] for e in episodes))
    out["collisions"] = int(sum(e["collisions"] for e in episodes))
    # the names of the brief
    out["jerk_rms"], out["jerk_rms_ci"] = out["jerk_rms_m_s3"], out["jerk_rms_m_s3_ci"]
    return out
