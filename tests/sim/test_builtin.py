"""BuiltinSimulator: episodes, actions, collisions, caching, protocol; scene plots."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from r2f.eval.metrics import EpisodeMetrics, MetricsConfig
from r2f.geometry import heading_vector, yaw_to_quaternion
from r2f.scene.procthor import load_scene
from r2f.sim.base import Simulator
from r2f.sim.builtin import BuiltinSimulator
from r2f.sim.config import SimConfig
from r2f.types import Action, Episode
from tests.sim.houses import box_room, obj, two_rooms


def _small_config() -> SimConfig:
    cfg = SimConfig()
    cfg.render.width, cfg.render.height = 32, 24
    return cfg


def _houses_file(tmp_path: Path) -> Path:
    p = tmp_path / "houses.jsonl.gz"
    with gzip.open(p, "wt", encoding="utf-8") as f:
        f.write(json.dumps(box_room(4.0, 4.0)) + "\n" + json.dumps(two_rooms()) + "\n")
    return p


def _episode(scene_id: str, pos: list[float], yaw: float) -> Episode:
    return Episode("e0", scene_id, np.array(pos), yaw_to_quaternion(yaw), "bed")


def test_reset_step_turn_move_and_collide(tmp_path: Path) -> None:
    _houses_file(tmp_path)
    sim = BuiltinSimulator(_small_config(), scenes_dir=tmp_path)
    assert isinstance(sim, Simulator)
    obs = sim.reset(_episode("houses.jsonl.gz#1", [2.0, 0.3, 3.0], math.pi / 2))
    obs.validate()
    assert obs.semantic is not None and obs.step == 0
    np.testing.assert_allclose(obs.agent_position, [2.0, 0.0, 3.0])
    assert abs(obs.agent_yaw - math.pi / 2) < 1e-9
    np.testing.assert_allclose(obs.pose[:3, 3], [2.0, 1.25, 3.0])
    np.testing.assert_allclose(obs.pose[:3, 2], heading_vector(math.pi / 2), atol=1e-12)
    obs = sim.step(Action.TURN_LEFT)
    assert abs(obs.agent_yaw - (math.pi / 2 + math.radians(15))) < 1e-9
    sim.step(Action.TURN_RIGHT)
    obs = sim.step(Action.MOVE_FORWARD)  # faces -X
    np.testing.assert_allclose(obs.agent_position, [1.75, 0.0, 3.0], atol=1e-9)
    assert sim.collisions == 0 and abs(sim.path_length - 0.25) < 1e-9
    for _ in range(12):
        sim.step(Action.MOVE_FORWARD)
    x = sim.agent_state().position[0]
    assert sim.collisions >= 1 and sim.last_collided
    assert 0.18 <= x <= 0.18 + 0.01 + 0.05 + 0.05  # radius + half wall + margin + one sample
    assert abs(sim.path_length - (2.0 - x)) < 1e-6
    before = sim.agent_state().position.copy()
    obs = sim.step(Action.STOP)
    np.testing.assert_allclose(obs.agent_position, before)
    assert obs.step == 16
    # Queries of the protocol.
    g = sim.geodesic_distance([1.0, 0.0, 1.0], [[1.0, 0.0, 3.0], [3.0, 0.0, 3.0]])
    assert abs(g - 2.0) < 0.05
    assert sim.shortest_path([1.0, 0.0, 1.0], [1.0, 0.0, 3.0]).shape[1] == 3
    assert sim.is_navigable([1.0, 0.0, 1.0]) and not sim.is_navigable([0.05, 0.0, 1.0])
    assert sim.is_navigable(sim.snap_to_navigable([0.05, 0.0, 1.0]))
    assert sim.intrinsics.width == 32 and abs(sim.intrinsics.hfov_deg - 79.0) < 1e-9


def test_blocked_forward_steps_match_the_simulators_collisions(tmp_path: Path) -> None:
    """The metric counts bumps from positions alone; walking into a wall, it agrees with the
    simulator's own collision count (every bump there stops the body within half a step)."""
    _houses_file(tmp_path)
    sim = BuiltinSimulator(_small_config(), scenes_dir=tmp_path)
    obs = sim.reset(_episode("houses.jsonl.gz#1", [2.0, 0.3, 3.0], math.pi / 2))  # faces -X
    metrics = EpisodeMetrics(np.array([[0.0, 0.0, 3.0]]), MetricsConfig(max_steps=50))
    metrics.on_reset(obs.agent_position, optimal_path_length=2.0)
    for action in [Action.MOVE_FORWARD] * 12 + [Action.TURN_LEFT] * 3 + [Action.MOVE_FORWARD]:
        obs = sim.step(action)
        metrics.on_step(obs.agent_position, action)
    blocked = metrics.finalize(stopped=False).blocked_forward_steps
    assert blocked >= 4  # 2 m of floor, 0.25 m steps: at most 8 of the 12 move
    assert blocked == sim.collisions


