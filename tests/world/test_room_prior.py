"""Room-type priors: the table, the region prior, the build script, the label encoder's channel."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from r2f.language.query import TargetQuery
from r2f.perception.label import LabelEncoder, LabelEncoderConfig
from r2f.perception.text import MiniLMTextModel
from r2f.policy.config import PolicyConfig
from r2f.policy.r2f_policy import r2f_policy
from r2f.scene.procthor import load_scene
from r2f.world.room_prior import RoomPriorConfig, RoomPriors, default_room_priors
from tests.policy.test_state_machine import StraightLinePlanner
from tests.sim.houses import obj, two_rooms

ROOMS = {"Bathroom": 10, "Bedroom": 20, "Kitchen": 5}


def _priors() -> RoomPriors:
    table = {"toilet": {"Bathroom": 0.99}, "chair": {"Bedroom": 0.4, "Kitchen": 0.6}}
    return RoomPriors(ROOMS, table, "test")


def test_region_prior_equals_the_per_region_reference() -> None:
    rng = np.random.default_rng(4)
    weights = rng.choice([0.0, 3.0, 25.0, 80.0], size=(30, 3))
    probs = np.array([0.99, 0.4, 0.6])
    got = RoomPriors.region_prior(weights, probs, min_rays=20.0)
    for m in range(30):  # the best probability among the room types seen with >= 20 rays
        seen = [probs[r] for r in range(3) if weights[m, r] >= 20.0]
        assert got[m] == (max(seen) if seen else 0.0)
    assert RoomPriors.region_prior(np.zeros((0, 3)), probs, 20.0).shape == (0,)
    # min_rays 0 still needs a ray: a room type no ray landed in was not seen.
    assert RoomPriors.region_prior(np.array([[0.0, 1.0, 0.0]]), probs, 0.0).tolist() == [0.4]


def test_vector_follows_the_query_forms_and_the_room_order() -> None:
    p = _priors()
    # Exact: the vector copies the table's stored values.
    np.testing.assert_array_equal(p.vector(["Toilet"], ("Kitchen", "Bathroom")), [0.0, 0.99])
    # The first form the table knows wins; unknown everywhere -> None.
    np.testing.assert_array_equal(p.vector(["stool", "chair"], ("Bedroom", "Kitchen")), [0.4, 0.6])
    assert p.vector(["zebra"], ("Bedroom",)) is None
    again = RoomPriors.from_json(json.loads(json.dumps(p.to_json())))
    assert again.rooms == ROOMS and again.get("chair") == p.get("chair") and again.source == "test"


def test_base_rate_and_the_lift_threshold() -> None:
    p = _priors()  # rooms: 10 bathrooms, 20 bedrooms, 5 kitchens
    assert p.base_rate(["toilet"]) == pytest.approx(0.99 * 10 / 35)
    assert p.base_rate(["chair"]) == pytest.approx((0.4 * 20 + 0.6 * 5) / 35)
    assert p.base_rate(["zebra"]) is None
    policy = r2f_policy(
        StraightLinePlanner(), PolicyConfig(room_prior=RoomPriorConfig(enabled=True, min_lift=2.0))
    )
    policy.goals.room_priors = p
    policy.reset(TargetQuery("chair", ("chair",)))  # 2 x 0.314: above any chair room's 0.6
    assert policy.goals.room_prior_threshold() == pytest.approx(2.0 * 11 / 35)
    policy.reset(TargetQuery("toilet", ("toilet",)))  # 2 x 0.283 < 0.99: the bathroom qualifies
    assert policy.goals.room_prior_threshold() == pytest.approx(2.0 * 0.99 * 10 / 35)
    policy.reset(TargetQuery("zebra", ("zebra",)))
    assert policy.goals.room_prior_threshold() == 0.5  # min_probability alone


def test_bad_tables_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no room count"):
        RoomPriors(ROOMS, {"bed": {"Garage": 0.5}})
    with pytest.raises(ValueError, match="not a probability"):
        RoomPriors(ROOMS, {"bed": {"Bedroom": 1.5}})
    with pytest.raises(ValueError, match="'rooms' and 'categories'"):
        RoomPriors.from_json({"categories": {}}, "t.json")
    with pytest.raises(ValueError, match=r"t\.json"):
        RoomPriors.from_json({"rooms": ROOMS, "categories": {"bed": 3}}, "t.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="cannot read room prior table"):
        RoomPriors.load(bad)
    # The configuration refuses a bad table before any episode, and out-of-range thresholds.
    with pytest.raises(ValueError, match="cannot read room prior table"):
        RoomPriorConfig(enabled=True, table=str(bad))
    bad_values = (
        {"min_probability": 1.5},
        {"min_probability": float("nan")},
        {"min_rays": -1.0},
        {"min_lift": -1.0},
    )
    for kwargs in bad_values:
        with pytest.raises(ValueError, match="RoomPriorConfig"):
            RoomPriorConfig(**kwargs)  # type: ignore[arg-type]


def test_shipped_table_holds_the_rooms_objectnav_targets_live_in() -> None:
    p = default_room_priors()
    assert "tuning" in p.source or "0:70,100:120" in p.source
    assert set(p.rooms) == {"Bathroom", "Bedroom", "Kitchen", "LivingRoom"}
    assert p.get("toilet")["Bathroom"] > 0.9 and p.get("bed")["Bedroom"] > 0.9  # type: ignore[index]
    assert p.get("sofa")["LivingRoom"] > 0.9 and p.get("tv")["LivingRoom"] > 0.9  # type: ignore[index]


def test_build_script_counts_the_share_of_rooms_holding_each_category(tmp_path: Path) -> None:
    build = runpy.run_path(str(Path(__file__).resolve().parents[2] / "scripts" / "build_room_priors.py"))
    with_bed = two_rooms()
    with_bed["objects"] = [obj("bed", "Bed_16", 2.0, 0.3, 1.0)]
    scenes = [load_scene(with_bed), load_scene(two_rooms())]  # two bedrooms, two kitchens
    p = build["room_priors"](scenes, 1, "constructed")
    assert p.rooms == {"Bedroom": 2, "Kitchen": 2}
    assert p.get("bed") == {"Bedroom": 0.5}
    assert build["room_priors"](scenes, 3).rooms == {}  # fewer rooms than --min-rooms: dropped


def test_policy_reads_the_probabilities_of_its_query() -> None:
    cfg = PolicyConfig(room_prior=RoomPriorConfig(enabled=True))
    policy = r2f_policy(StraightLinePlanner(), cfg)
    policy.reset(TargetQuery("toilet", ("toilet",)))
    probs = policy.goals.room_probabilities(("Bathroom", "Bedroom"))
    assert probs is not None and probs[0] > 0.9 and probs[1] < 0.1
    assert policy.goals.room_probabilities(()) is None  # no room channel yet
    policy.reset(TargetQuery("a zebra", ("zebra",)))
    assert policy.goals.room_probabilities(("Bathroom",)) is None
    off = r2f_policy(StraightLinePlanner(), PolicyConfig())
    off.reset(TargetQuery("toilet", ("toilet",)))
    assert off.goals.room_priors is None and off.goals.room_probabilities(("Bathroom",)) is None


# ----------------------------------------------------------------------------- label encoder channel


def test_label_room_channel_is_the_patch_majority_of_sampled_structure_pixels() -> None:
    scene = load_scene(two_rooms())
    bedroom_floor = next(r.floor_semantic_id for r in scene.rooms if r.room_type == "Bedroom")
    kitchen_walls = [w.semantic_id for w in scene.walls if w.room_id == "room|B" and not w.is_exterior]
    cfg = LabelEncoderConfig(room_channel=True, room_sample_stride=4)
    enc = LabelEncoder(scene.category_of, cfg, MiniLMTextModel.shared(), room_of=scene.room_type_of)
    rng = np.random.default_rng(0)
    ids = np.array([-1, bedroom_floor, kitchen_walls[0], 10**6])  # nothing, bedroom, kitchen, unknown
    sem = ids[rng.integers(0, 4, size=(48, 64))]
    got = enc.room_cells(sem)
    assert got.shape == (3, 4) and got.dtype == np.int16
    room_of_id = {-1: -1, bedroom_floor: 1, kitchen_walls[0]: 2, 10**6: -1}  # cfg.room_types order
    for r in range(3):  # reference: per patch, count the sampled pixels (rows/cols 2, 6, 10, 14)
        for c in range(4):
            counts = np.zeros(4, dtype=int)
            for v in range(r * 16 + 2, r * 16 + 16, 4):
                for u in range(c * 16 + 2, c * 16 + 16, 4):
                    k = room_of_id[int(sem[v, u])]
                    if k >= 0:
                        counts[k] += 1
            assert got[r, c] == (int(np.argmax(counts)) if counts.any() else -1)
    # The channel travels with the features, which it leaves unchanged.
    from r2f.types import CameraIntrinsics, Observation

    depth = np.ones((48, 64), np.float32)
    obs = Observation(
        np.zeros((48, 64, 3), np.uint8), depth, np.eye(4), CameraIntrinsics.from_hfov(64, 48, 90.0),
        np.zeros(3), 0.0, semantic=sem,
    )  # fmt: skip
    fm = enc.encode_image(obs)
    plain = LabelEncoder(scene.category_of, text_model=MiniLMTextModel.shared()).encode_image(obs)
    np.testing.assert_array_equal(fm.room_ids, got)
    assert fm.room_types == cfg.room_types and plain.room_ids is None
    np.testing.assert_array_equal(fm.features, plain.features)  # exact: the channel is added beside them


# ----------------------------------------------------------------------------- zero-shot channel


def test_zero_shot_classifier_takes_the_best_prompt_by_a_margin() -> None:
    from r2f.perception.room_classifier import RoomClassifierConfig, ZeroShotRoomClassifier

    rng = np.random.default_rng(1)
    table = rng.normal(size=(3, 16)).astype(np.float32)
    table /= np.linalg.norm(table, axis=1, keepdims=True)
    asked: list[list[str]] = []

    def encode_text(texts: list[str]) -> np.ndarray:
        asked.append(texts)
        return table[: len(texts)]

    cfg = RoomClassifierConfig(room_types=("Bathroom", "Bedroom", "LivingRoom"), margin=0.05)
    clf = ZeroShotRoomClassifier(encode_text, cfg)
    assert asked == [["a photo of a bathroom", "a photo of a bedroom", "a photo of a living room"]]
    feats = rng.normal(size=(5, 7, 16)).astype(np.float32)
    feats /= np.linalg.norm(feats, axis=2, keepdims=True)
    got = clf.classify(feats)
    for r in range(5):  # reference: best prompt when it leads the runner-up by more than the margin
        for c in range(7):
            sims = sorted(((float(feats[r, c] @ table[k]), k) for k in range(3)), reverse=True)
            assert got[r, c] == (sims[0][1] if sims[0][0] - sims[1][0] > 0.05 else -1)
    assert (got == -1).any() and (got >= 0).any()
    with pytest.raises(ValueError, match="D = 8"):
        clf.classify(np.zeros((2, 2, 8), np.float32))
    with pytest.raises(ValueError, match="prompt"):
        RoomClassifierConfig(prompt="a photo")


def test_zero_shot_rooms_of_room_context_label_features_in_minilm_space() -> None:
    """Real text model: patches embedded as "bathroom floor" / "kitchen wall" (room context) are
    told apart by the prompts "a photo of a bathroom" / "... kitchen", the way dense VLM features
    of a room's structure carry the room."""
    from r2f.perception.room_classifier import ZeroShotRoomClassifier

    model = MiniLMTextModel.shared()
    clf = ZeroShotRoomClassifier(model.embed_cached)
    texts = ["bathroom floor", "kitchen wall", "bedroom floor", "living room wall"]
    feats = model.embed_cached(texts).reshape(1, 4, -1)
    rooms = [clf.room_types[i] for i in clf.classify(feats)[0]]
    assert rooms == ["Bathroom", "Kitchen", "Bedroom", "LivingRoom"]


