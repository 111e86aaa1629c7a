"""Configuration of the sidewalk world (frozen dataclasses, loaded with classic.config.from_mapping).

Edge types, per side of the sidewalk (App. C.4.6): ``"drop"`` a curb down to the street (a
dénivellation Den1 on the right / Den2 on the left), ``"flush"`` grass or ground level with the
sidewalk (no edge), ``"wall"`` a building wall. Positions of obstacles, holes and crossings are
given along the path: arc length ``s_m`` from its first point and ``lateral_m`` (+ left).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from classic.errors import ConfigError

EdgeType = Literal["drop", "flush", "wall"]
ObstacleKind = Literal["pole", "bin", "tree", "bench", "bike", "box"]

# Default sizes (m) of the positive obstacles: (shape, radius or (length, width), height).
OBSTACLE_SIZES: dict[str, tuple[str, tuple[float, ...], float]] = {
    "pole": ("cylinder", (0.08,), 3.0),  # lamp / sign post
    "bin": ("cylinder", (0.30,), 1.0),  # street litter bin
    "tree": ("cylinder", (0.20,), 5.0),  # trunk (the canopy only shades GPS)
    "bench": ("box", (1.80, 0.60), 0.85),
    "bike": ("box", (1.80, 0.60), 1.00),  # parked bicycle, long side along the path
    "box": ("box", (0.50, 0.50), 0.50),
}


def _positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not value > 0.0:
            raise ConfigError(f"{owner}.{name} must be > 0, got {value}")


@dataclass(frozen=True)
class SidewalkConf:
    """The sidewalk cross-section. Defaults: 1.5 m wide, 10 cm curb (the thesis' Den test, §C.2.6)."""

    width_m: float = 1.5
    curb_drop_m: float = 0.10
    right_edge: EdgeType = "drop"
    left_edge: EdgeType = "drop"
    verge_width_m: float = 3.0
    """Width of the grass strip beside a ``flush`` edge (beyond it: the street level)."""
    wall_gap_m: float = 0.0
    """Flush strip between the sidewalk edge and a building wall."""
    wall_thickness_m: float = 0.3
    wall_height_m: float = 6.0
    end_apron_m: float = 0.0
    """Level ground at the sidewalk's height continuing this far past an open path's two ends (a parking
    lot, a plaza; 0: the sidewalk ends in a curb drop to the street)."""

    def __post_init__(self) -> None:
        if not 1.2 <= self.width_m <= 3.0:
            raise ConfigError(f"SidewalkConf.width_m must be in [1.2, 3.0], got {self.width_m}")
        if not 0.05 <= self.curb_drop_m <= 0.25:
            raise ConfigError(f"SidewalkConf.curb_drop_m must be in [0.05, 0.25], got {self.curb_drop_m}")
        for side in (self.right_edge, self.left_edge):
            if side not in ("drop", "flush", "wall"):
                raise ConfigError(f"SidewalkConf edge must be drop, flush or wall, got {side!r}")
        _positive(
            "SidewalkConf",
            verge_width_m=self.verge_width_m,
            wall_thickness_m=self.wall_thickness_m,
            wall_height_m=self.wall_height_m,
        )
        if self.wall_gap_m < 0.0:
            raise ConfigError(f"SidewalkConf.wall_gap_m must be >= 0, got {self.wall_gap_m}")
        if not 0.0 <= self.end_apron_m <= 50.0:
            raise ConfigError(f"SidewalkConf.end_apron_m must be in [0, 50], got {self.end_apron_m}")


@dataclass(frozen=True)
class ObstacleConf:
    """A positive obstacle on the sidewalk; unset sizes take ``OBSTACLE_SIZES[kind]``."""

    kind: ObstacleKind
    s_m: float
    lateral_m: float = 0.0
    yaw_rad: float = 0.0
    """Relative to the path direction at ``s_m``."""
    radius_m: float | None = None
    length_m: float | None = None
    width_m: float | None = None
    height_m: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in OBSTACLE_SIZES:
            kinds = ", ".join(OBSTACLE_SIZES)
            raise ConfigError(f"ObstacleConf.kind must be one of {kinds}, got {self.kind!r}")
        for name in ("radius_m", "length_m", "width_m", "height_m"):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ConfigError(f"ObstacleConf.{name} must be > 0, got {value}")


@dataclass(frozen=True)
class HoleConf:
    """A negative obstacle: a rectangular hole in the sidewalk (pothole, open utility box)."""

    s_m: float
    lateral_m: float = 0.0
    length_m: float = 0.6
    width_m: float = 0.4
    depth_m: float = 0.10
    """At most the curb drop (the hole floor is never below the street)."""
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        _positive("HoleConf", length_m=self.length_m, width_m=self.width_m, depth_m=self.depth_m)


@dataclass(frozen=True)
class CrossingConf:
    """A street crossing the path at ``s_m``: the sidewalk stops and a curb cut (ramp) leads down."""

    s_m: float
    street_width_m: float = 8.0
    ramp_length_m: float = 1.2
    """Along the path; 1.2 m for a 10 cm curb is a 1:12 slope (accessibility norm)."""

    def __post_init__(self) -> None:
        _positive("CrossingConf", street_width_m=self.street_width_m, ramp_length_m=self.ramp_length_m)


@dataclass(frozen=True)
class ShadowConf:
    """GPS shadowing (§2.10-2.11, §3.8.1 "le trottoir est caché par des arbres"), in [0, 1]."""

    tree_canopy_radius_m: float = 4.0
    tree_strength: float = 0.6
    """Shadow right under a tree; falls linearly to 0 at the canopy radius."""
    wall_strength: float = 0.8
    wall_decay_m: float = 4.0
    """Shadow beside a building wall decays as exp(-distance / wall_decay_m)."""

    def __post_init__(self) -> None:
        _positive("ShadowConf", tree_canopy_radius_m=self.tree_canopy_radius_m, wall_decay_m=self.wall_decay_m)
        for name in ("tree_strength", "wall_strength"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"ShadowConf.{name} must be in [0, 1], got {getattr(self, name)}")


@dataclass(frozen=True)
class WorldConf:
    """The whole world along one path polyline (ENU metres)."""

    sidewalk: SidewalkConf = field(default_factory=SidewalkConf)
    obstacles: tuple[ObstacleConf, ...] = ()
    holes: tuple[HoleConf, ...] = ()
    crossings: tuple[CrossingConf, ...] = ()
    shadow: ShadowConf = field(default_factory=ShadowConf)
    ground_friction: float = 1.0
    street_margin_m: float = 30.0
    """How far the street plane extends beyond the layout (it is an infinite plane in pybullet)."""
    closed_tolerance_m: float = 0.05
    """A path whose ends are closer than this is a closed loop (a city block)."""

    def __post_init__(self) -> None:
        if self.ground_friction < 0.0:
            raise ConfigError(f"WorldConf.ground_friction must be >= 0, got {self.ground_friction}")


DEN_SCENARIOS: dict[int, tuple[bool, bool]] = {1: (True, True), 2: (True, False), 3: (False, True), 4: (False, False)}
"""§C.4.6 scenario -> (Den1 = right curb present, Den2 = left curb present)."""


def den_sidewalk(scenario: int, base: SidewalkConf | None = None, absent: EdgeType = "flush") -> SidewalkConf:
    """The SidewalkConf of §C.4.6 scenario 1-4: both curbs, only right, only left, neither."""
    if scenario not in DEN_SCENARIOS:
        raise ConfigError(f"Den scenario must be 1, 2, 3 or 4, got {scenario!r}")
    if absent == "drop":
        raise ConfigError("an absent Den edge must be flush or wall, not drop")
    right, left = DEN_SCENARIOS[scenario]
    base = base or SidewalkConf()
    return SidewalkConf(
        **{**base.__dict__, "right_edge": "drop" if right else absent, "left_edge": "drop" if left else absent}
    )
