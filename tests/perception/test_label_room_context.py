"""Room context in the label encoder: structure ids embed as "<room type> <structure>"."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.config import compose
from r2f.experiment import build_encoder
from r2f.perception.label import LabelEncoder, LabelEncoderConfig, category_text
from r2f.perception.text import MiniLMTextModel
from r2f.scene.model import Scene
from r2f.scene.procthor import load_scene
from r2f.sim.builtin import BuiltinSimulator
from r2f.sim.config import SimConfig
from tests.sim.houses import obj, two_rooms


@pytest.fixture(scope="module")
def text_model() -> MiniLMTextModel:
    return MiniLMTextModel.shared()


@pytest.fixture(scope="module")
def scene() -> Scene:
    """Bedroom A = [0,4]x[0,4], kitchen B = [4,8]x[0,4] (shared wall x = 4, one door), a bed in A."""
    house = two_rooms()
    house["objects"] = [obj("bed", "Bed_16", 2.0, 0.3, 1.0)]
    return load_scene(house)


def _structure_ids(scene: Scene) -> dict[tuple[str, str], list[int]]:
    """(room id, "floor" | "ceiling" | "wall") -> the structure ids, from the scene's own records."""
    out: dict[tuple[str, str], list[int]] = {}
    for r in scene.rooms:
        out[(r.room_id, "floor")] = [r.floor_semantic_id]
        out[(r.room_id, "ceiling")] = [r.ceiling_semantic_id]
    for w in scene.walls:
        out.setdefault((w.room_id, "wall"), []).append(w.semantic_id)
    return out


def test_scene_room_type_of_structure_ids(scene: Scene) -> None:
    ids = _structure_ids(scene)
    assert len(ids[("room|A", "wall")]) == 4 and len(ids[("room|B", "wall")]) == 4
    types = {"room|A": "Bedroom", "room|B": "Kitchen"}
    for (room, _), sids in ids.items():
        assert {scene.room_type_of(i) for i in sids} == {types[room]}
    # The shared wall x = 4 has one copy per room, each with its own room's type.
    shared = [w for w in scene.walls if np.allclose(w.start[0], 4.0) and np.allclose(w.end[0], 4.0)]
    assert sorted(scene.room_type_of(w.semantic_id) or "" for w in shared) == ["Bedroom", "Kitchen"]
    # Objects (the bed) and -1 / unknown ids have no room type.
    assert [o.category for o in scene.objects] == ["Bed"]  # the doorway has no panel
    assert all(scene.room_type_of(o.semantic_id) is None for o in scene.objects)
    assert scene.room_type_of(-1) is None and scene.room_type_of(10**6) is None


def test_texts_with_and_without_room_context(scene: Scene, text_model: MiniLMTextModel) -> None:
    on = LabelEncoder(
        scene.category_of, LabelEncoderConfig(room_context=True), text_model, room_of=scene.room_type_of
    )
    off = LabelEncoder(scene.category_of, text_model=text_model, room_of=scene.room_type_of)
    ids = _structure_ids(scene)
    words = {"room|A": "bedroom", "room|B": "kitchen"}
    for (room, kind), sids in ids.items():
        for i in sids:
            assert on.text_of_id(i) == f"{words[room]} {kind}"
            assert off.text_of_id(i) == kind
    for o in scene.objects:
        assert on.text_of_id(o.semantic_id) == off.text_of_id(o.semantic_id) == o.category.lower()
    # Default off gives exactly the texts of the plain encoder (no room lookup at all).
    plain = LabelEncoder(scene.category_of, text_model=text_model)
    for i in np.unique(scene.triangle_semantic):
        name = scene.category_of(int(i))
        assert name is not None
        assert off.text_of_id(int(i)) == plain.text_of_id(int(i)) == category_text(name)
    assert on.text_of_id(-1) is None


def test_room_type_words_split_camel_case(text_model: MiniLMTextModel) -> None:
    enc = LabelEncoder(
        {1: "Floor", 2: "Wall", 3: "Sofa"},
        LabelEncoderConfig(room_context=True),
        text_model,
        room_of={1: "LivingRoom", 2: "Bathroom"},
    )
    assert [enc.text_of_id(i) for i in (1, 2, 3)] == ["living room floor", "bathroom wall", "sofa"]


