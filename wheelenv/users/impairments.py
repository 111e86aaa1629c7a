"""How an impaired hand turns the intended stick position into the one the joystick reads.

Each impairment is a small seeded class with a frozen conf: ``reset(t_s)`` then, once per control tick,
``apply(t_s, stick) -> stick`` on a (forward, turn) numpy pair. Models are written in continuous time
(rates in Hz, durations in s) so they hold at any tick rate; ``active`` tells whether the impairment is
acting at the last tick (for the env's ``info``).

- Lag: reaction delay; the hand acts on what the user intended ``delay_s`` ago (a ring buffer).
- LaggyPilot / NoisyPilot: the synthetic pilots of Reddy, Dragan & Levine 2018 ("Shared Autonomy via
  Deep RL"): repeat the previous action, or take a uniformly random one, with probability ``prob`` per
  tick (defaults 0.8 and 0.3 — our choice, in the spirit of that paper).
- Drift: a steady steering bias.
- Inattention: spells (exponential durations) with no correction: the stick holds its last value or
  sits at centre, and no new hazard is noticed (``wheelenv.users.perception``).
- Misjudge: the clearance the driver keeps is biased low (:class:`MisjudgeConf`; ``wheelenv.users.driver``
  applies it; low vision is ``perception.LowVisionConf``).
- Tremor: band-limited noise (Butterworth band-pass of white noise, 3-8 Hz by default, generated at
  ``internal_hz`` between ticks), scaled to an RMS stick amplitude. A 10 Hz loop sees it aliased, as a
  real 10 Hz joystick reader would.
- Spasm: Poisson-onset bursts of full deflection (|stick| = 1) in a random direction.
- Dropout: the user lets go (Poisson onsets): the stick returns to neutral.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import signal

NEUTRAL = np.zeros(2)


def _p_event(rate_hz: float, dt_s: float) -> float:
    """Probability of at least one Poisson event of ``rate_hz`` in ``dt_s``."""
    return 1.0 - math.exp(-rate_hz * max(dt_s, 0.0))


def _check_range(name: str, lo_hi: tuple[float, float], lo_min: float = 0.0) -> None:
    lo, hi = lo_hi
    if not lo_min <= lo <= hi:
        raise ValueError(f"{name} must satisfy {lo_min} <= low <= high, got {lo_hi}")


@dataclass(frozen=True)
class LagConf:
    delay_s: float = 0.8
    """Reaction delay (0.3-1.5 s in people with slowed reactions)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.delay_s <= 10.0:
            raise ValueError(f"delay_s {self.delay_s} must be in [0, 10] s")


