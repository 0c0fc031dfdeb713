"""Episode files: round trips, Habitat-style input, corrupt files, scene refs."""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from r2f.eval.episodes import (
    EpisodeFileError,
    GoalWithViewPoints,
    ViewPoint,
    episodes_to_dict,
    load_episodes,
    parse_episodes,
    resolve_scene_ref,
    save_episodes,
)
from r2f.geometry import yaw_to_quaternion
from r2f.types import Episode, Goal


def _objectnav() -> list[Episode]:
    chairs = [
        Goal("3|1", "Chair_204_1", "chair", np.array([1.0, 0.45, 2.0])),
        GoalWithViewPoints(
            "5|2",
            "ArmChair_3",
            "chair",
            np.array([4.0, 0.4, -1.0]),
            [ViewPoint(np.array([3.0, 0.0, -1.0]), yaw_to_quaternion(1.0), 0.25)],
        ),
    ]
    bed = [Goal("7|1", "Bed_12", "bed", np.array([-2.0, 0.3, 0.5]))]
    mk = lambda i, scene, cat, goals, yaw: Episode(  # noqa: E731
        str(i),
        scene,
        np.array([0.5 * i, 0.0, 1.0]),
        yaw_to_quaternion(yaw),
        cat,
        goals,
        info={
            "geodesic_distance": 3.0 + i,
            "euclidean_distance": 2.0 + i,
            "closest_goal_object_id": goals[0].object_id,
        },
    )
    return [
        mk(0, "houses.jsonl.gz#0", "chair", chairs, 0.3),
        mk(1, "houses.jsonl.gz#0", "chair", chairs, -2.0),
        mk(2, "houses.jsonl.gz#0", "bed", bed, 1.0),
        mk(3, "houses.jsonl.gz#4", "bed", bed, 3.0),
    ]


