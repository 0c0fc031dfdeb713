"""The frontier reachability test (:mod:`r2f.world.frontier_validity`) on constructed grids."""

from __future__ import annotations

import numpy as np
import pytest

from r2f.mapping.occupancy import VoxelClass
from r2f.world.frontier_validity import connected_floor_frontiers, connected_to_agent, segments_blocked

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


# -- connectivity in the own map (connected_to_agent, connected_floor_frontiers) ------------------


def voxels(*xz: tuple[float, float]) -> np.ndarray:
    return np.array([[x, 0.8, z] for x, z in xz])


def test_window_frontier_is_cut_off_and_door_and_room_frontiers_are_joined() -> None:
    g = house_with_window()
    g[10:30, 25:40] = VoxelClass.UNKNOWN  # outside, z in [-0.5, 1.0): unseen between window and door
    agent = floor(1.0, -1.0)
    points = np.concatenate(
        [
            voxels((-1.0, -1.0), (-1.2, -0.8)),  # 0: free air outside the window
            voxels((-0.5, 1.5)),  # 1: just outside the door gap: joined through it
            voxels((2.5, 2.5), (2.6, 2.5)),  # 2: the unseen corner of the room
            voxels((-1.0, -1.0), (2.0, -2.0)),  # 3: a region with one voxel on each side
        ]
    )
    owners = np.array([0, 0, 1, 2, 2, 3, 3])
    got = connected_to_agent(g, ORIGIN, RES, agent, points, owners, 5, agent_radius=0.5)
    assert got.tolist() == [False, True, True, True, False]  # 4 has no voxels
    g[30, :] = VoxelClass.OCCUPIED  # close the door: the outside is cut off entirely
    got = connected_to_agent(g, ORIGIN, RES, agent, points, owners, 4, agent_radius=0.5)
    assert got.tolist() == [False, False, True, True]


def test_no_diagonal_leak_through_a_wall_corner() -> None:
    """Two wall cells touching at a corner seal the gap between them (4-connectivity)."""
    g = np.full((10, 10), VoxelClass.FREE, dtype=np.uint8)
    for i in range(10):
        g[i, 9 - i] = VoxelClass.OCCUPIED  # a diagonal wall: lower-left and upper-right halves
    agent = np.array([0.15, 0.0, 0.15])
    points = voxels((0.85, 0.85), (0.35, 0.15))
    got = connected_to_agent(g, np.zeros(2), RES, agent, points, np.array([0, 1]), 2, agent_radius=0.1)
    assert got.tolist() == [False, True]


def test_agent_on_unknown_floor_is_seeded_from_free_cells_near_it() -> None:
    g = house_with_window()
    g[38:42, 18:22] = VoxelClass.UNKNOWN  # the floor under the camera, around (1.0, -1.0)
    agent, points = floor(1.0, -1.0), voxels((2.5, 2.5))
    assert connected_to_agent(g, ORIGIN, RES, agent, points, np.array([0]), 1, 0.5).tolist() == [True]
    assert connected_to_agent(g, ORIGIN, RES, agent, points, np.array([0]), 1, 0.1).tolist() == [False]


def bfs_reference(free: np.ndarray, seeds: list[tuple[int, int]]) -> np.ndarray:
    reach = np.zeros_like(free, dtype=bool)
    todo = [s for s in seeds if free[s]]
    for s in todo:
        reach[s] = True
    while todo:
        i, j = todo.pop()
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < free.shape[0] and 0 <= b < free.shape[1] and free[a, b] and not reach[a, b]:
                reach[a, b] = True
                todo.append((a, b))
    return reach


def test_connectivity_matches_a_breadth_first_reference_on_random_grids() -> None:
    rng = np.random.default_rng(3)
    origin = np.array([-1.0, 0.5])
    for trial in range(5):
        g = rng.choice(
            [VoxelClass.UNKNOWN, VoxelClass.FREE, VoxelClass.OCCUPIED], p=[0.2, 0.6, 0.2], size=(30, 25)
        ).astype(np.uint8)
        agent = np.array([rng.uniform(-1, 2), 0.0, rng.uniform(0.5, 3.0)])
        radius = 0.3
        seeds = [
            (i, j)
            for i in range(g.shape[0])
            for j in range(g.shape[1])
            if np.hypot(*(origin + (np.array([i, j]) + 0.5) * RES - agent[[0, 2]])) <= radius
        ]
        reach = bfs_reference(g == VoxelClass.FREE, seeds)
        pts = np.column_stack([rng.uniform(-1.5, 2.5, 300), np.zeros(300), rng.uniform(0, 3.5, 300)])
        owners = rng.integers(0, 60, 300)
        got = connected_to_agent(g, origin, RES, agent, pts, owners, 60, radius)
        want = np.zeros(60, dtype=bool)
        for p, o in zip(pts, owners, strict=True):
            i, j = (int(v) for v in np.floor((p[[0, 2]] - origin) / RES))
            if 0 <= i < g.shape[0] and 0 <= j < g.shape[1] and reach[i, j]:
                want[o] = True
        assert got.tolist() == want.tolist(), trial