@dataclass(frozen=True)
class LaggyPilotConf:
    prob: float = 0.8
    """Probability per tick of repeating the previous action (Reddy et al. 2018's laggy pilot)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.prob <= 1.0:
            raise ValueError(f"prob {self.prob} must be in [0, 1]")


@dataclass(frozen=True)
class NoisyPilotConf:
    prob: float = 0.3
    """Probability per tick of a uniformly random stick (Reddy et al. 2018's noisy pilot)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.prob <= 1.0:
            raise ValueError(f"prob {self.prob} must be in [0, 1]")


@dataclass(frozen=True)
class DriftConf:
    turn_bias: float = 0.15
    """Added to the turn axis (+ = pulls left)."""
    forward_bias: float = 0.0


@dataclass(frozen=True)
class MisjudgeConf:
    """Misjudged clearance: the gap the user keeps from a hazard is biased low (applied by the driver)."""

    clearance_bias_m: float = -0.15
    """Added to the driver's kept and least clearances (m; clipped at 0)."""

    def __post_init__(self) -> None:
        if not -1.0 <= self.clearance_bias_m <= 0.0:
            raise ValueError(f"clearance_bias_m {self.clearance_bias_m} must be in [-1, 0] m")


@dataclass(frozen=True)
class InattentionConf:
    mean_attentive_s: float = 8.0
    mean_spell_s: float = 1.5
    hold: Literal["last", "centre"] = "last"

    def __post_init__(self) -> None:
        if not (self.mean_attentive_s > 0.0 and self.mean_spell_s > 0.0):
            raise ValueError("mean_attentive_s and mean_spell_s must be > 0")


@dataclass(frozen=True)
class TremorConf:
    band_hz: tuple[float, float] = (3.0, 8.0)
    amplitude: float = 0.15
    """RMS stick deflection added on each axis (before the axis gains)."""
    axis_gains: tuple[float, float] = (1.0, 1.0)
    """(forward, turn) multipliers."""
    order: int = 2
    internal_hz: float = 100.0

    def __post_init__(self) -> None:
        lo, hi = self.band_hz
        if not 0.0 < lo < hi < self.internal_hz / 2.0:
            raise ValueError(f"band_hz {self.band_hz} must satisfy 0 < low < high < internal_hz/2")
        if self.amplitude < 0.0 or self.order < 1:
            raise ValueError("amplitude must be >= 0 and order >= 1")


@dataclass(frozen=True)
class SpasmConf:
    rate_hz: float = 0.1
    duration_s: tuple[float, float] = (0.2, 0.5)

    def __post_init__(self) -> None:
        if self.rate_hz < 0.0:
            raise ValueError("rate_hz must be >= 0")
        _check_range("duration_s", self.duration_s)


@dataclass(frozen=True)
class DropoutConf:
    rate_hz: float = 0.05
    duration_s: tuple[float, float] = (1.0, 4.0)

    def __post_init__(self) -> None:
        if self.rate_hz < 0.0:
            raise ValueError("rate_hz must be >= 0")
        _check_range("duration_s", self.duration_s)


class Impairment:
    """Base: seeded state, the last tick time, ``active`` at the last tick."""

    def __init__(self, conf, rng: np.random.Generator):
        self.conf = conf
        self.rng = rng
        self.active = False
        self._t: float | None = None

    def reset(self, t_s: float) -> None:
        self.active = False
        self._t = t_s

    def _dt(self, t_s: float) -> float:
        dt = 0.0 if self._t is None else t_s - self._t
        self._t = t_s
        return max(dt, 0.0)

    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class Lag(Impairment):
    def reset(self, t_s: float) -> None:
        super().reset(t_s)
        self._buf: collections.deque[tuple[float, np.ndarray]] = collections.deque()

    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        self._buf.append((t_s, np.array(stick, dtype=float)))
        due = t_s - self.conf.delay_s + 1e-9
        while len(self._buf) > 1 and self._buf[1][0] <= due:
            self._buf.popleft()
        self.active = True
        t0, value = self._buf[0]
        return value.copy() if t0 <= due else NEUTRAL.copy()  # nothing seen long enough ago yet


class LaggyPilot(Impairment):
    def reset(self, t_s: float) -> None:
        super().reset(t_s)
        self._prev: np.ndarray | None = None

    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        repeat = self.rng.random() < self.conf.prob
        self.active = bool(repeat and self._prev is not None)
        out = self._prev.copy() if self.active else np.array(stick, dtype=float)
        self._prev = out
        return out


class NoisyPilot(Impairment):
    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        noisy = self.rng.random() < self.conf.prob
        random_stick = self.rng.uniform(-1.0, 1.0, size=2)
        self.active = bool(noisy)
        return random_stick if noisy else np.array(stick, dtype=float)


class Drift(Impairment):
    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        self.active = True
        return stick + np.array([self.conf.forward_bias, self.conf.turn_bias])


class Inattention(Impairment):
    def reset(self, t_s: float) -> None:
        super().reset(t_s)
        self._held = NEUTRAL.copy()
        self._last = NEUTRAL.copy()

    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        dt = self._dt(t_s)
        mean = self.conf.mean_spell_s if self.active else self.conf.mean_attentive_s
        if self.rng.random() < _p_event(1.0 / mean, dt):
            self.active = not self.active
            if self.active:
                self._held = self._last.copy() if self.conf.hold == "last" else NEUTRAL.copy()
        out = self._held.copy() if self.active else np.array(stick, dtype=float)
        self._last = out
        return out


class Tremor(Impairment):
    """Band-passed white noise, drawn and filtered ``BLOCK`` samples ahead (one scipy call per block).

    The raw noise is buffered, not only its filtered values: a reset restarts the filter from rest on
    the remaining raw samples, so the output is the same, sample for sample, as drawing and filtering
    each tick's samples at that tick (the Generator's normals do not depend on how they are chunked).
    """

    BLOCK = 256

    def __init__(self, conf: TremorConf, rng: np.random.Generator):
        super().__init__(conf, rng)
        self._sos = signal.butter(conf.order, conf.band_hz, btype="bandpass", fs=conf.internal_hz, output="sos")
        impulse = np.zeros(int(20 * conf.internal_hz))
        impulse[0] = 1.0
        gain = float(np.sqrt(np.sum(signal.sosfilt(self._sos, impulse) ** 2)))
        self._scale = conf.amplitude / gain  # unit white noise -> output RMS = amplitude
        self._gains = np.asarray(conf.axis_gains, dtype=float)
        self._raw = np.empty((0, 2))
        """White noise drawn but not yet consumed, (M, 2)."""

    def reset(self, t_s: float) -> None:
        super().reset(t_s)
        self._zi = np.zeros((self._sos.shape[0], 2, 2))  # filter state after the buffered samples
        self._filtered, self._zi = self._filter(self._raw, np.zeros_like(self._zi))
        self._value = NEUTRAL.copy()
        self._advance(int(2.0 * self.conf.internal_hz))  # start in the filter's steady state
        self._carry = 0.0

    def _filter(self, w: np.ndarray, zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if len(w) == 0:
            return np.empty((0, 2)), zi
        return signal.sosfilt(self._sos, w, axis=0, zi=zi)

    def _advance(self, n: int) -> None:
        if n <= 0:
            return
        if n > len(self._raw):  # draw (and filter) ahead
            w = self.rng.normal(0.0, self._scale, size=(max(self.BLOCK, n - len(self._raw)), 2))
            y, self._zi = self._filter(w, self._zi)
            self._raw = np.concatenate([self._raw, w])
            self._filtered = np.concatenate([self._filtered, y])
        self._value = self._filtered[n - 1]
        self._raw, self._filtered = self._raw[n:], self._filtered[n:]

    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        steps = self._dt(t_s) * self.conf.internal_hz + self._carry
        n = math.floor(steps + 1e-9)
        self._carry = steps - n
        self._advance(min(n, int(10 * self.conf.internal_hz)))
        self.active = self.conf.amplitude > 0.0
        return stick + self._gains * self._value


class _Bursts(Impairment):
    """Poisson-onset bursts of a random duration in ``conf.duration_s``."""

    def reset(self, t_s: float) -> None:
        super().reset(t_s)
        self._until = -math.inf

    def _in_burst(self, t_s: float) -> bool:
        dt = self._dt(t_s)
        if t_s >= self._until and self.rng.random() < _p_event(self.conf.rate_hz, dt):
            self._until = t_s + float(self.rng.uniform(*self.conf.duration_s))
            self._start_burst()
        self.active = t_s < self._until
        return self.active

    def _start_burst(self) -> None:
        pass


class Spasm(_Bursts):
    def reset(self, t_s: float) -> None:
        super().reset(t_s)
        self._dir = NEUTRAL.copy()

    def _start_burst(self) -> None:
        a = self.rng.uniform(-math.pi, math.pi)
        self._dir = np.array([math.cos(a), math.sin(a)])

    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        return self._dir.copy() if self._in_burst(t_s) else stick


class Dropout(_Bursts):
    def apply(self, t_s: float, stick: np.ndarray) -> np.ndarray:
        return NEUTRAL.copy() if self._in_burst(t_s) else stick


ORDER: tuple[tuple[str, type[Impairment]], ...] = (
    ("lag", Lag),
    ("laggy_pilot", LaggyPilot),
    ("drift", Drift),
    ("inattention", Inattention),
    ("noisy_pilot", NoisyPilot),
    ("tremor", Tremor),
    ("spasm", Spasm),
    ("dropout", Dropout),
)
"""The order the impairments act in: perception/decision first, the hand's motor faults last."""
