"""Frontier regions: single-linkage clusters of frontier voxels with stable identities.

Clustering: two frontier points belong to the same region when a chain of points
joins them in which consecutive points are at most ``merge_radius`` apart
(single linkage). It is computed exactly with a grid of cells of edge
``merge_radius / sqrt(3)`` (points sharing a cell are always linked), and a
union-find over cells that checks point pairs only between cells whose boxes can
be within the radius.

Identity rule (applied on every :meth:`FrontierRegions.update`):

1. Overlap between a new region and an old one is the number of voxels (points
   quantised to ``voxel_size`` cells) they share.
2. Each new region proposes the old region it overlaps most; ties go to the
   older id (ids are issued in increasing order, so the smaller id).
3. An old id is inherited by at most one new region: among the new regions
   proposing it, the one with the largest overlap (ties: the one whose smallest
   voxel comes first lexicographically). All other new regions, and those with no
   overlap at all, get fresh ids, issued in the lexicographic order of their
   smallest voxel.
4. ``RegionUpdate.id_map`` maps every previous id to the id of the new region that
   holds most of its voxels (itself when inherited, the absorbing region's id after a
   merge), or -1 when none of its voxels is left. A consumer keyed by region id (the
   ray-frontier memory) can merge or drop its entries with it.

A recomputation on unchanged frontier points therefore returns the same regions
with the same ids.

Invalidation and visited filter: :meth:`FrontierRegions.invalidate_near` drops the
regions whose centroid is within the radius and suppresses frontier points within
it in every later update; regions whose centroid is within ``visited_filter`` of
a position passed to :meth:`FrontierRegions.record_position` are left out of the
valid regions (they keep their identity internally and reappear if the filter is
changed). Distances are planar (XZ) when ``planar_distances`` is set.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.mapping.config import RegionConfig

log = logging.getLogger(__name__)

_OFFSETS = np.array(
    [
        (dx, dy, dz)
        for dx in range(-2, 3)
        for dy in range(-2, 3)
        for dz in range(-2, 3)
        if (dx, dy, dz) > (0, 0, 0)
    ],
    dtype=np.int64,
)


@nb.njit(cache=True)
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@nb.njit(cache=True)
def _cluster_cells(pts, starts, codes, cells, offsets, dims, r2, cell):
    """Union-find over occupied cells; returns the root cell of every cell.

    pts: (N, 3) points sorted by cell; starts: (C + 1,) offsets of each cell's points;
    codes: (C,) sorted int64 cell codes; cells: (C, 3) cell coords (relative, >= 0);
    dims: (3,) code strides base; r2: squared radius; cell: cell edge.
    """
    n_cells = codes.shape[0]
    parent = np.arange(n_cells)
    for a in range(n_cells):
        for o in range(offsets.shape[0]):
            bx = cells[a, 0] + offsets[o, 0]
            by = cells[a, 1] + offsets[o, 1]
            bz = cells[a, 2] + offsets[o, 2]
            if bx < 0 or by < 0 or bz < 0 or bx >= dims[0] or by >= dims[1] or bz >= dims[2]:
                continue
            code = (bx * dims[1] + by) * dims[2] + bz
            b = np.searchsorted(codes, code)
            if b >= n_cells or codes[b] != code:
                continue
            ra = _find(parent, a)
            rb = _find(parent, b)
            if ra == rb:
                continue
            # Largest possible distance between the two cell boxes: link without checking.
            gx = abs(offsets[o, 0]) + 1
            gy = abs(offsets[o, 1]) + 1
            gz = abs(offsets[o, 2]) + 1
            linked = (gx * gx + gy * gy + gz * gz) * cell * cell <= r2
            if not linked:
                # Smallest possible distance: skip if the boxes are too far apart.
                hx = max(abs(offsets[o, 0]) - 1, 0)
                hy = max(abs(offsets[o, 1]) - 1, 0)
                hz = max(abs(offsets[o, 2]) - 1, 0)
                if (hx * hx + hy * hy + hz * hz) * cell * cell > r2:
                    continue
                for i in range(starts[a], starts[a + 1]):
                    for j in range(starts[b], starts[b + 1]):
                        dx = pts[i, 0] - pts[j, 0]
                        dy = pts[i, 1] - pts[j, 1]
                        dz = pts[i, 2] - pts[j, 2]
                        if dx * dx + dy * dy + dz * dz <= r2:
                            linked = True
                            break
                    if linked:
                        break
            if linked:
                if ra < rb:
                    parent[rb] = ra
                else:
                    parent[ra] = rb
    for a in range(n_cells):
        parent[a] = _find(parent, a)
    return parent


def single_linkage(points: ArrayLike, radius: float) -> NDArray[np.int64]:
    """Single-linkage cluster labels (N,) of points (N, 3) with linkage distance ``radius``.

    Two points share a label iff a chain of points with consecutive distances
    ``<= radius`` joins them. Labels are 0..K-1, numbered in order of each cluster's
    first point in the input.
    """
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    n = len(p)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if not np.all(np.isfinite(p)):
        raise ValueError("single_linkage: points must be finite")
    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    cell = radius / math.sqrt(3.0) * (1.0 - 1e-9)
    c = np.floor(p / cell).astype(np.int64)
    c -= c.min(axis=0)
    dims = c.max(axis=0) + 1
    code = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
    order = np.argsort(code, kind="stable")
    sc = code[order]
    uniq, first = np.unique(sc, return_index=True)
    starts = np.append(first, n).astype(np.int64)
    cells = c[order][first]
    r2 = radius * radius * (1.0 + 1e-12)
    root = _cluster_cells(p[order], starts, uniq, cells, _OFFSETS, dims.astype(np.int64), r2, cell)
    cell_of_sorted = np.repeat(np.arange(len(uniq)), np.diff(starts))
    lab_sorted = root[cell_of_sorted]
    raw = np.empty(n, dtype=np.int64)
    raw[order] = lab_sorted
    # Renumber by first appearance in the input order.
    _, first_pos, inv = np.unique(raw, return_index=True, return_inverse=True)
    rank = np.empty(len(first_pos), dtype=np.int64)
    rank[np.argsort(first_pos, kind="stable")] = np.arange(len(first_pos))
    return rank[inv.reshape(-1)]


@dataclass
class Region:
    """One frontier region.

    Attributes:
        id: stable integer identity (see the module docstring).
        centroid: (3,) float64 mean of the member points.
        voxels: (N, 3) float64 member points (frontier voxel centres), world frame.
    """

    id: int
    centroid: NDArray[np.float64]
    voxels: NDArray[np.float64]

    @property
    def size(self) -> int:
        """Number of member voxels."""
        return len(self.voxels)


@dataclass
class RegionUpdate:
    """Result of :meth:`FrontierRegions.update`.

    Attributes:
        regions: the valid regions (after invalidation and visited filtering), by id.
        id_map: every id of the previous update's regions -> the id of the new region
            holding most of its voxels, or -1 if none is left.
        created: ids issued by this update.
        removed: previous ids that no longer exist.
    """

    regions: list[Region]
    id_map: dict[int, int] = field(default_factory=dict)
    created: list[int] = field(default_factory=list)
    removed: list[int] = field(default_factory=list)

    def ids(self) -> NDArray[np.int64]:
        """(M,) int64 ids of :attr:`regions`."""
        return np.array([r.id for r in self.regions], dtype=np.int64)

    def centroids(self) -> NDArray[np.float64]:
        """(M, 3) float64 centroids of :attr:`regions`."""
        return np.array([r.centroid for r in self.regions], dtype=np.float64).reshape(-1, 3)


def _keys(points: NDArray[np.float64], voxel_size: float) -> NDArray[np.int64]:
    q = np.floor(points / voxel_size).astype(np.int64) + (1 << 20)
    if len(q) and (q.min() < 0 or q.max() >= (1 << 21)):
        raise ValueError("frontier points lie too far from the origin (beyond 2^20 voxels)")
    return (q[:, 0] << 42) | (q[:, 1] << 21) | q[:, 2]


class FrontierRegions:
    """Clusters frontier points into regions and keeps their identities across updates.

    Args:
        config: thresholds (merge radius, invalidation radius, visited filter, ...).
        voxel_size: cell (m) to which points are quantised when counting shared voxels.
    """

    def __init__(self, config: RegionConfig | None = None, voxel_size: float = 0.1) -> None:
        if not voxel_size > 0:
            raise ValueError("voxel_size must be positive")
        self.config = config if config is not None else RegionConfig()
        self.voxel_size = float(voxel_size)
        self.reset()

    def reset(self) -> None:
        """Forget regions, ids, suppressions and visited positions (a new episode)."""
        self._next_id = 0
        self._all: list[Region] = []  # every region of the last update, by id
        self._valid: list[Region] = []
        self._keys = np.zeros(0, dtype=np.int64)  # sorted voxel keys of _all
        self._key_ids = np.zeros(0, dtype=np.int64)  # region id of each key
        self._suppressed: list[tuple[NDArray[np.float64], float]] = []
        self._visited = np.zeros((0, 3), dtype=np.float64)

    # --------------------------------------------------------------- access
    @property
    def regions(self) -> list[Region]:
        """The valid regions of the last update (minus those invalidated since), by id."""
        return list(self._valid)

    def __len__(self) -> int:
        return len(self._valid)

    def ids(self) -> NDArray[np.int64]:
        """(M,) int64 ids of the valid regions."""
        return np.array([r.id for r in self._valid], dtype=np.int64)

    def centroids(self) -> NDArray[np.float64]:
        """(M, 3) float64 centroids of the valid regions (same order as :meth:`ids`)."""
        return np.array([r.centroid for r in self._valid], dtype=np.float64).reshape(-1, 3)

    def get(self, region_id: int) -> Region | None:
        """The valid region with this id, or None."""
        for r in self._valid:
            if r.id == region_id:
                return r
        return None

    @property
    def visited_positions(self) -> NDArray[np.float64]:
        """(P, 3) recorded agent positions."""
        return self._visited.copy()

    # ------------------------------------------------------------- distances
    def _dist2(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """Squared distances (len(a), len(b)) between point sets (planar if configured)."""
        d = a[:, None, :] - b[None, :, :]
        if self.config.planar_distances:
            return d[..., 0] ** 2 + d[..., 2] ** 2
        return np.einsum("ijk,ijk->ij", d, d)

    # --------------------------------------------------------------- update
    def record_position(self, position: ArrayLike) -> None:
        """Record an agent position (3,) for the visited filter."""
        p = np.asarray(position, dtype=np.float64).reshape(1, 3)
        if not np.all(np.isfinite(p)):
            raise ValueError("record_position: position must be finite")
        if len(self._visited):
            last = self._visited[-1:]
            if float(self._dist2(p, last)[0, 0]) < self.config.visited_spacing**2:
                return
        self._visited = np.vstack([self._visited, p])

    def invalidate_near(self, point: ArrayLike, radius: float | None = None) -> list[int]:
        """Invalidate regions whose centroid is within ``radius`` (default
        ``invalidation_radius``) of ``point`` (3,); suppress frontier points there from
        now on. Returns the invalidated ids."""
        r = self.config.invalidation_radius if radius is None else float(radius)
        p = np.asarray(point, dtype=np.float64).reshape(1, 3)
        if not np.all(np.isfinite(p)) or not r >= 0:
            raise ValueError("invalidate_near: point must be finite and radius >= 0")
        self._suppressed.append((p[0].copy(), r))
        if not self._all:
            return []
        cents = np.array([g.centroid for g in self._all])
        hit = self._dist2(cents, p)[:, 0] <= r * r
        gone = {g.id for g, h in zip(self._all, hit, strict=True) if h}
        if gone:
            self._all = [g for g in self._all if g.id not in gone]
            self._valid = [g for g in self._valid if g.id not in gone]
            keep = ~np.isin(self._key_ids, np.fromiter(gone, dtype=np.int64))
            self._keys, self._key_ids = self._keys[keep], self._key_ids[keep]
        return sorted(gone)

    def update(self, frontier_points: ArrayLike, agent_position: ArrayLike | None = None) -> RegionUpdate:
        """Recluster the current frontier points (N, 3) and carry identities over.

        Args:
            frontier_points: (N, 3) world points (frontier voxel centres).
            agent_position: optional (3,) position to :meth:`record_position` first.
        """
        if agent_position is not None:
            self.record_position(agent_position)
        pts = np.asarray(frontier_points, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(pts)):
            raise ValueError("frontier_points must be finite")
        cfg = self.config
        if self._suppressed and len(pts):
            centres = np.array([c for c, _ in self._suppressed])
            radii = np.array([r for _, r in self._suppressed])
            keep = ~np.any(self._dist2(pts, centres) <= radii[None] ** 2, axis=1)
            pts = pts[keep]
        keys = _keys(pts, self.voxel_size)
        # Canonical order (by voxel key) so that labels do not depend on input order.
        order = np.argsort(keys, kind="stable")
        pts, keys = pts[order], keys[order]
        labels = single_linkage(pts, cfg.merge_radius)
        n_new = int(labels.max()) + 1 if len(labels) else 0
        sizes = np.bincount(labels, minlength=n_new)
        # Overlaps with the previous regions.
        prev_ids = [g.id for g in self._all]
        if len(self._keys) and len(keys):
            pos = np.minimum(np.searchsorted(self._keys, keys), len(self._keys) - 1)
            match = self._keys[pos] == keys
            old_of_pt = np.where(match, self._key_ids[pos], -1)
        else:
            old_of_pt = np.full(len(keys), -1, dtype=np.int64)
        m = old_of_pt >= 0
        pairs_new, pairs_old, counts = _pair_counts(labels[m], old_of_pt[m])
        # Rule 2: each new region proposes its best old id (ties -> smaller id).
        best_old = np.full(n_new, -1, dtype=np.int64)
        best_cnt = np.zeros(n_new, dtype=np.int64)
        for nl, ol, ct in zip(pairs_new.tolist(), pairs_old.tolist(), counts.tolist(), strict=True):
            if ct > best_cnt[nl] or (ct == best_cnt[nl] and ol < best_old[nl]):
                best_cnt[nl], best_old[nl] = ct, ol
        # Rule 3: an old id goes to the proposer with the largest overlap (ties -> first label).
        winner: dict[int, int] = {}
        for nl in range(n_new):
            ol = int(best_old[nl])
            if ol < 0:
                continue
            w = winner.get(ol)
            if w is None or best_cnt[nl] > best_cnt[w]:
                winner[ol] = nl
        new_ids = np.full(n_new, -1, dtype=np.int64)
        for ol, nl in winner.items():
            new_ids[nl] = ol
        created: list[int] = []
        for nl in range(n_new):
            if new_ids[nl] < 0:
                new_ids[nl] = self._next_id
                created.append(self._next_id)
                self._next_id += 1
        # id_map: old id -> id of the new region holding most of its voxels.
        id_map = {i: -1 for i in prev_ids}
        best_for_old: dict[int, tuple[int, int]] = {}
        for nl, ol, ct in zip(pairs_new.tolist(), pairs_old.tolist(), counts.tolist(), strict=True):
            cur = best_for_old.get(ol)
            if cur is None or ct > cur[0] or (ct == cur[0] and int(new_ids[nl]) < cur[1]):
                best_for_old[ol] = (ct, int(new_ids[nl]))
        for ol, (_, nid) in best_for_old.items():
            id_map[ol] = nid
        removed = sorted(set(prev_ids) - set(new_ids.tolist()))
        # Build regions.
        regions: list[Region] = []
        if n_new:
            grp = np.argsort(labels, kind="stable")
            bounds = np.concatenate([[0], np.cumsum(sizes)])
            for nl in range(n_new):
                members = pts[grp[bounds[nl] : bounds[nl + 1]]]
                regions.append(Region(int(new_ids[nl]), members.mean(axis=0), members))
        regions.sort(key=lambda g: g.id)
        regions = [g for g in regions if g.size >= cfg.min_region_size]
        self._all = regions
        kept_ids = np.array([g.id for g in regions], dtype=np.int64)
        keep_pt = np.isin(new_ids[labels], kept_ids) if len(labels) else np.zeros(0, dtype=bool)
        self._keys, self._key_ids = keys[keep_pt], new_ids[labels][keep_pt]
        self._valid = self._visited_filter(regions)
        return RegionUpdate(list(self._valid), id_map, created, removed)

    def _visited_filter(self, regions: list[Region]) -> list[Region]:
        r = self.config.visited_filter
        if r <= 0 or not len(self._visited) or not regions:
            return list(regions)
        cents = np.array([g.centroid for g in regions])
        near = np.any(self._dist2(cents, self._visited) <= r * r, axis=1)
        return [g for g, n in zip(regions, near, strict=True) if not n]


def _pair_counts(
    new_labels: NDArray[np.int64], old_ids: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Unique (new label, old id) pairs and their counts."""
    if len(new_labels) == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    stride = int(old_ids.max()) + 1
    code = new_labels * stride + old_ids
    u, c = np.unique(code, return_counts=True)
    return u // stride, u % stride, c