def test_world_model_adds_a_zero_shot_channel_only_where_the_encoder_has_none() -> None:
    from r2f.geometry import camera_pose
    from r2f.types import CameraIntrinsics, Observation
    from r2f.world.model import WorldConfig, WorldModel

    scene = load_scene(two_rooms())
    bedroom_floor = next(r.floor_semantic_id for r in scene.rooms if r.room_type == "Bedroom")
    kitchen_floor = next(r.floor_semantic_id for r in scene.rooms if r.room_type == "Kitchen")
    sem = np.full((48, 64), bedroom_floor, dtype=np.int32)
    sem[:, 32:] = kitchen_floor
    depth = np.full((48, 64), 2.0, np.float32)
    pose = camera_pose(np.array([2.0, 0.0, 2.0]), 0.0, 1.25)
    obs = Observation(
        np.zeros((48, 64, 3), np.uint8), depth, pose, CameraIntrinsics.from_hfov(64, 48, 90.0),
        np.array([2.0, 0.0, 2.0]), 0.0, semantic=sem,
    )  # fmt: skip
    model = MiniLMTextModel.shared()
    context = LabelEncoder(
        scene.category_of, LabelEncoderConfig(room_context=True), model, room_of=scene.room_type_of
    )
    world = WorldModel(WorldConfig(), context, room_channel=True)
    world.reset("bed", obs)
    world.update(obs)
    assert world.features is not None and world.features.room_ids is not None
    names = [world.features.room_types[i] for i in world.features.room_ids[1]]
    assert names == ["Bedroom"] * 2 + ["Kitchen"] * 2  # "bedroom floor" / "kitchen floor" patches
    # Without the request the features carry no channel; a native channel is kept as it is.
    plain = WorldModel(WorldConfig(), context)
    plain.reset("bed", obs)
    plain.update(obs)
    assert plain.features is not None and plain.features.room_ids is None
    native = LabelEncoder(
        scene.category_of, LabelEncoderConfig(room_channel=True), model, room_of=scene.room_type_of
    )
    own = WorldModel(WorldConfig(), native, room_channel=True)
    own.reset("bed", obs)
    own.update(obs)
    assert own.features is not None and own._room_classifier is None
    np.testing.assert_array_equal(own.features.room_ids, native.room_cells(sem))


