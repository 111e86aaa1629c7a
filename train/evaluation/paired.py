"""Paired comparison of controllers on the same seeded episodes (``wheelnav compare``).

``wheelnav evaluate`` runs every controller on the same worlds, users and noise (episode i has seed
S + i), so two controllers can be compared episode by episode rather than only by their intervals:
of the episodes where exactly one of the two had a fall or collision, how many went each way. Under
"no difference" each such discordant episode is a fair coin, so the two-sided exact sign test (a
binomial test, McNemar's exact test) gives the p-value. Pairing removes the variance between
episodes, which is most of it: two controllers whose 95 % intervals overlap can still differ clearly.

Input: the JSON Lines files of ``wheelnav evaluate --episodes-out`` (one record per episode,
:data:`train.evaluation.records.EPISODE_KEYS`), from one run or several (a checkpoint evaluated today against
the classical stack evaluated last week), paired by (scenario, user, seed).
"""

from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

from scipy.stats import binomtest

from classic.errors import ConfigError
from train.evaluation.metrics import aggregate

NO_LAST_LINE = "-nolastline"
"""Suffix of a controller's name in records run without the last line of defence (``last_line: false``)."""
REQUIRED_KEYS = ("controller", "scenario", "user", "seed", "falls", "collisions", "success")


@dataclass(frozen=True)
class PairedCount:
    """One binary outcome of ``other`` against ``reference`` on their shared episodes.

    ``gained``: episodes where ``other`` has the outcome and ``reference`` not; ``lost``: the reverse;
    ``p``: two-sided exact sign test on gained against lost (1.0 when there is no discordant episode).
    """

    gained: int
    lost: int
    p: float


@dataclass(frozen=True)
class PairedComparison:
    """``other`` against ``reference`` on ``episodes`` shared episodes: events (a fall or a collision)
    and success (the user's goal reached); rates are per episode over the shared episodes. ``spells``:
    episodes where ``other`` took over the stick in more intervention spells than ``reference``
    (gained) or in fewer (lost), the cooperative-user test; None when a record has no spell count."""

    reference: str
    other: str
    episodes: int
    event_rate_reference: float
    event_rate_other: float
    events: PairedCount
    success_rate_reference: float
    success_rate_other: float
    success: PairedCount
    spells: PairedCount | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def sign_test_p(gained: int, lost: int) -> float:
    """Two-sided exact sign test: the probability, with a fair coin over ``gained + lost`` discordant
    episodes, of a split at least as uneven as the one seen (capped at 1)."""
    n = gained + lost
    return 1.0 if n == 0 else float(binomtest(min(gained, lost), n, 0.5).pvalue)


def load_episodes(paths: list[str | Path]) -> list[dict]:
    """Read ``--episodes-out`` JSON Lines files; a missing file, a line that is not a JSON object with
    :data:`REQUIRED_KEYS`, or the same (controller, scenario, user, seed) twice is a ConfigError that
    names the file and line (nothing is silently dropped)."""
    records: list[dict] = []
    seen: dict[tuple, str] = {}
    for path in map(Path, paths):
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise ConfigError(f"cannot read episodes file {path}: {exc}") from exc
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            where = f"{path}:{number}"
            try:
                record = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ConfigError(f"{where}: not JSON ({exc.msg})") from exc
            if not isinstance(record, dict) or any(k not in record for k in REQUIRED_KEYS):
                raise ConfigError(f"{where}: an episode record needs {', '.join(REQUIRED_KEYS)}")
            if record.get("last_line") is False:  # wheelnav evaluate --no-last-line
                record["controller"] = f"{record['controller']}{NO_LAST_LINE}"
            key = (record["controller"], *episode_key(record))
            if key in seen:
                raise ConfigError(f"{where}: episode {key} already read from {seen[key]}")
            seen[key] = where
            records.append(record)
    return records


def episode_key(record: dict) -> tuple:
    """What makes two controllers' episodes the same episode: scenario, user and seed."""
    return (record["scenario"], record["user"], int(record["seed"]))


def episode_events(record: dict) -> int:
    """Falls + collisions of one episode record (an errored episode's missing counts are 0)."""
    return int(record["falls"] or 0) + int(record["collisions"] or 0)


def had_event(record: dict) -> bool:
    """A fall or a collision ended or marked the episode (an errored episode counts as neither)."""
    return episode_events(record) > 0


def by_controller(records: list[dict]) -> dict[str, dict[tuple, dict]]:
    """Each controller's episodes by :func:`episode_key`, those that errored (``error`` set) left out."""
    index: dict[str, dict[tuple, dict]] = {}
    for r in records:
        if not r.get("error"):
            index.setdefault(r["controller"], {})[episode_key(r)] = r
    return index


