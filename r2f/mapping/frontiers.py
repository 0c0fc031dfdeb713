"""Frontier voxels of an :class:`~r2f.mapping.occupancy.OccupancyMap` (paper Sec. III-C).

A voxel ``x`` is a frontier voxel when

1. it is free (log-odds < tau_free);
2. its centre height lies in the band ``floor_y + [band_min, band_max]``;
3. at least ``k_unknown`` of its six face neighbours are unknown
   (tau_free <= l <= tau_occ, never-observed voxels included), and
4. at least ``k_free`` of its six face neighbours are free.

:class:`FrontierExtractor` keeps the frontier voxels of each map block and, on
:meth:`~FrontierExtractor.update`, recomputes only the blocks the map changed
since the previous call and their six face-neighbour blocks (a voxel's status
depends on its face neighbours only, which lie in the same or an adjacent block).
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from r2f.mapping import _kernels as K
from r2f.mapping.config import FrontierConfig
from r2f.mapping.occupancy import OccupancyMap

log = logging.getLogger(__name__)

_FACE = np.array(
    [[0, 0, 0], [-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], dtype=np.int64
)


def frontier_voxels(
    omap: OccupancyMap, floor_y: float, config: FrontierConfig | None = None
) -> NDArray[np.int64]:
    """All frontier voxel indices (N, 3) of ``omap`` (no caching, no thinning)."""
    cfg = config if config is not None else FrontierConfig()
    slots = np.arange(omap.n_blocks, dtype=np.int64)
    return _extract(omap, floor_y, cfg, slots)[0]


def _band_slots(omap: OccupancyMap, slots: NDArray[np.int64], iy_lo: int, iy_hi: int) -> NDArray[np.int64]:
    b = omap.block_size
    by = omap.block_coords()[slots, 1] * b
    return slots[(by + b - 1 >= iy_lo) & (by <= iy_hi)]


def _extract(
    omap: OccupancyMap, floor_y: float, cfg: FrontierConfig, slots: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Frontier voxel indices (N, 3) in blocks ``slots`` and the slot (N,) of each."""
    iy_lo, iy_hi = omap.band_index_range(floor_y, (cfg.band_min, cfg.band_max))
    slots = _band_slots(omap, np.ascontiguousarray(slots, dtype=np.int64), iy_lo, iy_hi)
    if len(slots) == 0:
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    oc = omap.config
    bc = omap.block_coords()[slots]
    nbr = omap.block_slots((bc[:, None, :] + _FACE[None, 1:]).reshape(-1, 3)).reshape(-1, 6)
    row, loc = K.frontier_mask(
        slots, nbr, omap._logodds, omap._coords, omap._shift, iy_lo, iy_hi,
        np.float32(oc.tau_free), np.float32(oc.tau_occ), int(cfg.k_unknown), int(cfg.k_free),
    )
    b = omap.block_size
    lx, rem = np.divmod(loc, b * b)
    ly, lz = np.divmod(rem, b)
    idx = omap.block_coords()[slots[row]] * b + np.stack([lx, ly, lz], axis=-1)
    return idx.astype(np.int64), slots[row]


def downsample_voxels(idx: NDArray[np.int64], voxel_size: float, cell: float) -> NDArray[np.int64]:
    """Keep one voxel per cubic ``cell`` (m): the lexicographically smallest index (x, y, z).

    Args:
        idx: (N, 3) voxel indices.
    Returns:
        (M, 3) kept indices, sorted lexicographically.
    """
    if len(idx) == 0:
        return idx
    cells = np.floor((idx.astype(np.float64) + 0.5) * voxel_size / cell).astype(np.int64)
    order = np.lexsort((idx[:, 2], idx[:, 1], idx[:, 0], cells[:, 2], cells[:, 1], cells[:, 0]))
    c = cells[order]
    first = np.ones(len(c), dtype=bool)
    first[1:] = np.any(c[1:] != c[:-1], axis=1)
    kept = idx[order[first]]
    return kept[np.lexsort((kept[:, 2], kept[:, 1], kept[:, 0]))]


class FrontierExtractor:
    """Incremental frontier-voxel extraction (see the module docstring)."""

    def __init__(self, config: FrontierConfig | None = None) -> None:
        self.config = config if config is not None else FrontierConfig()
        self._idx = np.zeros((0, 3), dtype=np.int64)  # frontier voxels, grouped by block
        self._owner = np.zeros(0, dtype=np.int64)  # block slot of each
        self._map_id: int | None = None
        self._epoch = -1
        self._seen = -1
        self._floor_y: float | None = None
        self._indices = np.zeros((0, 3), dtype=np.int64)
        self._voxel_size = 0.1
        self.last_recomputed_blocks = 0
        """Number of blocks the last :meth:`update` re-examined (for diagnostics)."""

    def reset(self) -> None:
        """Forget the cache; the next :meth:`update` recomputes everything."""
        self._map_id = None

    def update(self, omap: OccupancyMap, floor_y: float) -> NDArray[np.float64]:
        """Frontier voxel centres (N, 3) world points of ``omap`` with the floor at ``floor_y``.

        Re-examines only the blocks changed since the previous call (and their face
        neighbours); a different map, a cleared map or a new ``floor_y`` recomputes all.
        With ``downsample_cell`` set, one voxel per cell is returned.
        """
        cfg = self.config
        full = (
            self._map_id != id(omap) or self._epoch != omap.epoch or self._floor_y != floor_y
        )
        if full:
            slots = np.arange(omap.n_blocks, dtype=np.int64)
        else:
            changed = omap.changed_blocks(self._seen)
            if len(changed):
                nb = (omap.block_coords()[changed][:, None, :] + _FACE[None]).reshape(-1, 3)
                slots = np.unique(omap.block_slots(nb))
                slots = slots[slots >= 0]
            else:
                slots = changed
        self._map_id, self._epoch, self._floor_y = id(omap), omap.epoch, floor_y
        self._seen = omap.update_count
        self._voxel_size = omap.voxel_size
        self.last_recomputed_blocks = len(slots)
        if len(slots) or full:
            idx, owner = _extract(omap, floor_y, cfg, slots)
            if full:
                self._idx, self._owner = idx, owner
            else:
                keep = ~np.isin(self._owner, slots)
                self._idx = np.concatenate([self._idx[keep], idx])
                self._owner = np.concatenate([self._owner[keep], owner])
                order = np.argsort(self._owner, kind="stable")  # by block, as a full pass
                self._idx, self._owner = self._idx[order], self._owner[order]
            allidx = self._idx
            if cfg.downsample_cell is not None:
                allidx = downsample_voxels(allidx, omap.voxel_size, cfg.downsample_cell)
            self._indices = allidx
        return self.points()

    def indices(self) -> NDArray[np.int64]:
        """Voxel indices (N, 3) of the frontier voxels of the last :meth:`update`."""
        return self._indices

    def points(self) -> NDArray[np.float64]:
        """Voxel centres (N, 3) world points of the frontier voxels of the last :meth:`update`."""
        return (self._indices.astype(np.float64) + 0.5) * self._voxel_size
