"""The safety critic of :mod:`policies.safety_filter`: rollouts, labels, supervised fit, the model file.

``wheelnav train-critic`` runs three steps:

1. **Rollouts** (:func:`train.critic_rollouts.collect`): SharedControl-v0 episodes drawn as
   ``wheelnav train`` draws them (:class:`train.train.RandomisedEnv`: scenarios, ``train`` users, GPS
   presets, chair parameters) under the ``imitate`` base (the classical stack's command) plus
   exploration: a per-episode level of first-order autoregressive noise on the residual's Δv and Δω
   (``noise_levels``, correlation time ``noise_tau_s``) and the shield on in a share ``shield_share`` of
   the episodes. Each step keeps the observation, the command the chair executed (after the shield: the
   critic judges what was driven) and whether a fall or collision happened.
2. **Labels** (:func:`label`): a step is positive when a fall or collision happens within the next
   ``horizon_s`` (itself included). The last ``horizon_s`` of an episode cut by the time limit are
   dropped: nobody knows what followed them.
3. **Fit** (:func:`fit`): a tanh MLP on ``[obs, v / v_full, ω / ω_full]``, binary cross-entropy with the
   positives weighted to balance the classes, Adam, whole episodes held out for validation (ROC AUC,
   the share of steps above the threshold, the share of events flagged beforehand).

The labelled risk is that of the behaviour policy: the filter drives more carefully than the rollouts
did after the step it judges, so the critic overestimates the filter's own risk (a conservative error).
Counterfactual rows (:mod:`train.counterfactual`: every candidate tried from the same state) label the
candidates themselves; the fit weighs them against the behaviour rows by ``cf_weight``.
"""

from __future__ import annotations

import itertools
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from classic.errors import ConfigError
from policies.contract import OBS_SIZE
from policies.residual import action_spec
from policies.safety_filter import (
    CONTROL_DT_S,
    FILTER_RESIDUAL,
    WIDE,
    InteractionHistory,
    mlp_risk,
    save_filter,
)
from train.counterfactual import cf_holdout_metrics
from train.critic_rollouts import branch_rows, collect, load_rollouts, merge_rollouts, progress_bar

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CriticConf:
    """What ``wheelnav train-critic`` collects and fits (SI units)."""

    episodes: int = 400
    workers: int = 2
    seed: int = 0
    max_steps: int | None = None
    """Cut every rollout after this many control steps (None: the env's own time limit)."""
    noise_levels: tuple[float, ...] = (0.0, 0.15, 0.4)
    """Std of the residual noise on Δv (m/s) and Δω (x 1.5 rad/s), one level drawn per episode."""
    noise_tau_s: float = 1.0
    shield_share: float = 0.5
    horizon_s: float = 2.0
    hidden: tuple[int, ...] = (64, 64)
    epochs: int = 40
    batch_size: int = 2048
    learning_rate: float = 1e-3
    weight_decay: float = 1e-5
    holdout_share: float = 0.2
    cf_weight: float = 1.0
    """Total loss weight of the counterfactual rows against the behaviour rows' 1 (:func:`sample_weights`)."""
    threshold: float = 0.5
    """Risk above which the filter replaces the base command (a probability under the balanced loss)."""
    speed_scales: tuple[float, ...] = (1.0, 0.7, 0.4, 0.0)
    """The filter's candidates: (s x v, s x ω + dω) for each scale s and each of ``turn_offsets_rad_s``."""
    turn_offsets_rad_s: tuple[float, ...] = (-0.6, -0.3, 0.0, 0.3, 0.6)
    history_taus_s: tuple[float, ...] = ()
    """Time constants (s) of the critic's :class:`policies.safety_filter.InteractionHistory` (none: it
    reads each observation alone). Not with counterfactual rows (a branch row has no past)."""
    hold_s: float = 0.0
    """Once the filter acts it refuses the base command for this long (s)."""

    def __post_init__(self) -> None:
        if self.episodes < 2 or self.workers < 1 or self.epochs < 1:
            raise ConfigError("CriticConf: episodes >= 2, workers >= 1, epochs >= 1")
        if not (self.horizon_s > 0.0 and self.noise_tau_s > 0.0):
            raise ConfigError("CriticConf: horizon_s and noise_tau_s must be > 0")
        if not (0.0 <= self.shield_share <= 1.0 and 0.0 < self.holdout_share < 1.0):
            raise ConfigError("CriticConf: shield_share in [0, 1], holdout_share in (0, 1)")
        if not 0.0 < self.threshold < 1.0:
            raise ConfigError(f"CriticConf.threshold must be in (0, 1), got {self.threshold}")
        if not (self.hold_s >= 0.0 and all(t > 0.0 for t in self.history_taus_s)):
            raise ConfigError("CriticConf: hold_s >= 0 and history time constants > 0 s")

    @property
    def horizon_steps(self) -> int:
        return max(1, round(self.horizon_s / CONTROL_DT_S))


