"""Export a trained residual (SB3 PPO ``.zip``) to ONNX for chairs without torch.

The exported graph is the policy's deterministic action: observation (B, N) float32 -> the mean of the
Gaussian, i.e. ``action_net(mlp_extractor.forward_actor(features(obs)))`` - the correction ``delta`` that
:func:`policies.residual.compose` adds to the base arbitration (clipping stays outside the graph, in
the same numpy code for both backends). What the model's action means (residual bounds,
base) goes into the graph's metadata (:data:`policies.residual.SPEC_KEY`), so the ONNX file runs as trained.
:func:`export_onnx` checks the file with ``onnx.checker`` and
compares onnxruntime with torch on probe observations; it raises if they differ by more than ``atol``.
"""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path

import numpy as np

from classic.errors import ConfigError
from deploy.model_check import sha256_of
from policies.contract import OBS_SIZE

log = logging.getLogger(__name__)

OPSET = 17


def _actor_module(sb3_policy):
    import torch

    class Actor(torch.nn.Module):
        def __init__(self, policy):
            super().__init__()
            self.features = policy.features_extractor
            self.mlp = policy.mlp_extractor
            self.action_net = policy.action_net

        def forward(self, obs):
            return self.action_net(self.mlp.forward_actor(self.features(obs)))

    return Actor(sb3_policy).eval()


def probe_observations(n: int = 256, seed: int = 0) -> np.ndarray:
    """Observations to compare backends on: uniform in the contract's box [-1, 1]^N plus its corners."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1.0, 1.0, (n, OBS_SIZE)).astype(np.float32)
    return np.vstack(
        [
            obs,
            np.zeros((1, OBS_SIZE), np.float32),
            np.ones((1, OBS_SIZE), np.float32),
            -np.ones((1, OBS_SIZE), np.float32),
        ]
    )


def export_onnx(model_path: str | Path, out_path: str | Path, atol: float = 1e-5) -> dict:
    """Write the ONNX twin of ``model_path`` and its ``<name>.sha256`` (sha256sum format, checked by the
    chair's runtime at start-up: deploy.model_check); returns {"out", "max_abs_diff", "probes", "bytes",
    "sha256", "spec"}."""
    import onnx
    import onnxruntime as ort
    import torch

    from policies.residual import SPEC_KEY, TorchModel

    src = Path(model_path)
    if src.suffix.lower() != ".zip" or not src.is_file():
        raise ConfigError(f"export: expected an existing stable-baselines3 .zip, got {src}")
    out = Path(out_path)
    if not out.parent.is_dir():
        raise ConfigError(f"export: no such directory {out.parent}")
    torch_model = TorchModel(src)
    actor = _actor_module(torch_model.model.policy)
    dummy = torch.zeros(1, OBS_SIZE, dtype=torch.float32)
    with warnings.catch_warnings():  # the TorchScript exporter (the dynamo one needs onnxscript)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            actor,
            (dummy,),
            str(out),
            input_names=["obs"],
            output_names=["delta"],
            dynamic_axes={"obs": {0: "batch"}, "delta": {0: "batch"}},
            opset_version=OPSET,
            dynamo=False,
        )
    graph = onnx.load(str(out))
    onnx.helper.set_model_props(graph, {SPEC_KEY: json.dumps(torch_model.spec)})
    onnx.checker.check_model(graph)
    onnx.save(graph, str(out))
    probes = probe_observations()
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"obs": probes})[0]
    want = torch_model.deltas(probes)
    diff = float(np.max(np.abs(got - want)))
    if not diff <= atol:
        raise ConfigError(f"export: ONNX and torch differ by {diff:.3g} > {atol:g}")
    digest = sha256_of(out)
    out.with_name(out.name + ".sha256").write_text(f"{digest}  {out.name}\n")  # the chair checks it at start-up
    log.info("exported %s -> %s (max |onnx - torch| = %.3g over %d probes)", src, out, diff, len(probes))
    return {
        "out": str(out),
        "max_abs_diff": diff,
        "probes": len(probes),
        "bytes": out.stat().st_size,
        "sha256": digest,
        "spec": torch_model.spec,
    }


__all__ = ["OPSET", "export_onnx", "probe_observations"]