def test_room_context_without_room_lookup_is_an_error(text_model: MiniLMTextModel) -> None:
    enc = LabelEncoder({1: "Floor"}, LabelEncoderConfig(room_context=True), text_model)
    with pytest.raises(RuntimeError, match="room_of"):
        enc.encode_semantic(np.ones((16, 16), np.int32))


def test_room_context_moves_toilet_towards_the_bathroom_floor(text_model: MiniLMTextModel) -> None:
    """The issue's measurement in the real all-MiniLM-L6-v2 space: "toilet" scores 0.633 against
    "bathroom floor", 0.399 against "bedroom floor"; "oven" 0.470 vs "kitchen wall", 0.238 vs
    "bedroom wall". Patches of pure structure features reproduce them."""
    cats = {1: "Floor", 2: "Floor", 3: "Wall", 4: "Wall"}
    rooms = {1: "Bathroom", 2: "Bedroom", 3: "Kitchen", 4: "Bedroom"}
    enc = LabelEncoder(cats, LabelEncoderConfig(room_context=True), text_model, room_of=rooms)
    plain = LabelEncoder(cats, text_model=text_model)
    q = enc.encode_text(["toilet", "oven"])

    def score(e: LabelEncoder, inst: int, query: int) -> float:
        patch = e.encode_semantic(np.full((16, 16), inst, np.int32))[0, 0]
        return float(patch @ q[query])

    bath, bed_floor = score(enc, 1, 0), score(enc, 2, 0)
    kitchen, bed_wall = score(enc, 3, 1), score(enc, 4, 1)
    assert bath == pytest.approx(0.633, abs=0.01) and bed_floor == pytest.approx(0.399, abs=0.01)
    assert kitchen == pytest.approx(0.470, abs=0.01) and bed_wall == pytest.approx(0.238, abs=0.01)
    # Without room context both floors are the same "floor" feature.
    assert score(plain, 1, 0) == pytest.approx(score(plain, 2, 0), abs=1e-6)


def test_build_encoder_wires_room_context_from_the_config(scene: Scene) -> None:
    cfg = SimConfig()
    cfg.render.width, cfg.render.height = 64, 48
    sim = BuiltinSimulator(cfg)
    obs = sim.set_scene(scene, position=[0.5, 0.0, 2.0], yaw=-math.pi / 2)  # in A, facing B
    assert obs.semantic is not None
    off = build_encoder(compose("paper"), sim)
    on = build_encoder(compose("paper", overrides=["agent.encoder.room_context=true"]), sim)
    assert isinstance(on, LabelEncoder) and isinstance(off, LabelEncoder)
    assert on.config.room_context and not off.config.room_context
    texts_on, texts_off = set(on.text_of_pixels(obs.semantic)), set(off.text_of_pixels(obs.semantic))
    assert {"bedroom floor", "bedroom wall", "bedroom ceiling"} <= texts_on
    assert not {"floor", "wall", "ceiling"} & texts_on
    assert {"floor", "wall", "ceiling"} <= texts_off and not any("room" in t for t in texts_off)


def test_room_context_is_for_the_label_encoder_only() -> None:
    # An agent configured by hand (compose refuses this earlier, see the test below).
    cfg = compose("paper")
    cfg.agent.encoder.name, cfg.agent.encoder.room_context = "naradio", True
    with pytest.raises(ValueError, match="label"):
        build_encoder(cfg, BuiltinSimulator(SimConfig()))


def test_generated_house_structure_has_room_types() -> None:
    """The built-in generator writes ProcTHOR ``roomType``: every floor and interior wall copy of a
    generated house gets its room's type."""
    from r2f.housegen.house import generate_house
    from r2f.scene.procthor import house_to_scene

    house = generate_house(seed=3, n_rooms=3)
    s = house_to_scene(house, "gen#3")
    types = {r["id"]: r["roomType"] for r in house["rooms"]}
    assert len(s.rooms) == 3
    for r in s.rooms:
        assert s.room_type_of(r.floor_semantic_id) == types[r.room_id] != ""
    interior = [w for w in s.walls if not w.is_exterior]
    assert interior and all(s.room_type_of(w.semantic_id) == types[w.room_id] for w in interior)
    assert all(s.room_type_of(w.semantic_id) is None for w in s.walls if w.is_exterior)


def test_room_context_with_another_encoder_is_a_config_error() -> None:
    from r2f.config import ConfigError, compose

    with pytest.raises(ConfigError, match="room_context applies to the 'label' encoder only"):
        compose("paper", overrides=["agent.encoder.name=naclip", "agent.encoder.room_context=true"])
