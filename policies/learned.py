"""``learned``: the shipped (or any) residual shared-control model as a Policy - the factory everyone calls.

``make_policy(spec=None, conf=None, shield=None)`` returns a :class:`policies.residual.ResidualPolicy`:

* ``spec`` None: the shipped model (:data:`DEFAULT_MODEL`, or ``$WHEELNAV_LEARNED_MODEL`` when set -
  how ``wheelnav evaluate``'s spawned workers are pointed at a candidate checkpoint);
* ``spec`` a path: that ``.zip`` (stable-baselines3, needs torch) or ``.onnx`` (onnxruntime) file;
* ``spec`` a deploy ``ControllerChoice`` (the deploy runtime's ``CONTROLLERS["learned"]`` factory,
  ``factory(choice)``): the model in ``choice.policy`` (when empty: the shipped model's ONNX export, so a
  chair needs no torch and the 10 Hz tick no torch latency spikes - per call median 0.14 ms, p99 4.6 ms
  with torch vs 0.013 / 0.034 ms with onnxruntime, same actions to 1e-7), the classical stack
  of ``choice.classical`` in the semi-autonomous mode, and ``choice.params`` (only ``shield``: bool,
  default True) - unknown keys are rejected.

``conf`` is the :class:`policies.contract.SharedConf` (the classical stack fitted to the chair or the
simulated env, the contract, the shield); ``shield`` overrides ``conf.shield``. Loaded models are
cached per file, so an evaluation that builds a policy per episode loads the network once per process.
torch / SB3 / onnxruntime are imported only when a model is loaded.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from pathlib import Path
from typing import Any

from classic.errors import ConfigError
from policies.contract import SharedConf
from policies.residual import ResidualModel, ResidualPolicy, load_model

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
DEFAULT_MODEL = PRETRAINED_DIR / "residual_ppo.zip"
"""The shipped SB3 model; its ONNX export sits beside it (``residual_ppo.onnx``)."""
DEFAULT_ONNX = PRETRAINED_DIR / "residual_ppo.onnx"
ENV_VAR = "WHEELNAV_LEARNED_MODEL"


def default_model_path() -> Path:
    """``$WHEELNAV_LEARNED_MODEL`` if set, else the shipped zip (its ONNX twin when torch is missing)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR])
    if not _has_torch() and DEFAULT_ONNX.is_file():
        return DEFAULT_ONNX
    return DEFAULT_MODEL


def _has_torch() -> bool:
    import importlib.util

    return importlib.util.find_spec("torch") is not None and importlib.util.find_spec("stable_baselines3") is not None


@functools.lru_cache(maxsize=8)
def _cached(path: str, mtime_ns: int) -> ResidualModel:
    return load_model(path)


def cached_model(path: str | Path) -> ResidualModel:
    """:func:`policies.residual.load_model`, once per (file, modification time) per process."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"no such model file: {p}")
    return _cached(str(p.resolve()), p.stat().st_mtime_ns)


def _from_choice(choice) -> tuple[Path | None, SharedConf, bool | None]:
    params: dict[str, Any] = dict(getattr(choice, "params", {}) or {})
    unknown = set(params) - {"shield"}
    if unknown:
        raise ConfigError(
            f"controller.params: the learned controller takes only 'shield', got {', '.join(sorted(unknown))}"
        )
    shield = params.get("shield")
    if shield is not None and not isinstance(shield, bool):
        raise ConfigError(f"controller.params.shield must be true or false, got {shield!r}")
    ctl = dataclasses.replace(choice.classical, mode="semi_autonomous")
    path = Path(choice.policy) if getattr(choice, "policy", None) else deploy_model_path()
    return path, SharedConf(controller=ctl), shield


def deploy_model_path() -> Path:
    """The model a chair runs when its config names none: ``$WHEELNAV_LEARNED_MODEL`` if set, else the
    shipped ONNX export (else the shipped zip)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR])
    return DEFAULT_ONNX if DEFAULT_ONNX.is_file() else DEFAULT_MODEL


def make_policy(spec=None, conf: SharedConf | None = None, shield: bool | None = None) -> ResidualPolicy:
    """The learned residual policy (module docstring)."""
    path: Path | None
    if spec is None or isinstance(spec, str | os.PathLike):
        path = Path(spec) if spec is not None else None
    elif hasattr(spec, "classical") and hasattr(spec, "policy"):
        path, choice_conf, choice_shield = _from_choice(spec)
        conf = conf or choice_conf
        shield = choice_shield if shield is None else shield
    else:
        raise ConfigError(f"learned policy: expected a model path or a ControllerChoice, got {spec!r}")
    conf = conf or SharedConf()
    if shield is not None:
        conf = dataclasses.replace(conf, shield=bool(shield))
    model = cached_model(path or default_model_path())
    policy = ResidualPolicy(model, conf)
    policy.name = "learned" if conf.shield else "learned-noshield"
    return policy


__all__ = [
    "DEFAULT_MODEL",
    "DEFAULT_ONNX",
    "ENV_VAR",
    "PRETRAINED_DIR",
    "cached_model",
    "default_model_path",
    "make_policy",
]
