"""Errors of the simulated sensors (GPS receiver, wheel encoders)."""

from __future__ import annotations

from classic.errors import WheelnavError


class SensorError(WheelnavError):
    """Bad input to a simulated sensor (shadow outside [0, 1], time running backwards, dt <= 0)."""
