"""Scenarios: the thesis' field tests (§3.8) and a seeded city-block generator, each a YAML config file.

A scenario config (``wheelenv/scenarios/NAME.yaml``, loaded through ``classic.config.from_mapping``
into a frozen :class:`ScenarioConf`) names the route source (a bundled GPX, any GPX path, a straight
line or the ``city`` generator), the §2.17 transposition of the route onto the sidewalk (side, offset),
the world (sidewalk cross-section, obstacles, holes, crossings, GPS shadowing; walls are ``wall``
edges), the GPS error preset, the default user, the time limit and the classical stack's settings for
that test (``controller:``, overrides of :class:`classic.controller_conf.ControllerConf`: the thesis'
R = 1.5 m on the line, §3.8.4; wall following on the wall, §C.4.7).

``load_scenario(name_or_path, rng)`` returns a concrete :class:`Scenario`: the route, the world path
(sidewalk centreline, ENU metres about the route's datum), the user's path and the world conf. The
generator (``city``) draws everything from ``rng``: another seed gives another block.

Scenarios (see :func:`list_scenarios`): ``thesis-square`` (tests 2-3), ``thesis-line`` (test 4),
``thesis-corridor`` (test 5, Fig 3.33), ``thesis-wall`` (test 6, §C.4.7), ``city`` (training), and
any ``FILE.gpx`` (a default sidewalk along it) or ``FILE.yaml``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np

from classic.config import from_mapping, load_yaml, with_overrides
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError, WheelnavError
from classic.navigation.gpx import load_gpx
from classic.navigation.route import Route
from wheelenv.kidnap import KidnapConf
from wheelenv.world.conf import (
    CrossingConf,
    HoleConf,
    ObstacleConf,
    ShadowConf,
    SidewalkConf,
    WorldConf,
)
from wheelenv.world.layout import Layout

log = logging.getLogger(__name__)

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
DATA_DIR = Path(__file__).resolve().parents[1] / "wheelnav" / "data"
MONTREAL = (45.50231, -73.62751)
"""Default datum (lat, lon) of generated routes: the thesis square's corner (École Polytechnique)."""


@dataclass(frozen=True)
class RouteSourceConf:
    """Where the route comes from: ``gpx`` (bundled name or path), ``straight`` or the ``city`` generator."""

    source: Literal["gpx", "straight", "city"] = "gpx"
    gpx: str = ""
    """A file name in ``wheelnav/data`` or a path (relative paths: to the YAML file, then the cwd)."""
    gpx_kind: Literal["auto", "route", "track", "waypoints"] = "auto"
    length_m: float = 20.0
    """Length of a ``straight`` route."""
    bearing_deg: float = 0.0
    """Initial bearing of a ``straight`` route (degrees clockwise from north)."""
    datum_lat_deg: float = MONTREAL[0]
    datum_lon_deg: float = MONTREAL[1]
    out_and_back: bool = False
    """The route goes out and returns over itself (test 4): the world is built on the outbound leg and
    the user drives to its end, turns round and comes back."""

    def __post_init__(self) -> None:
        if self.source == "gpx" and not self.gpx:
            raise ConfigError("RouteSourceConf: source gpx needs a gpx file name or path")
        if not self.length_m > 2.0:
            raise ConfigError(f"RouteSourceConf.length_m must be > 2 m, got {self.length_m}")


