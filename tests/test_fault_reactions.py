"""deploy.virtual.faults: attribution of reactions to overlapping faults and the safe-state timing,
on synthetic runtime ticks and ground truth (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest

from deploy.virtual.faults import FaultConf, Trace, fault_reactions, names_fault

DT = 0.1


def tick(t, state, reasons=(), cap=None, source="navigator"):
    return {
        "t_s": t,
        "decision": {"state": state, "reasons": list(reasons), "speed_cap_m_s": cap},
        "raw": {"source": source},
    }


def timeline(spans):
    """Ticks every DT from (start, end, state, reasons, cap) spans; 'run' elsewhere up to 30 s."""
    out = []
    for k in range(300):
        t = round(k * DT, 6)
        span = next((s for s in spans if s[0] <= t < s[1]), None)
        out.append(tick(t, *span[2:]) if span else tick(t, "run"))
    return out


def braking_trace(t_brake, v0=1.0, decel=2.0):
    """The applied command and true speed: v0 until t_brake, then falling at ``decel`` (the true speed
    one period behind)."""
    t = np.round(np.arange(0, 30, DT), 6)
    cmd = np.where(t < t_brake, v0, np.maximum(0.0, v0 - decel * (t - t_brake + DT)))
    v = np.concatenate([[v0], cmd[:-1]])
    return Trace(t, np.cumsum(v) * DT, v, cmd)


def test_a_fault_meeting_another_fault_s_stop_gets_its_own_reaction_not_the_other_s():
    laser = FaultConf("port_pulled", 10.0, 3.0, {"device": "laser"})
    gps = FaultConf("gps_outage", 11.0, 5.0, {"mode": "silent"})
    ticks = timeline(
        [
            (10.1, 13.5, "stop", ("laser not healthy: read failed",)),
            (13.5, 14.0, "hold", ("faults cleared: stick to neutral to resume",)),
            (14.0, 18.0, "degraded", ("GPS: fix stale (3.00 s > 1.00 s)",), 0.4),
        ]
    )
    r_laser, r_gps = fault_reactions([laser, gps], ticks, braking_trace(10.1), 0.0, emergency_decel_m_s2=2.0)
    assert r_laser["attributed"] and r_laser["reaction"] == "stop" and r_laser["detect_s"] == pytest.approx(0.1)
    assert r_gps["attributed"] and r_gps["reaction"] == "degraded" and r_gps["detect_s"] == pytest.approx(3.0)
    # the stop came first after the GPS onset too, but it names the laser: not the GPS fault's
    assert "laser" not in "; ".join(r_gps["reasons"])


def test_a_reaction_naming_another_device_is_reported_unattributed():
    joystick = FaultConf("joystick_stuck", 10.0, 3.0)
    ticks = timeline([(10.5, 12.0, "stop", ("laser stale (0.40 s > 0.30 s)",))])
    (r,) = fault_reactions([joystick], ticks, braking_trace(10.5), 0.0, emergency_decel_m_s2=2.0)
    assert not r["attributed"] and r["reaction"] == "stop"
    assert names_fault(joystick, ["motor controller: joystick forward input AI1 frozen at 4100 mV"])


def test_the_safe_state_is_the_emergency_braking_in_force_and_rest_comes_later():
    laser = FaultConf("laser_frozen", 10.0, 3.0, {"mode": "silent"})
    ticks = timeline([(10.4, 13.0, "stop", ("laser stale (0.40 s > 0.30 s)",))])
    (r,) = fault_reactions([laser], ticks, braking_trace(10.4), 0.0, emergency_decel_m_s2=2.0)
    assert r["time_to_safe_s"] == pytest.approx(0.4)  # the first braking step reaches the motors
    assert r["time_to_rest_s"] == pytest.approx(0.4 + 0.5, abs=DT + 1e-9)  # 1 m/s at 2 m/s², true speed a tick behind
    slow = braking_trace(10.4, decel=0.8)  # a jerk-free but normal-decel stop is not the emergency one
    (r2,) = fault_reactions([laser], ticks, slow, 0.0, emergency_decel_m_s2=2.0)
    assert r2["time_to_safe_s"] > 1.0  # safe only once under the creep speed
