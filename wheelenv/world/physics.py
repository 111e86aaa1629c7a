"""One pybullet physics client per env: creation, solver settings, the physics/control rate split.

The control loop runs at ``control_hz`` (the thesis' 10 Hz Acropolis clock); physics runs
``substeps`` times faster. Every pybullet call passes ``physicsClientId``: there is no global client.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import pybullet as p

from classic.errors import ConfigError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PhysicsConf:
    """Physics settings. 100 Hz physics / 10 Hz control: stable on a 10 cm curb drop (tests)."""

    control_hz: float = 10.0
    substeps: int = 10
    """Physics steps per control step (physics rate = control_hz * substeps)."""
    solver_iterations: int = 10
    gravity_m_s2: float = 9.81

    def __post_init__(self) -> None:
        if self.control_hz <= 0.0:
            raise ConfigError(f"PhysicsConf.control_hz must be > 0, got {self.control_hz}")
        if not 1 <= self.substeps <= 100:
            raise ConfigError(f"PhysicsConf.substeps must be in [1, 100], got {self.substeps}")
        if self.solver_iterations < 1:
            raise ConfigError(f"PhysicsConf.solver_iterations must be >= 1, got {self.solver_iterations}")

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / (self.control_hz * self.substeps)


def new_client(conf: PhysicsConf | None = None) -> int:
    """Connect a new headless (p.DIRECT) client, configured by ``conf``; returns its id."""
    conf = conf or PhysicsConf()
    cid = p.connect(p.DIRECT)
    configure(cid, conf)
    return cid


def configure(client_id: int, conf: PhysicsConf) -> None:
    """Apply ``conf`` to an existing client (time step, gravity, solver iterations)."""
    p.setGravity(0.0, 0.0, -conf.gravity_m_s2, physicsClientId=client_id)
    p.setPhysicsEngineParameter(
        fixedTimeStep=conf.physics_dt_s,
        numSubSteps=0,
        numSolverIterations=conf.solver_iterations,
        deterministicOverlappingPairs=1,
        physicsClientId=client_id,
    )
    log.debug("client %d: physics %.1f Hz, control %.1f Hz", client_id, 1 / conf.physics_dt_s, conf.control_hz)


def step_control(client_id: int, conf: PhysicsConf) -> None:
    """Advance one control period: ``conf.substeps`` calls of ``stepSimulation``."""
    for _ in range(conf.substeps):
        p.stepSimulation(physicsClientId=client_id)
