"""The joystick on the RoboteQ's analog inputs: calibration and plausibility (ISO 7176-14 style).

:class:`AxisCal` maps one axis' mV to a deflection in [-1, 1]; :class:`JoystickCheck` says why a
reading is not believable, in this order:

- out of window: an input outside ``min_mv``..``max_mv`` (a broken wire or a disabled input reads
  0 mV, a short ~5 V);
- tracks disagreeing: an axis with a second track (``AxisCal.redundant_channel``, the complementary
  output of a dual-track potentiometer or Hall sensor) whose two deflections differ by more than the
  tolerance;
- frozen: a deflected axis whose raw mV has not changed at all for ``frozen_s`` (a real input through
  a 12-bit ADC flickers by a 1.2 mV step or more between conversions; one value for a second is a
  stuck potentiometer, a frozen converter or a controller repeating its last conversion). A neutral
  axis is not checked (a centred stick may read one value for ever).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from deploy.drivers.base import DriverConfigError


@dataclass(frozen=True)
class AxisCal:
    """One joystick axis on an analog input: centre and full-deflection span in mV, sign."""

    channel: int = 1
    centre_mv: float = 2500.0
    span_mv: float = 2000.0
    """mV from centre to full deflection."""
    sign: int = 1
    min_mv: float = 250.0
    """Lowest plausible reading (mV); below it the input is broken or disabled (0 mV)."""
    max_mv: float = 4750.0
    """Highest plausible reading (mV); above it the input is shorted to the supply (~5 V)."""
    redundant_channel: int | None = None
    """Analog input of the axis' second track (a dual-track potentiometer or Hall sensor), None if it
    has none. It reads ``redundant_sign`` times the deflection about the same centre and span
    (-1: the complementary track of most wheelchair joysticks, whose two outputs sum to 2 x centre)."""
    redundant_sign: int = -1

    def __post_init__(self) -> None:
        if self.channel < 1 or self.span_mv <= 0 or self.sign not in (-1, 1) or self.redundant_sign not in (-1, 1):
            raise DriverConfigError(f"joystick axis: bad calibration {self}")
        if self.redundant_channel is not None and not (1 <= self.redundant_channel != self.channel):
            raise DriverConfigError(f"joystick axis {self.channel}: redundant_channel must be another input >= 1")
        lo, hi = self.centre_mv - self.span_mv, self.centre_mv + self.span_mv
        if not self.min_mv <= lo or not hi <= self.max_mv or self.min_mv >= self.max_mv:
            raise DriverConfigError(
                f"joystick axis {self.channel}: plausibility window {self.min_mv}..{self.max_mv} mV must hold the "
                f"full deflection range {lo}..{hi} mV"
            )

    def plausible(self, mv: float) -> bool:
        return self.min_mv <= mv <= self.max_mv

    def raw(self, mv: float) -> float:
        """Deflection in [-1, 1] before the deadband."""
        return max(-1.0, min(1.0, self.sign * (mv - self.centre_mv) / self.span_mv))

    def redundant_raw(self, mv: float) -> float:
        """Deflection the second track reads (``redundant_sign`` applied), before the deadband."""
        return max(-1.0, min(1.0, self.redundant_sign * self.sign * (mv - self.centre_mv) / self.span_mv))

    def value(self, mv: float, deadband: float) -> float:
        """Axis in [-1, 1]: 0 inside the deadband, rising continuously from it to ±1 at full span."""
        x = self.raw(mv)
        if abs(x) <= deadband:
            return 0.0
        return math.copysign((abs(x) - deadband) / (1.0 - deadband), x)


class JoystickCheck:
    """``fault(values, now_s) -> str | None`` for each ``?AI`` reply (mV per input, 1-based channels)."""

    def __init__(self, forward: AxisCal, turn: AxisCal, deadband: float, frozen_s: float, tolerance: float):
        self.axes = (("forward", forward), ("turn", turn))
        self.deadband, self.frozen_s, self.tolerance = deadband, frozen_s, tolerance
        self._held: dict[int, tuple[int, float]] = {}
        """Analog input -> (its last raw mV, since when it has read exactly that)."""

    def reset(self) -> None:
        """A new session (the controller may have been power-cycled)."""
        self._held = {}

    def fault(self, values: tuple[int, ...], now_s: float) -> str | None:
        """Why this reading is not believable (module doc), None if it is."""
        bad = [
            f"joystick {name} input AI{ch} reads {values[ch - 1]} mV, outside "
            f"{cal.min_mv:.0f}..{cal.max_mv:.0f} mV (broken wire or disabled input?)"
            for name, cal in self.axes
            for ch in (cal.channel, cal.redundant_channel)
            if ch is not None and not cal.plausible(values[ch - 1])
        ]
        if not bad:
            bad = [why for name, cal in self.axes if (why := self._axis(name, cal, values, now_s))]
        return "; ".join(bad) or None

    def _axis(self, name: str, cal: AxisCal, values: tuple[int, ...], now_s: float) -> str | None:
        mv = values[cal.channel - 1]
        x = cal.raw(mv)
        if cal.redundant_channel is not None:
            mv2 = values[cal.redundant_channel - 1]
            x2 = cal.redundant_raw(mv2)
            if abs(x - x2) > self.tolerance:
                return (
                    f"joystick {name} tracks disagree: AI{cal.channel} {mv} mV reads {x:+.2f}, "
                    f"AI{cal.redundant_channel} {mv2} mV reads {x2:+.2f} (tolerance {self.tolerance:.2f})"
                )
        last = self._held.get(cal.channel)
        if last is None or last[0] != mv or abs(x) <= self.deadband:
            self._held[cal.channel] = (mv, now_s)
            return None
        if self.frozen_s > 0 and now_s - last[1] >= self.frozen_s:
            return (
                f"joystick {name} input AI{cal.channel} frozen at {mv} mV for {self.frozen_s:.1f} s or more "
                "while deflected (no ADC noise at all: stuck potentiometer or frozen converter?)"
            )
        return None


__all__ = ["AxisCal", "JoystickCheck"]
