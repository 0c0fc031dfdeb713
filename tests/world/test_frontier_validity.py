"""The frontier reachability test (:mod:`r2f.world.frontier_validity`) on constructed grids."""

from __future__ import annotations

import numpy as np
import pytest

from r2f.mapping.occupancy import VoxelClass
from r2f.world.frontier_validity import segments_blocked

RES = 0.1
ORIGIN = np.array([-3.0, -3.0])


def house_with_window() -> np.ndarray:
    """6 x 6 m grid, free inside (x > 0), a one-voxel wall at x in [0, 0.1) whose sill blocks the
    band, with a door gap at z in [1.0, 2.0); outside (x < 0) free where seen through the window."""
    g = np.full((60, 60), VoxelClass.FREE, dtype=np.uint8)
    g[30, :] = VoxelClass.OCCUPIED  # wall cells: x in [0, 0.1)
    door = (np.arange(60) * RES + ORIGIN[1] >= 1.0) & (np.arange(60) * RES + ORIGIN[1] < 2.0)
    g[30, door] = VoxelClass.FREE
    g[:10, :] = VoxelClass.UNKNOWN  # far outside: never seen
    return g


def floor(x: float, z: float) -> np.ndarray:
    return np.array([x, 0.0, z])


def test_frontier_outside_the_window_is_blocked_and_one_through_the_door_is_not() -> None:
    g = house_with_window()
    starts = np.stack([floor(0.3, -1.0), floor(0.3, 1.5), floor(1.0, -1.0)])  # navigable projections
    ends = np.stack([floor(-1.5, -1.0), floor(-1.5, 1.5), floor(2.5, -2.0)])  # frontier centroids
    blocked = segments_blocked(g, ORIGIN, RES, starts, ends, sample_step=0.05)
    assert blocked.tolist() == [True, False, False]


def test_a_one_voxel_wall_is_not_stepped_over_at_any_angle() -> None:
    """Any segment through a 0.1 m column has a chord of at least 0.1 m in it: half-voxel
    samples always land in it."""
    g = np.full((40, 40), VoxelClass.FREE, dtype=np.uint8)
    g[20, :] = VoxelClass.OCCUPIED  # x in [2.0, 2.1)
    rng = np.random.default_rng(1)
    angles = rng.uniform(-1.5, 1.5, 300)  # radians from the wall normal, up to ~86 degrees
    length = 0.3 / np.cos(angles)
    mid = np.column_stack([np.full(300, 2.05), np.zeros(300), rng.uniform(1.0, 3.0, 300)])
    d = np.column_stack([np.cos(angles), np.zeros(300), np.sin(angles)]) * length[:, None]
    assert segments_blocked(g, np.zeros(2), RES, mid - d, mid + d, 0.05).all()


def test_matches_a_per_sample_reference_on_random_grids() -> None:
    rng = np.random.default_rng(0)
    g = rng.choice(
        [VoxelClass.UNKNOWN, VoxelClass.FREE, VoxelClass.OCCUPIED], p=[0.3, 0.65, 0.05], size=(40, 30)
    )
    origin = np.array([-1.0, 0.5])
    starts = np.column_stack([rng.uniform(-2, 4, 200), np.zeros(200), rng.uniform(0, 4, 200)])
    ends = np.column_stack([rng.uniform(-2, 4, 200), np.zeros(200), rng.uniform(0, 4, 200)])
    step = 0.05
    got = segments_blocked(g.astype(np.uint8), origin, RES, starts, ends, step)
    n = int(np.ceil(np.max(np.linalg.norm((ends - starts)[:, [0, 2]], axis=1)) / step)) + 1
    for k in range(len(starts)):
        seen_obstacle, hit = False, False
        for t in np.linspace(0.0, 1.0, n):
            p = starts[k, [0, 2]] + t * (ends[k, [0, 2]] - starts[k, [0, 2]])
            i, j = (int(v) for v in np.floor((p - origin) / RES))
            occupied = 0 <= i < g.shape[0] and 0 <= j < g.shape[1] and g[i, j] == VoxelClass.OCCUPIED
            if occupied:
                seen_obstacle = True
            elif seen_obstacle:
                hit = True
                break
        assert got[k] == hit, k
    assert 0 < got.sum() < len(got)


def test_centroid_above_furniture_is_not_blocked() -> None:
    """The segment ends on the obstacle (a frontier right above a sideboard): nothing is crossed."""
    g = np.full((40, 40), VoxelClass.FREE, dtype=np.uint8)
    g[20:25, 10:15] = VoxelClass.OCCUPIED  # the sideboard, x in [2.0, 2.5)
    start, on_top, beyond = np.array([1.5, 0, 1.2]), np.array([2.2, 0, 1.2]), np.array([3.0, 0, 1.2])
    got = segments_blocked(g, np.zeros(2), RES, np.stack([start, start]), np.stack([on_top, beyond]), 0.05)
    assert got.tolist() == [False, True]


def test_empty_inputs_and_bad_arguments() -> None:
    g = house_with_window()
    assert segments_blocked(g, ORIGIN, RES, np.zeros((0, 3)), np.zeros((0, 3)), 0.05).shape == (0,)
    empty = np.zeros((0, 0), dtype=np.uint8)
    assert segments_blocked(empty, ORIGIN, RES, np.zeros((1, 3)), np.ones((1, 3)), 0.05).tolist() == [False]
    with pytest.raises(ValueError, match="sample_step"):
        segments_blocked(g, ORIGIN, RES, np.zeros((1, 3)), np.ones((1, 3)), 0.0)
    with pytest.raises(ValueError, match="differ in length"):
        segments_blocked(g, ORIGIN, RES, np.zeros((2, 3)), np.ones((1, 3)), 0.05)