def test_build_script_refuses_a_missing_houses_file_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    main = runpy.run_path(str(Path(__file__).resolve().parents[2] / "scripts" / "build_room_priors.py"))[
        "main"
    ]
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "missing.jsonl.gz"), "--out", str(tmp_path / "rp.json")])
    assert e.value.code == 2 and "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("query", ["toilet", "bed"])
def test_room_prior_takes_the_far_likely_region_over_near_unknown_and_unlikely_ones(query: str) -> None:
    from tests.policy.test_state_machine import FakeRayFrontiers, FakeWorld, Kinematics

    class RoomRays(FakeRayFrontiers):
        room_types = ("Bathroom", "Bedroom", "Kitchen", "LivingRoom")

        def region_room_weights(self) -> np.ndarray:  # regions 0, 1, 2 (sorted ids)
            # 0: 3 m, saw no room (5 rays < min_rays); 1: 6 m, saw a kitchen (no toilet, no bed:
            # never chosen); 2: 9 m, saw a bathroom and a bedroom
            return np.array([[0, 0, 5, 0], [0, 0, 50, 0], [40, 60, 0, 0]], dtype=float)

    world = FakeWorld({0: np.array([3.0, 0, 0]), 1: np.array([0.0, 0, 6.0]), 2: np.array([-9.0, 0, 0])})
    world.ray_frontiers = RoomRays()
    cfg = PolicyConfig(initial_spin=False, room_prior=RoomPriorConfig(enabled=True))
    policy = r2f_policy(StraightLinePlanner(), cfg)
    policy.reset(TargetQuery(query, (query,)))
    policy.act(Kinematics().obs(), world)
    goal = policy.trace.goals[0]
    assert goal.reason == "room-prior" and goal.region_id == 2  # the region that saw a bathroom and a bedroom


