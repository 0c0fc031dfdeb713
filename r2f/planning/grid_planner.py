"""Global path planning on the agent's own 2D navigability grid.

Grid convention (the planner's input):

* ``classes`` is an ``(nx, nz)`` integer array (uint8 or int8): axis 0 indexes
  world X, axis 1 world Z. Codes are :class:`CellClass` (``UNKNOWN = 0``,
  ``FREE = 1``, ``OBSTACLE = 2``, the same values as the occupancy map's
  ``VoxelClass``, so its ``navigability_2d`` grid can be passed as is); any
  other value is treated as an obstacle.
* ``origin_xz`` is the world (x, z) of the lower corner of cell ``[0, 0]``;
  cell ``[i, j]`` covers ``x in [ox + i r, ox + (i + 1) r)`` and
  ``z in [oz + j r, oz + (j + 1) r)`` for resolution ``r`` (m). Its centre is
  ``origin + (index + 0.5) r``.

The search is A* (octile heuristic, admissible since every cell costs >= 1
per metre) on the 8-connected grid with no corner cutting, compiled with
numba. Obstacles are inflated by the agent radius with a Euclidean distance
transform; unknown cells are optionally traversable at a higher cost per
metre, and a soft clearance band keeps paths off walls. The same kernel,
without a target, gives a geodesic distance field from the start to every
cell (for nearest-frontier selection).
"""

from __future__ import annotations

import enum
import logging
import math
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from r2f.planning.config import PlannerConfig

log = logging.getLogger(__name__)

_SQRT2 = math.sqrt(2.0)


class CellClass(enum.IntEnum):
    """Codes of the planner's input grid (same values as the occupancy map's classes)."""

    UNKNOWN = 0
    FREE = 1
    OBSTACLE = 2


# ----------------------------------------------------------------------------
# numba kernels
# ----------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _heap_push(keys: Any, vals: Any, size: int, key: float, val: int) -> int:
    i = size
    keys[i] = key
    vals[i] = val
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= keys[i]:
            break
        keys[p], keys[i] = keys[i], keys[p]
        vals[p], vals[i] = vals[i], vals[p]
        i = p
    return size + 1


@numba.njit(cache=True, inline="always")
def _heap_pop(keys: Any, vals: Any, size: int) -> tuple[float, int, int]:
    key = keys[0]
    val = vals[0]
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        c = left
        right = left + 1
        if right < size and keys[right] < keys[left]:
            c = right
        if keys[i] <= keys[c]:
            break
        keys[c], keys[i] = keys[i], keys[c]
        vals[c], vals[i] = vals[i], vals[c]
        i = c
    return key, val, size


@numba.njit(cache=True)
def _search(cost: Any, start: int, target: int) -> tuple[Any, Any, bool]:
    """A* / Dijkstra over an (nx, nz) float64 per-metre cost grid (inf = blocked).

    Edge cost = step length (cells) x mean of the two cells' costs. With
    ``target < 0`` the whole reachable component is expanded (Dijkstra).
    Returns (dist (nx*nz,) in cell units, parent (nx*nz,) flat indices, found).
    """
    nx, nz = cost.shape
    n = nx * nz
    flat = cost.ravel()
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.bool_)
    cap = 8 * n + 8
    keys = np.empty(cap, np.float64)
    vals = np.empty(cap, np.int64)
    tx = target // nz
    tz = target % nz
    use_h = target >= 0
    dist[start] = 0.0
    size = _heap_push(keys, vals, 0, 0.0, start)
    di = np.array([-1, 1, 0, 0, -1, -1, 1, 1])
    dj = np.array([0, 0, -1, 1, -1, 1, -1, 1])
    found = False
    while size > 0:
        _, u, size = _heap_pop(keys, vals, size)
        if closed[u]:
            continue
        closed[u] = True
        if u == target:
            found = True
            break
        ui = u // nz
        uj = u % nz
        cu = flat[u]
        du = dist[u]
        for k in range(8):
            vi = ui + di[k]
            vj = uj + dj[k]
            if vi < 0 or vi >= nx or vj < 0 or vj >= nz:
                continue
            v = vi * nz + vj
            cv = flat[v]
            if closed[v] or not np.isfinite(cv):
                continue
            if k >= 4:
                # Diagonal: both orthogonal neighbours must be free (no corner cutting).
                if not (np.isfinite(flat[ui * nz + vj]) and np.isfinite(flat[vi * nz + uj])):
                    continue
                step = 1.4142135623730951
            else:
                step = 1.0
            nd = du + step * 0.5 * (cu + cv)
            if nd < dist[v]:
                dist[v] = nd
                parent[v] = u
                h = 0.0
                if use_h:
                    ax = abs(vi - tx)
                    az = abs(vj - tz)
                    h = max(ax, az) + (1.4142135623730951 - 1.0) * min(ax, az)
                size = _heap_push(keys, vals, size, nd + h, v)
    return dist, parent, found


