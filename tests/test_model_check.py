"""What model the chair loads: ONNX by default, any other file only when chair.yaml pins its sha256."""

from __future__ import annotations

import dataclasses
import logging

import pytest

from classic.errors import ConfigError
from deploy.config import ControllerChoice
from deploy.model_check import check_model, sha256_of
from deploy.runtime import make_controller
from policies.learned import DEFAULT_MODEL, DEFAULT_ONNX


def test_the_shipped_export_matches_its_shipped_hash_and_is_logged(caplog):
    with caplog.at_level(logging.INFO, logger="deploy.model_check"):
        digest = check_model(DEFAULT_ONNX)
    assert digest == sha256_of(DEFAULT_ONNX) and "matches the shipped hash" in caplog.text and digest in caplog.text


def test_an_sb3_zip_is_refused_unless_pinned():
    with pytest.raises(ConfigError, match=r"not ONNX.*policy_sha256"):
        check_model(DEFAULT_MODEL)
    assert check_model(DEFAULT_MODEL, sha256_of(DEFAULT_MODEL)) == sha256_of(DEFAULT_MODEL)


def test_a_wrong_pin_is_refused_for_onnx_too():
    with pytest.raises(ConfigError, match="pins"):
        check_model(DEFAULT_ONNX, "0" * 64)


def test_a_replaced_shipped_export_is_refused(tmp_path):
    fake = tmp_path / "residual_ppo.onnx"
    fake.write_bytes(DEFAULT_ONNX.read_bytes()[:-1] + b"\x00")
    (tmp_path / "residual_ppo.onnx.sha256").write_text(f"{sha256_of(DEFAULT_ONNX)}  residual_ppo.onnx\n")
    with pytest.raises(ConfigError, match="differs from the shipped"):
        check_model(fake)


def test_the_runtime_runs_onnx_by_default_and_refuses_a_zip_named_in_chair_yaml(monkeypatch):
    monkeypatch.delenv("WHEELNAV_LEARNED_MODEL", raising=False)
    ctl = make_controller(ControllerChoice(name="learned"))
    assert ctl.model_sha256 == sha256_of(DEFAULT_ONNX)
    choice = ControllerChoice(name="learned", policy=str(DEFAULT_MODEL))
    with pytest.raises(ConfigError, match="not ONNX"):
        make_controller(choice)
    pinned = make_controller(dataclasses.replace(choice, policy_sha256=sha256_of(DEFAULT_MODEL)))
    assert pinned.model_sha256 == sha256_of(DEFAULT_MODEL)
