"""Navigable grid: brute-force Dijkstra, snapping, paths, collision-free random walks."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from r2f.scene.model import Scene, points_in_polygon
from r2f.scene.procthor import load_scene
from r2f.sim.config import NavConfig, SimConfig
from r2f.sim.navigation import NavGrid
from r2f.types import Action
from tests.reference import brute_dijkstra
from tests.sim.houses import SHARED_HOUSES, box_room, obj, two_rooms


def _small_scene() -> Scene:
    # A 3 x 2.5 m room with a chair in the middle; coarse grid keeps the brute force fast.
    return load_scene(box_room(3.0, 2.5, objects=[obj("c", "Chair_007_1", 1.5, 0.45, 1.2, yaw_deg=30.0)]))


def test_geodesic_equals_brute_force_dijkstra() -> None:
    scene = _small_scene()
    grid = NavGrid(scene, NavConfig(resolution=0.1, agent_radius=0.18, geodesic_mode="grid"))
    nav = grid.navigable
    assert 50 < nav.sum() < nav.size
    rng = np.random.default_rng(0)
    cells = np.argwhere(nav)
    for _ in range(5):
        s = tuple(int(v) for v in cells[rng.integers(len(cells))])
        brute = brute_dijkstra(np.where(nav, 1.0, np.inf), s) * 0.1  # type: ignore[arg-type]
        field = grid.distance_field(grid.cell_to_world(np.array([s]))[0])
        np.testing.assert_allclose(field[nav], brute[nav], atol=1e-9)
        assert np.isinf(field[~nav]).all()
        targets = cells[rng.integers(len(cells), size=4)]
        pts = grid.cell_to_world(targets)
        g = grid.geodesic_distance(grid.cell_to_world(np.array([s]))[0], pts)
        assert abs(g - brute[targets[:, 0], targets[:, 1]].min()) < 1e-9


def test_grid_distances_to_nearest_source_equal_brute_force() -> None:
    scene = _small_scene()
    grid = NavGrid(scene, NavConfig(resolution=0.1, agent_radius=0.18, geodesic_mode="grid"))
    nav = grid.navigable
    cells = np.argwhere(nav)
    rng = np.random.default_rng(1)
    sources = cells[rng.choice(len(cells), size=3, replace=False)]
    queries = cells[rng.choice(len(cells), size=40, replace=False)]
    cost = np.where(nav, 1.0, np.inf)
    brute = np.min([brute_dijkstra(cost, tuple(int(v) for v in s)) for s in sources], axis=0)  # type: ignore[arg-type]
    got = grid.grid_distances_to(grid.cell_to_world(sources), grid.cell_to_world(queries))
    np.testing.assert_allclose(got, brute[queries[:, 0], queries[:, 1]] * 0.1, atol=1e-9)
    # A query inside the chair takes its nearest navigable cell's distance.
    chair = scene.objects[0].center
    near = grid.snap_to_navigable(chair)
    one = grid.grid_distances_to(grid.cell_to_world(sources), np.stack([chair, near]))
    assert one[0] == pytest.approx(one[1]) and np.isfinite(one[0])
    assert grid.grid_distances_to(np.zeros((0, 3)), grid.cell_to_world(queries[:2])).tolist() == [np.inf] * 2


def test_grid_distances_to_unreachable_sources_are_inf() -> None:
    h = two_rooms()
    h["doors"][0]["openness"] = 0
    closed = NavGrid(load_scene(h))
    a, b = np.array([2.0, 0.0, 3.5]), np.array([6.0, 0.0, 3.5])
    d = closed.grid_distances_to(b[None], np.stack([a, b]))
    assert math.isinf(d[0]) and d[1] == 0.0


def test_smoothed_geodesic_is_close_to_euclidean_in_the_open() -> None:
    scene = load_scene(box_room(8.0, 8.0))
    smooth = NavGrid(scene, NavConfig(geodesic_mode="smoothed"))
    grid = NavGrid(scene)
    rng = np.random.default_rng(3)
    for _ in range(10):
        a, b = rng.uniform(0.5, 7.5, size=(2, 3))
        a[1] = b[1] = 0.0
        e = math.dist(a, b)
        g, s = grid.geodesic_distance(a, b), smooth.geodesic_distance(a, b)
        assert e - 0.08 <= s <= g + 1e-9
        assert s <= e * 1.01 + 0.08  # the grid alone can be up to 8 % longer
    p = np.array([2.0, 0.0, 2.0])
    assert smooth.geodesic_distance(p, p) == 0.0
    with pytest.raises(ValueError, match="geodesic_mode"):
        NavGrid(scene, NavConfig(geodesic_mode="nope")).geodesic_distance(p, p)


def test_geodesic_through_a_door_and_unreachable() -> None:
    scene = load_scene(two_rooms(door_u=(1.0, 2.0)))
    grid = NavGrid(scene)
    a, b = np.array([2.0, 0.0, 3.5]), np.array([6.0, 0.0, 3.5])
    assert grid.is_navigable(a) and grid.is_navigable(b)
    g = grid.geodesic_distance(a, b)
    # Must go around via the door at z in [1, 2]: at least via (4, 1.5).
    via = math.dist((2.0, 3.5), (4.0, 1.77)) + math.dist((4.0, 1.77), (6.0, 3.5))
    assert via - 0.05 < g < via * 1.09
    path = grid.shortest_path(a, b)
    np.testing.assert_allclose(path[0], a)
    np.testing.assert_allclose(path[-1], b)
    assert all(grid.line_of_sight(p, q) for p, q in itertools.pairwise(path))
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert math.dist(a, b) < length <= g + 1e-9
    door_z = path[np.abs(path[:, 0] - 4.0) < 0.3][:, 2] if (np.abs(path[:, 0] - 4.0) < 0.3).any() else None
    crossing = np.interp(4.0, path[:, 0], path[:, 2])
    assert 1.0 + 0.18 <= crossing <= 2.0 - 0.18, (door_z, crossing)
    # Close the door: room B becomes unreachable from room A.
    h = two_rooms()
    h["doors"][0]["openness"] = 0
    closed = NavGrid(load_scene(h))
    assert math.isinf(closed.geodesic_distance(a, b))
    assert len(closed.shortest_path(a, b)) == 0
    assert closed.n_components == 2


@pytest.mark.parametrize(("bottom", "blocks"), [(0.85, True), (1.6, False)])
def test_wall_mounted_tv_blocks_the_body_below_its_top(bottom: float, blocks: bool) -> None:
    """A television on a wall is no floor obstacle, but mounted lower than the body's top
    (``agent_height``; 0.85 m is even below the paper's 0.88 m camera) the body cannot stand
    under it; mounted above, the floor under it stays navigable."""
    probe = load_scene(box_room(4.0, 4.0, objects=[obj("tv", "Television_1", 2.0, 1.0, 0.5)]))
    tv = probe.objects[0]
    depth = float(np.ptp(tv.footprint()[:, 1]))
    y = bottom + tv.size[1] / 2
    scene = load_scene(box_room(4.0, 4.0, objects=[obj("tv", "Television_1", 2.0, y, 0.01 + depth / 2)]))
    tv = scene.objects[0]
    assert not tv.is_floor_obstacle and tv.parent_id is None and tv.y_range[0] == pytest.approx(bottom)
    grid = NavGrid(scene)
    bare = NavGrid(load_scene(box_room(4.0, 4.0)))
    front = np.array([2.0, 0.0, 0.01 + depth + 0.1])  # 0.1 m in front of the screen
    beside = np.array([0.5, 0.0, front[2]])  # same distance from the wall, away from the screen
    assert bare.is_navigable(front) and grid.is_navigable(beside)
    assert grid.is_navigable(front) is not blocks


def test_snap_and_is_navigable() -> None:
    scene = _small_scene()
    grid = NavGrid(scene)
    chair = scene.objects[0]
    assert not grid.is_navigable(chair.center)
    s = grid.snap_to_navigable(chair.center)
    assert grid.is_navigable(s) and s[1] == grid.floor_y
    # The snapped point is the nearest navigable cell centre (brute force over all cells).
    cells = np.argwhere(grid.navigable)
    centres = grid.cell_to_world(cells)
    d = np.hypot(centres[:, 0] - chair.center[0], centres[:, 2] - chair.center[2])
    assert abs(math.hypot(s[0] - chair.center[0], s[2] - chair.center[2]) - d.min()) < 1e-9
    p = np.array([0.9, 0.3, 0.9])
    assert grid.is_navigable(p)
    np.testing.assert_allclose(grid.snap_to_navigable(p), [0.9, 0.0, 0.9])
    with pytest.raises(ValueError, match="no navigable point within"):
        NavGrid(scene, NavConfig(max_snap_distance=0.5)).snap_to_navigable([50.0, 0.0, 50.0])
    with pytest.raises(ValueError, match="non-finite"):
        grid.snap_to_navigable([np.nan, 0.0, 0.0])


def _exact_clearance(scene: Scene, cfg: NavConfig, pts: np.ndarray) -> np.ndarray:
    """Brute force: distance from floor points (N, 2) to densely sampled blocking geometry.

    Independent of the grid code: walls are sampled from their built solid
    rectangles (pieces reaching below the agent's height, both faces of the
    slab), floor-obstacle boxes from their footprint edges plus an inside test.
    """
    samples = []
    step = 0.005
    for w in scene.walls:
        d = w.direction
        n = np.array([-d[1], d[0]])
        for u0, u1, y0, y1 in w.solid_rectangles():
            if y0 >= cfg.agent_height or y1 <= cfg.step_height:
                continue
            u = np.arange(u0, u1 + step, step).clip(u0, u1)
            for side in (-0.5, 0.5):
                samples.append(w.start + u[:, None] * d + side * w.thickness * n)
    inside = np.zeros(len(pts), dtype=bool)
    for o in scene.objects:
        fl = scene.floor_y
        in_band = o.y_range[0] - fl < cfg.agent_height and o.y_range[1] - fl > cfg.step_height
        if not in_band or not (o.is_floor_obstacle or o.parent_id is None):
            continue
        fp = o.footprint()
        for k in range(4):
            a, b = fp[k], fp[(k + 1) % 4]
            t = np.linspace(0.0, 1.0, max(int(np.linalg.norm(b - a) / step), 2))[:, None]
            samples.append(a + t * (b - a))
        inside |= points_in_polygon(pts, fp)
    d, _ = cKDTree(np.concatenate(samples)).query(pts)
    d = np.asarray(d, dtype=np.float64)
    d[inside] = 0.0
    return d


def _random_walk(scene: Scene, config: SimConfig, n_steps: int, seed: int) -> tuple[np.ndarray, int]:
    from r2f.sim.builtin import BuiltinSimulator

    config.render.width, config.render.height = 16, 12  # frames are not under test here
    sim = BuiltinSimulator(config)
    sim.set_scene(scene)
    rng = np.random.default_rng(seed)
    positions = [sim.agent_state().position]
    for _ in range(n_steps):
        a = rng.choice([Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT], p=[0.7, 0.15, 0.15])
        sim.step(a)
        positions.append(sim.agent_state().position)
    return np.asarray(positions), sim.collisions


def _check_walk(scene: Scene, config: SimConfig, positions: np.ndarray) -> None:
    # Every position and every point between consecutive positions (1 cm apart).
    seg = []
    for p, q in itertools.pairwise(positions):
        n = max(int(math.dist(p, q) / 0.01), 1)
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        seg.append(p[[0, 2]] + t * (q - p)[[0, 2]])
    pts = np.unique(np.round(np.concatenate(seg), 4), axis=0)
    clear = _exact_clearance(scene, config.nav, pts)
    # The 5 mm sampling of the geometry can overestimate the true distance by < 2.5 mm.
    overlap = config.nav.agent_radius - clear.min()
    assert overlap <= 0.003, f"body overlaps geometry by {overlap:.3f} m"
    on_floor = np.zeros(len(pts), dtype=bool)
    for r in scene.rooms:
        on_floor |= points_in_polygon(pts, r.polygon)
    assert on_floor.all()


@pytest.mark.parametrize("sliding", [False, True])
def test_random_walk_never_passes_walls_or_furniture(sliding: bool) -> None:
    h = two_rooms(door_u=(1.0, 2.0))
    h["objects"] = [
        obj("bed", "Bed_16", 6.0, 0.45, 2.5, yaw_deg=90.0),
        obj("chair", "Chair_007_1", 2.0, 0.45, 2.0, yaw_deg=20.0),
        obj("tv", "Television_1", 0.1, 1.2, 1.0),
    ]
    scene = load_scene(h)
    cfg = SimConfig()
    cfg.embodiment.allow_sliding = sliding
    pos, collisions = _random_walk(scene, cfg, 1500, seed=1 + int(sliding))
    assert collisions > 20  # the walk really pushed against things
    moved = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    assert (moved <= cfg.embodiment.forward_step + 1e-9).all()
    visited_b = (pos[:, 0] > 4.2).any() and (pos[:, 0] < 3.8).any()
    assert visited_b or collisions > 0
    _check_walk(scene, cfg, pos)


@pytest.mark.skipif(not SHARED_HOUSES.is_file(), reason="shared ProcTHOR houses not present")
def test_random_walk_in_a_procthor_house() -> None:
    scene = load_scene(f"{SHARED_HOUSES}#13")  # the small house whose start needs snapping
    cfg = SimConfig()
    pos, collisions = _random_walk(scene, cfg, 1000, seed=7)
    assert collisions > 0
    _check_walk(scene, cfg, pos)


def test_sliding_moves_along_a_wall() -> None:
    from r2f.sim.builtin import BuiltinSimulator

    cfg = SimConfig()
    cfg.render.width, cfg.render.height = 16, 12
    cfg.embodiment.allow_sliding = True
    sim = BuiltinSimulator(cfg)
    scene = load_scene(box_room(4.0, 4.0))
    # Next to the west wall, heading 30 degrees off the wall into it.
    sim.set_scene(scene, position=[0.3, 0.0, 3.0], yaw=math.radians(30.0))
    z0 = sim.agent_state().position[2]
    for _ in range(4):
        sim.step(Action.MOVE_FORWARD)
    p = sim.agent_state().position
    assert sim.collisions >= 1
    assert z0 - p[2] > 0.5  # kept moving along -Z by sliding
    cfg2 = SimConfig()
    cfg2.render.width, cfg2.render.height = 16, 12
    sim2 = BuiltinSimulator(cfg2)
    sim2.set_scene(scene, position=[0.3, 0.0, 3.0], yaw=math.radians(30.0))
    for _ in range(4):
        sim2.step(Action.MOVE_FORWARD)
    assert z0 - sim2.agent_state().position[2] < z0 - p[2]