@numba.njit(cache=True)
def _segment_cost(cost: Any, level: Any, x0: float, z0: float, x1: float, z1: float) -> tuple[float, int]:
    """Line integral of ``cost`` and max ``level`` over the cells a segment touches.

    The segment runs between continuous cell coordinates (x0, z0) and (x1, z1)
    (cell [i, j] spans [i, i + 1) x [j, j + 1)); the integral is in cell units.
    Amanatides-Woo traversal; a segment passing exactly through a cell corner
    also touches both side cells (conservative, like the search's no corner
    cutting). Any blocked (inf) or off-grid cell touched gives an inf integral.
    """
    nx, nz = cost.shape
    inf = np.inf
    i = math.floor(x0)
    j = math.floor(z0)
    i1 = math.floor(x1)
    j1 = math.floor(z1)
    if i < 0 or i >= nx or j < 0 or j >= nz or i1 < 0 or i1 >= nx or j1 < 0 or j1 >= nz:
        return inf, 0
    dx = x1 - x0
    dz = z1 - z0
    length = math.sqrt(dx * dx + dz * dz)
    si = 1 if dx > 0 else -1
    sj = 1 if dz > 0 else -1
    if dx != 0.0:
        tmx = ((i + (1 if si > 0 else 0)) - x0) / dx
        tdx = abs(1.0 / dx)
    else:
        tmx = inf
        tdx = inf
    if dz != 0.0:
        tmz = ((j + (1 if sj > 0 else 0)) - z0) / dz
        tdz = abs(1.0 / dz)
    else:
        tmz = inf
        tdz = inf
    total = 0.0
    lev = level[i, j]
    t = 0.0
    eps = 1e-9
    guard = 4 * (nx + nz) + 8
    while guard > 0:
        guard -= 1
        c = cost[i, j]
        if not np.isfinite(c):
            return inf, lev
        lev = max(lev, level[i, j])
        t_next = min(tmx, tmz, 1.0)
        total += c * (t_next - t) * length
        t = t_next
        if (i == i1 and j == j1) or t >= 1.0:
            break
        if abs(tmx - tmz) < eps:
            # Through a corner: both side cells are touched (with zero length).
            ci = i + si
            cj = j + sj
            if ci < 0 or ci >= nx or cj < 0 or cj >= nz:
                return inf, lev
            if not (np.isfinite(cost[ci, j]) and np.isfinite(cost[i, cj])):
                return inf, lev
            lev = max(lev, max(level[ci, j], level[i, cj]))
            i = ci
            j = cj
            tmx += tdx
            tmz += tdz
        elif tmx < tmz:
            i += si
            tmx += tdx
        else:
            j += sj
            tmz += tdz
        if i < 0 or i >= nx or j < 0 or j >= nz:
            return inf, lev
    return total, lev


