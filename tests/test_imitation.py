"""policies.imitation: the contract action nearest to the classical command (the shield-off bound)."""

from __future__ import annotations

import numpy as np
import pytest

from classic.types import Command
from policies.contract import OBS_INDEX, OBS_SIZE, Blend, ContractConf, blend_command, decode_action
from policies.imitation import ImitationModel
from policies.residual import ResidualConf, compose

CONTRACT = ContractConf()


def obs_of(stick, auto, classical):
    o = np.zeros(OBS_SIZE, np.float32)
    o[[OBS_INDEX["stick_forward"], OBS_INDEX["stick_turn"]]] = stick
    o[[OBS_INDEX["autonomy_v"], OBS_INDEX["autonomy_omega"]]] = auto
    o[[OBS_INDEX["classical_v"], OBS_INDEX["classical_omega"]]] = classical
    return o


def executed(o, contract=CONTRACT):
    model = ImitationModel(contract)
    action = compose(o, model.delta(o), ResidualConf(deadband=contract.deadband))
    user = Command(float(o[0]), float(o[1])) if np.hypot(o[0], o[1]) > contract.deadband else Command.stop()
    auto = Command(float(o[2]), float(o[3]))
    cmd = blend_command(decode_action(action, contract), user, auto, contract)
    return cmd.v_m_s, cmd.omega_rad_s


@pytest.mark.parametrize(
    "stick, auto, classical",
    [
        ((0.7, 0.2), (0.8, 0.0), (0.7, 0.2)),  # the stick drives: α = 0, no residual
        ((0.0, 0.0), (0.8, -0.1), (0.8, -0.1)),  # released: the navigator, α = 1
        ((0.7, 0.0), (0.8, 0.0), (0.4, 0.0)),  # a reflex slows the chair by 0.3 m/s: within the bound
        ((0.6, 0.4), (0.2, -0.4), (0.4, 0.0)),  # α = 0 and a residual of (-0.2, -0.4) reach it
    ],
)
def test_reachable_classical_commands_are_executed_exactly(stick, auto, classical):
    assert executed(obs_of(stick, auto, classical)) == pytest.approx(classical, abs=1e-6)


def test_beyond_the_bounds_the_residual_saturates_toward_the_classical_command():
    # user and navigator both drive on; the classical stack stops and turns in place (a drop ahead)
    v, w = executed(obs_of((0.7, 0.0), (0.8, 0.0), (0.0, 0.5)))
    assert v == pytest.approx(0.7 - CONTRACT.dv_max_m_s) and w == pytest.approx(CONTRACT.domega_max_rad_s)
    wide = ContractConf(dv_max_m_s=1.0)
    assert executed(obs_of((0.7, 0.0), (0.8, 0.0), (0.0, 0.5)), wide) == pytest.approx((0.0, 0.5))


def test_the_action_is_in_the_contract_box():
    rng = np.random.default_rng(0)
    model = ImitationModel()
    for _ in range(500):
        o = rng.uniform(-1, 1, OBS_SIZE).astype(np.float32)
        a = model.action(o)
        assert a.dtype == np.float32 and np.all(np.abs(a) <= 1.0 + 1e-6)
        assert isinstance(decode_action(a, CONTRACT), Blend)


def test_the_base_alpha_is_kept_when_the_residual_alone_reaches_the_command():
    """The label is smooth: α stays the base's (0 with the stick deflected, 1 released) wherever the
    residual can close the gap, and the least-squares α is used only where it gets nearer."""
    model = ImitationModel(ContractConf(dv_max_m_s=1.0, domega_max_rad_s=1.5))
    deflected = model.action(obs_of((0.6, 0.4), (0.2, -0.4), (0.4, 0.0)))
    assert deflected == pytest.approx([-1.0, -0.2, -0.4 / 1.5], abs=1e-6)
    released = model.action(obs_of((0.0, 0.0), (0.8, 0.1), (0.0, 0.5)))
    assert released == pytest.approx([1.0, -0.8, 0.4 / 1.5], abs=1e-6)
    narrow = ImitationModel()  # ±0.3 m/s: α = 0 leaves 0.3 m/s to go, the blend toward a stop gets there
    a = narrow.action(obs_of((0.7, 0.0), (0.0, 0.0), (0.0, 0.0)))
    assert executed(obs_of((0.7, 0.0), (0.0, 0.0), (0.0, 0.0))) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert a[0] > -1.0