@pytest.mark.parametrize("vln_room_prior", [False, True])
def test_r2f_vln_uses_the_tier_only_when_asked(vln_room_prior: bool) -> None:
    from r2f.policy.landmark_check import r2f_vln_policy
    from r2f.policy.vln import VLNConfig

    encoder = LabelEncoder(category_of={0: "Bed"}, text_model=MiniLMTextModel.shared())
    cfg = PolicyConfig(room_prior=RoomPriorConfig(enabled=True))
    policy = r2f_vln_policy(
        StraightLinePlanner(), encoder, cfg, vln_config=VLNConfig(room_prior=vln_room_prior)
    )
    policy.reset(TargetQuery("toilet", ("toilet",)))
    assert (policy.goals.room_probabilities(("Bathroom",)) is not None) is vln_room_prior


def test_the_tier_runs_with_map_planning_only_when_asked() -> None:
    from r2f.config import compose

    assert compose("ours").agent.room_prior_in_use
    assert not compose("ours", overrides=["agent.planning=map"]).agent.room_prior_in_use
    both = ["agent.planning=map", "agent.state_machine.room_prior.with_map_planning=true"]
    assert compose("ours", overrides=both).agent.room_prior_in_use
    assert not compose("paper").agent.room_prior_in_use
    # Only policies that run the tier get it (and the room channel): not the baselines, not R2F-VLN
    # unless asked.
    for policy in ("nearest-frontier", "value-map", "random", "r2f-vln"):
        assert not compose("ours", overrides=[f"agent.policy={policy}"]).agent.room_prior_in_use, policy
    assert compose(
        "ours", overrides=["agent.policy=r2f-vln", "agent.vln.room_prior=true"]
    ).agent.room_prior_in_use