@numba.njit(cache=True)
def _simplify(cost: Any, level: Any, pts: Any, slack: float) -> Any:
    """Greedy line-of-sight string pulling over path points (m, 2) in cell units.

    Point a may jump to point b when the straight segment touches no blocked
    cell, enters no higher ``level`` (e.g. unknown space) than the stretch of
    path a..b it replaces, and its cost integral is at most (1 + slack) times the stretch's.
    Returns the indices (k,) of kept points, first and last included.
    """
    m = pts.shape[0]
    seg_cost = np.zeros(m)
    seg_lev = np.zeros(m, np.int64)
    for k in range(m - 1):
        c, lv = _segment_cost(cost, level, pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1])
        seg_cost[k] = c
        seg_lev[k] = lv
    keep = np.empty(m, np.int64)
    nk = 0
    keep[nk] = 0
    nk += 1
    a = 0
    while a < m - 1:
        b = a + 1
        stretch = seg_cost[a]
        stretch_lev = seg_lev[a]
        while b + 1 < m:
            s2 = stretch + seg_cost[b]
            l2 = max(stretch_lev, seg_lev[b])
            c, lv = _segment_cost(cost, level, pts[a, 0], pts[a, 1], pts[b + 1, 0], pts[b + 1, 1])
            if np.isfinite(c) and lv <= l2 and c <= s2 * (1.0 + slack + 1e-9) + 1e-12:
                b += 1
                stretch = s2
                stretch_lev = l2
            else:
                break
        keep[nk] = b
        nk += 1
        a = b
    return keep[:nk]


@numba.njit(cache=True)
def _backtrack(parent: Any, start: int, goal: int) -> Any:
    """Flat cell indices (k,) from start to goal along the parent chain."""
    n = 1
    u = goal
    while u != start:
        u = parent[u]
        n += 1
    out = np.empty(n, np.int64)
    u = goal
    for k in range(n - 1, -1, -1):
        out[k] = u
        u = parent[u]
    return out


# ----------------------------------------------------------------------------
# Planner
# ----------------------------------------------------------------------------


def _as_xz(p: ArrayLike) -> NDArray[np.float64]:
    """(2,) world XZ from a (2,) XZ or (3,) XYZ point."""
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.size == 3:
        return a[[0, 2]]
    if a.size == 2:
        return a
    raise ValueError(f"expected a (2,) XZ or (3,) XYZ point, got shape {np.shape(p)}")


