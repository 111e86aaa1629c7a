"""policies.braking: the hand-written braking residual (the learned residual's headroom baseline)."""

from __future__ import annotations

import numpy as np
import pytest

from classic.errors import ConfigError
from policies.braking import BrakeConf, BrakingModel
from policies.contract import OBS_INDEX as IX
from policies.contract import OBS_SIZE, SECTORS, ContractConf, decode_action
from policies.residual import ResidualConf, compose

CONTRACT = ContractConf()


def obs(**metres) -> np.ndarray:
    """An observation with nothing detected and no margin known, then the given fields in metres."""
    o = np.zeros(OBS_SIZE, np.float32)
    for k in range(SECTORS):
        o[IX[f"positive_{k}"]] = o[IX[f"negative_{k}"]] = 1.0  # nothing within obstacle_range_m
    o[IX["mrdd"]] = o[IX["mrdg"]] = 1.0
    o[IX["stick_forward"]] = 1.0
    for name, m in metres.items():
        scale = CONTRACT.margin_scale_m if name.startswith("mrd") else CONTRACT.obstacle_range_m
        o[IX[name]] = m / scale
    return o


@pytest.mark.parametrize("field", ["positive_0", "positive_3", "negative_6"])
def test_brakes_within_near_m_of_any_sector_only(field):
    model = BrakingModel()
    np.testing.assert_array_equal(model.delta(obs(**{field: 1.9})), [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(model.delta(obs(**{field: 2.1})), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(model.delta(obs()), [0.0, 0.0, 0.0])


@pytest.mark.parametrize("side", ["mrdd", "mrdg"])
def test_brakes_below_the_curb_margin(side):
    model = BrakingModel()
    assert model.braking(obs(**{side: 0.25})) and not model.braking(obs(**{side: 0.35}))


def test_the_executed_residual_is_the_configured_speed_and_alpha_is_the_classical_one():
    model = BrakingModel(BrakeConf(dv_m_s=0.2))
    o = obs(positive_2=1.0)
    blend = decode_action(compose(o, model.delta(o), ResidualConf()), CONTRACT)
    assert blend.dv_m_s == pytest.approx(-0.2) and blend.domega_rad_s == 0.0
    assert blend.alpha == 0.0  # stick deflected: the classical arbitration gives the user the chair
    batch = model.deltas(np.stack([o, obs()]))
    np.testing.assert_allclose(batch, [[0.0, -0.2 / CONTRACT.dv_max_m_s, 0.0], [0.0, 0.0, 0.0]], rtol=1e-6)


def test_bad_settings_are_config_errors_and_the_controller_is_registered():
    with pytest.raises(ConfigError):
        BrakeConf(near_m=-1.0)
    with pytest.raises(ConfigError, match="residual bound"):
        BrakingModel(BrakeConf(dv_m_s=0.5))
    from train.evaluation.evaluate import resolve_controllers

    assert resolve_controllers("classical,brake") == ("classical", "brake")
