"""Habitat view points: generated for every goal, and the presets that score by them run on
the project's own episodes (or refuse, before any episode, a file without them)."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.episodes import GoalWithViewPoints, load_episodes, save_episodes
from r2f.eval.generate import builtin_world, make_objectnav_episodes
from r2f.geometry import heading_vector, quaternion_to_yaw
from r2f.housegen.house import write_houses
from r2f.scene.procthor import load_scene
from r2f.sim.navigation import NavGrid
from r2f.types import Goal


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("vp")
    houses = write_houses(d / "houses.jsonl.gz", [3], n_rooms=3)
    episodes = d / "episodes.json.gz"
    make_objectnav_episodes(houses, episodes, 2, 3)
    return {"d": d, "houses": houses, "episodes": episodes}


def test_every_goal_has_view_points_as_habitat_defines_them(generated: dict[str, Path]) -> None:
    data = json.loads(gzip.decompress(generated["episodes"].read_bytes()))
    scene = load_scene(f"{generated['houses']}#0")
    grid = NavGrid(scene)
    objects = {o.object_id: o for o in scene.objects}
    goals = [g for gs in data["goals_by_category"].values() for g in gs]
    assert goals
    for g in goals:
        vps = g["view_points"]
        assert vps, g["object_id"]
        obj = objects[g["object_id"]]
        ious = [vp["iou"] for vp in vps]
        assert ious == sorted(ious, reverse=True) and 0.001 <= ious[-1] and ious[0] <= 1.0
        for vp in vps:
            assert set(vp) == {"agent_state", "iou"} and set(vp["agent_state"]) == {"position", "rotation"}
            p = np.asarray(vp["agent_state"]["position"])
            assert grid.is_navigable(p)
            # within 1 m (planar) of the object's box: its centre is at most 1 m + the half-diagonal away
            half_diag = math.hypot(obj.size[0], obj.size[2]) / 2
            assert math.hypot(*(p - obj.center)[[0, 2]]) <= 1.0 + half_diag + 1e-9
            # the agent faces the object
            to_obj = (obj.center - p)[[0, 2]]
            facing = heading_vector(quaternion_to_yaw(vp["agent_state"]["rotation"]))[[0, 2]]
            assert float(facing @ to_obj) / float(np.linalg.norm(to_obj)) > 0.999
    categories = sorted({e["object_category"] for e in data["episodes"]})
    for key in ("category_to_task_category_id", "category_to_scene_annotation_category_id"):
        ids = data[key]
        assert set(categories) <= set(ids) and sorted(ids.values()) == list(range(len(ids)))
    loaded = load_episodes(generated["episodes"])
    assert all(isinstance(g, GoalWithViewPoints) and g.view_points for e in loaded for g in e.goals)


def test_view_points_leave_the_episodes_unchanged(generated: dict[str, Path], tmp_path: Path) -> None:
    import dataclasses

    def without_view_points(ref: str):  # type: ignore[no-untyped-def]
        return dataclasses.replace(builtin_world(ref), view_points=None)

    plain = make_objectnav_episodes(
        generated["houses"], tmp_path / "plain.json.gz", 2, 3, world_loader=without_view_points
    )
    with_vps = load_episodes(generated["episodes"])
    assert [e.episode_id for e in plain] == [e.episode_id for e in with_vps]
    for a, b in zip(plain, with_vps, strict=True):
        np.testing.assert_array_equal(a.start_position, b.start_position)
        np.testing.assert_array_equal(a.start_rotation, b.start_rotation)
        assert a.object_category == b.object_category
        assert a.info == {k: v for k, v in b.info.items() if k != "view_point_geodesic_distance"}
        # view points lie within 1 m of the box, success points within 1.5 m of the centre
        assert abs(b.info["view_point_geodesic_distance"] - a.info["geodesic_distance"]) < 1.5


def _strip_view_points(src: Path, dst: Path) -> None:
    eps = load_episodes(src)
    plain = [
        type(e)(
            **{
                **e.__dict__,
                "goals": [Goal(g.object_id, g.object_name, g.object_category, g.position) for g in e.goals],
            }
        )
        for e in eps
    ]
    save_episodes(plain, dst)


@pytest.mark.parametrize("preset", ["habitat", "authors_code"])
def test_view_point_presets_run_on_generated_episodes(generated: dict[str, Path], preset: str) -> None:
    out = generated["d"] / f"eval_{preset}"
    args = ["eval", "--episodes", str(generated["episodes"]), "--out", str(out), "--preset", preset]
    small = ["--set", "sim.render.width=160", "--set", "sim.render.height=120"]
    res = CliRunner().invoke(app, [*args, "--limit", "1", "--max-steps", "20", *small])
    assert res.exit_code == 0, res.output
    record = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    assert record["error"] is None and record["view_point_success"] is not None
    # L* is Habitat's, to the nearest view point (on this preset's grid: authors_code's body is thinner)
    stored = load_episodes(generated["episodes"])[0].info["view_point_geodesic_distance"]
    assert abs(record["optimal_path_length"] - stored) <= 0.1 * stored


def test_a_file_without_view_points_is_refused_before_any_episode_and_the_fix_works(
    generated: dict[str, Path], tmp_path: Path
) -> None:
    bare = generated["d"] / "bare.json.gz"  # beside the houses: its scene ids resolve
    _strip_view_points(generated["episodes"], bare)
    out = tmp_path / "refused"
    res = CliRunner().invoke(app, ["eval", "--episodes", str(bare), "--out", str(out), "--preset", "habitat"])
    assert res.exit_code == 2, res.output
    lines = [s for s in res.output.splitlines() if s.startswith("error:")]
    assert len(lines) == 1 and "without view points" in lines[0] and "r2f episodes view-points" in lines[0]
    assert not (out / "episodes.jsonl").exists()
    fixed = tmp_path / "elsewhere" / "fixed.json.gz"  # another folder: scene ids are rewritten
    res = CliRunner().invoke(app, ["episodes", "view-points", str(bare), "--out", str(fixed)])
    assert res.exit_code == 0, res.output
    again = load_episodes(fixed)
    want = load_episodes(generated["episodes"])
    for a, b in zip(again, want, strict=True):
        for ga, gb in zip(a.goals, b.goals, strict=True):
            assert isinstance(ga, GoalWithViewPoints) and len(ga.view_points) == len(gb.view_points)
            np.testing.assert_allclose(ga.view_point_positions(), gb.view_point_positions(), atol=1e-9)
        assert math.isclose(a.info["view_point_geodesic_distance"], b.info["view_point_geodesic_distance"])
    args = ["eval", "--episodes", str(fixed), "--out", str(tmp_path / "ok"), "--preset", "habitat"]
    res = CliRunner().invoke(app, [*args, "--limit", "1", "--max-steps", "5"])
    assert res.exit_code == 0, res.output
