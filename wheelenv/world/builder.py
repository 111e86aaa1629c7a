"""Build a Layout's geometry as static pybullet bodies in one client (few bodies, merged meshes).

Bodies: the street (an infinite plane at z = 0), the ground (one concave triangle mesh: sidewalk,
verges, wall bases, hole floors and curb-cut ramps, extruded from the layout's polygons), the
walls (one mesh) and one primitive body per positive obstacle.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass

import numpy as np
import pybullet as p
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from wheelenv.world.layout import Layout, Ramp, WorldError

log = logging.getLogger(__name__)

COLOURS = {
    "street": (0.25, 0.25, 0.27, 1),
    "ground": (0.72, 0.70, 0.66, 1),
    "wall": (0.65, 0.45, 0.35, 1),
    "pole": (0.3, 0.3, 0.3, 1),
    "bin": (0.1, 0.4, 0.1, 1),
    "tree": (0.4, 0.25, 0.1, 1),
    "bench": (0.5, 0.35, 0.2, 1),
    "bike": (0.8, 0.1, 0.1, 1),
    "box": (0.6, 0.6, 0.2, 1),
}


class Mesh:
    """A triangle soup being accumulated: vertices (M, 3) and indices (3K,)."""

    def __init__(self) -> None:
        self.vertices: list[np.ndarray] = []
        self.indices: list[np.ndarray] = []
        self._n = 0

    def add(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        self.vertices.append(np.asarray(vertices, float))
        self.indices.append(np.asarray(triangles, int).reshape(-1) + self._n)
        self._n += len(vertices)

    def add_top(self, poly: Polygon, z: float) -> None:
        """Triangulate ``poly`` (holes allowed) at height ``z``, triangles facing up."""
        for tri in shapely.constrained_delaunay_triangles(poly).geoms:
            xy = np.asarray(tri.exterior.coords)[:3]
            d1, d2 = xy[1] - xy[0], xy[2] - xy[0]
            if d1[0] * d2[1] - d1[1] * d2[0] < 0:
                xy = xy[::-1]
            self.add(np.column_stack([xy, np.full(3, z)]), np.arange(3))

    def add_walls(self, poly: Polygon, z0: float, z1: float) -> None:
        """Vertical faces along every ring of ``poly`` from ``z0`` to ``z1``."""
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords)
            for a, b in itertools.pairwise(xy):
                quad = np.array([[a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]])
                self.add(quad, np.array([0, 1, 2, 0, 2, 3]))

    def add_prism(self, geom: BaseGeometry, z0: float, z1: float) -> None:
        for poly in getattr(geom, "geoms", [geom]):
            if isinstance(poly, Polygon) and not poly.is_empty:
                self.add_top(poly, z1)
                self.add_walls(poly, z0, z1)

    def add_ramp(self, ramp: Ramp) -> None:
        """The sloped top quad and the side faces of a curb cut (a wedge)."""
        c = ramp.corners_xyz
        self.add(c, np.array([0, 1, 2, 0, 2, 3]))
        for i in range(4):
            a, b = c[i], c[(i + 1) % 4]
            if a[2] <= 1e-9 and b[2] <= 1e-9:
                continue
            quad = np.array([[a[0], a[1], 0.0], [b[0], b[1], 0.0], b, a])
            self.add(quad, np.array([0, 1, 2, 0, 2, 3]))

    @property
    def empty(self) -> bool:
        return self._n == 0

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.vstack(self.vertices), np.concatenate(self.indices)


@dataclass(frozen=True)
class BodyInfo:
    kind: str
    """``street``, ``ground``, ``wall`` or an obstacle kind."""
    index: int = -1
    """Index into ``layout.obstacles`` for obstacles."""


class World:
    """The static bodies of ``layout`` in client ``client_id``; ``bodies`` maps body id -> BodyInfo."""

    def __init__(self, client_id: int, layout: Layout, visuals: bool = True):
        self.client_id = client_id
        self.layout = layout
        self.visuals = visuals
        self.bodies: dict[int, BodyInfo] = {}
        friction = layout.conf.ground_friction
        cid = client_id
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        vis = -1
        if visuals:
            vis = p.createVisualShape(p.GEOM_PLANE, rgbaColor=COLOURS["street"], physicsClientId=cid)
        self.street_id = p.createMultiBody(0, plane, vis, physicsClientId=cid)
        self.bodies[self.street_id] = BodyInfo("street")

        ground = Mesh()
        h = layout.curb_top_z_m
        ground.add_prism(layout._clean(layout.raised.difference(layout.hole_union)), 0.0, h)
        for hole in layout.holes:
            if hole.depth_m < h - 1e-9:
                ground.add_prism(hole.polygon, 0.0, h - hole.depth_m)
        for ramp in layout.ramps:
            ground.add_ramp(ramp)
        self.ground_id = self._mesh_body(ground, "ground")
        self.wall_id = -1
        if layout.walls:
            walls = Mesh()
            for wall in layout.walls:
                walls.add_prism(wall, h, h + layout.conf.sidewalk.wall_height_m)
            self.wall_id = self._mesh_body(walls, "wall")
        for body in (self.street_id, self.ground_id):
            if body >= 0:
                p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=cid)
        self.obstacle_ids = [self._obstacle_body(i) for i in range(len(layout.obstacles))]
        log.debug("world: %d bodies", len(self.bodies))

    def _mesh_body(self, mesh: Mesh, kind: str) -> int:
        if mesh.empty:
            return -1
        cid = self.client_id
        verts, idx = mesh.arrays()
        col = p.createCollisionShape(
            p.GEOM_MESH,
            vertices=verts.tolist(),
            indices=idx.tolist(),
            flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
            physicsClientId=cid,
        )
        if col < 0:
            raise WorldError(f"pybullet refused the {kind} mesh ({len(verts)} vertices)")
        vis = -1
        if self.visuals:
            vis = p.createVisualShape(
                p.GEOM_MESH, vertices=verts.tolist(), indices=idx.tolist(), rgbaColor=COLOURS[kind], physicsClientId=cid
            )
        body = p.createMultiBody(0, col, vis, physicsClientId=cid)
        self.bodies[body] = BodyInfo(kind)
        return body

    def _obstacle_body(self, i: int) -> int:
        cid, o = self.client_id, self.layout.obstacles[i]
        z0 = float(self.layout.surface_z(o.x_m, o.y_m))
        if o.shape == "cylinder":
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=o.radius_m, height=o.height_m, physicsClientId=cid)
            vis = (
                p.createVisualShape(
                    p.GEOM_CYLINDER,
                    radius=o.radius_m,
                    length=o.height_m,
                    rgbaColor=COLOURS[o.kind],
                    physicsClientId=cid,
                )
                if self.visuals
                else -1
            )
        else:
            half = [0.5 * o.length_m, 0.5 * o.width_m, 0.5 * o.height_m]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            vis = (
                p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=COLOURS[o.kind], physicsClientId=cid)
                if self.visuals
                else -1
            )
        orn = p.getQuaternionFromEuler((0.0, 0.0, o.yaw_rad))
        body = p.createMultiBody(
            0, col, vis, basePosition=(o.x_m, o.y_m, z0 + 0.5 * o.height_m), baseOrientation=orn, physicsClientId=cid
        )
        self.bodies[body] = BodyInfo(o.kind, i)
        return body

    def ground_height(self, x_m: float, y_m: float, z_from_m: float = 20.0) -> float:
        """Height of the first surface hit by a vertical ray at (x, y) (any body), -inf if none."""
        hit = p.rayTest((x_m, y_m, z_from_m), (x_m, y_m, -1.0), physicsClientId=self.client_id)[0]
        return float(hit[3][2]) if hit[0] >= 0 else float("-inf")
