"""Frontier voxels against a literal neighbour count; incremental == full recomputation."""

from __future__ import annotations

import math

import numpy as np

from r2f.geometry import camera_pose
from r2f.mapping.config import FrontierConfig, MappingConfig
from r2f.mapping.frontiers import FrontierExtractor, downsample_voxels, frontier_voxels
from r2f.mapping.occupancy import OccupancyMap, VoxelClass
from r2f.types import CameraIntrinsics
from tests.mapping.scenes import render_box_room

NEIGHBOURS = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]


def literal_frontiers(m: OccupancyMap, floor_y: float, cfg: FrontierConfig) -> set:
    """Plain-Python definition: free, centre height in band, >= k_u unknown, >= k_f free neighbours."""
    idx, lo = m.observed_voxels()
    cls = dict(zip(map(tuple, idx.tolist()), m.classify_log_odds(lo).tolist(), strict=True))
    out = set()
    for k, c in cls.items():
        if c != VoxelClass.FREE:
            continue
        y = (k[1] + 0.5) * m.voxel_size - floor_y
        if not (cfg.band_min - 1e-9 <= y <= cfg.band_max + 1e-9):
            continue
        nu = nf = 0
        for d in NEIGHBOURS:
            n = cls.get((k[0] + d[0], k[1] + d[1], k[2] + d[2]), VoxelClass.UNKNOWN)
            nu += n == VoxelClass.UNKNOWN
            nf += n == VoxelClass.FREE
        if nu >= cfg.k_unknown and nf >= cfg.k_free:
            out.add(k)
    return out


def random_map(seed: int, n: int = 4000) -> OccupancyMap:
    """Random log-odds (free / occupied / unknown) in a box spanning several blocks."""
    rng = np.random.default_rng(seed)
    m = OccupancyMap()
    idx = rng.integers([-13, -2, -11], [12, 20, 14], size=(n, 3))
    vals = rng.choice([-1.0, -0.3, 0.0, 0.7, 2.0], size=n, p=[0.35, 0.25, 0.1, 0.15, 0.15])
    m.set_log_odds(idx, vals)
    return m


def as_set(idx: np.ndarray) -> set:
    return set(map(tuple, idx.tolist()))


def test_frontiers_match_literal_neighbour_count_on_random_maps():
    for seed in range(4):
        m = random_map(seed)
        for cfg in (FrontierConfig(), MappingConfig.authors_code().frontier,
                    FrontierConfig(k_unknown=1, k_free=0, band_min=-0.25, band_max=0.95)):
            got = frontier_voxels(m, floor_y=0.05, config=cfg)
            assert len(got) == len(as_set(got))
            assert as_set(got) == literal_frontiers(m, 0.05, cfg)


def test_frontiers_of_an_integrated_room_match_literal_count():
    intr = CameraIntrinsics.from_hfov(96, 72, 79.0)
    m = OccupancyMap()
    for k in range(3):
        pose = camera_pose([0.2 * k, 0.0, -0.3 * k], 0.9 * k, 1.25)
        m.integrate(render_box_room(intr, pose, (-3, 0, -4), (3, 2.5, 4)), intr, pose)
    cfg = FrontierConfig()
    got = as_set(frontier_voxels(m, 0.0, cfg))
    assert got and got == literal_frontiers(m, 0.0, cfg)


def test_incremental_update_equals_full_recomputation():
    intr = CameraIntrinsics.from_hfov(120, 90, 79.0)
    m = OccupancyMap()
    fe = FrontierExtractor()
    for k in range(8):
        pose = camera_pose([0.3 * math.sin(k), 0.0, 0.35 * k - 1.2], 0.8 * k, 1.25)
        m.integrate(render_box_room(intr, pose, (-3, 0, -4), (3, 2.5, 4),
                                    obstacles=[((1, 0, 0), (1.5, 1, 0.5))]), intr, pose)
        pts = fe.update(m, 0.0)
        full = frontier_voxels(m, 0.0)
        assert as_set(fe.indices()) == as_set(full)
        np.testing.assert_allclose(pts, (fe.indices() + 0.5) * m.voxel_size)
        if k:
            assert fe.last_recomputed_blocks <= m.n_blocks
    # Nothing changed: nothing recomputed, same answer.
    before = fe.indices().copy()
    fe.update(m, 0.0)
    assert fe.last_recomputed_blocks == 0
    np.testing.assert_array_equal(fe.indices(), before)
    # Direct edits mark blocks changed too.
    m.set_log_odds(before[:5], np.zeros(5))
    fe.update(m, 0.0)
    assert as_set(fe.indices()) == as_set(frontier_voxels(m, 0.0))
    # A new floor height recomputes everything.
    fe.update(m, 0.3)
    assert as_set(fe.indices()) == as_set(frontier_voxels(m, 0.3))


def test_band_is_relative_to_floor_and_downsampling_keeps_one_per_cell():
    m = random_map(7)
    cfg = MappingConfig.authors_code().frontier
    full = frontier_voxels(m, 0.1, cfg)
    heights = (full[:, 1] + 0.5) * m.voxel_size - 0.1
    assert np.all((heights >= 0.3 - 1e-9) & (heights <= 1.5 + 1e-9))
    fe = FrontierExtractor(cfg)
    fe.update(m, 0.1)
    kept = fe.indices()
    cells = np.floor((kept + 0.5) * m.voxel_size / 0.5).astype(int)
    all_cells = np.floor((full + 0.5) * m.voxel_size / 0.5).astype(int)
    assert len(as_set(cells)) == len(kept) == len(as_set(all_cells))
    assert as_set(kept) <= as_set(full)
    # The kept voxel is the lexicographically smallest of its cell.
    for c, k in zip(cells.tolist(), kept.tolist(), strict=True):
        members = sorted(map(tuple, full[(all_cells == c).all(1)].tolist()))
        assert tuple(k) == members[0]
    assert len(downsample_voxels(np.zeros((0, 3), dtype=np.int64), 0.1, 0.5)) == 0


def test_empty_map_has_no_frontiers():
    m = OccupancyMap()
    assert len(FrontierExtractor().update(m, 0.0)) == 0
    assert frontier_voxels(m, 0.0).shape == (0, 3)
