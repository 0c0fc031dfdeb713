"""Episode generation on small fake worlds."""

from __future__ import annotations

import gzip
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from r2f.eval.episodes import load_episodes, resolve_scene_ref
from r2f.eval.generate import (
    INSTRUCTION_TEMPLATES,
    EpisodeGenConfig,
    GenerationWorld,
    humanize,
    make_objectnav_episodes,
    make_vln_episodes,
    objectnav_episodes_for_world,
    vln_episodes_for_world,
)
from r2f.eval.metrics import optimal_path_length
from r2f.geometry import quaternion_to_yaw
from tests.eval.fakes import GridWorld, open_room


@dataclass
class Obj:
    object_id: str
    category: str
    center: np.ndarray
    size: np.ndarray = field(default_factory=lambda: np.array([0.6, 0.8, 0.6]))
    room_id: str | None = "r1"
    asset_id: str = "asset"


def _sampler(sim: GridWorld) -> Callable[[np.random.Generator], np.ndarray]:
    cells = np.argwhere(sim.free)

    def sample(rng: np.random.Generator) -> np.ndarray:
        i, j = cells[int(rng.integers(len(cells)))]
        return np.array([i * sim.res, 0.0, j * sim.res])

    return sample


def _world(objects: list[Obj], x: float = 12.0, z: float = 8.0) -> GenerationWorld:
    sim = open_room(x, z)
    return GenerationWorld(objects, {"r1": "LivingRoom", "r2": "Bedroom"}, sim, _sampler(sim))


def _objnav_objects() -> list[Obj]:
    return [
        Obj("c1", "Chair", np.array([1.0, 0.45, 1.0])),
        Obj("c2", "ArmChair", np.array([11.0, 0.4, 7.0])),
        Obj("b1", "Bed", np.array([6.0, 0.3, 4.0]), np.array([2.0, 0.6, 1.6]), "r2"),
        Obj("t1", "Television", np.array([0.2, 1.2, 7.5])),
        Obj("lamp", "FloorLamp", np.array([3.0, 0.8, 3.0])),
    ]


def test_objectnav_episodes_properties() -> None:
    world = _world(_objnav_objects())
    cfg = EpisodeGenConfig(max_geodesic=9.0)
    eps = objectnav_episodes_for_world(world, "h.jsonl.gz#0", 9, np.random.default_rng(0), cfg, "0-")
    assert len(eps) == 9
    assert [e.episode_id for e in eps] == [f"0-{k}" for k in range(9)]
    cats = [e.object_category for e in eps]
    assert set(cats) == {"chair", "bed", "tv"}  # round robin over the present categories
    assert all(cats.count(c) == 3 for c in ("chair", "bed", "tv"))
    for e in eps:
        goal_ids = sorted(g.object_id for g in e.goals)
        assert goal_ids == {"chair": ["c1", "c2"], "bed": ["b1"], "tv": ["t1"]}[e.object_category]
        assert world.nav.is_navigable(e.start_position)
        lstar = optimal_path_length(world.nav, e.start_position, e.goals, 1.5)
        assert e.info["geodesic_distance"] == pytest.approx(lstar)
        assert 2.0 <= lstar <= 9.0
        per = {g.object_id: optimal_path_length(world.nav, e.start_position, [g], 1.5) for g in e.goals}
        assert e.info["closest_goal_object_id"] == min(per, key=per.__getitem__)
        eu = min(float(np.linalg.norm(g.position - e.start_position)) for g in e.goals)
        assert e.info["euclidean_distance"] == pytest.approx(eu)
        assert -math.pi <= quaternion_to_yaw(e.start_rotation) <= math.pi


def test_objectnav_is_seeded() -> None:
    world = _world(_objnav_objects())

    def run(seed: int) -> list[tuple[str, list[float]]]:
        eps = objectnav_episodes_for_world(world, "h#0", 5, np.random.default_rng(seed))
        return [(e.object_category, e.start_position.tolist() + e.start_rotation.tolist()) for e in eps]

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_objectnav_distance_filter() -> None:
    world = _world(_objnav_objects())
    # No start in a 12 x 8 m room is 30 m from anything.
    cfg = EpisodeGenConfig(min_geodesic=30.0, max_geodesic=40.0, max_start_tries=20)
    assert objectnav_episodes_for_world(world, "h#0", 3, np.random.default_rng(0), cfg) == []
    # Only the toilet category configured, and there is no toilet.
    cfg = EpisodeGenConfig(categories={"toilet": ("Toilet",)})
    assert objectnav_episodes_for_world(world, "h#0", 3, np.random.default_rng(0), cfg) == []


