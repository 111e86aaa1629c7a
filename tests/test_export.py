"""train.export / wheelnav export: the ONNX graph gives the torch policy's actions (<= 1e-5) on probe
observations and inside a pybullet episode, for a randomly weighted network and for the shipped model."""

from __future__ import annotations

import numpy as np
import pytest

from classic.errors import ConfigError
from policies.contract import OBS_SIZE
from policies.learned import DEFAULT_MODEL, DEFAULT_ONNX
from policies.residual import OnnxModel, ResidualPolicy, TorchModel, load_model
from train.export import export_onnx, probe_observations
from wheelnav.cli import main


@pytest.fixture(scope="module")
def random_model(tmp_path_factory):
    """The training architecture with every weight random (a zero last layer would hide errors)."""
    import torch
    from test_residual import _zero_init_model

    model = _zero_init_model()
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.5)
    path = tmp_path_factory.mktemp("export") / "random.zip"
    model.save(str(path))
    return path


def test_onnx_equals_torch_on_probes(random_model, tmp_path):
    out = tmp_path / "random.onnx"
    res = export_onnx(random_model, out)
    assert res["max_abs_diff"] <= 1e-5 and out.stat().st_size < 1_000_000
    t, o = load_model(random_model), load_model(out)
    assert isinstance(t, TorchModel) and isinstance(o, OnnxModel)
    obs = probe_observations(500, seed=3)
    want = t.deltas(obs)
    assert np.abs(want).max() > 0.1  # a non-trivial network
    assert np.max(np.abs(o.deltas(obs) - want)) <= 1e-5
    # one by one (the chair's path) as in a batch
    assert np.max(np.abs(np.stack([o.delta(x) for x in obs[:20]]) - want[:20])) <= 1e-5
    # the hash the chair checks at start-up is written beside the export, and it is this file's
    from deploy.model_check import check_model, shipped_hash

    assert shipped_hash(out) == res["sha256"] == check_model(out)


def test_onnx_and_torch_drive_the_same_episode(random_model, tmp_path):
    from wheelenv.env import SidewalkEnv
    from wheelenv.shared_control import shared_conf_for

    out = tmp_path / "random.onnx"
    export_onnx(random_model, out)
    env = SidewalkEnv("thesis-line", "cooperative")
    try:
        pt = ResidualPolicy(load_model(random_model), shared_conf_for(env))
        po = ResidualPolicy(load_model(out), shared_conf_for(env))
        env.reset(seed=2)
        pt.reset(env.route, env.start_pose, env.t_s)
        po.reset(env.route, env.start_pose, env.t_s)
        for _ in range(40):
            a = pt.step(env.frame)
            b = po.step(env.frame)
            assert abs(a.v_m_s - b.v_m_s) <= 1e-5 and abs(a.omega_rad_s - b.omega_rad_s) <= 1e-5
            env.step_command(a)
    finally:
        env.close()


def test_shipped_onnx_is_the_shipped_zip():
    assert DEFAULT_MODEL.is_file() and DEFAULT_ONNX.is_file(), "the shipped model or its ONNX export is missing"
    obs = probe_observations(300, seed=7)
    t, o = load_model(DEFAULT_MODEL), load_model(DEFAULT_ONNX)
    assert np.max(np.abs(t.deltas(obs) - o.deltas(obs))) <= 1e-5
    assert DEFAULT_MODEL.stat().st_size < 1_000_000 and DEFAULT_ONNX.stat().st_size < 1_000_000


def test_cli_export(random_model, tmp_path, capsys):
    out = tmp_path / "cli.onnx"
    assert main(["export", "--onnx", "--model", str(random_model), "--out", str(out)]) == 0
    assert '"max_abs_diff"' in capsys.readouterr().out and out.is_file()
    assert main(["export", "--onnx", "--model", str(tmp_path / "none.zip")]) == 2
    with pytest.raises(ConfigError):
        load_model(tmp_path / "cli.txt")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ConfigError):
        load_model(bad)
    assert load_model(out).session.get_inputs()[0].shape[-1] == OBS_SIZE