# ------------------------------------------------------------------------------------------ labels
def label(event: np.ndarray, truncated: bool, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(y, keep) of one episode: y[t] = an event at a step in [t, t + horizon); keep drops the last
    ``horizon`` steps of an episode cut by the time limit."""
    e = np.asarray(event, bool)
    n = len(e)
    y = np.zeros(n, bool)
    for t in np.flatnonzero(e):
        y[max(0, t - horizon + 1): t + 1] = True
    keep = np.ones(n, bool)
    if truncated:
        keep[max(0, n - horizon):] = False
    return y, keep


def dataset(rollouts: list[dict], horizon: int, history_taus_s=()) -> dict[str, np.ndarray]:
    """Stacked ``x``, ``y``, ``episode`` (index), ``plain`` (the episode had no noise and the shield on:
    the classical stack as it ships) and ``cf`` (a counterfactual row, :mod:`train.counterfactual`) arrays
    of the kept steps of ``rollouts`` followed by their counterfactual rows. With ``history_taus_s`` each
    row also holds the :class:`policies.safety_filter.InteractionHistory` after its step."""
    history = InteractionHistory(history_taus_s) if history_taus_s else None
    xs, ys, eps, plain, cf = [], [], [], [], []
    for r in rollouts:
        y, keep = label(r["event"], r["truncated"], horizon)
        bx, by = branch_rows(r)
        x = r["x"]
        if history is not None:
            if len(by):
                raise ConfigError("a critic with a history cannot learn from counterfactual rows")
            x = np.concatenate([x, history.features(x[:, :OBS_SIZE])], axis=1)
        for x_part, y_part, is_cf in ((x[keep], y[keep], False), (bx, by, True)):
            if not len(y_part):
                continue
            xs.append(x_part)
            ys.append(y_part)
            eps.append(np.full(len(y_part), r["index"], np.int64))
            plain.append(np.full(len(y_part), r["noise"] == 0.0 and r["shield"], bool))
            cf.append(np.full(len(y_part), is_cf, bool))
    if not xs:
        raise ConfigError("no rollouts to learn from")
    return {"x": np.concatenate(xs), "y": np.concatenate(ys), "episode": np.concatenate(eps),
            "plain": np.concatenate(plain), "cf": np.concatenate(cf)}


def sample_weights(y: np.ndarray, cf: np.ndarray, cf_weight: float) -> np.ndarray:
    """Per-row loss weights (mean 1): the behaviour rows and the counterfactual rows each weigh 1 and
    ``cf_weight`` in total, split equally between their positives and their negatives."""
    w = np.zeros(len(y), np.float64)
    for group, mass in ((~cf, 1.0), (cf, cf_weight)):
        for cls in (y, ~y):
            cell = group & cls
            if cell.any():
                w[cell] = mass / cell.sum()
    return (w * len(w) / w.sum()).astype(np.float32)


# ------------------------------------------------------------------------------------------ fit
def roc_auc(y: np.ndarray, score: np.ndarray) -> float | None:
    """Area under the ROC curve (the Mann-Whitney statistic, ties half); None with one class only."""
    from scipy.stats import rankdata

    y = np.asarray(y, bool)
    n1, n0 = int(y.sum()), int((~y).sum())
    if n1 == 0 or n0 == 0:
        return None
    r = rankdata(score)
    return float((r[y].sum() - n1 * (n1 + 1) / 2.0) / (n1 * n0))


def fit(data: dict[str, np.ndarray], conf: CriticConf, progress: bool = True):
    """(layers, metrics): the critic trained on the training episodes, measured on the held-out ones."""
    import torch

    torch.manual_seed(conf.seed)
    torch.set_num_threads(max(1, conf.workers))
    rng = np.random.default_rng([conf.seed, 13])
    episodes = np.unique(data["episode"])
    held = rng.choice(episodes, size=max(1, round(conf.holdout_share * len(episodes))), replace=False)
    is_held = np.isin(data["episode"], held)
    x_tr, y_tr = data["x"][~is_held], data["y"][~is_held]
    cf = data.get("cf", np.zeros(len(data["y"]), bool))
    w_tr = sample_weights(y_tr, cf[~is_held], conf.cf_weight)
    if not y_tr.any():
        raise ConfigError("the training rollouts hold no fall or collision: collect more episodes")
    sizes = [data["x"].shape[1], *conf.hidden, 1]
    mods = []
    for a, b in itertools.pairwise(sizes):
        mods += [torch.nn.Linear(a, b), torch.nn.Tanh()]
    net = torch.nn.Sequential(*mods[:-1])
    loss_fn = torch.nn.BCEWithLogitsLoss(reduction="none")
    opt = torch.optim.Adam(net.parameters(), lr=conf.learning_rate, weight_decay=conf.weight_decay)
    xt, yt, wt = torch.as_tensor(x_tr), torch.as_tensor(y_tr.astype(np.float32)), torch.as_tensor(w_tr)
    gen = torch.Generator().manual_seed(conf.seed)
    bar = progress_bar(conf.epochs, "fit", progress)
    for _ in range(conf.epochs):
        order = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for i in range(0, len(xt), conf.batch_size):
            idx = order[i:i + conf.batch_size]
            opt.zero_grad()
            loss = (loss_fn(net(xt[idx]).squeeze(-1), yt[idx]) * wt[idx]).mean()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        bar.set_postfix(loss=f"{total / len(xt):.4f}")
        bar.update(1)
    bar.close()
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    layers = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in linears]
    metrics = {"train_steps": len(x_tr), "train_positive": int(y_tr.sum()),
               **holdout_metrics(layers, data, is_held, conf)}
    return layers, metrics


SWEEP = (0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.98)
"""Thresholds the held-out metrics are also given at (``holdout_sweep``)."""


def holdout_metrics(layers, data: dict[str, np.ndarray], is_held: np.ndarray, conf: CriticConf) -> dict:
    """On the held-out episodes: ROC AUC; at the threshold (and at each of :data:`SWEEP`) the share of
    steps above it (all, and of the ``plain`` episodes: how often the filter would act on the stack as it
    ships) and the events with a step above it within the horizon before."""
    cf = data.get("cf", np.zeros(len(data["y"]), bool))
    rows = is_held & ~cf
    x, y, ep = data["x"][rows], data["y"][rows], data["episode"][rows]
    plain = data["plain"][rows]
    p = mlp_risk(layers, x)
    event_eps = np.unique(ep[y])

    def at(threshold: float) -> dict:
        flagged = p > threshold
        caught = sum(bool(flagged[(ep == e) & y].any()) for e in event_eps)
        return {"flagged_share": float(flagged.mean()) if len(y) else None,
                "plain_flagged_share": float(flagged[plain].mean()) if plain.any() else None,
                "events_flagged": int(caught)}

    own = at(conf.threshold)
    return {"holdout_steps": len(y), "holdout_positive": int(y.sum()), "holdout_auc": roc_auc(y, p),
            "holdout_flagged_share": own["flagged_share"],
            "holdout_plain_flagged_share": own["plain_flagged_share"],
            "holdout_events": len(event_eps), "holdout_events_flagged": own["events_flagged"],
            "holdout_sweep": {str(t): at(t) for t in SWEEP},
            **cf_holdout_metrics(layers, data["x"][is_held & cf], data["y"][is_held & cf],
                                 sorted({conf.threshold, *SWEEP}))}


def filter_meta(conf: CriticConf, stick_full: tuple[float, float]) -> dict:
    """The ``meta`` entry of the model file (:data:`policies.safety_filter.META_KEYS`); ``stick_full``:
    the speed (m/s) and yaw rate (rad/s) of a full stick in the rollouts (the critic's command scale)."""
    return {"horizon_s": conf.horizon_s, "threshold": conf.threshold,
            "speed_scales": list(conf.speed_scales), "turn_offsets_rad_s": list(conf.turn_offsets_rad_s),
            "v_full_m_s": float(stick_full[0]), "omega_full_rad_s": float(stick_full[1]),
            "spec": action_spec(WIDE, FILTER_RESIDUAL), "history_taus_s": list(conf.history_taus_s),
            "hold_s": conf.hold_s}


def train_critic(conf: CriticConf, out_dir: str | Path, rollouts_path: str | Path | None = None,
                 progress: bool = True, branch=None, extra_rollouts=()) -> dict:
    """Collect (with ``branch``, a :class:`train.counterfactual.BranchConf`, with counterfactual labels) or
    read ``rollouts_path``; add the files ``extra_rollouts``
    (:func:`train.critic_rollouts.merge_rollouts`); label, fit; write
    ``rollouts.npz`` (resumed when the same command is run again on the same ``out_dir``),
    ``safety_filter.npz`` and return the summary (counts, timings, held-out metrics)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if rollouts_path is not None:
        rollouts = load_rollouts(rollouts_path)
    else:
        rollouts = collect(conf, progress, checkpoint=out / "rollouts.npz", branch=branch,
                           save_every=10 if branch is not None else 25)
    t_collect = time.perf_counter() - t0
    for extra in extra_rollouts or ():
        rollouts = merge_rollouts(rollouts, load_rollouts(extra))
    data = dataset(rollouts, conf.horizon_steps, conf.history_taus_s)
    t1 = time.perf_counter()
    layers, metrics = fit(data, conf, progress)
    scales = {tuple(r["stick_full"]) for r in rollouts}
    if len(scales) != 1:
        raise ConfigError(f"the rollouts mix stick scales {sorted(scales)}: one critic cannot read them all")
    path = save_filter(out / "safety_filter.npz", layers, filter_meta(conf, scales.pop()))
    steps = int(sum(len(r["event"]) for r in rollouts))
    summary = {"model": str(path), "episodes": len(rollouts), "steps": steps,
               "events": int(sum(int(r["event"].any()) for r in rollouts)),
               "collect_s": round(t_collect, 1), "steps_per_s": round(steps / max(t_collect, 1e-9), 1),
               "fit_s": round(time.perf_counter() - t1, 1), **metrics}
    log.info("safety critic: %s", summary)
    return summary


__all__ = ["CriticConf", "dataset", "fit", "holdout_metrics", "label", "roc_auc", "train_critic"]