def test_unreachable_goal_never_chosen() -> None:
    free = np.ones((121, 81), dtype=bool)
    free[80, :] = False  # a closed wall at x = 8: the bed side is unreachable from the left part
    sim = GridWorld(free)
    cells = np.argwhere(free[:80])

    def sample(rng: np.random.Generator) -> np.ndarray:
        i, j = cells[int(rng.integers(len(cells)))]
        return np.array([i * 0.1, 0.0, j * 0.1])

    objs = [Obj("b1", "Bed", np.array([11.0, 0.3, 4.0])), Obj("c1", "Chair", np.array([1.0, 0.4, 1.0]))]
    world = GenerationWorld(objs, {}, sim, sample)
    eps = objectnav_episodes_for_world(
        world, "h#0", 4, np.random.default_rng(1), EpisodeGenConfig(max_start_tries=30)
    )
    assert len(eps) == 4 and {e.object_category for e in eps} == {"chair"}


def _vln_objects() -> list[Obj]:
    return [
        # bed A with a dresser and a painting close by, and a pen (too small to be a landmark)
        Obj("bedA", "Bed", np.array([2.0, 0.3, 2.0]), np.array([2.0, 0.6, 1.8]), "r2"),
        Obj("dresser", "Dresser", np.array([2.5, 0.5, 3.5]), np.array([1.0, 1.0, 0.5]), "r2"),
        Obj("painting", "Painting", np.array([1.0, 1.5, 0.3]), np.array([0.8, 0.6, 0.05]), "r2"),
        Obj("pen", "Pen", np.array([2.2, 0.7, 2.1]), np.array([0.14, 0.02, 0.02]), "r2"),
        # bed B, smaller, with a floor lamp and a painting of its own
        Obj("bedB", "Bed", np.array([9.0, 0.3, 6.0]), np.array([1.0, 0.6, 1.0]), "r1"),
        Obj("lamp", "FloorLamp", np.array([10.0, 0.8, 7.0]), np.array([0.4, 1.6, 0.4]), "r1"),
        Obj("painting2", "Painting", np.array([9.0, 1.5, 7.6]), np.array([0.8, 0.6, 0.05]), "r1"),
        # a lone toilet: no distractor, never a VLN target
        Obj("toilet", "Toilet", np.array([11.0, 0.4, 1.0]), np.array([0.5, 0.8, 0.7]), "r1"),
    ]


def test_vln_targets_distractors_and_landmarks() -> None:
    world = _world(_vln_objects())
    eps = vln_episodes_for_world(world, "h.jsonl.gz#0", 8, np.random.default_rng(0))
    assert len(eps) == 8
    distinctive = {"bedA": {"Dresser"}, "bedB": {"FloorLamp"}}  # the paintings are shared
    for e in eps:
        assert e.object_category == "bed" and len(e.goals) == 1
        target = e.goals[0].object_id
        assert target in distinctive and e.info["target_object_id"] == target
        assert set(e.info["landmarks"]) <= distinctive[target]
        other = "bedB" if target == "bedA" else "bedA"
        assert [d["object_id"] for d in e.info["distractors"]] == [other]
        text = e.instruction_text or ""
        assert "bed" in text and "pen" not in text and "painting" not in text
        assert all(humanize(lm) in text for lm in e.info["landmarks"])
        assert "{" not in text and "  " not in text
        if "large " in text:
            assert target == "bedA"
        if "small " in text:
            assert target == "bedB"
        if e.info["template"] == "room":
            assert ("bedroom" if target == "bedA" else "living room") in text
        assert e.info["geodesic_distance"] == pytest.approx(
            optimal_path_length(world.nav, e.start_position, e.goals, 1.5)
        )


def test_vln_needs_a_distinctive_landmark() -> None:
    objs = [o for o in _vln_objects() if o.object_id not in ("dresser", "lamp")]
    assert vln_episodes_for_world(_world(objs), "h#0", 3, np.random.default_rng(0)) == []


def test_vln_phrasings_vary_and_are_seeded() -> None:
    world = _world(_vln_objects())
    names, texts = set(), []
    templates = EpisodeGenConfig(phrasing="templates")
    for seed in range(40):
        eps = vln_episodes_for_world(world, "h#0", 2, np.random.default_rng(seed), templates)
        names |= {e.info["template"] for e in eps}
        texts += [e.instruction_text for e in eps]
    assert len(names) >= 6 and len(INSTRUCTION_TEMPLATES) >= 6
    assert len(set(texts)) >= 10
    a = [e.instruction_text for e in vln_episodes_for_world(world, "h#0", 3, np.random.default_rng(7))]
    b = [e.instruction_text for e in vln_episodes_for_world(world, "h#0", 3, np.random.default_rng(7))]
    assert a == b


