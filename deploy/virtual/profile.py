"""How hard the virtual devices are to please: ``--profile easy`` (the default) or ``hostile``.

``hostile`` turns on what the real devices do and an emulator need not:

- byte pacing: every device's output leaves at its line rate (10 bits a byte at the baud the device
  runs at: a 181-value LMS telegram takes 97 ms at 38400 baud, 388 ms at 9600), a scan that finds
  the line still busy is skipped (as a real LMS streams only as fast as its line allows);
- a host that talks at another baud than the device hears garbage, and so does the device;
- boot delays: the devices are deaf and silent for ``boot_s`` after power-up; the LMS then sends its
  90h power-on telegram and streams at 9600 baud at once (a scanner set to stream at power-up);
- the LMS is strict (92h for what it refuses, the stream stops on a variant change), reports the
  "info" status bits on every telegram and is delivered in cm units (the driver must write mm);
- the RoboteQ echoes with the answers interleaved and its unused analog inputs read 0 mV;
- the GPS is a GPS 18-5Hz: no PGRME, and its PGRMC differs from chair.yaml's (3D only) at power-up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from classic.errors import ConfigError


@dataclass(frozen=True)
class DeviceProfile:
    """The virtual devices' behaviour (module doc); ``easy`` is every field at its default."""

    name: str = "easy"
    pace_bytes: bool = False
    garble_on_baud_mismatch: bool = False
    boot_s: dict[str, float] = field(default_factory=dict)
    """Device -> seconds deaf and silent after power-up."""
    sick_strict: bool = False
    sick_streams_at_power_up: bool = False
    sick_status: int = 0x00
    sick_units_cm: bool = False
    roboteq_interleave_echo: bool = False
    roboteq_unused_inputs_mv: int | None = None
    gps_5hz_no_pgrme: bool = False
    gps_pgrmc_fix_mode: str | None = None

    def boot(self, device: str) -> float:
        return float(self.boot_s.get(device, 0.0))


PROFILES = {
    "easy": DeviceProfile(),
    "hostile": DeviceProfile(
        name="hostile",
        pace_bytes=True,
        garble_on_baud_mismatch=True,
        boot_s={"laser": 3.0, "drive": 0.5, "gps": 1.0},
        sick_strict=True,
        sick_streams_at_power_up=True,
        sick_status=0x01,
        sick_units_cm=True,
        roboteq_interleave_echo=True,
        roboteq_unused_inputs_mv=0,
        gps_5hz_no_pgrme=True,
        gps_pgrmc_fix_mode="3",
    ),
}


def profile(name: str) -> DeviceProfile:
    """The profile called ``name``; ConfigError for an unknown one."""
    if name not in PROFILES:
        raise ConfigError(f"device profile {name!r}: not one of {', '.join(PROFILES)}")
    return PROFILES[name]


__all__ = ["PROFILES", "DeviceProfile", "profile"]