def test_floor_frontiers_border_large_unknown_areas_joined_to_the_agent() -> None:
    """A flat free/unknown boundary at the depth range (no 3D frontier voxels) is a floor
    frontier; a small unknown pocket behind furniture and the free air outside the window are not."""
    g = house_with_window()
    g[30, :] = VoxelClass.OCCUPIED  # sealed west wall: outside (x < 0) free air, cut off
    g[10:, [0, -1]] = VoxelClass.OCCUPIED  # the north and south walls (the grid's edge is unknown)
    g[50:, :] = VoxelClass.UNKNOWN  # the room beyond x >= 2.0 unseen: a flat boundary at x = 2.0
    g[35:37, 45:47] = VoxelClass.UNKNOWN  # a 0.04 m2 pocket at x in [0.5, 0.7), z in [1.5, 1.7)
    xz = connected_floor_frontiers(g, ORIGIN, RES, floor(1.0, -1.0), 0.5, min_unknown_area=1.0)
    assert len(xz) == 58  # the whole boundary column x in [1.9, 2.0) between the walls
    assert np.allclose(xz[:, 0], 1.95)
    small = connected_floor_frontiers(g, ORIGIN, RES, floor(1.0, -1.0), 0.5, min_unknown_area=0.01)
    assert len(small) == 58 + 8  # the pocket's 8 edge-adjacent cells join in
    outside = connected_floor_frontiers(g, ORIGIN, RES, floor(-1.0, -1.0), 0.5, min_unknown_area=1.0)
    assert np.all(outside[:, 0] < 0.0)  # from outside, only the outside's own frontier


def test_connectivity_edge_cases() -> None:
    g = house_with_window()
    empty = np.zeros((0, 0), dtype=np.uint8)
    pts, own = voxels((1.0, 1.0)), np.array([0])
    assert connected_to_agent(empty, ORIGIN, RES, floor(0, 0), pts, own, 1, 0.5).tolist() == [False]
    assert connected_to_agent(g, ORIGIN, RES, floor(50, 50), pts, own, 1, 0.5).tolist() == [False]
    assert connected_floor_frontiers(empty, ORIGIN, RES, floor(0, 0), 0.5, 1.0).shape == (0, 2)
    with pytest.raises(ValueError, match="agent_radius"):
        connected_to_agent(g, ORIGIN, RES, floor(0, 0), pts, own, 1, -1.0)
    with pytest.raises(ValueError, match="differ in length"):
        connected_to_agent(g, ORIGIN, RES, floor(0, 0), pts, np.array([0, 0]), 1, 0.5)
    with pytest.raises(ValueError, match="owners"):
        connected_to_agent(g, ORIGIN, RES, floor(0, 0), pts, np.array([3]), 1, 0.5)


def test_world_model_region_voxels_follow_region_ids() -> None:
    """The accessor the connectivity rule reads: every member voxel with its region's index in
    ``region_ids`` order, on the real region clustering."""
    from r2f.perception.label import LabelEncoder
    from r2f.perception.text import MiniLMTextModel
    from r2f.world.model import WorldConfig, WorldModel

    world = WorldModel(
        WorldConfig(), LabelEncoder(category_of={0: "Bed"}, text_model=MiniLMTextModel.shared())
    )
    assert world.region_voxels()[0].shape == (0, 3)
    a = np.array([[x, 0.8, 0.0] for x in np.arange(0.0, 0.5, 0.1)])
    b = np.array([[5.0, 0.8, z] for z in np.arange(0.0, 0.3, 0.1)])
    world.regions.update(np.vstack([a, b]))
    points, owners = world.region_voxels()
    ids = world.region_ids()
    assert len(ids) == 2 and len(points) == 8
    for i, rid in enumerate(ids.tolist()):
        region = world.regions.get(rid)
        assert region is not None
        assert np.allclose(np.sort(points[owners == i], axis=0), np.sort(region.voxels, axis=0))