def _assert_same(a: list[Episode], b: list[Episode]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert (x.episode_id, x.scene_id, x.object_category, x.instruction_text) == (
            y.episode_id,
            y.scene_id,
            y.object_category,
            y.instruction_text,
        )
        np.testing.assert_allclose(x.start_position, y.start_position)
        np.testing.assert_allclose(x.start_rotation, y.start_rotation)
        assert x.info == y.info
        assert len(x.goals) == len(y.goals)
        for g, h in zip(x.goals, y.goals, strict=True):
            assert (g.object_id, g.object_name, g.object_category) == (
                h.object_id,
                h.object_name,
                h.object_category,
            )
            np.testing.assert_allclose(g.position, h.position)
            assert type(g) is type(h)
            if isinstance(g, GoalWithViewPoints):
                assert isinstance(h, GoalWithViewPoints)
                np.testing.assert_allclose(g.view_point_positions(), h.view_point_positions())
                assert [v.iou for v in g.view_points] == [v.iou for v in h.view_points]


@pytest.mark.parametrize("name", ["eps.json.gz", "eps.json"])
def test_objectnav_round_trip(tmp_path: Path, name: str) -> None:
    eps = _objectnav()
    path = save_episodes(eps, tmp_path / name)
    _assert_same(eps, load_episodes(path))
    raw = path.read_bytes()
    assert (raw[:2] == b"\x1f\x8b") == name.endswith(".gz")
    data = json.loads(gzip.decompress(raw) if name.endswith(".gz") else raw)
    assert sorted(data["goals_by_category"]) == [
        "houses.jsonl.gz#0_bed",
        "houses.jsonl.gz#0_chair",
        "houses.jsonl.gz#4_bed",
    ]
    vp = data["goals_by_category"]["houses.jsonl.gz#0_chair"][1]["view_points"][0]
    assert vp["agent_state"]["position"] == [3.0, 0.0, -1.0] and vp["iou"] == 0.25


def test_vln_round_trip_keys_goals_by_episode(tmp_path: Path) -> None:
    bed1 = Goal("7|1", "Bed_12", "bed", np.array([-2.0, 0.3, 0.5]))
    bed2 = Goal("9|1", "Bed_3", "bed", np.array([6.0, 0.3, 0.5]))
    eps = [
        Episode(
            "0",
            "h.jsonl.gz#2",
            np.zeros(3),
            yaw_to_quaternion(0.0),
            "bed",
            [bed1],
            "the bed next to the dresser",
            {"geodesic_distance": 4.0, "distractors": [{"object_id": "9|1"}]},
        ),
        Episode(
            "1",
            "h.jsonl.gz#2",
            np.ones(3),
            yaw_to_quaternion(1.0),
            "bed",
            [bed2],
            "find the bed that is beside a lamp",
            {"geodesic_distance": 5.0},
        ),
    ]
    path = save_episodes(eps, tmp_path / "vln.json.gz")
    data = json.loads(gzip.decompress(path.read_bytes()))
    assert sorted(data["goals_by_category"]) == ["h.jsonl.gz#2_0", "h.jsonl.gz#2_1"]
    assert data["episodes"][0]["instruction_text"] == "the bed next to the dresser"
    back = load_episodes(path)
    _assert_same(eps, back)
    assert back[1].query == "find the bed that is beside a lamp"


def test_reads_habitat_style_file(tmp_path: Path) -> None:
    # Integer ids, a scene path with folders keyed by its basename, extra fields, view points.
    data = {
        "episodes": [
            {
                "episode_id": 12,
                "scene_id": "hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb",
                "start_position": [1, 0.1, -2.5],
                "start_rotation": [0, 0.7071, 0, 0.7071],
                "object_category": "toilet",
                "info": {"geodesic_distance": 6.2, "euclidean_distance": 4.1, "closest_goal_object_id": 341},
                "goals": [],
                "start_room": None,
                "shortest_paths": None,
            }
        ],
        "goals_by_category": {
            "TEEsavR23oF.basis.glb_toilet": [
                {
                    "object_id": 341,
                    "object_name": "toilet_341",
                    "object_category": "toilet",
                    "position": [3.0, 0.5, -4.0],
                    "view_points": [
                        {"agent_state": {"position": [2.5, 0.1, -3.5], "rotation": [0, 0, 0, 1]}, "iou": 0.4}
                    ],
                }
            ]
        },
    }
    p = tmp_path / "val.json"
    p.write_text(json.dumps(data))
    (ep,) = load_episodes(p)
    assert ep.episode_id == "12" and ep.goals[0].object_id == "341"
    assert isinstance(ep.goals[0], GoalWithViewPoints)
    np.testing.assert_allclose(ep.goals[0].view_point_positions(), [[2.5, 0.1, -3.5]])


def test_load_folder_of_content_files(tmp_path: Path) -> None:
    eps = _objectnav()
    save_episodes(eps[:2], tmp_path / "content" / "a.json.gz")
    save_episodes(eps[2:], tmp_path / "content" / "b.json")
    _assert_same(eps, load_episodes(tmp_path / "content"))


def _write(tmp_path: Path, data: Any, name: str = "bad.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return p


def _good() -> dict[str, Any]:
    return episodes_to_dict(_objectnav())


def _expect(tmp_path: Path, data: Any, match: str, index: int | None, field: str | None) -> EpisodeFileError:
    p = _write(tmp_path, data)
    with pytest.raises(EpisodeFileError, match=match) as ei:
        load_episodes(p)
    err = ei.value
    assert err.path == str(p) and str(p) in str(err)
    assert err.episode_index == index
    assert err.field == field
    return err


def test_bad_gzip(tmp_path: Path) -> None:
    p = tmp_path / "eps.json.gz"
    p.write_bytes(b"\x1f\x8b\x08\x00garbage")
    with pytest.raises(EpisodeFileError, match="gzip") as ei:
        load_episodes(p)
    assert str(p) in str(ei.value)


def test_bad_json_names_line(tmp_path: Path) -> None:
    p = _write(tmp_path, '{"episodes": [\n  {"episode_id": "0",\n  oops}\n]}')
    with pytest.raises(EpisodeFileError, match="invalid JSON") as ei:
        load_episodes(p)
    assert ei.value.line == 3 and f"{p}:3" in str(ei.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFileError, match="cannot read"):
        load_episodes(tmp_path / "nope.json.gz")


def test_missing_key(tmp_path: Path) -> None:
    d = _good()
    del d["episodes"][1]["start_position"]
    err = _expect(tmp_path, d, "missing", 1, "start_position")
    assert "episode 1" in str(err) and "'start_position'" in str(err)
    _expect(tmp_path, {"goals_by_category": {}}, "missing", None, "episodes")


def test_wrong_types(tmp_path: Path) -> None:
    d = _good()
    d["episodes"][2]["start_rotation"] = "north"
    _expect(tmp_path, d, "4 numbers", 2, "start_rotation")
    d = _good()
    d["episodes"][0]["start_position"] = [1, 2]
    _expect(tmp_path, d, "3 numbers", 0, "start_position")
    d = _good()
    d["episodes"][3]["object_category"] = 5
    _expect(tmp_path, d, "string", 3, "object_category")
    d = _good()
    d["episodes"][0]["start_rotation"] = [0, 0, 0, 0]
    _expect(tmp_path, d, "zero-norm", 0, "start_rotation")
    d = _good()
    d["episodes"] = {}
    _expect(tmp_path, d, "list", None, "episodes")
    _expect(tmp_path, [1, 2], "JSON object", None, "<root>")


def test_nan_position(tmp_path: Path) -> None:
    text = json.dumps(_good()).replace(
        '"start_position": [1.0, 0.0, 1.0]', '"start_position": [NaN, 0.0, 1.0]'
    )
    assert "NaN" in text
    _expect(tmp_path, text, "non-finite", 2, "start_position")
    d = _good()
    d["goals_by_category"]["houses.jsonl.gz#0_bed"][0]["position"] = [1.0, float("inf"), 0.0]
    _expect(
        tmp_path, json.dumps(d), "non-finite", 2, "goals_by_category['houses.jsonl.gz#0_bed'][0].position"
    )


def test_goals_key_missing(tmp_path: Path) -> None:
    d = _good()
    del d["goals_by_category"]["houses.jsonl.gz#4_bed"]
    err = _expect(tmp_path, d, "no goals", 3, "goals_by_category")
    assert "houses.jsonl.gz#4_bed" in str(err)


def test_bad_goal_and_view_point(tmp_path: Path) -> None:
    d = _good()
    del d["goals_by_category"]["houses.jsonl.gz#0_chair"][0]["object_id"]
    _expect(tmp_path, d, "missing", 0, "goals_by_category['houses.jsonl.gz#0_chair'][0].object_id")
    d = _good()
    d["goals_by_category"]["houses.jsonl.gz#0_chair"][1]["view_points"][0]["iou"] = "high"
    _expect(
        tmp_path, d, "finite number", 0, "goals_by_category['houses.jsonl.gz#0_chair'][1].view_points[0].iou"
    )


def test_duplicate_episode_ids(tmp_path: Path) -> None:
    d = _good()
    d["episodes"][1]["episode_id"] = "0"
    _expect(tmp_path, d, "duplicate", 1, "episode_id")
    eps = _objectnav()
    eps[1].episode_id = "0"
    with pytest.raises(ValueError, match="duplicate"):
        episodes_to_dict(eps)


def test_conflicting_goal_lists_refused() -> None:
    eps = _objectnav()
    eps[1].goals = eps[1].goals[:1]
    with pytest.raises(ValueError, match="goals differ"):
        episodes_to_dict(eps)


def test_resolve_scene_ref(tmp_path: Path) -> None:
    ep_file = tmp_path / "episodes" / "val.json.gz"
    assert resolve_scene_ref("houses.jsonl.gz#3", ep_file) == f"{tmp_path / 'episodes' / 'houses.jsonl.gz'}#3"
    assert (
        resolve_scene_ref("../data/h.jsonl.gz#0", ep_file)
        == f"{tmp_path / 'episodes' / '..' / 'data' / 'h.jsonl.gz'}#0"
    )
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    assert resolve_scene_ref("houses.jsonl.gz#3", ep_file, scenes) == f"{scenes / 'houses.jsonl.gz'}#3"
    # A relative path that does not exist under scenes_dir falls back to its basename there.
    (scenes / "h.jsonl.gz").write_bytes(b"")
    assert resolve_scene_ref("../data/h.jsonl.gz#1", ep_file, scenes) == f"{scenes / 'h.jsonl.gz'}#1"
    assert resolve_scene_ref("/abs/house.json", ep_file, scenes) == "/abs/house.json"
    assert resolve_scene_ref("house.json") == "house.json"
    with pytest.raises(ValueError, match="non-negative integer"):
        resolve_scene_ref("houses.jsonl.gz#-1", ep_file)
    with pytest.raises(ValueError, match="non-negative integer"):
        resolve_scene_ref("houses.jsonl.gz#x", ep_file)


def test_object_name_may_be_null() -> None:
    data = episodes_to_dict(_objectnav())
    for goals in data["goals_by_category"].values():
        for g in goals:
            g["object_name"] = None  # habitat-lab declares it Optional
    eps = parse_episodes(data)
    assert eps and all(g.object_name == "" for e in eps for g in e.goals)