@dataclass(frozen=True)
class CityConf:
    """The random city-block generator (ranges are drawn uniformly; counts per 100 m of path)."""

    loop_prob: float = 0.3
    """Probability of a closed walk round one block (else an open walk along 1-3 streets)."""
    block_m: tuple[float, float] = (40.0, 90.0)
    """Block side lengths."""
    max_legs: int = 2
    """Streets of an open walk (turns of 60-120 degrees between them)."""
    max_blocks_per_leg: int = 2
    """Blocks along one street of an open walk: the side streets between them are crossings."""
    corner_jitter_m: float = 6.0
    """Random displacement of a loop's corners (irregular block polygons)."""
    width_m: tuple[float, float] = (1.2, 3.0)
    curb_drop_m: tuple[float, float] = (0.08, 0.15)
    den_probs: tuple[float, float, float, float] = (0.4, 0.25, 0.25, 0.1)
    """§C.4.6 scenarios 1-4: both curbs, only the right, only the left, neither."""
    wall_prob: float = 0.4
    """Probability that an absent Den edge is a building wall (else a flush verge)."""
    street_width_m: tuple[float, float] = (7.0, 12.0)
    obstacles_per_100m: float = 3.0
    trees_per_100m: float = 2.0
    holes_per_100m: float = 0.5
    obstacle_kinds: tuple[str, ...] = ("pole", "bin", "bench", "bike", "box")
    clear_passage_m: float = 0.9
    """Obstacles sit at the edges and leave at least this much of the sidewalk free."""
    min_passage_m: float = 1.0
    """Every generated world leaves at least this free passage (m) along the whole path, all hazards
    counted (``wheelenv.world.passage``; the chair's 0.7 m width + 0.3 m); else it is drawn again."""
    max_redraws: int = 100

    def __post_init__(self) -> None:
        for name in ("block_m", "width_m", "curb_drop_m", "street_width_m"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi:
                raise ConfigError(f"CityConf.{name} must be 0 < low <= high, got {(lo, hi)}")
        if self.block_m[0] < 25.0:
            raise ConfigError("CityConf.block_m must be >= 25 m (crossings and corners must fit)")
        if not 1 <= self.max_legs <= 6 or not 1 <= self.max_blocks_per_leg <= 4:
            raise ConfigError("CityConf.max_legs must be in [1, 6] and max_blocks_per_leg in [1, 4]")
        if len(self.den_probs) != 4 or min(self.den_probs) < 0.0 or not sum(self.den_probs) > 0.0:
            raise ConfigError(f"CityConf.den_probs must be 4 non-negative numbers, got {self.den_probs}")
        for name in ("loop_prob", "wall_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"CityConf.{name} must be in [0, 1]")
        for name in ("obstacles_per_100m", "trees_per_100m", "holes_per_100m", "corner_jitter_m", "min_passage_m"):
            if getattr(self, name) < 0.0:
                raise ConfigError(f"CityConf.{name} must be >= 0")
        if self.max_redraws < 0:
            raise ConfigError("CityConf.max_redraws must be >= 0")


@dataclass(frozen=True)
class ScenarioConf:
    """One scenario. Positions of obstacles, holes and crossings are along the world path (s, lateral)."""

    name: str
    description: str = ""
    thesis: str = ""
    """Where in the thesis it comes from (section, test number, figure)."""
    route: RouteSourceConf = field(default_factory=lambda: RouteSourceConf(source="straight"))
    side: Literal["center", "right", "left"] = "center"
    """``center``: the route is the sidewalk centreline; else transpose it (§2.17) by ``offset_m``."""
    offset_m: float = 0.0
    world: WorldConf = field(default_factory=WorldConf)
    city: CityConf = field(default_factory=CityConf)
    gps_preset: str = "gps18-waas"
    user: str = "cooperative"
    """Default user of the env: a preset name, ``train`` or ``heldout`` (a random user of that pool)."""
    goal: Literal["end", "sample"] = "end"
    """``end``: the user drives to the end of the path; ``sample``: ``users.sample_goal`` per episode."""
    time_limit_s: float | None = None
    """None: 30 s + 2.5 x the path length at 0.9 m/s."""
    start_s_m: float = 1.0
    """Arc length of the start (the drive axle) along the user's path."""
    end_margin_m: float = 1.2
    """The user's path stops this far before the end of the sidewalk (room for the chair's front)."""
    controller: dict[str, Any] = field(default_factory=dict)
    """Overrides of the classical stack's :class:`ControllerConf` on this scenario (nested confs field by
    field, e.g. ``{nav: {point_radius_m: 1.5}, wall_follow: true}``); every controller built on the
    stack takes them (:func:`controller_settings`)."""
    kidnap: KidnapConf | None = None
    """§3.7.2: lift the chair mid-route and set it down elsewhere (:mod:`wheelenv.kidnap`); None: never."""

    def __post_init__(self) -> None:
        if "mode" in (self.controller or {}):
            raise ConfigError("ScenarioConf.controller: the mode is the controller's (--controllers), not a setting")
        self.controller_settings(ControllerConf())  # validates the keys and values now
        if self.side != "center" and not self.offset_m > 0.0:
            raise ConfigError(f"ScenarioConf.offset_m must be > 0 for side {self.side}")
        if self.time_limit_s is not None and not self.time_limit_s > 0.0:
            raise ConfigError(f"ScenarioConf.time_limit_s must be > 0, got {self.time_limit_s}")
        if self.start_s_m < 0.0 or self.end_margin_m < 0.0:
            raise ConfigError("ScenarioConf.start_s_m and end_margin_m must be >= 0")

    def controller_settings(self, base: ControllerConf) -> ControllerConf:
        """``base`` with this scenario's ``controller`` overrides."""
        return with_overrides(base, self.controller, f"scenario {self.name}: controller")


@dataclass(frozen=True, eq=False)
class Scenario:
    """A concrete scenario: its route, world path, user path and world conf (all ENU metres)."""

    conf: ScenarioConf
    route: Route
    """The route as given (GPX or generated); its datum is the frame of everything here."""
    path_xy: np.ndarray
    """The sidewalk centreline the world is built along, (N, 2)."""
    user_path_xy: np.ndarray
    """The path the user drives (start to goal), (M, 2); reversed back for out-and-back."""
    return_path_xy: np.ndarray | None = None
    """Out-and-back: the path back to the start after the turn."""
    redraws: int = 0
    """Generated worlds drawn and rejected (too narrow a passage) before this one."""

    @property
    def name(self) -> str:
        return self.conf.name

    @cached_property
    def layout(self) -> Layout:
        return Layout(self.path_xy, self.conf.world)

    @property
    def length_m(self) -> float:
        """Length the user drives (both legs for out-and-back)."""
        n = _length(self.user_path_xy)
        return n + (_length(self.return_path_xy) if self.return_path_xy is not None else 0.0)

    @property
    def time_limit_s(self) -> float:
        if self.conf.time_limit_s is not None:
            return self.conf.time_limit_s
        return 30.0 + 2.5 * self.length_m / 0.9

    @property
    def is_generated(self) -> bool:
        return self.conf.route.source == "city"


def _length(xy: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


# -- listing and loading -----------------------------------------------------------------------------
def list_scenarios() -> list[str]:
    """Names of the bundled scenarios (the YAML files in ``wheelenv/scenarios``)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def scenario_conf(name_or_path: str | Path) -> ScenarioConf:
    """The ScenarioConf of a bundled name, a ``.yaml`` file or a ``.gpx`` file (default sidewalk)."""
    text = str(name_or_path)
    if text in list_scenarios():
        return load_yaml(ScenarioConf, SCENARIO_DIR / f"{text}.yaml")
    path = Path(text)
    if path.suffix.lower() in (".yaml", ".yml"):
        conf = load_yaml(ScenarioConf, path)
        gpx = conf.route.gpx
        local = path.parent / gpx
        if conf.route.source == "gpx" and gpx and not Path(gpx).is_absolute() and local.is_file():
            conf = dataclasses.replace(conf, route=dataclasses.replace(conf.route, gpx=str(local)))
        return conf
    if path.suffix.lower() == ".gpx":
        back = bool(_u_turns(np.asarray(load_gpx(path).xy_m)))  # a route that doubles back: out and back
        return ScenarioConf(
            name=path.stem,
            description=f"a 1.5 m sidewalk along {path.name}",
            route=RouteSourceConf(source="gpx", gpx=str(path), out_and_back=back),
            user="cooperative",
        )
    raise ConfigError(
        f"unknown scenario {text!r}; choose one of {', '.join(list_scenarios())}, or give a FILE.gpx or FILE.yaml"
    )


def load_scenario(name_or_path: str | Path | ScenarioConf, rng: np.random.Generator | None = None) -> Scenario:
    """The concrete scenario; ``rng`` (a numpy Generator) is required by the ``city`` generator."""
    conf = name_or_path if isinstance(name_or_path, ScenarioConf) else scenario_conf(name_or_path)
    if conf.route.source == "city":
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"scenario {conf.name!r} is generated: pass rng=np.random.default_rng(seed)")
        return generate_city(conf, rng)
    return _build(conf, _route(conf))


def _route(conf: ScenarioConf) -> Route:
    src = conf.route
    if src.source == "straight":
        b = math.radians(src.bearing_deg)
        xy = np.array([[0.0, 0.0], [src.length_m * math.sin(b), src.length_m * math.cos(b)]])
        return Route.from_local(xy, src.datum_lat_deg, src.datum_lon_deg, conf.name)
    path = Path(src.gpx)
    if not path.is_absolute() and not path.is_file() and (DATA_DIR / src.gpx).is_file():
        path = DATA_DIR / src.gpx
    return load_gpx(path, kind=src.gpx_kind)


def _build(conf: ScenarioConf, route: Route) -> Scenario:
    """World path, user path(s) from a route and the conf's side/offset and margins."""
    xy = np.array(route.xy_m, dtype=float)
    ret = None
    if conf.route.out_and_back:
        far = int(np.argmax(np.linalg.norm(xy - xy[0], axis=1)))
        if far == 0:
            raise ConfigError(f"scenario {conf.name!r}: out_and_back route does not go out")
        xy = xy[: far + 1]
    if _u_turns(xy):
        raise ConfigError(
            f"scenario {conf.name!r}: the route doubles back on itself at point(s) "
            f"{_u_turns(xy)}; set route.out_and_back for an out-and-back route"
        )
    if conf.side != "center":
        sub = Route.from_local(xy, route.frame.lat0_deg, route.frame.lon0_deg, route.name)
        xy = np.array(sub.offset(conf.side, conf.offset_m).xy_m, dtype=float)
    closed = len(xy) >= 4 and float(np.linalg.norm(xy[0] - xy[-1])) <= conf.world.closed_tolerance_m
    if closed:
        xy[-1] = xy[0]
    length = _length(xy)
    lo, hi = conf.start_s_m, length - conf.end_margin_m
    if hi - lo < 1.0:
        raise ConfigError(f"scenario {conf.name!r}: path of {length:.1f} m too short for its start and end margins")
    user = _sub_path(xy, lo, hi)
    if conf.route.out_and_back:
        ret = _sub_path(xy, lo, hi)[::-1].copy()
    return Scenario(conf, route, xy, user, ret)


def _u_turns(xy: np.ndarray) -> list[int]:
    """Indices of the interior vertices where the path turns back on itself (more than 175 degrees)."""
    d = np.diff(xy, axis=0)
    d = d / np.linalg.norm(d, axis=1)[:, None]
    cos = np.einsum("ij,ij->i", d[:-1], d[1:])
    return [int(k) + 1 for k in np.flatnonzero(cos < math.cos(math.radians(175.0)))]


def _sub_path(xy: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """Points of the polyline from arc length s0 to s1 (s0 < s1), ends interpolated."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])

    def at(s: float) -> np.ndarray:
        k = min(int(np.searchsorted(cum, s, side="right")) - 1, len(xy) - 2)
        u = (s - cum[k]) / (cum[k + 1] - cum[k])
        return xy[k] + u * (xy[k + 1] - xy[k])

    inner = xy[(cum > s0 + 1e-9) & (cum < s1 - 1e-9)]
    return np.vstack([at(s0), inner, at(s1)])


# -- the city-block generator --------------------------------------------------------------------------
def generate_city(conf: ScenarioConf, rng: np.random.Generator) -> Scenario:
    """A random city walk drawn from ``rng`` (:func:`draw_city`), drawn again (from the same generator)
    while its narrowest free passage is below ``city.min_passage_m``; ``Scenario.redraws`` counts the
    rejected draws. ConfigError after ``city.max_redraws`` of them."""
    from wheelenv.world.passage import narrowest_passage

    for redraws in range(conf.city.max_redraws + 1):
        scenario = draw_city(conf, rng)
        width, s_m = narrowest_passage(scenario.layout)
        if width >= conf.city.min_passage_m:
            if redraws:
                log.debug("city world accepted after %d redraws", redraws)
            accepted = dataclasses.replace(scenario, redraws=redraws)
            accepted.__dict__["layout"] = scenario.layout  # the cached_property: not built twice
            return accepted
        log.debug("city world redrawn: free passage %.2f m at s = %.1f m", width, s_m)
    raise ConfigError(
        f"city generator: no world with a {conf.city.min_passage_m} m free passage in {conf.city.max_redraws + 1} draws"
    )


def draw_city(conf: ScenarioConf, rng: np.random.Generator) -> Scenario:
    """One random city walk drawn from ``rng``: a block loop or 1-3 streets with side-street crossings.

    Sidewalk width and curb drop are uniform in the CityConf ranges; the edges follow one of the four
    §C.4.6 Den scenarios, an absent curb being a building wall or a flush verge; obstacles stand at the
    edges (leaving ``clear_passage_m``), trees on the curb side shade GPS, holes sit inside the sidewalk.
    """
    c = conf.city
    closed = bool(rng.random() < c.loop_prob)
    crossings: list[CrossingConf] = []
    if closed:
        w, h = rng.uniform(*c.block_m, size=2)
        corners = np.array([[0.0, 0.0], [0.0, h], [w, h], [w, 0.0]])  # clockwise: the block on the right
        corners[1:] += rng.uniform(-c.corner_jitter_m, c.corner_jitter_m, size=(3, 2))
        xy = np.vstack([corners, corners[:1]])
    else:
        legs = int(rng.integers(1, c.max_legs + 1))
        pts = [np.zeros(2)]
        heading = rng.uniform(0.0, 2.0 * math.pi)
        s = 0.0
        for leg in range(legs):
            if leg > 0:
                heading += math.radians(rng.uniform(60.0, 120.0)) * (1.0 if rng.random() < 0.5 else -1.0)
            blocks = rng.uniform(*c.block_m, size=int(rng.integers(1, c.max_blocks_per_leg + 1)))
            streets = rng.uniform(*c.street_width_m, size=len(blocks) - 1)
            for k in range(len(blocks) - 1):  # a side street after each block but the last
                cs = s + float(np.sum(blocks[: k + 1]) + np.sum(streets[:k]) + 0.5 * streets[k])
                crossings.append(CrossingConf(s_m=cs, street_width_m=float(streets[k])))
            length = float(np.sum(blocks) + np.sum(streets))
            pts.append(pts[-1] + length * np.array([math.cos(heading), math.sin(heading)]))
            s += length
        xy = np.array(pts)
    den = int(rng.choice(4, p=np.asarray(c.den_probs) / np.sum(c.den_probs))) + 1
    right_curb, left_curb = {1: (True, True), 2: (True, False), 3: (False, True), 4: (False, False)}[den]

    def absent() -> str:
        return "wall" if rng.random() < c.wall_prob else "flush"

    sidewalk = SidewalkConf(
        width_m=float(rng.uniform(*c.width_m)),
        curb_drop_m=float(rng.uniform(*c.curb_drop_m)),
        right_edge="drop" if right_curb else absent(),
        left_edge="drop" if left_curb else absent(),
        wall_gap_m=float(rng.choice([0.0, 0.3])),
    )
    length = _length(xy)
    half = 0.5 * sidewalk.width_m
    spans = [
        (x.s_m - 0.5 * x.street_width_m - x.ramp_length_m - 1.0, x.s_m + 0.5 * x.street_width_m + x.ramp_length_m + 1.0)
        for x in crossings
    ]
    cum = np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))[:-1]
    spans += [(float(v) - 2.0, float(v) + 2.0) for v in cum]  # keep obstacles off the corners
    lo, hi = conf.start_s_m + 4.0, length - conf.end_margin_m - 2.0

    def free_s() -> float | None:
        for _ in range(20):
            s_m = float(rng.uniform(lo, hi))
            if all(not a <= s_m <= b for a, b in spans):
                return s_m
        return None

    def edge_lateral(size_m: float) -> float:
        room = max(sidewalk.width_m - c.clear_passage_m - size_m - 0.02, 0.0)  # room beside the passage
        side = 1.0 if rng.random() < 0.5 else -1.0
        return side * (half - 0.5 * size_m - float(rng.uniform(0.0, min(room, 0.3))) - 0.02)

    obstacles: list[ObstacleConf] = []
    for _ in range(int(rng.poisson(c.obstacles_per_100m * length / 100.0))):
        s_m = free_s()
        kind = str(rng.choice(list(c.obstacle_kinds)))
        size = {"pole": 0.16, "bin": 0.6, "bench": 0.6, "bike": 0.6, "box": 0.5}.get(kind, 0.6)
        if s_m is None or sidewalk.width_m - size - 0.02 < c.clear_passage_m:
            continue
        obstacles.append(ObstacleConf(kind, s_m, edge_lateral(size)))
    for _ in range(int(rng.poisson(c.trees_per_100m * length / 100.0))):
        s_m = free_s()
        if s_m is None or sidewalk.width_m - 0.4 - 0.02 < c.clear_passage_m:
            continue
        obstacles.append(ObstacleConf("tree", s_m, edge_lateral(0.4)))
    holes: list[HoleConf] = []
    for _ in range(int(rng.poisson(c.holes_per_100m * length / 100.0))):
        s_m = free_s()
        if s_m is None:
            continue
        hw = float(rng.uniform(0.25, min(0.5, sidewalk.width_m - 0.6)))
        lat = float(rng.uniform(-1.0, 1.0)) * (half - 0.5 * hw - 0.1)
        holes.append(
            HoleConf(s_m, lat, float(rng.uniform(0.3, 0.8)), hw, float(rng.uniform(0.03, sidewalk.curb_drop_m)))
        )
    world = WorldConf(
        sidewalk=sidewalk,
        obstacles=tuple(obstacles),
        holes=tuple(holes),
        crossings=tuple(crossings),
        shadow=conf.world.shadow if conf.world else ShadowConf(),
    )
    kind = "loop" if closed else f"{len(xy) - 1}-street walk"
    concrete = dataclasses.replace(
        conf,
        description=f"{kind}, {length:.0f} m, Den scenario {den}, {sidewalk.right_edge}/"
        f"{sidewalk.left_edge}, {len(crossings)} crossings, {len(obstacles)} obstacles, {len(holes)} holes",
        world=world,
        route=dataclasses.replace(conf.route, source="city"),
    )
    route = Route.from_local(xy, conf.route.datum_lat_deg, conf.route.datum_lon_deg, conf.name)
    try:
        scenario = _build(concrete, route)
        _ = scenario.layout  # validate now: a failure here is a generator bug, not the user's
    except WheelnavError as exc:
        raise ConfigError(f"city generator produced an invalid world ({exc})") from exc
    return scenario


def scenario_from_mapping(data: dict) -> ScenarioConf:
    """A ScenarioConf from a plain mapping (unknown keys rejected)."""
    return from_mapping(ScenarioConf, data, where="scenario")