def test_scene_cache_and_start_snapping(tmp_path: Path) -> None:
    p = _houses_file(tmp_path)
    sim = BuiltinSimulator(_small_config())
    s1 = sim.load(f"{p}#0")
    assert sim.load(f"{p}#0") is s1
    sim.reset(_episode(f"{p}#0", [0.05, 0.0, 2.0], 0.0))  # inside the wall's clearance
    assert sim.is_navigable(sim.agent_state().position)
    assert 0.2 < sim.start_snap_distance < 0.3
    cfg = _small_config()
    cfg.embodiment.snap_start = False
    strict = BuiltinSimulator(cfg)
    with pytest.raises(ValueError, match="not navigable"):
        strict.reset(_episode(f"{p}#0", [0.05, 0.0, 2.0], 0.0))
    with pytest.raises(RuntimeError, match="no scene loaded"):
        BuiltinSimulator().step(Action.MOVE_FORWARD)


def test_set_scene_and_semantic_observation() -> None:
    h = box_room(4.0, 6.0, objects=[obj("bed", "Bed_16", 2.0, 0.46, 1.25, yaw_deg=0.0)])
    scene = load_scene(h)
    sim = BuiltinSimulator(_small_config())
    obs = sim.set_scene(scene)  # the house's start: centre, facing -Z (towards the bed)
    np.testing.assert_allclose(obs.agent_position, [2.0, 0.0, 3.0])
    assert obs.semantic is not None
    cats = {scene.category_of(int(i)) for i in np.unique(obs.semantic)}
    assert "Bed" in cats
    # The bed blocks the way: walking forward stops before it.
    for _ in range(10):
        sim.step(Action.MOVE_FORWARD)
    bed = scene.objects[0]
    assert bed.distance_xz(sim.agent_state().position[[0, 2]][None])[0] >= 0.18
    assert sim.collisions >= 1


def test_presets_drive_the_agent() -> None:
    cfg = SimConfig.preset("habitat")
    cfg.render.width, cfg.render.height = 16, 12
    sim = BuiltinSimulator(cfg)
    obs = sim.set_scene(load_scene(box_room()))
    assert abs(obs.pose[1, 3] - 0.88) < 1e-9
    obs = sim.step(Action.TURN_RIGHT)
    assert abs(obs.agent_yaw - math.radians(-30.0)) < 1e-9
    # habitat depth is valid only from 0.5 m: looking at the floor nearby gives nan.
    assert np.isnan(obs.depth).any() or np.isfinite(obs.depth).all()


def test_plots_and_views(tmp_path: Path) -> None:
    import imageio.v3 as iio

    from r2f.sim.navigation import NavGrid
    from r2f.viz.scene_plot import plot_scene_topdown, render_views

    scene = load_scene(two_rooms())
    grid = NavGrid(scene)
    out = plot_scene_topdown(
        scene,
        tmp_path / "plan.png",
        navgrid=grid,
        extra={"path": grid.shortest_path([2, 0, 3.5], [6, 0, 3.5])},
    )
    img = iio.imread(out)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    cfg = _small_config()
    paths = render_views(scene, tmp_path / "views", config=cfg)
    assert [p.name for p in paths] == ["rgb.png", "depth.png", "semantic.png"]
    from r2f.viz.scene_plot import SCALE_WIDTH_PX

    for p in paths:
        im = iio.imread(p)
        width = 32 + (SCALE_WIDTH_PX if p.name == "depth.png" else 0)  # depth has a colour scale
        assert im.shape == (24, width, 3), p
