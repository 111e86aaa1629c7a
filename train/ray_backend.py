"""Ray as the distributed engine (the optional ``[ray]`` extra): evaluation episodes as Ray tasks and SB3
environments in Ray actors, on this machine or a cluster (docs/distributed.md).

* :func:`init_ray`: connect to a running cluster (``address`` ``auto`` or ``HOST:PORT``) or start a local
  one (``address`` None, ``num_cpus`` cores).
* :func:`ray_imap`: ``fn(job)`` for each job as one Ray task (one CPU each), yielded as they finish.
  The project's functions are shipped by reference: the workers import this project, so it must be
  installed on every node (``pip install -e '.[ray]'``, same version).
* :class:`train.ray_vec_env.RayVecEnv`: SB3 environments in Ray actors.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from classic.errors import ConfigError

log = logging.getLogger(__name__)


def add_backend_arguments(parser, local_help: str, cpus_from: str) -> None:
    """The ``--backend local|ray`` and ``--ray-address`` options of a command (evaluate, train);
    ``cpus_from``: the option whose value sizes a local Ray."""
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help=f"local: {local_help}; ray: on Ray (pip install -e '.[ray]'; docs/distributed.md)",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="auto|HOST:PORT",
        help=f"with --backend ray: join this Ray cluster (default: start a local one of {cpus_from} CPUs)",
    )


def check_backend_arguments(args) -> None:
    """A one-line error for ``--ray-address`` without ``--backend ray``."""
    if args.ray_address and args.backend != "ray":
        raise ConfigError("--ray-address needs --backend ray")


def import_ray():
    """The ray module, or a one-line error saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install -e '.[ray]'") from None
    return ray


def init_ray(address: str | None = None, num_cpus: int | None = None):
    """Ray, initialised once: joined to the cluster at ``address`` (``auto``: the one ``ray start`` runs
    here; ``HOST:PORT``: its head) or, with None, a local instance of ``num_cpus`` cores (None: all)."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    kwargs: dict[str, Any] = {"log_to_driver": False, "include_dashboard": False}
    if address:
        kwargs["address"] = address
    elif num_cpus is not None:
        kwargs["num_cpus"] = num_cpus
    try:
        ray.init(**kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise ConfigError(f"--ray-address {address}: cannot join the Ray cluster: {exc}") from exc
    log.info("Ray: %s CPUs in the cluster", ray.cluster_resources().get("CPU"))
    return ray


def ray_imap(fn: Callable[[Any], Any], jobs: Sequence, desc: str, progress: bool = True) -> Iterator[Any]:
    """Yield ``fn(job)`` for every job, each one Ray task (one CPU), in the order they finish; a tqdm bar
    on stderr. Ray must be initialised (:func:`init_ray`). A task's exception is raised here."""
    from tqdm import tqdm

    ray = import_ray()
    task = ray.remote(num_cpus=1)(fn)
    pending = [task.remote(job) for job in jobs]
    bar = tqdm(total=len(jobs), file=sys.stderr, disable=not progress, unit="ep", desc=desc)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
            bar.update(1)
    finally:
        for ref in pending:
            ray.cancel(ref)
        bar.close()
