"""What model file the chair agrees to load: ONNX by default, anything else only when chair.yaml pins it.

A stable-baselines3 ``.zip`` carries cloudpickled objects: ``PPO.load`` runs code from a crafted file.
So the runtime runs an ``.onnx`` model (onnxruntime: a graph, no code) and refuses any other model
file unless ``controller.policy_sha256`` in chair.yaml pins its SHA-256. A pinned hash is checked for
every model, ONNX included; the shipped export (``policies/pretrained/residual_ppo.onnx``) is checked
against the hash shipped beside it (``residual_ppo.onnx.sha256``, ``sha256sum`` format). The file's
hash is logged at start-up and recorded in the session log.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

from classic.errors import ConfigError

log = logging.getLogger(__name__)

CHUNK = 1 << 20


def sha256_of(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(CHUNK):
            h.update(block)
    return h.hexdigest()


def shipped_hash(path: Path) -> str | None:
    """The hash shipped beside ``path`` (``<name>.sha256``, first field), None if there is none."""
    side = path.with_name(path.name + ".sha256")
    if not side.is_file():
        return None
    fields = side.read_text().split()
    return fields[0].lower() if fields else None


def check_model(path: str | Path, pinned_sha256: str | None = None) -> str:
    """Raise :class:`ConfigError` unless the chair may load ``path`` (module doc); returns its hash."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"no such model file: {p}")
    digest = sha256_of(p)
    if pinned_sha256 is not None:
        if digest != pinned_sha256.strip().lower():
            raise ConfigError(
                f"model {p}: sha256 {digest}, but chair.yaml pins controller.policy_sha256 {pinned_sha256}"
            )
        log.info("model %s: sha256 %s (pinned in chair.yaml)", p, digest)
        return digest
    if p.suffix.lower() != ".onnx":
        raise ConfigError(
            f"model {p}: not ONNX; a {p.suffix or 'non-ONNX'} model file can run code when loaded "
            "(an SB3 .zip holds pickled objects): run its ONNX export (wheelnav export --onnx) or pin "
            f"its sha256 in chair.yaml (controller.policy_sha256: {digest})"
        )
    shipped = shipped_hash(p)
    if shipped is not None and shipped != digest:
        raise ConfigError(f"model {p}: sha256 {digest} differs from the shipped {shipped} (corrupted or replaced)")
    log.info("model %s: sha256 %s%s", p, digest, " (matches the shipped hash)" if shipped else "")
    return digest


__all__ = ["check_model", "sha256_of", "shipped_hash"]