def test_humanize() -> None:
    assert humanize("ArmChair") == "armchair"
    assert humanize("HousePlant") == "plant"
    assert humanize("Television") == "tv"
    assert humanize("DiningTable") == "dining table"
    assert humanize("TVStand") == "tv stand"
    assert humanize("LivingRoom") == "living room"
    assert humanize("FloorLamp") == "floor lamp"
    assert humanize("Bed") == "bed"
    rng = np.random.default_rng(0)
    assert {humanize("Television", rng) for _ in range(30)} == {"tv", "television"}


def _houses(path: Path, n: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(("{}\n" * n).encode()))
    return path


def test_make_files_round_trip_and_scene_refs(tmp_path: Path) -> None:
    houses = _houses(tmp_path / "data" / "houses.jsonl.gz", 2)
    loaded: list[str] = []

    def loader(ref: str) -> GenerationWorld:
        loaded.append(ref)
        return _world(_objnav_objects() + _vln_objects()[4:6] + [_vln_objects()[0], _vln_objects()[1]])

    out = tmp_path / "eps" / "objectnav.json.gz"
    eps = make_objectnav_episodes(houses, out, 3, seed=5, world_loader=loader)
    assert loaded == [f"{houses}#0", f"{houses}#1"]
    assert len(eps) == 6 and [e.episode_id for e in eps[:3]] == ["0-0", "0-1", "0-2"]
    back = load_episodes(out)
    assert [e.episode_id for e in back] == [e.episode_id for e in eps]
    assert back[0].scene_id == "../data/houses.jsonl.gz#0" and back[3].scene_id.endswith("#1")
    ref = resolve_scene_ref(back[3].scene_id, out)
    assert Path(ref.split("#")[0]).resolve() == houses.resolve() and ref.endswith("#1")
    # Same folder: the scene id is the bare file name.
    eps2 = make_objectnav_episodes(houses, tmp_path / "data" / "on.json", 2, seed=5, world_loader=loader)
    assert eps2[0].scene_id == "houses.jsonl.gz#0"
    # Seeded per house: the same call gives the same file content.
    again = make_objectnav_episodes(
        houses, tmp_path / "eps" / "again.json.gz", 3, seed=5, world_loader=loader
    )
    assert [e.start_position.tolist() for e in again] == [e.start_position.tolist() for e in eps]
    vln = make_vln_episodes(houses, tmp_path / "eps" / "vln.json.gz", 2, seed=1, world_loader=loader)
    vback = load_episodes(tmp_path / "eps" / "vln.json.gz")
    assert [e.instruction_text for e in vback] == [e.instruction_text for e in vln]
    assert all(re.search(r"bed|armchair|chair", e.instruction_text or "") for e in vback)


def test_make_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        make_objectnav_episodes(tmp_path / "none.jsonl.gz", tmp_path / "o.json", 1)
    houses = _houses(tmp_path / "h.jsonl.gz", 1)
    with pytest.raises(ValueError, match="n_per_house"):
        make_objectnav_episodes(houses, tmp_path / "o.json", 0)
    with pytest.raises(ValueError, match="no vln episode"):
        make_vln_episodes(
            houses, tmp_path / "o.json", 1, world_loader=lambda ref: _world(_objnav_objects()[:1])
        )


def test_straight_episodes_are_mostly_rejected_like_habitat() -> None:
    from r2f.eval.generate import _keeps_ratio, straight_episode_keep_probability

    assert straight_episode_keep_probability(1.0) == pytest.approx(0.008)
    assert straight_episode_keep_probability(1.1) == pytest.approx(0.288)
    rng = np.random.default_rng(0)
    start, points = np.zeros(3), np.array([[4.0, 0.0, 0.0]])
    kept = np.mean([_keeps_ratio(start, 4.0, points, rng, 1.1) for _ in range(20000)])
    assert kept == pytest.approx(0.008, abs=0.003)  # ratio 1.0
    assert _keeps_ratio(start, 4.8, points, rng, 1.1)  # ratio 1.2: always kept
    assert _keeps_ratio(start, 4.0, points, rng, None)  # filter off
    # In one open room every path is straight: with the filter few starts survive.
    world = _world(_objnav_objects())
    off = EpisodeGenConfig(min_geodesic_to_euclid_ratio=None, max_start_tries=5)
    on = EpisodeGenConfig(max_start_tries=5)
    assert len(objectnav_episodes_for_world(world, "h#0", 4, np.random.default_rng(0), off)) == 4
    assert len(objectnav_episodes_for_world(world, "h#0", 4, np.random.default_rng(0), on)) < 4


