"""The hostile virtual devices (deploy.virtual.profile) and the virtual user's reaction to a stop."""

from __future__ import annotations

import numpy as np
import pytest
from test_virtual_chair import rig

from classic.errors import ConfigError
from deploy.drivers import sick_protocol as sp
from deploy.virtual.chair import VirtualChair
from deploy.virtual.person import StopReaction
from deploy.virtual.profile import PROFILES, profile


def test_stop_reaction_lets_go_waits_and_drives_on():
    p = StopReaction(notice_s=0.5, release_s=1.5)
    t = np.arange(0.0, 5.0, 0.1)
    held = [p.stick(float(x), 0.8, 0.0, motors_zero=x < 3.0) for x in t]  # the chair stopped until 3 s
    fwd = np.array([h[0] for h in held])
    assert np.all(fwd[t < 0.45] == 0.8)  # noticed after 0.5 s
    assert np.all(fwd[(t > 0.55) & (t < 1.95)] == 0.0)  # let go for 1.5 s
    assert fwd[np.argmin(np.abs(t - 2.1))] == 0.8  # tries again
    assert np.all(fwd[(t > 2.55) & (t < 3.95)] == 0.0)  # still stopped at 2.5 s: let go once more
    assert np.all(fwd[t > 4.05] == 0.8) and p.releases == 2


def test_stop_reaction_never_lets_go_of_a_moving_chair_or_a_neutral_stick():
    p = StopReaction()
    for k in range(50):
        assert p.stick(k * 0.1, 0.8, 0.2, motors_zero=False) == (0.8, 0.2)
        assert p.stick(k * 0.1, 0.0, 0.0, motors_zero=True) == (0.0, 0.0)
    assert p.releases == 0


def test_unknown_profile_is_a_config_error():
    with pytest.raises(ConfigError, match="hostile"):
        profile("nasty")
    assert PROFILES["easy"].pace_bytes is False and PROFILES["hostile"].pace_bytes is True


@pytest.fixture
def hostile(tmp_path):
    chair = VirtualChair(tmp_path, "thesis-square", seed=2, profile="hostile")
    yield chair
    chair.close()


def test_the_drivers_bring_the_hostile_devices_up(hostile):
    chair = hostile
    clock, devs = rig(chair)
    scans, ok_at = [], None
    for _ in range(120):
        now = clock.now()
        scans += [(now, s) for s in devs["laser"].poll(now)]
        devs["gps"].poll(now)
        devs["drive"].poll(now)
        devs["drive"].drive(0.0, 0.0, now)
        if ok_at is None and all(d.health(now).ok for d in devs.values()):
            ok_at = now
        clock.sleep(0.1)
    assert ok_at is not None and 3.0 < ok_at < 10.0  # after the LMS' 3 s boot and the probe
    lms = devs["laser"]
    assert lms.lms_baud == 9600  # found at its power-up rate, streaming
    assert chair.sick.units == sp.UNITS_MM and chair.sick.config_writes == 1  # delivered in cm: rewritten
    assert chair.sick.baud == 38400 and lms.status_fault is None  # the info bits are no fault
    late = [t for t, _ in scans if t > ok_at + 1.0]
    assert len(late) >= 0.8 * 10 * (clock.now() - ok_at - 1.0)  # ~10 Hz at 38400 baud, paced
    t_rx, s = scans[-1]
    assert 372 * 10 / 38400 - 1e-6 <= t_rx - s.t_s <= 0.2 + 1e-6  # stamped at the start of its 97 ms on the wire
    assert devs["gps"].config_state == "verified" and devs["gps"].pgrmc_writes == 1 and chair.gps.nv_writes == 1
    assert not devs["gps"].pgrme_seen and devs["gps"].latest(clock.now())[0].hdop is not None
    assert devs["drive"].refused is None and devs["drive"].joystick_fault is None  # AI3/AI4 at 0 mV: unused
