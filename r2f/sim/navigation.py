"""The navigable grid: the built-in equivalent of Habitat's navmesh pathfinder.

A cell of the floor-plane grid is navigable when its centre lies on a room
floor and its *clearance* — the exact planar distance from the centre to the
nearest blocking geometry (wall pieces at body height, the footprints of object
boxes at body height that stand on the floor or hang on a wall, :func:`blocks_body`;
the edge of the floor) — is at least ``agent_radius + margin``.
With the default margin of one cell, every point within a navigable cell and
every point of a motion sampled at half-cell spacing keeps the agent's full
radius from walls and furniture (see :class:`r2f.sim.config.NavConfig`).

Geodesic distances are shortest paths on the 8-connected grid graph (edge
lengths ``res`` and ``res * sqrt(2)``; a diagonal move needs both orthogonal
neighbours navigable, so paths never cut corners), computed with
:func:`scipy.sparse.csgraph.dijkstra`. Grid indices are ``(row, col)`` =
``(z, x)``.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from r2f.scene.model import Scene, SceneObject, points_in_polygon
from r2f.sim.config import NavConfig

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]


@dataclass
class Obstacles:
    """Blocking geometry in the floor plane.

    Attributes:
        segments: (S, 4) wall pieces ``x0, z0, x1, z1`` (wall centre lines, at body height).
        half_thickness: (S,) half wall thickness (m): the wall is every point within it of the segment.
        boxes: floor-obstacle objects (oriented box footprints).
    """

    segments: F64
    half_thickness: F64
    boxes: list[SceneObject]

    def distance(self, points: ArrayLike) -> F64:
        """Exact planar distance (N,) from points (N, 2) (x, z) to the nearest obstacle (0 inside)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        best = np.full(len(p), np.inf)
        if len(self.segments):
            best = np.minimum(
                best, (segment_distance(p, self.segments) - self.half_thickness[None]).min(axis=1)
            )
        for b in self.boxes:
            best = np.minimum(best, b.distance_xz(p))
        return np.maximum(best, 0.0)


def segment_distance(points: F64, segments: F64) -> F64:
    """Distance (N, S) from points (N, 2) to segments (S, 4) ``x0, z0, x1, z1``."""
    a = segments[None, :, 0:2]
    b = segments[None, :, 2:4]
    p = points[:, None, :]
    ab = b - a
    denom = np.maximum((ab * ab).sum(-1), 1e-18)
    t = np.clip(((p - a) * ab).sum(-1) / denom, 0.0, 1.0)
    q = a + t[..., None] * ab
    return np.asarray(np.linalg.norm(p - q, axis=-1))


def blocks_body(obj: SceneObject, floor_y: float, config: NavConfig) -> bool:
    """Whether ``obj``'s box blocks the agent's body: it reaches into the body's height band
    (``step_height``, ``agent_height``) over the floor at ``floor_y``, and it stands on the floor
    or hangs on its own (a television mounted 0.9 m up a wall, below the camera: the body cannot
    pass under it). Items on furniture lie inside their parent's footprint and are skipped."""
    reaches = obj.y_range[1] - floor_y > config.step_height and obj.y_range[0] - floor_y < config.agent_height
    return reaches and (obj.is_floor_obstacle or obj.parent_id is None)


def scene_obstacles(scene: Scene, config: NavConfig) -> Obstacles:
    """The walls and objects of ``scene`` that block a body of ``config.agent_height``."""
    segs: list[list[float]] = []
    half: list[float] = []
    for w in scene.walls:
        walkable = sorted(
            (h.u0, h.u1)
            for h in w.holes
            if h.is_open and h.y0 <= config.step_height and h.y1 >= config.agent_height
        )
        if w.height <= config.step_height:
            continue
        u = 0.0
        pieces: list[tuple[float, float]] = []
        for u0, u1 in walkable:
            if u0 > u:
                pieces.append((u, min(u0, w.length)))
            u = max(u, u1)
        if u < w.length:
            pieces.append((u, w.length))
        d = w.direction
        for u0, u1 in pieces:
            if u1 - u0 <= 1e-9:
                continue
            p0, p1 = w.start + u0 * d, w.start + u1 * d
            segs.append([p0[0], p0[1], p1[0], p1[1]])
            half.append(0.5 * w.thickness)
    boxes = [o for o in scene.objects if blocks_body(o, scene.floor_y, config)]
    return Obstacles(
        segments=np.asarray(segs, dtype=np.float64).reshape(-1, 4),
        half_thickness=np.asarray(half, dtype=np.float64),
        boxes=boxes,
    )