def compare(records: list[dict] | dict, reference: str, other: str) -> PairedComparison:
    """``other`` against ``reference`` on the episodes both ran (``records``, or their
    :func:`by_controller` index); ConfigError when they share none. Episodes that errored in either are
    left out of the pairing."""
    index = records if isinstance(records, dict) else by_controller(records)
    for name in (reference, other):
        if name not in index:
            have = ", ".join(sorted(index))
            raise ConfigError(f"no episodes of controller {name!r} (have: {have})")
    ref, oth = index[reference], index[other]
    shared = sorted(set(ref) & set(oth))
    if not shared:
        raise ConfigError(f"{reference!r} and {other!r} share no episode (scenario, user, seed)")
    pairs = [(ref[k], oth[k]) for k in shared]
    n = len(pairs)

    def count(outcome) -> tuple[float, float, PairedCount]:
        a = [outcome(r) for r, _ in pairs]
        b = [outcome(o) for _, o in pairs]
        gained = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
        lost = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
        return sum(a) / n, sum(b) / n, PairedCount(gained, lost, sign_test_p(gained, lost))

    ev_ref, ev_oth, events = count(had_event)
    su_ref, su_oth, success = count(lambda r: bool(r["success"]))
    return PairedComparison(reference, other, n, ev_ref, ev_oth, events, su_ref, su_oth, success, _spells(pairs))


def _spells(pairs: list[tuple[dict, dict]]) -> PairedCount | None:
    """More / fewer intervention spells of the second of each pair (None if a record lacks the count)."""
    if not all(r.get("intervention_spells") is not None for pair in pairs for r in pair):
        return None
    diffs = [int(o["intervention_spells"]) - int(r["intervention_spells"]) for r, o in pairs]
    more, fewer = sum(d > 0 for d in diffs), sum(d < 0 for d in diffs)
    return PairedCount(more, fewer, sign_test_p(more, fewer))


def compare_all(records: list[dict], reference: str) -> list[PairedComparison]:
    """Every other controller in ``records`` against ``reference``, in the order first seen."""
    names = list(dict.fromkeys(r["controller"] for r in records))
    if reference not in names:
        raise ConfigError(f"no episodes of controller {reference!r} (have: {', '.join(names)})")
    index = by_controller(records)
    return [compare(index, reference, name) for name in names if name != reference]


def markdown_table(comparisons: list[PairedComparison]) -> str:
    """The comparisons as a Markdown table (events: fewer is better; success: more is better)."""
    head = (
        "| controller | against | episodes | event rate | events gained / lost | p | success | "
        "success gained / lost | p | spells more / fewer | p |\n" + "|---" * 11 + "|"
    )
    rows = [
        f"| {c.other} | {c.reference} | {c.episodes} "
        f"| {c.event_rate_other:.3f} vs {c.event_rate_reference:.3f} "
        f"| +{c.events.gained} / -{c.events.lost} | {c.events.p:.3g} "
        f"| {c.success_rate_other:.3f} vs {c.success_rate_reference:.3f} "
        f"| +{c.success.gained} / -{c.success.lost} | {c.success.p:.3g} "
        + ("| - | - |" if c.spells is None else f"| {c.spells.gained} / {c.spells.lost} | {c.spells.p:.3g} |")
        for c in comparisons
    ]
    return "\n".join([head, *rows])


SUMMARY_COLUMNS = (
    ("episodes", "episodes", "{:d}"),
    ("km", "distance_km", "{:.2f}"),
    ("falls", "falls", "{:d}"),
    ("collisions", "collisions", "{:d}"),
    ("falls/km", "falls_per_km", "{:.2f}"),
    ("(falls+collisions)/km", "falls_collisions_per_km", "{:.2f}"),
    ("episodes with a fall or collision", "fall_or_collision_rate", "{:.0%}"),
    ("success", "success", "{:.2f}"),
    ("agreement", "agreement", "{:.2f}"),
    ("overridden", "overridden", "{:.2f}"),
    ("interventions/km", "interventions_per_km", "{:.0f}"),
    ("spells/km", "intervention_spells_per_km", "{:.1f}"),
)
"""The columns of :func:`summary_table` (header, key of :func:`train.evaluation.metrics.aggregate`, format)."""


def summarise_records(records: list[dict], seed: int = 0) -> dict[str, dict]:
    """Each controller's figures over its records (errored episodes left out), with the 95 % bootstrap
    intervals of :func:`train.evaluation.metrics.aggregate` (seeded by ``seed`` and the controller's name, so a
    controller's row does not depend on which other records are read with it, nor in what order): the
    figures of one evaluation run as several (seeds 0-99 and 100-199), or of its records re-read later.
    The intervals are their own draw, so they may differ from the evaluation's report in the last digit;
    the counts and means are the same."""
    out: dict[str, dict] = {}
    for name, episodes in by_controller(records).items():
        rows = [
            {**r, "fell": int(r["falls"] or 0) > 0, "collided": int(r["collisions"] or 0) > 0}
            for _, r in sorted(episodes.items())
        ]
        out[name] = aggregate(rows, seed=seed + zlib.crc32(name.encode()))
    return out


def _summary_cell(fmt: str, value, ci) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "-"
    text = fmt.format(value)
    if ci and all(c is not None and c == c for c in ci):
        text += f" [{fmt.format(ci[0]).rstrip('%')}, {fmt.format(ci[1]).rstrip('%')}]"
    return text


def summary_table(summary: dict[str, dict]) -> str:
    """:func:`summarise_records` as a Markdown table, one row per controller (the README's columns)."""
    head = "| controller | " + " | ".join(h for h, _, _ in SUMMARY_COLUMNS) + " |"
    rows = [head, "|---" * (len(SUMMARY_COLUMNS) + 1) + "|"]
    for name, m in summary.items():
        cells = [_summary_cell(fmt, m.get(key), m.get(f"{key}_ci")) for _, key, fmt in SUMMARY_COLUMNS]
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)