def _natural_objects() -> list[Obj]:
    """Two beds far apart; bed A has a dresser, two floor lamps, a remote control (small) and an
    egg hidden inside the dresser; bed B has a painting, and a vase 3 m away (too far to be named
    near it)."""
    return [
        Obj("bedA", "Bed", np.array([2.0, 0.3, 2.0]), np.array([2.0, 0.6, 1.8])),
        Obj("dresser", "Dresser", np.array([2.5, 0.5, 3.5]), np.array([1.0, 1.0, 0.5])),
        Obj("egg", "Egg", np.array([2.5, 0.5, 3.5]), np.array([0.2, 0.2, 0.2])),
        Obj("lamp1", "FloorLamp", np.array([1.0, 0.8, 3.0]), np.array([0.4, 1.6, 0.4])),
        Obj("lamp2", "FloorLamp", np.array([3.2, 0.8, 1.0]), np.array([0.4, 1.6, 0.4])),
        Obj("remote", "RemoteControl", np.array([2.2, 0.65, 2.2]), np.array([0.2, 0.05, 0.05])),
        Obj("bedB", "Bed", np.array([9.0, 0.3, 6.0]), np.array([1.0, 0.6, 1.0])),
        Obj("painting", "Painting", np.array([9.0, 1.5, 7.6]), np.array([0.8, 0.6, 0.05])),
        Obj("vase", "Vase", np.array([6.0, 0.5, 6.0]), np.array([0.3, 0.4, 0.3])),
    ]


def test_natural_phrasings_cover_the_parts_people_use() -> None:
    world = _world(_natural_objects())
    eps = []
    for seed in range(60):
        eps += vln_episodes_for_world(world, "h#0", 2, np.random.default_rng(seed))
    texts = [e.instruction_text or "" for e in eps]
    names = {e.info["template"] for e in eps}
    assert {n.split("/")[1] for n in names} == {"verb", "bare"}
    assert {n.split("/")[2] for n in names} == {"clause", "relation"}
    assert {int(n.split("/")[3]) for n in names} == {1, 2, 3}  # bed A has 3 distinctive types
    for needle in (" that is ", " located ", " next to ", " by ", " beside ", " in front of ", " and "):
        assert any(needle in t for t in texts), needle
    assert any(re.search(r", \w", t) for t in texts), "comma lists"
    assert any(t.startswith(("the ", "a ")) for t in texts), "no leading verb"
    assert any(" an " in t or " a " in t for t in texts) and any(" the " in t for t in texts)
    assert any("floor lamps" in t for t in texts), "two floor lamps near bed A: a plural"
    assert any("remote control" in t for t in texts), "small objects are landmarks"
    distinctive = {"bedA": {"Dresser", "FloorLamp", "RemoteControl"}, "bedB": {"Painting"}}
    for e, t in zip(eps, texts, strict=True):
        target = e.goals[0].object_id
        assert "egg" not in t and "vase" not in t
        assert set(e.info["landmarks"]) <= distinctive[target]
        assert all(p in t for p in e.info["landmark_phrases"]) and e.info["target_phrase"] in t
        assert [d["object_id"] for d in e.info["distractors"]] == ["bedB" if target == "bedA" else "bedA"]
        assert "{" not in t and "  " not in t


def test_natural_landmark_must_be_absent_around_every_other_instance() -> None:
    objs = _natural_objects()
    # A dresser 3 m from bed B: not within 2 m (it would not be named there), but within the 3.5 m
    # exclusion radius, so it no longer tells bed A apart.
    objs.append(Obj("dresser2", "Dresser", np.array([9.0, 0.5, 3.0]), np.array([1.0, 1.0, 0.5])))
    world = _world(objs)
    for seed in range(20):
        for e in vln_episodes_for_world(world, "h#0", 2, np.random.default_rng(seed)):
            assert "Dresser" not in e.info["landmarks"]
    cfg = EpisodeGenConfig(landmark_exclusion_radius=2.0)
    used = set()
    for seed in range(20):
        for e in vln_episodes_for_world(world, "h#0", 2, np.random.default_rng(seed), cfg):
            used |= set(e.info["landmarks"])
    assert "Dresser" in used


def test_pluralize() -> None:
    from r2f.eval.generate import pluralize

    assert pluralize("floor lamp") == "floor lamps"
    assert pluralize("box") == "boxes"
    assert pluralize("shelf") == "shelves"
    assert pluralize("tv stand") == "tv stands"
    assert pluralize("toy") == "toys"
    assert pluralize("body") == "bodies"
