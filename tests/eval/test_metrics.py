"""Metrics on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.eval.episodes import GoalWithViewPoints, ViewPoint
from r2f.eval.metrics import (
    HABITAT_METRICS,
    EpisodeMetrics,
    MetricsConfig,
    false_positive_stop,
    is_success,
    optimal_path_length,
    path_length,
    planar_distance,
    planar_distance_to_goals,
    spl,
    success_points,
)
from r2f.types import Action, Goal
from tests.eval.fakes import GridWorld, open_room


class Clock:
    def __init__(self, *times: float) -> None:
        self.times = list(times)

    def __call__(self) -> float:
        return self.times.pop(0)


def test_planar_distance_ignores_height() -> None:
    assert planar_distance([0, 5, 0], [3, 0, 4]) == pytest.approx(5.0)
    assert planar_distance_to_goals([0, 0, 0], np.array([[3, 9, 4], [1, -2, 0]])) == pytest.approx(1.0)
    assert planar_distance_to_goals([0, 0, 0], np.zeros((0, 3))) == math.inf


def test_path_length_sums_planar_steps() -> None:
    pts = np.array([[0, 0, 0], [0.25, 0, 0], [0.25, 0, 0], [0.25, 1.0, 0.25], [0.55, 0, 0.65]])
    assert path_length(pts) == pytest.approx(0.25 + 0 + 0.25 + 0.5)
    assert path_length([[1, 2, 3]]) == 0.0


def test_spl_cases() -> None:
    assert spl(True, 4.0, 5.0) == pytest.approx(0.8)
    assert spl(True, 4.0, 3.0) == 1.0  # shorter than L* (grid rounding) caps at 1
    assert spl(False, 4.0, 4.0) == 0.0
    assert spl(True, math.inf, 3.0) == 0.0
    assert spl(True, 0.0, 0.0) == 1.0
    assert spl(True, 0.0, 2.0) == 0.0


def test_is_success_budget_radius_and_stop() -> None:
    cfg = MetricsConfig(success_radius=1.5, max_steps=1000)
    assert is_success(True, 1000, 1.5, cfg)
    assert not is_success(True, 1001, 0.0, cfg)
    assert not is_success(False, None, 0.0, cfg)
    assert not is_success(True, 10, 1.5000001, cfg)
    assert not is_success(True, 10, 1.5, cfg, strict=True)
    no_stop = MetricsConfig(require_stop=False)
    assert is_success(False, None, 1.0, no_stop)


def test_blocked_forward_steps_count_forward_moves_that_went_nowhere() -> None:
    """Forward steps of 0.25 m, 0.05 m (a bump), 0 m (against a wall) and 0.15 m (a slide along
    it); turns in place and the STOP do not count as bumps; the one turn counts in turn_steps."""
    m = EpisodeMetrics(
        np.array([[10.0, 0.0, 0.0]]), MetricsConfig(max_steps=10), clock=Clock(0.0, 1.0, 2.0, 3.0)
    )
    m.on_reset([0.0, 0.0, 0.0], optimal_path_length=10.0)
    moves = [
        (Action.MOVE_FORWARD, [0.25, 0.0, 0.0]),
        (Action.MOVE_FORWARD, [0.30, 0.0, 0.0]),
        (Action.TURN_LEFT, [0.30, 0.0, 0.0]),
        (Action.MOVE_FORWARD, [0.30, 0.0, 0.0]),
        (Action.MOVE_FORWARD, [0.30, 0.0, 0.15]),
        (Action.STOP, [0.30, 0.0, 0.15]),
    ]
    for action, position in moves:
        m.on_step(position, action)
    result = m.finalize()
    assert result.blocked_forward_steps == 2
    assert result.to_dict()["blocked_forward_steps"] == 2
    assert result.turn_steps == 1
    m.on_reset([0.0, 0.0, 0.0], optimal_path_length=10.0)  # a new episode starts from zero
    fresh = m.finalize()
    assert fresh.blocked_forward_steps == 0 and fresh.turn_steps == 0


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="success_radius"):
        MetricsConfig(success_radius=0)
    with pytest.raises(ValueError, match="max_steps"):
        MetricsConfig(max_steps=0)
    with pytest.raises(ValueError, match="success_mode"):
        MetricsConfig(success_mode="geodesic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="blocked_motion"):
        MetricsConfig(blocked_motion=float("nan"))


def test_false_positive_stop() -> None:
    d = np.array([[5.0, 0.4, 5.0]])
    assert false_positive_stop(True, False, [5.0, 0, 6.4], d, 1.5)
    assert not false_positive_stop(True, False, [5.0, 0, 6.6], d, 1.5)
    assert not false_positive_stop(True, True, [5.0, 0, 5.0], d, 1.5)
    assert not false_positive_stop(False, False, [5.0, 0, 5.0], d, 1.5)


@pytest.mark.parametrize("vectorised", [False, True])
def test_optimal_path_length_open_room(vectorised: bool) -> None:
    sim = open_room(10.0, 4.0, vectorised=vectorised)
    # Goal centre 5 m ahead: the nearest navigable point within 1.5 m is 3.5 m from the start.
    assert optimal_path_length(sim, [0, 0, 2], [[5.0, 0.5, 2.0]], 1.5) == pytest.approx(3.5)
    # Start already within the radius.
    assert optimal_path_length(sim, [4.0, 0, 2], [[5.0, 0.5, 2.0]], 1.5) == 0.0
    pts = success_points(sim, [[5.0, 0.5, 2.0]], 1.5, 0.1)
    assert np.all(np.hypot(pts[:, 0] - 5.0, pts[:, 2] - 2.0) <= 1.5 + 1e-9)
    assert len(pts) == 709  # lattice points of a radius-15 disc (Gauss circle count)


def test_optimal_path_length_around_a_corner() -> None:
    # An L-shaped corridor one cell wide: x from 0 to 4 at z = 0, then z from 0 to 4 at x = 4.
    free = np.zeros((41, 41), dtype=bool)
    free[:, 0] = True
    free[40, :] = True
    sim = GridWorld(free)
    # Goal at (3, 4): corridor points (4, z) within 1.5 m need |z - 4| <= sqrt(1.25) = 1.118, so z >= 2.9.
    assert optimal_path_length(sim, [0, 0, 0], [[3.0, 0.7, 4.0]], 1.5) == pytest.approx(4.0 + 2.9)


def test_optimal_path_length_unreachable() -> None:
    free = np.ones((41, 11), dtype=bool)
    free[20, :] = False  # a wall across the room at x = 2
    sim = GridWorld(free)
    assert optimal_path_length(sim, [0, 0, 0.5], [[4.0, 0.5, 0.5]], 1.5) == math.inf


def _walk(m: EpisodeMetrics, start: list[float], moves: list[tuple[float, float]], stop: bool) -> None:
    p = np.array(start, dtype=float)
    for dx, dz in moves:
        p = p + np.array([dx, 0.0, dz])
        m.on_step(p, Action.MOVE_FORWARD)
    if stop:
        m.on_step(p, Action.STOP)


def test_episode_metrics_straight_success() -> None:
    sim = open_room(10.0, 4.0)
    goals = [Goal("g", "chair_1", "chair", np.array([5.0, 0.5, 2.0]))]
    m = EpisodeMetrics(goals, MetricsConfig(max_steps=500), sim, clock=Clock(10.0, 13.0))
    m.on_reset([0.0, 0.0, 2.0])
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 14, stop=True)
    r = m.finalize()
    assert r.success and r.stopped and r.stop_step == 15 and r.steps == 15
    assert r.path_length == pytest.approx(3.5)
    assert r.optimal_path_length == pytest.approx(3.5)
    assert r.spl == pytest.approx(1.0)
    assert r.distance_to_goal == pytest.approx(1.5)
    assert r.geodesic_distance_to_goal == 0.0
    assert r.episode_s == pytest.approx(3.0)
    assert r.mean_step_ms == pytest.approx(200.0)
    d = r.to_dict()
    assert d["spl"] == pytest.approx(1.0) and d["view_point_success"] is None


def test_episode_metrics_detour_and_failures() -> None:
    sim = open_room(10.0, 4.0)
    goals = [Goal("g", "chair_1", "chair", np.array([5.0, 0.5, 2.0]))]
    m = EpisodeMetrics(goals, MetricsConfig(), sim, clock=Clock(0.0, 1.0))
    m.on_reset([0.0, 0.0, 2.0])
    # 1 m the wrong way, then 4.5 m to x = 3.5: L = 5.5, L* = 3.5.
    _walk(m, [0.0, 0.0, 2.0], [(-0.25, 0.0)] * 4 + [(0.25, 0.0)] * 18, stop=True)
    r = m.finalize()
    assert r.success and r.spl == pytest.approx(3.5 / 5.5)
    # Same path without STOP: no success, SPL 0, final distance still 1.5 m.
    m = EpisodeMetrics(goals, MetricsConfig(), sim, clock=Clock(0.0, 1.0))
    m.on_reset([0.0, 0.0, 2.0])
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 14, stop=False)
    r = m.finalize()
    assert not r.success and not r.stopped and r.spl == 0.0 and r.distance_to_goal == pytest.approx(1.5)
    # STOP after the step budget.
    m = EpisodeMetrics(goals, MetricsConfig(max_steps=14), sim, clock=Clock(0.0, 1.0))
    m.on_reset([0.0, 0.0, 2.0])
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 14, stop=True)
    r = m.finalize()
    assert r.stop_step == 15 and not r.success
    # STOP too far away: geodesic distance to the success region 3.5 - 2.5 = 1.0.
    m = EpisodeMetrics(goals, MetricsConfig(), sim, clock=Clock(0.0, 1.0))
    m.on_reset([0.0, 0.0, 2.0])
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 10, stop=True)
    r = m.finalize()
    assert not r.success and r.distance_to_goal == pytest.approx(2.5)
    assert r.geodesic_distance_to_goal == pytest.approx(1.0)


def test_episode_metrics_without_sim_uses_given_optimal() -> None:
    goals = np.array([[5.0, 0.5, 2.0]])
    m = EpisodeMetrics(goals, clock=Clock(0.0, 0.5))
    m.on_reset([0.0, 0.0, 2.0], optimal_path_length=3.0)
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 16, stop=True)
    r = m.finalize()
    assert r.success and r.spl == pytest.approx(3.0 / 4.0) and r.geodesic_distance_to_goal is None
    m = EpisodeMetrics(goals, clock=Clock(0.0, 0.5))
    m.on_reset([0.0, 0.0, 2.0])
    m.on_step([3.5, 0.0, 2.0], Action.STOP)
    r = m.finalize()
    assert r.success and r.spl == 0.0 and math.isnan(r.optimal_path_length)
    assert r.to_dict()["optimal_path_length"] is None


def test_episode_metrics_misuse() -> None:
    m = EpisodeMetrics(np.array([[1.0, 0, 0]]))
    with pytest.raises(RuntimeError, match="on_reset"):
        m.on_step([0, 0, 0], Action.STOP)
    m.on_reset([0, 0, 0])
    m.on_step([0, 0, 0], Action.STOP)
    with pytest.raises(RuntimeError, match="after STOP"):
        m.on_step([0, 0, 0], Action.MOVE_FORWARD)
    with pytest.raises(ValueError, match="at least one goal"):
        EpisodeMetrics(np.zeros((0, 3)))


def test_finalize_stopped_flag_overrides() -> None:
    m = EpisodeMetrics(np.array([[1.0, 0, 0]]), clock=Clock(0.0, 1.0))
    m.on_reset([0, 0, 0])
    m.on_step([0.25, 0, 0], Action.MOVE_FORWARD)
    r = m.finalize(stopped=True, episode_id="7")
    assert r.stopped and r.stop_step == 1 and r.success
    assert r.to_dict()["episode_id"] == "7"


def test_view_point_success_variant() -> None:
    sim = open_room(10.0, 4.0)
    vp = ViewPoint(np.array([4.0, 0.0, 2.0]), np.array([0, 0, 0, 1.0]), 0.5)
    goals = [GoalWithViewPoints("g", "tv_1", "tv", np.array([5.0, 1.2, 2.0]), [vp])]
    m = EpisodeMetrics(goals, HABITAT_METRICS, sim, clock=Clock(0.0, 1.0))
    m.on_reset([0.0, 0.0, 2.0])
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 16, stop=True)  # exactly on the view point
    r = m.finalize()
    assert r.view_point_success and r.success
    m = EpisodeMetrics(goals, HABITAT_METRICS, sim, clock=Clock(0.0, 1.0))
    m.on_reset([0.0, 0.0, 2.0])
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 14, stop=True)  # 0.5 m short of it
    r = m.finalize()
    assert r.view_point_success is False and not r.success
    # Paper mode still reports the view-point variant beside its own success.
    m = EpisodeMetrics(goals, MetricsConfig(), sim, clock=Clock(0.0, 1.0))
    m.on_reset([0.0, 0.0, 2.0])
    _walk(m, [0.0, 0.0, 2.0], [(0.25, 0.0)] * 14, stop=True)
    r = m.finalize()
    assert r.success and r.view_point_success is True  # 0.5 m < 1.5 m
    with pytest.raises(ValueError, match="view points"):
        EpisodeMetrics([Goal("g", "", "tv", np.zeros(3))], HABITAT_METRICS)