class NavGrid:
    """Navigable cells of a scene's floor, with geodesic queries and collision-checked motion."""

    def __init__(self, scene: Scene, config: NavConfig | None = None) -> None:
        self.config = cfg = config or NavConfig()
        if cfg.resolution <= 0:
            raise ValueError(f"nav.resolution must be positive, got {cfg.resolution}")
        if cfg.agent_radius < 0:
            raise ValueError(f"nav.agent_radius must be >= 0, got {cfg.agent_radius}")
        if not scene.rooms:
            raise ValueError(f"scene {scene.name}: no rooms, so no floor to navigate")
        self.scene = scene
        self.floor_y = scene.floor_y
        res = cfg.resolution
        pts = np.concatenate([r.polygon for r in scene.rooms])
        lo = pts.min(0) - cfg.border
        hi = pts.max(0) + cfg.border
        self.origin = lo  # (x, z) of the grid's corner
        self.shape = (math.ceil((hi[1] - lo[1]) / res), math.ceil((hi[0] - lo[0]) / res))
        nz, nx = self.shape
        xs = lo[0] + (np.arange(nx) + 0.5) * res
        zs = lo[1] + (np.arange(nz) + 0.5) * res
        self._xs, self._zs = xs, zs
        gx, gz = np.meshgrid(xs, zs)
        centres = np.stack([gx.ravel(), gz.ravel()], axis=1)
        floor = np.zeros(nz * nx, dtype=bool)
        for r in scene.rooms:
            floor |= points_in_polygon(centres, r.polygon)
        self.floor = floor.reshape(nz, nx)
        self.obstacles = scene_obstacles(scene, cfg)
        self.clearance = self._clearance_field(centres).reshape(nz, nx)
        # Distance from a floor cell centre to the nearest non-floor cell centre, less half a cell.
        edge = ndimage.distance_transform_edt(self.floor) * res - 0.5 * res
        self.clearance = np.minimum(self.clearance, np.where(self.floor, edge, 0.0))
        self.navigable = self.floor & (self.clearance >= cfg.agent_radius + cfg.margin)
        self.components, self.n_components = ndimage.label(
            self.navigable, structure=np.ones((3, 3), dtype=int)
        )
        if self.n_components:
            sizes = np.bincount(self.components.ravel())[1:]
            self.largest_component = int(np.argmax(sizes)) + 1
        else:
            self.largest_component = 0
        self._grad = np.stack(np.gradient(self.clearance, res), axis=-1)  # (nz, nx, 2): d/dz, d/dx
        self._build_graph()
        _, idx = ndimage.distance_transform_edt(~self.navigable, return_indices=True)
        self._nearest = idx  # (2, nz, nx) nearest navigable cell of every cell
        self._cache: OrderedDict[int, tuple[F64, NDArray[np.int32]]] = OrderedDict()
        log.debug(
            "navgrid %s: %dx%d cells, %d navigable, %d components",
            scene.name,
            nz,
            nx,
            int(self.navigable.sum()),
            self.n_components,
        )

    # ----------------------------------------------------------------- construction

    def _clearance_field(self, centres: F64) -> F64:
        cfg = self.config
        res = cfg.resolution
        nz, nx = self.shape
        reach = cfg.agent_radius + cfg.margin + 2 * res
        clear = np.full((nz, nx), np.inf)
        obs = self.obstacles

        def window(xmin: float, zmin: float, xmax: float, zmax: float) -> tuple[slice, slice] | None:
            j0 = max(math.floor((xmin - reach - self.origin[0]) / res), 0)
            j1 = min(math.ceil((xmax + reach - self.origin[0]) / res), nx)
            i0 = max(math.floor((zmin - reach - self.origin[1]) / res), 0)
            i1 = min(math.ceil((zmax + reach - self.origin[1]) / res), nz)
            if i1 <= i0 or j1 <= j0:
                return None
            return slice(i0, i1), slice(j0, j1)

        for s, ht in zip(obs.segments, obs.half_thickness, strict=True):
            w = window(min(s[0], s[2]), min(s[1], s[3]), max(s[0], s[2]), max(s[1], s[3]))
            if w is None:
                continue
            gx, gz = np.meshgrid(self._xs[w[1]], self._zs[w[0]])
            p = np.stack([gx.ravel(), gz.ravel()], axis=1)
            d = segment_distance(p, s[None])[:, 0] - ht
            clear[w] = np.minimum(clear[w], d.reshape(gx.shape))
        for b in obs.boxes:
            fp = b.footprint()
            w = window(fp[:, 0].min(), fp[:, 1].min(), fp[:, 0].max(), fp[:, 1].max())
            if w is None:
                continue
            gx, gz = np.meshgrid(self._xs[w[1]], self._zs[w[0]])
            p = np.stack([gx.ravel(), gz.ravel()], axis=1)
            clear[w] = np.minimum(clear[w], b.distance_xz(p).reshape(gx.shape))
        return np.maximum(clear, 0.0).ravel()

    def _build_graph(self) -> None:
        nav = self.navigable
        nz, nx = nav.shape
        res = self.config.resolution
        ids = np.full(nav.shape, -1, dtype=np.int64)
        cells = np.flatnonzero(nav)
        ids.ravel()[cells] = np.arange(len(cells))
        self._node_ids = ids
        self._node_cells = cells
        rows: list[NDArray[np.int64]] = []
        cols: list[NDArray[np.int64]] = []
        wts: list[F64] = []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            i = np.arange(nz)[:, None]
            j = np.arange(nx)[None, :]
            valid = (i + di >= 0) & (i + di < nz) & (j + dj >= 0) & (j + dj < nx) & nav
            ii, jj = np.nonzero(valid)
            i2f, j2f = ii + di, jj + dj
            ok = nav[i2f, j2f]
            if di != 0 and dj != 0:
                ok &= nav[ii + di, jj] & nav[ii, jj + dj]
            ii, jj, i2f, j2f = ii[ok], jj[ok], i2f[ok], j2f[ok]
            u = ids[ii, jj]
            v = ids[i2f, j2f]
            w = np.full(len(u), res * (math.sqrt(2.0) if di and dj else 1.0))
            rows += [u, v]
            cols += [v, u]
            wts += [w, w]
        n = len(cells)
        if rows:
            r = np.concatenate(rows)
            c = np.concatenate(cols)
            w = np.concatenate(wts)
        else:
            r = c = np.zeros(0, dtype=np.int64)
            w = np.zeros(0)
        self._graph = csr_matrix((w, (r, c)), shape=(n, n))

    # ----------------------------------------------------------------- coordinates

    @property
    def resolution(self) -> float:
        return self.config.resolution

    def world_to_cell(self, points: ArrayLike) -> NDArray[np.int64]:
        """(N, 2) ``(row, col)`` cells of world points (N, 3) (not clipped to the grid)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        res = self.config.resolution
        col = np.floor((p[:, 0] - self.origin[0]) / res).astype(np.int64)
        row = np.floor((p[:, 2] - self.origin[1]) / res).astype(np.int64)
        return np.stack([row, col], axis=1)

    def cell_to_world(self, cells: ArrayLike) -> F64:
        """(N, 3) floor points at the centres of cells (N, 2) ``(row, col)``."""
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        res = self.config.resolution
        x = self.origin[0] + (c[:, 1] + 0.5) * res
        z = self.origin[1] + (c[:, 0] + 0.5) * res
        return np.stack([x, np.full(len(c), self.floor_y), z], axis=1)

    def _in_grid(self, cells: NDArray[np.int64]) -> NDArray[np.bool_]:
        nz, nx = self.shape
        return (cells[:, 0] >= 0) & (cells[:, 0] < nz) & (cells[:, 1] >= 0) & (cells[:, 1] < nx)

    def navigable_points(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether each world point (N, 3) lies in a navigable cell."""
        c = self.world_to_cell(points)
        ok = self._in_grid(c)
        out = np.zeros(len(c), dtype=bool)
        out[ok] = self.navigable[c[ok, 0], c[ok, 1]]
        return out

    def is_navigable(self, p: ArrayLike) -> bool:
        """Whether the agent's body fits at floor point ``p`` (3,)."""
        return bool(self.navigable_points(np.asarray(p, dtype=np.float64).reshape(1, 3))[0])

    def component_of(self, p: ArrayLike) -> int:
        """Connected-component label of the cell of ``p`` (0 when not navigable)."""
        c = self.world_to_cell(p)
        if not self._in_grid(c)[0]:
            return 0
        return int(self.components[c[0, 0], c[0, 1]])

    def _clip_cells(self, cells: NDArray[np.int64]) -> NDArray[np.int64]:
        nz, nx = self.shape
        return np.stack([np.clip(cells[:, 0], 0, nz - 1), np.clip(cells[:, 1], 0, nx - 1)], axis=1)

    def snap_to_navigable(self, p: ArrayLike, largest_component: bool = False) -> F64:
        """Nearest navigable floor point (3,) to ``p`` (3,): ``p`` itself (on the floor) when navigable.

        Args:
            largest_component: snap into the largest connected component only.

        Raises:
            ValueError: when no navigable cell lies within ``max_snap_distance``.
        """
        q = np.asarray(p, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(q)):
            raise ValueError(f"cannot snap a non-finite point {q}")
        if self.n_components == 0:
            raise ValueError(f"scene {self.scene.name}: no navigable floor at all")
        on_floor = np.array([q[0], self.floor_y, q[2]])
        cell = self.world_to_cell(q)
        inside = bool(self._in_grid(cell)[0])
        if inside and self.navigable[cell[0, 0], cell[0, 1]]:
            if not largest_component or self.components[cell[0, 0], cell[0, 1]] == self.largest_component:
                return on_floor
        if largest_component:
            mask = self.components == self.largest_component
            cand = np.argwhere(mask)
            centres = self.cell_to_world(cand)
            d2 = (centres[:, 0] - q[0]) ** 2 + (centres[:, 2] - q[2]) ** 2
            k = int(np.argmin(d2))
            best = centres[k]
        else:
            c = self._clip_cells(cell)[0]
            near = self._nearest[:, c[0], c[1]]
            # The EDT's nearest cell is exact for the cell centre; refine among its neighbours for p.
            i0, j0 = int(near[0]), int(near[1])
            nz, nx = self.shape
            ii, jj = np.meshgrid(
                np.arange(max(i0 - 2, 0), min(i0 + 3, nz)),
                np.arange(max(j0 - 2, 0), min(j0 + 3, nx)),
                indexing="ij",
            )
            cand = np.stack([ii.ravel(), jj.ravel()], axis=1)
            cand = cand[self.navigable[cand[:, 0], cand[:, 1]]]
            centres = self.cell_to_world(cand)
            d2 = (centres[:, 0] - q[0]) ** 2 + (centres[:, 2] - q[2]) ** 2
            best = centres[int(np.argmin(d2))]
        dist = math.hypot(best[0] - q[0], best[2] - q[2])
        if dist > self.config.max_snap_distance:
            raise ValueError(
                f"scene {self.scene.name}: no navigable point within {self.config.max_snap_distance} m "
                f"of {q.tolist()} (nearest is {dist:.2f} m away)"
            )
        return np.asarray(best)

    # ----------------------------------------------------------------- geodesics

    def _node_of(self, p: ArrayLike) -> int:
        s = self.snap_to_navigable(p)
        c = self.world_to_cell(s)[0]
        return int(self._node_ids[c[0], c[1]])

    def _nodes_of(self, points: F64) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Graph nodes of points (N, 3) (navigable ones directly, others snapped); and which
        points got one (``False`` where nothing navigable lies within ``max_snap_distance``)."""
        cells = self.world_to_cell(points)
        inside = self._in_grid(cells)
        nodes = np.full(len(points), -1, dtype=np.int64)
        c = cells[inside]
        nodes[inside] = self._node_ids[c[:, 0], c[:, 1]]
        for k in np.flatnonzero(nodes < 0):
            try:
                nodes[k] = self._node_of(points[k])
            except ValueError:
                continue
        ok = nodes >= 0
        return nodes[ok], ok

    def _field(self, node: int) -> tuple[F64, NDArray[np.int32]]:
        hit = self._cache.get(node)
        if hit is not None:
            self._cache.move_to_end(node)
            return hit
        dist, pred = dijkstra(self._graph, directed=True, indices=node, return_predecessors=True)
        out = (np.asarray(dist), np.asarray(pred, dtype=np.int32))
        self._cache[node] = out
        while len(self._cache) > max(self.config.geodesic_cache_size, 1):
            self._cache.popitem(last=False)
        return out

    def distance_field(self, p: ArrayLike) -> F64:
        """(nz, nx) geodesic distance (m) from ``p`` (snapped) to every cell (``inf`` elsewhere)."""
        dist, _ = self._field(self._node_of(p))
        out = np.full(self.shape, np.inf)
        out.ravel()[self._node_cells] = dist
        return out

    def grid_distance_field_to(self, sources: ArrayLike) -> F64:
        """(nz, nx) grid geodesic distance (m) from every cell to the nearest of ``sources``
        (N, 3), one multi-source Dijkstra (the graph is symmetric).

        Sources are snapped like :meth:`geodesic_distance`'s targets (none within
        ``max_snap_distance``: dropped); a cell off the navigable ones takes its nearest
        navigable cell's distance. ``inf`` where no source is reachable. Unlike
        :meth:`geodesic_distance` this is the grid path length, never smoothed. Read it at world
        points with :meth:`grid_values_at`.
        """
        out = np.full(self.shape, np.inf)
        nodes, _ = self._nodes_of(np.asarray(sources, dtype=np.float64).reshape(-1, 3))
        if len(nodes) == 0:
            return out
        out.ravel()[self._node_cells] = dijkstra(
            self._graph, directed=True, indices=np.unique(nodes), min_only=True
        )
        return np.asarray(out[self._nearest[0], self._nearest[1]])

    def grid_values_at(self, field: ArrayLike, points: ArrayLike) -> F64:
        """(M,) values of a (nz, nx) grid ``field`` at the cells of world points (M, 3), points
        outside the grid clipped to its edge."""
        cells = self._clip_cells(self.world_to_cell(points))
        return np.asarray(np.asarray(field, dtype=np.float64)[cells[:, 0], cells[:, 1]])

    def grid_distances_to(self, sources: ArrayLike, queries: ArrayLike) -> F64:
        """(M,) grid geodesic distance (m) from each of ``queries`` (M, 3) to the nearest of
        ``sources`` (N, 3): :meth:`grid_distance_field_to` read at the queries."""
        return self.grid_values_at(self.grid_distance_field_to(sources), queries)

    def geodesic_distance(self, a: ArrayLike, b: ArrayLike) -> float:
        """Geodesic length (m) from ``a`` (3,) to the nearest of ``b`` (3,) or (N, 3).

        Both ends are snapped to navigable cells. ``nav.geodesic_mode`` picks the
        grid path length or its line-of-sight-smoothed length (the default).
        ``inf`` when no target is reachable (different components) or ``b`` is empty.
        """
        targets = np.asarray(b, dtype=np.float64).reshape(-1, 3)
        if len(targets) == 0:
            return math.inf
        mode = self.config.geodesic_mode
        if mode not in ("grid", "smoothed"):
            raise ValueError(f"nav.geodesic_mode must be 'grid' or 'smoothed', got {mode!r}")
        na = self._node_of(a)
        dist, _ = self._field(na)
        nodes, keep = self._nodes_of(targets)
        targets = targets[keep]
        grid_d = [float(d) for d in dist[nodes]]
        if not grid_d or not math.isfinite(min(grid_d)):
            return math.inf
        best = min(grid_d)
        if mode == "grid":
            return best
        order = np.argsort(grid_d)[: max(self.config.geodesic_smooth_candidates, 1)]
        limit = best * 1.0824 + 2.0 * self.config.resolution
        pa = self.snap_to_navigable(a)
        lengths = []
        for k in order:
            if grid_d[k] > limit:
                break
            path = self._path(na, nodes[k], pa, self.snap_to_navigable(targets[k]))
            lengths.append(float(np.linalg.norm(np.diff(path[:, [0, 2]], axis=0), axis=1).sum()))
        return min(lengths)

    def shortest_path(self, a: ArrayLike, b: ArrayLike) -> F64:
        """Waypoints (N, 3) from ``a`` to ``b`` (both snapped), ends included; (0, 3) if unreachable."""
        na, nb = self._node_of(a), self._node_of(b)
        dist, _ = self._field(na)
        if not math.isfinite(dist[nb]):
            return np.zeros((0, 3))
        return self._path(na, nb, self.snap_to_navigable(a), self.snap_to_navigable(b))

    def _path(self, na: int, nb: int, pa: F64, pb: F64) -> F64:
        _, pred = self._field(na)
        chain = [nb]
        while chain[-1] != na:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        if len(chain) == 1:
            return np.stack([pa, pb])
        cells = np.stack(np.unravel_index(self._node_cells[np.asarray(chain)], self.shape), axis=1)
        pts = self.cell_to_world(cells)
        pts[0] = pa
        pts[-1] = pb
        if self.config.path_simplify and len(pts) > 2:
            pts = self._simplify(pts)
        return pts

    def line_of_sight(self, a: ArrayLike, b: ArrayLike) -> bool:
        """Whether the floor segment a -> b (3,) stays within navigable cells (sampled at res / 2)."""
        pa = np.asarray(a, dtype=np.float64).reshape(3)
        pb = np.asarray(b, dtype=np.float64).reshape(3)
        n = max(math.ceil(math.hypot(pb[0] - pa[0], pb[2] - pa[2]) / (0.5 * self.config.resolution)), 1)
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        return bool(self.navigable_points(pa + t * (pb - pa)).all())

    def _simplify(self, pts: F64) -> F64:
        out = [pts[0]]
        anchor = 0
        i = 1
        while i < len(pts):
            if not self.line_of_sight(pts[anchor], pts[i]):
                anchor = i - 1
                out.append(pts[anchor])
            i += 1
        out.append(pts[-1])
        return np.asarray(out)

    # ----------------------------------------------------------------- motion

    def move(self, start: ArrayLike, end: ArrayLike, allow_sliding: bool = False) -> tuple[F64, bool]:
        """Move the body from ``start`` towards ``end`` (3,), stopping at the first blocked sample.

        Returns the reached floor point (3,) and whether the motion was blocked.
        With ``allow_sliding`` the blocked remainder is projected onto the
        obstacle's tangent (from the clearance gradient) and followed as far as it is free.
        """
        s = np.asarray(start, dtype=np.float64).reshape(3).copy()
        e = np.asarray(end, dtype=np.float64).reshape(3).copy()
        s[1] = e[1] = self.floor_y
        reached, blocked_at = self._advance(s, e)
        if blocked_at is None:
            return reached, False
        if allow_sliding:
            rest = e - reached
            c = self._clip_cells(self.world_to_cell(blocked_at))[0]
            g = self._grad[c[0], c[1]]  # (d/dz, d/dx)
            n = np.array([g[1], 0.0, g[0]])
            nn = float(np.linalg.norm(n))
            if nn > 1e-9:
                n /= nn
                along = float(rest @ n)
                if along < 0:
                    slide = rest - along * n
                    if float(np.linalg.norm(slide)) > 1e-6:
                        reached, _ = self._advance(reached, reached + slide)
        return reached, True

    def _advance(self, s: F64, e: F64) -> tuple[F64, F64 | None]:
        length = math.hypot(e[0] - s[0], e[2] - s[2])
        n = max(math.ceil(length / (0.5 * self.config.resolution)), 1)
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        samples = s + t * (e - s)
        ok = self.navigable_points(samples)
        if ok.all():
            return e, None
        first_bad = int(np.argmin(ok))
        if first_bad == 0:
            return s, samples[0]
        return samples[first_bad - 1], samples[first_bad]
