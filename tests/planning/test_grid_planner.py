"""GridPlanner against brute-force references on small grids."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from r2f.planning.config import PlannerConfig
from r2f.planning.grid_planner import CellClass, GridPlanner
from tests.reference import brute_dijkstra

F, OB, U = int(CellClass.FREE), int(CellClass.OBSTACLE), int(CellClass.UNKNOWN)


def brute_blocked(classes: np.ndarray, res: float, radius: float, unknown_blocked: bool) -> np.ndarray:
    obst = np.argwhere((classes != F) & (classes != U))
    ii, jj = np.indices(classes.shape)
    blocked = np.zeros(classes.shape, bool)
    for a, b in obst:
        blocked |= np.hypot(ii - a, jj - b) * res < radius + 0.5 * res - 1e-9
    if unknown_blocked:
        blocked |= classes == U
    return blocked


def random_grid(rng: np.random.Generator, shape: tuple[int, int] = (18, 14)) -> np.ndarray:
    g = np.where(rng.random(shape) < 0.06, OB, F).astype(np.uint8)
    g[rng.random(shape) < 0.15] = U
    return g


def on_polyline_cells(planner: GridPlanner, wp: np.ndarray, step: float = 0.005) -> np.ndarray:
    """Cells (K, 2) visited by densely sampling a waypoint polyline."""
    pts = []
    for a, b in itertools.pairwise(wp):
        n = max(2, int(np.linalg.norm(b - a) / step) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts.append(a + t * (b - a))
    return planner.world_to_cell(np.vstack(pts))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("unknown_traversable", [True, False])
def test_distance_field_matches_brute_force(seed: int, unknown_traversable: bool) -> None:
    rng = np.random.default_rng(seed)
    g = random_grid(rng)
    res = 0.1
    cfg = PlannerConfig(agent_radius=0.12, unknown_traversable=unknown_traversable)
    p = GridPlanner(cfg)
    p.update(g, (-0.7, 2.0), res)
    np.testing.assert_array_equal(p.blocked, brute_blocked(g, res, 0.12, not unknown_traversable))
    free = np.argwhere(~p.blocked)
    s = tuple(free[rng.integers(len(free))])
    start_xz = p.cell_to_world([s])[0]
    ref = brute_dijkstra(p.cost, s) * res
    np.testing.assert_allclose(p.distances_from(start_xz), ref, rtol=1e-9, atol=1e-12)
    unit = np.where(p.blocked, np.inf, 1.0)
    np.testing.assert_allclose(
        p.distances_from(start_xz, weighted=False), brute_dijkstra(unit, s) * res, rtol=1e-9
    )


@pytest.mark.parametrize("seed", range(8))
def test_plan_is_optimal_and_collision_free(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    g = random_grid(rng, (24, 20))
    res = 0.1
    raw = GridPlanner(PlannerConfig(agent_radius=0.1, simplify=False, goal_snap_radius=0.0))
    raw.update(g, (0.0, 0.0), res)
    simp = GridPlanner(PlannerConfig(agent_radius=0.1, goal_snap_radius=0.0))
    simp.update(g, (0.0, 0.0), res)
    free = np.argwhere(~raw.blocked)
    s, t = free[rng.choice(len(free), 2, replace=False)]
    ref = brute_dijkstra(raw.cost, tuple(s))
    sxz, gxz = raw.cell_to_world([s, t])
    wp = raw.plan(sxz, gxz)
    if not np.isfinite(ref[tuple(t)]):
        assert wp is None
        return
    assert wp is not None
    np.testing.assert_allclose(wp[0], sxz)
    np.testing.assert_allclose(wp[-1], gxz)
    # Unsimplified: consecutive cell centres; its cost equals the optimum.
    cells = raw.world_to_cell(wp)
    total = 0.0
    for (a, b), (c, d) in itertools.pairwise(cells):
        if (a, b) == (c, d):
            continue
        assert max(abs(a - c), abs(b - d)) == 1
        total += math.hypot(a - c, b - d) * 0.5 * (raw.cost[a, b] + raw.cost[c, d])
    assert total == pytest.approx(ref[tuple(t)], rel=1e-9)
    # Simplified: never crosses a blocked cell, not longer than the raw path.
    wp2 = simp.plan(sxz, gxz)
    assert wp2 is not None
    c2 = on_polyline_cells(simp, wp2)
    assert simp.in_grid(c2).all()
    assert not simp.blocked[c2[:, 0], c2[:, 1]].any()
    assert simp.path_length(wp2) <= raw.path_length(wp) + 1e-9
    assert len(wp2) <= len(wp)


def test_straight_corridor_simplifies_to_two_points() -> None:
    g = np.full((40, 9), OB, np.uint8)
    g[1:-1, 1:-1] = F
    p = GridPlanner(PlannerConfig(agent_radius=0.1, clearance_distance=0.0))
    p.update(g, (0.0, 0.0), 0.1)
    wp = p.plan((0.45, 0.45), (3.55, 0.45))
    assert wp is not None
    assert wp.shape == (2, 2)
    np.testing.assert_allclose(wp, [[0.45, 0.45], [3.55, 0.45]])


def test_l_shaped_room_goes_around_the_wall() -> None:
    g = np.full((30, 30), F, np.uint8)
    g[0:22, 14:16] = OB  # wall along X (z in [1.4, 1.6)) leaving a gap beyond x = 2.2
    p = GridPlanner()
    p.update(g, (0.0, 0.0), 0.1)
    wp = p.plan((0.5, 0.5), (0.5, 2.5))
    assert wp is not None
    assert wp[:, 0].max() > 2.2  # detours through the gap
    c = on_polyline_cells(p, wp)
    assert not p.blocked[c[:, 0], c[:, 1]].any()


def test_unreachable_returns_none_and_snapping() -> None:
    g = np.full((30, 30), F, np.uint8)
    g[10:20, 10] = OB
    g[10:20, 19] = OB
    g[10, 10:20] = OB
    g[19, 10:20] = OB  # a closed box around (1.5, 1.5)
    p = GridPlanner(PlannerConfig(unknown_traversable=False, goal_snap_radius=0.3))
    p.update(g, (0.0, 0.0), 0.1)
    assert p.plan((0.3, 0.3), (1.5, 1.5)) is None
    # Goal inside the wall: snapped to the nearest reachable cell outside it.
    wp = p.plan((0.3, 0.3), (1.05, 0.55))
    assert wp is not None
    end = wp[-1]
    assert p.is_traversable(end)
    assert np.hypot(*(end - [1.05, 0.55])) <= 0.3 + 1e-9
    # Nothing reachable within the snap radius: None.
    assert p.plan((0.3, 0.3), (1.5, 1.2)) is None
    # Goal off the grid entirely.
    assert p.plan((0.3, 0.3), (50.0, 50.0)) is None


@pytest.mark.parametrize("unknown_traversable", [True, False])
def test_frontier_goal_is_reachable(unknown_traversable: bool) -> None:
    # Known free room [0, 2) x [0, 2) m, everything else unknown, a wall on the left.
    g = np.full((60, 60), U, np.uint8)
    g[0:20, 0:20] = F
    g[0, 0:20] = OB
    p = GridPlanner(PlannerConfig(unknown_traversable=unknown_traversable))
    p.update(g, (0.0, 0.0), 0.1)
    frontier_free = (1.95, 1.05)  # free cell touching unknown
    frontier_unknown = (2.05, 1.05)  # unknown cell beside it
    for goal in (frontier_free, frontier_unknown):
        wp = p.plan((0.5, 0.5), goal)
        assert wp is not None, goal
        assert np.hypot(*(wp[-1] - goal)) <= 0.11
    field = p.distances_from((0.5, 0.5))
    d = p.lookup(field, np.array([frontier_free, frontier_unknown]), snap_radius=0.2)
    assert np.isfinite(d).all()
    if not unknown_traversable:
        # Through known space only: the unknown cell costs its 0.1 m snap offset more.
        assert d[1] == pytest.approx(d[0] + 0.1, abs=1e-9)


def test_unknown_is_avoided_when_costly() -> None:
    g = np.full((40, 40), F, np.uint8)
    g[5:35, 15:25] = U  # an unknown block between start and goal
    cheap = GridPlanner(PlannerConfig(unknown_cost=1.0, clearance_distance=0.0))
    dear = GridPlanner(PlannerConfig(unknown_cost=10.0, clearance_distance=0.0))
    for p in (cheap, dear):
        p.update(g, (0.0, 0.0), 0.1)
    a, b = (2.0, 0.5), (2.0, 3.5)
    wc, wd = cheap.plan(a, b), dear.plan(a, b)
    assert wc is not None and wd is not None
    assert cheap.path_length(wc) == pytest.approx(3.0, abs=1e-6)
    cells = on_polyline_cells(dear, wd)
    # At most touching unknown cells at corners (measure-zero), never through them.
    assert (g[cells[:, 0], cells[:, 1]] == U).sum() <= 2 * len(wd)


def test_blocked_start_escapes() -> None:
    g = np.full((30, 30), F, np.uint8)
    g[:, 0] = OB
    p = GridPlanner(PlannerConfig(agent_radius=0.18, start_snap_radius=0.5))
    p.update(g, (0.0, 0.0), 0.1)
    start = (1.5, 0.12)  # pressed against the wall, inside the inflation
    assert not p.is_traversable(start)
    wp = p.plan(start, (1.5, 2.5))
    assert wp is not None
    np.testing.assert_allclose(wp[0], start)
    assert p.is_traversable(wp[1])
    field = p.distances_from(start)
    assert np.isfinite(field).sum() > 0


def test_accepts_xyz_points_and_validates() -> None:
    p = GridPlanner()
    with pytest.raises(RuntimeError):
        p.plan((0, 0), (1, 1))
    with pytest.raises(ValueError):
        p.update(np.zeros((4, 3, 2), np.uint8), (0, 0), 0.1)
    # An empty map (nothing observed yet): nothing is reachable, nothing crashes.
    p.update(np.zeros((0, 0), np.int8), (0, 0), 0.1)
    assert p.plan((0, 0), (1, 1)) is None
    assert p.distances_from((0, 0)).shape == (0, 0)
    assert p.nearest_traversable((0, 0)) is None
    assert np.isinf(p.path_lengths((0, 0), np.ones((2, 2)))).all()
    p.update(np.full((20, 20), F, np.uint8), (0.0, 0.0), 0.1)
    wp = p.plan((0.5, 0.0, 0.5), (1.5, 0.0, 1.5))
    assert wp is not None and wp.shape[1] == 2
    with pytest.raises(ValueError):
        PlannerConfig(unknown_cost=0.5)


def test_lookup_matches_cells() -> None:
    p = GridPlanner(PlannerConfig(agent_radius=0.0, clearance_distance=0.0))
    p.update(np.full((10, 10), F, np.uint8), (0.0, 0.0), 0.1)
    field = p.distances_from((0.05, 0.05))
    v = p.lookup(field, np.array([[0.95, 0.05], [0.05, 0.55], [5.0, 5.0]]))
    np.testing.assert_allclose(v[:2], [0.9, 0.5])
    assert np.isinf(v[2])


def test_codes_match_occupancy_convention_and_path_lengths() -> None:
    assert (int(CellClass.UNKNOWN), int(CellClass.FREE), int(CellClass.OBSTACLE)) == (0, 1, 2)
    g = np.full((30, 30), F, np.int8)
    g[10, :25] = OB
    p = GridPlanner(PlannerConfig(agent_radius=0.0, clearance_distance=0.0, goal_snap_radius=0.3))
    p.set_grid(g, (0.0, 0.0), 0.1)
    start = (0.55, 0.55)
    goals = np.array([[0.55, 1.55], [1.05, 2.55], [1.05, 0.55, 0.0][:2], [9.0, 9.0]])
    lengths = p.path_lengths(start, goals)
    for k in range(3):
        wp = p.plan(start, goals[k])
        assert wp is not None
        # 8-connected lengths overestimate straight shortcuts by at most 8.3 %.
        rest = np.hypot(*(wp[-1] - goals[k]))  # snapped goals: offset from the path end
        assert lengths[k] <= 1.083 * p.path_length(wp) + rest + 1e-9
        assert lengths[k] >= np.hypot(*(goals[k] - start)) - 1e-9
    assert np.isinf(lengths[3])
    # Goal on the wall: nearest traversable point beside it.
    q = p.nearest_traversable((1.05, 0.0, 0.55))
    assert q is not None and p.is_traversable(q)
    assert np.hypot(q[0] - 1.05, q[1] - 0.55) == pytest.approx(0.1)
    assert p.nearest_traversable((0.55, 0.55)) is not None
    assert p.nearest_traversable((50.0, 50.0)) is None