class GridPlanner:
    """A* planner over a free / obstacle / unknown grid (see module docstring).

    Call :meth:`update` whenever the map changes (it builds the inflated cost
    grid once), then :meth:`plan` and :meth:`distances_from` as often as needed.
    """

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self._cost: NDArray[np.float64] | None = None
        self._unit: NDArray[np.float64] | None = None
        self._classes: NDArray[np.integer[Any]] | None = None
        self._level: NDArray[np.int64] = np.zeros((1, 1), np.int64)
        self.origin_xz = np.zeros(2)
        self.resolution = 0.1

    # -- map ---------------------------------------------------------------

    def update(self, classes: NDArray[np.integer[Any]], origin_xz: ArrayLike, resolution: float) -> None:
        """Set the map.

        Args:
            classes: (nx, nz) integer :class:`CellClass` codes.
            origin_xz: (2,) world (x, z) of the lower corner of cell [0, 0].
            resolution: cell size (m).
        """
        cls = np.asarray(classes)
        if cls.ndim != 2:
            raise ValueError(f"classes must be an (nx, nz) grid, got shape {cls.shape}")
        if resolution <= 0:
            raise ValueError(f"resolution must be > 0, got {resolution}")
        cfg = self.config
        self._classes = cls
        self.origin_xz = _as_xz(origin_xz).copy()
        self.resolution = float(resolution)
        free = cls == CellClass.FREE
        unknown = cls == CellClass.UNKNOWN
        obstacle = ~(free | unknown)
        source = obstacle | unknown if cfg.inflate_unknown else obstacle
        hard = cfg.agent_radius + cfg.inflation_margin + 0.5 * resolution
        if source.any() and source.size:
            # Distance (m) from each cell centre to the nearest source cell centre.
            d = ndimage.distance_transform_edt(~source) * resolution
        else:
            d = np.full(cls.shape, np.inf)  # no obstacle at all (or an empty map)
        blocked = source | (d < hard - 1e-9)
        if not cfg.unknown_traversable:
            blocked |= unknown
        base = np.where(unknown, cfg.unknown_cost, 1.0)
        if cfg.clearance_distance > 0 and cfg.clearance_cost > 0:
            frac = np.clip(1.0 - (d - hard) / cfg.clearance_distance, 0.0, 1.0)
            base = base + cfg.clearance_cost * frac
        cost = np.where(blocked, np.inf, base)
        self._cost = np.ascontiguousarray(cost, dtype=np.float64)
        self._unit = np.ascontiguousarray(np.where(blocked, np.inf, 1.0), dtype=np.float64)
        self._level = np.ascontiguousarray(unknown, dtype=np.int64)

    set_grid = update
    """Alias of :meth:`update`."""

    @property
    def cost(self) -> NDArray[np.float64]:
        """(nx, nz) per-metre traversal cost (>= 1), ``inf`` where blocked."""
        if self._cost is None:
            raise RuntimeError("GridPlanner.update() must be called before planning")
        return self._cost

    @property
    def blocked(self) -> NDArray[np.bool_]:
        """(nx, nz) True where the agent's centre may not be (inflated obstacles)."""
        return ~np.isfinite(self.cost)

    @property
    def shape(self) -> tuple[int, int]:
        c = self.cost
        return int(c.shape[0]), int(c.shape[1])

    def world_to_cell(self, xz: ArrayLike) -> NDArray[np.int64]:
        """Cell indices (N, 2) (may be outside the grid) of world XZ points (N, 2)."""
        p = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        return np.floor((p - self.origin_xz) / self.resolution).astype(np.int64)

    def cell_to_world(self, cells: ArrayLike) -> NDArray[np.float64]:
        """World XZ (N, 2) of the centres of cells (N, 2)."""
        c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return self.origin_xz + (c + 0.5) * self.resolution

    def in_grid(self, cells: NDArray[np.int64]) -> NDArray[np.bool_]:
        nx, nz = self.shape
        return (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < nz)

    def is_traversable(self, xz: ArrayLike) -> bool:
        """Whether the agent's centre may be at world point ``xz`` (2,) or (3,)."""
        return bool(self.traversable(_as_xz(xz)[None])[0])

    def traversable(self, xz: ArrayLike) -> NDArray[np.bool_]:
        """Whether the agent's centre may be at each of the world points ``xz`` (M, 2): (M,)."""
        c = self.world_to_cell(np.asarray(xz, dtype=np.float64).reshape(-1, 2))
        inside = self.in_grid(c)
        out = np.zeros(len(c), dtype=bool)
        out[inside] = np.isfinite(self.cost[c[inside, 0], c[inside, 1]])
        return out

    # -- search ------------------------------------------------------------

    def _nearest_cell(
        self, p: NDArray[np.float64], radius: float, ok: NDArray[np.bool_], tie: NDArray[np.float64] | None
    ) -> tuple[int, int] | None:
        """The ``ok`` cell whose centre is nearest to point p (2,) within ``radius``.

        Ties (equal Euclidean distance) break on ``tie`` (smaller first).
        """
        nx, nz = self.shape
        r = self.resolution
        c = (p - self.origin_xz) / r
        k = math.ceil(radius / r) + 1
        i0, i1 = max(math.floor(c[0]) - k, 0), min(math.floor(c[0]) + k + 1, nx)
        j0, j1 = max(math.floor(c[1]) - k, 0), min(math.floor(c[1]) + k + 1, nz)
        if i0 >= i1 or j0 >= j1:
            return None
        ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
        d = np.hypot(ii + 0.5 - c[0], jj + 0.5 - c[1]) * r
        valid = ok[i0:i1, j0:j1] & (d <= radius + 1e-9)
        if not valid.any():
            return None
        d = np.where(valid, d, np.inf)
        if tie is not None:
            t = np.where(valid, tie[i0:i1, j0:j1], np.inf)
            # Lexicographic (distance rounded to 1 mm, tie).
            order = np.lexsort((t.ravel(), np.round(d.ravel(), 3)))
            flat = int(order[0])
        else:
            flat = int(np.argmin(d))
        a, b = np.unravel_index(flat, d.shape)
        return int(a) + i0, int(b) + j0

    def _start_cell(self, start: NDArray[np.float64]) -> tuple[tuple[int, int], bool] | None:
        """Start cell and whether it was snapped (None if no traversable cell nearby)."""
        c = self.world_to_cell(start)
        if self.in_grid(c)[0] and np.isfinite(self.cost[c[0, 0], c[0, 1]]):
            return (int(c[0, 0]), int(c[0, 1])), False
        cell = self._nearest_cell(start, self.config.start_snap_radius, np.isfinite(self.cost), None)
        if cell is None:
            return None
        return cell, True

    def distances_from(self, start_xz: ArrayLike, weighted: bool = True) -> NDArray[np.float64]:
        """Geodesic distance field (nx, nz) from the start to every cell.

        Args:
            start_xz: (2,) world XZ or (3,) XYZ start.
            weighted: True gives the planner's cost (metres x per-metre cost, as
                :meth:`plan` minimises); False gives plain 8-connected path
                length in metres on the inflated grid.

        Returns:
            (nx, nz) float64, ``inf`` where blocked or unreachable (everywhere if
            the start has no traversable cell within ``start_snap_radius``).
        """
        start = _as_xz(start_xz)
        grid = self.cost if weighted else self._unit
        assert grid is not None
        sc = self._start_cell(start)
        if sc is None:
            return np.full(self.shape, np.inf)
        (si, sj), _ = sc
        dist, _, _ = _search(grid, si * self.shape[1] + sj, -1)
        return dist.reshape(self.shape) * self.resolution

    def lookup(
        self, field: NDArray[np.float64], points_xz: ArrayLike, snap_radius: float = 0.0
    ) -> NDArray[np.float64]:
        """Field values (M,) at world points (M, 2) (or (M, 3)).

        With ``snap_radius`` > 0 each point takes the smallest value of
        ``field + euclidean offset`` over cells within that radius (a frontier
        point on an unknown or inflated cell gets the distance to the nearest
        reachable cell beside it). Points off the grid give ``inf``.
        """
        p = np.asarray(points_xz, dtype=np.float64)
        p = p.reshape(-1, p.shape[-1] if p.ndim > 1 else p.size)
        if p.shape[1] == 3:
            p = p[:, [0, 2]]
        nx, nz = field.shape
        r = self.resolution
        k = math.ceil(snap_radius / r)
        offs = np.arange(-k, k + 1)
        oi, oj = np.meshgrid(offs, offs, indexing="ij")
        oi_f, oj_f = oi.ravel(), oj.ravel()
        cont = (p - self.origin_xz) / r  # (M, 2)
        base = np.floor(cont).astype(np.int64)
        ci = base[:, 0:1] + oi_f[None, :]
        cj = base[:, 1:2] + oj_f[None, :]
        off = np.hypot(ci + 0.5 - cont[:, 0:1], cj + 0.5 - cont[:, 1:2]) * r
        inside = (ci >= 0) & (ci < nx) & (cj >= 0) & (cj < nz)
        if k > 0:
            inside &= off <= snap_radius + 1e-9
        else:
            off = np.zeros_like(off)
        vals = np.full(ci.shape, np.inf)
        vals[inside] = field[ci[inside], cj[inside]] + off[inside]
        return np.asarray(vals.min(axis=1), dtype=np.float64)

    def plan(self, start_xz: ArrayLike, goal_xz: ArrayLike) -> NDArray[np.float64] | None:
        """Waypoints (N, 2) world XZ from start to goal, both ends included (N >= 2).

        The path ends at ``goal_xz`` when its cell is reachable, else at the
        centre of the reachable cell nearest to it within ``goal_snap_radius``.
        Returns None when no such cell exists or the start has no traversable
        cell within ``start_snap_radius``.
        """
        cfg = self.config
        cost = self.cost
        nx, nz = self.shape
        start = _as_xz(start_xz)
        goal = _as_xz(goal_xz)
        sc = self._start_cell(start)
        if sc is None:
            log.debug("plan: no traversable start cell near %s", start)
            return None
        (si, sj), start_snapped = sc
        gc = self.world_to_cell(goal)
        goal_ok = bool(self.in_grid(gc)[0]) and bool(np.isfinite(cost[gc[0, 0], gc[0, 1]]))
        target = int(gc[0, 0] * nz + gc[0, 1]) if goal_ok else -1
        dist, parent, found = _search(cost, si * nz + sj, target)
        goal_snapped = not found
        if found:
            gi, gj = int(gc[0, 0]), int(gc[0, 1])
        else:
            # Search exhausted the start's component: dist is complete there.
            d2 = dist.reshape(nx, nz)
            cell = self._nearest_cell(goal, cfg.goal_snap_radius, np.isfinite(d2), d2)
            if cell is None:
                log.debug("plan: goal %s unreachable from %s", goal, start)
                return None
            gi, gj = cell
        idx = _backtrack(parent, si * nz + sj, gi * nz + gj)
        cc = np.stack([idx // nz, idx % nz], axis=1)
        pts = cc.astype(np.float64) + 0.5
        # Exact ends (continuous cell units) unless snapped; the cell centres stay
        # in, so every segment of the unsimplified path is collision free.
        if not start_snapped:
            pts = np.vstack([(start - self.origin_xz)[None] / self.resolution, pts])
        if not goal_snapped:
            pts = np.vstack([pts, (goal - self.origin_xz)[None] / self.resolution])
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        if cfg.simplify and len(pts) > 2:
            keep = _simplify(cost, self._level, pts, cfg.simplify_cost_slack)
            pts = pts[keep]
        world = self.origin_xz + pts * self.resolution
        if start_snapped:
            world = np.vstack([start[None], world])
        return np.asarray(world, dtype=np.float64)

    def nearest_traversable(self, xz: ArrayLike, radius: float | None = None) -> NDArray[np.float64] | None:
        """World XZ (2,) where the agent may stand nearest to ``xz`` (2,) or (3,).

        The point itself when traversable, else the nearest traversable cell
        centre within ``radius`` (default ``goal_snap_radius``); None if none.
        """
        p = _as_xz(xz)
        if self.is_traversable(p):
            return p.copy()
        r = self.config.goal_snap_radius if radius is None else radius
        cell = self._nearest_cell(p, r, np.isfinite(self.cost), None)
        if cell is None:
            return None
        return self.cell_to_world([cell])[0]

    def path_lengths(self, start_xz: ArrayLike, goals_xz: ArrayLike) -> NDArray[np.float64]:
        """Planar path length (M,) in metres from the start to each goal (M, 2) or (M, 3).

        One Dijkstra flood (unit cost, so plain 8-connected length on the
        inflated grid, at most 8.3 % above the length of a straight shortcut);
        a goal on a blocked or unreachable cell gets the smallest length to a
        reachable cell within ``goal_snap_radius`` of it plus the straight
        offset from there (``plan`` would end at such a cell).
        ``inf`` where unreachable.
        """
        g = np.asarray(goals_xz, dtype=np.float64)
        if g.size == 0:
            return np.zeros(0)
        field = self.distances_from(start_xz, weighted=False)
        exact = self.lookup(field, g)
        snapped = self.lookup(field, g, snap_radius=self.config.goal_snap_radius)
        return np.where(np.isfinite(exact), exact, snapped)

    def path_length(self, waypoints: NDArray[np.float64]) -> float:
        """Planar length (m) of a waypoint polyline (N, 2)."""
        if len(waypoints) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
