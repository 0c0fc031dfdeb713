"""R2F-VLN's spatial verification: the landmark map on constructed scenes.

Real components throughout: the parser, WordNet, the all-MiniLM-L6-v2 text model behind the
label encoder, :class:`LandmarkMap` and the policy's ranking and retry logic.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from r2f.language.query import understand_query
from r2f.perception.label import LabelEncoder
from r2f.policy.config import PolicyConfig
from r2f.policy.landmark_check import r2f_vln_policy
from r2f.policy.state_machine import FrontierNavigationPolicy
from r2f.policy.types import Mode
from r2f.policy.verification import LandmarkMap, LandmarkMapConfig, LandmarkVerifier, VerificationConfig
from r2f.policy.vln import VLNConfig
from r2f.types import Action, CameraIntrinsics, FeatureMap, Observation
from tests.policy.test_state_machine import FakeWorld, StraightLinePlanner


@pytest.fixture(scope="module")
def encoder() -> LabelEncoder:
    return LabelEncoder()


def _blob(centre: tuple[float, float, float], n: int = 5, spread: float = 0.3) -> np.ndarray:
    """(n*n, 3) points on a small square around ``centre`` (an object's seen surface)."""
    g = np.linspace(-spread, spread, n)
    xx, zz = np.meshgrid(g, g)
    return np.stack([centre[0] + xx.ravel(), np.full(n * n, centre[1]), centre[2] + zz.ravel()], axis=1)


def test_landmark_within_and_beyond_the_radius() -> None:
    cfg = LandmarkMapConfig(relation_radius=2.5)
    lm = LandmarkMap(cfg)
    lm.begin(1)
    assert lm.add_target_points(_blob((0.0, 0.5, 0.0))) == [0]
    assert lm.add_target_points(_blob((8.0, 0.5, 0.0))) == [1]
    verifier = LandmarkVerifier(VerificationConfig(tau_l=0.7))
    verifier.begin([np.ones((1, 4), dtype=np.float32)])
    # Seen 2.3 m from instance 0 (inside the radius), 5.7 m from instance 1.
    lm.add_landmark_points(0, np.array([[2.3, 0.8, 0.0]]), np.array([0.9]))
    assert verifier.decide_scores(lm.instance_support(0), 1).confirmed
    assert not verifier.decide_scores(lm.instance_support(1), 1).confirmed
    assert lm.instance_support(1)[0] == -np.inf
    # A second sighting 2.7 m from instance 1: just beyond the radius, still no support.
    lm.add_landmark_points(0, np.array([[8.0, 0.8, 2.7]]), np.array([0.95]))
    assert lm.instance_support(1)[0] == -np.inf
    # ... at 2.4 m it supports it; the best similarity within the radius is reported.
    lm.add_landmark_points(0, np.array([[8.0, 0.8, 2.4]]), np.array([0.8]))
    assert lm.instance_support(1)[0] == pytest.approx(0.8)
    assert lm.instance_support(0)[0] == pytest.approx(0.9)
    # A larger radius reaches the farther sighting too.
    assert lm.support(lm.instances[1].centroid[None], radius=3.0)[0] == pytest.approx(0.95)


def test_target_points_group_into_instances_and_voxels() -> None:
    lm = LandmarkMap(LandmarkMapConfig(instance_radius=0.8, voxel_size=0.2))
    lm.begin(0)
    pts = _blob((1.0, 0.5, 1.0), n=9, spread=0.4)
    lm.add_target_points(pts)
    lm.add_target_points(pts + 0.01)  # the same surface seen again: no new voxels to speak of
    assert len(lm.instances) == 1
    assert len(lm.instances[0].points) <= 2 * 25
    lm.add_target_points(_blob((4.0, 0.5, 1.0)))
    assert len(lm.instances) == 2
    assert lm.instance_at(np.array([4.1, 0.4, 1.1])) == 1
    assert lm.instance_at(np.array([9.0, 0.4, 1.0])) == 2  # nothing there yet: a new one


@pytest.mark.parametrize(
    ("instruction", "label", "passes"),
    [
        ("the bed near the plant", "house plant", True),
        ("the bed near the shelf", "shelving unit", True),
        ("the bed near the tv", "television", True),
        ("the chair close to a table top decor", "table top decor", True),
        ("the sofa next to the tv", "tv stand", False),
        ("the bed near the plant", "toaster", False),
    ],
)
def test_landmark_words_whose_label_text_differs(
    encoder: LabelEncoder, instruction: str, label: str, passes: bool
) -> None:
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query(instruction, instruction=True))
    assert len(policy.verification.landmark_embeddings) == 1
    patch = encoder.encode_text([label])[0]
    score = float((policy.verification.landmark_embeddings[0] @ patch).max())
    assert (score >= policy.verification.spatial_verifier.config.tau_l) is passes, score
    if label in ("house plant", "shelving unit"):
        # These two pass only with the spatial threshold: the sweep's tau_l alone misses them.
        assert score < policy.verification.verifier.config.tau_l


def test_rejected_candidate_is_retried_when_new_landmark_evidence_arrives(encoder: LabelEncoder) -> None:
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query("the bed near the lamp", instruction=True))
    lm = policy.verification.landmark_map
    target = np.array([3.0, 0.5, -4.0])
    k = lm.add_target_points(_blob(tuple(target)))[0]
    policy.verification.current_instance = k
    policy.reject_candidate(target)  # verified without a lamp in sight: rejected
    assert lm.instances[k].rejected and policy.mode is Mode.SELECT_GOAL
    assert any(np.allclose(q, target) for q in policy.approach.rejected)
    assert policy.verification.support.rank() == []
    assert not policy.verification.approach_supported_instance()
    # A lamp seen elsewhere does not bring it back ...
    lm.add_landmark_points(0, np.array([[12.0, 1.0, 5.0]]), np.array([1.0]))
    assert not policy.verification.approach_supported_instance()
    # ... a lamp seen 1.5 m from it does: the agent goes back, the detector may fire there again.
    lm.add_landmark_points(0, np.array([[4.5, 1.0, -4.0]]), np.array([1.0]))
    assert policy.verification.support.rank() == [k]
    assert policy.verification.approach_supported_instance()
    assert policy.mode is Mode.APPROACH and policy.verification.current_instance == k
    assert not lm.instances[k].rejected and lm.instances[k].visits == 2
    assert not any(np.linalg.norm((q - target)[[0, 2]]) < 1.0 for q in policy.approach.rejected)
    # After max_visits (2) it is never retried again.
    policy.reject_candidate(target)
    lm.add_landmark_points(0, np.array([[2.0, 1.0, -3.0]]), np.array([1.0]))
    assert policy.verification.support.rank() == []


def test_ranking_prefers_the_instance_the_map_supports(encoder: LabelEncoder) -> None:
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query("the bed near the lamp and the dresser", instruction=True))
    lm = policy.verification.landmark_map
    a = lm.add_target_points(_blob((0.0, 0.5, -3.0)))[0]
    b = lm.add_target_points(_blob((0.0, 0.5, -9.0)))[0]
    lm.add_landmark_points(0, np.array([[1.0, 1.0, -9.5]]), np.array([1.0]))
    assert policy.verification.support.rank() == [b]
    lm.add_landmark_points(0, np.array([[1.0, 1.0, -3.5]]), np.array([1.0]))
    lm.add_landmark_points(1, np.array([[-1.0, 0.6, -3.0]]), np.array([1.0]))
    assert policy.verification.support.rank() == [a, b]  # two landmarks beat one
    # The detector fires at b: the agent goes to a, which the map supports better.
    world_point = lm.instances[b].anchor()
    policy.verification.on_detection(None, None, world_point, True)  # type: ignore[arg-type]
    assert policy.mode is Mode.APPROACH and policy.verification.current_instance == a


def _frame(
    encoder: LabelEncoder, labels: list[list[str]], depth_m: float = 2.0
) -> tuple[Observation, FeatureMap]:
    """An observation looking along -Z from the origin whose feature cells are the label encoder's
    features of ``labels`` (rows x cols of label texts), every pixel at ``depth_m``."""
    rows, cols = len(labels), len(labels[0])
    H, W = 4 * rows, 4 * cols
    feats = np.stack([encoder.encode_text(row) for row in labels]).astype(np.float32)
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # OpenCV camera (x right, y down, z forward) facing -Z
    pose[1, 3] = 1.25
    obs = Observation(
        rgb=np.zeros((H, W, 3), dtype=np.uint8),
        depth=np.full((H, W), depth_m, dtype=np.float32),
        pose=pose,
        intrinsics=CameraIntrinsics.from_hfov(W, H, 79.0),
        agent_position=np.zeros(3),
        agent_yaw=0.0,
    )
    return obs, FeatureMap(feats, H, W)


def _world(encoder: LabelEncoder, fm: FeatureMap, query: str) -> SimpleNamespace:
    """The parts of a world model that the landmark map and a stop read: this frame's features,
    the target phrase's embedding, the detector's range (and reset) and no detection."""
    return SimpleNamespace(
        features=fm,
        query_embedding=encoder.encode_text([query]),
        detector=SimpleNamespace(config=SimpleNamespace(r_max=3.5), reset=lambda: None),
        detection=None,
    )


def test_landmark_patches_enter_the_map_as_world_points(encoder: LabelEncoder) -> None:
    """ "the tv next to a tv stand": the stand's patch and the television itself (which scores
    "tv stand" above the spatial threshold) are both landmark evidence, at their world points."""
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query("the tv next to a tv stand", instruction=True))
    obs, fm = _frame(encoder, [["television", "tv stand"], ["wall", "floor"]])
    tv_as_stand = float((policy.verification.landmark_embeddings[0] @ fm.features[0, 0]).max())
    assert tv_as_stand >= policy.verification.spatial_verifier.config.tau_l
    policy.verification.update_landmark_map(obs, _world(encoder, fm, "tv"))  # type: ignore[arg-type]
    evidence = policy.verification.landmark_map.landmarks[0]
    assert len(evidence) == 2
    # The stand's patch (top right): right of the camera axis, 2 m ahead.
    best = evidence.points[np.argmax(evidence.scores)]
    assert best[0] > 0 and best[2] == pytest.approx(-2.0, abs=0.01)
    assert evidence.scores.max() == pytest.approx(1.0, abs=1e-5)


def test_equally_supported_instances_rank_by_summed_similarity(encoder: LabelEncoder) -> None:
    """ "the chair next to the laptop": every chair of a dining set is within the radius of the
    laptop on the table; the one beside the exact sighting ranks first."""
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query("the chair next to the laptop", instruction=True))
    lm = policy.verification.landmark_map
    far_chair = lm.add_target_points(_blob((0.0, 0.5, -3.0), spread=0.2))[0]
    near_chair = lm.add_target_points(_blob((1.3, 0.5, -3.0), spread=0.2))[0]
    other_room = lm.add_target_points(_blob((1.0, 0.5, -9.0), spread=0.2))[0]
    assert len({far_chair, near_chair, other_room}) == 3
    # Two laptop sightings: a weaker one nearer the far chair, the exact one beside the near chair.
    lm.add_landmark_points(0, np.array([[-1.1, 0.8, -3.0]]), np.array([0.95]))
    lm.add_landmark_points(0, np.array([[1.8, 0.8, -3.0]]), np.array([1.0]))
    lm.add_landmark_points(0, np.array([[1.0, 0.8, -8.8]]), np.array([0.99]))  # 0.2 m from its chair
    support = policy.verification.support
    assert all(support.supported(k).confirmed for k in (far_chair, near_chair, other_room))
    assert support.rank() == [near_chair, far_chair, other_room]


def _vln_world(
    encoder: LabelEncoder, fm: FeatureMap, query: str, regions: dict[int, np.ndarray]
) -> FakeWorld:
    """The state machine's fake world (frontier regions, no detection) with this frame's features,
    the target phrase's embedding and the detector's range: enough for verification and for
    exploration to go on (or to end: no region left)."""
    world = FakeWorld(regions)
    world.features = fm  # type: ignore[assignment]
    world.query_embedding = encoder.encode_text([query])
    world.detector = SimpleNamespace(config=SimpleNamespace(r_max=3.5), reset=lambda: None)  # type: ignore[attr-defined]
    return world


def _verify_until_done(policy: FrontierNavigationPolicy, obs: Observation, world: FakeWorld) -> list[Action]:
    """Step the policy while it verifies (the sweep and the look-around); the actions it took,
    the last one being the first action after verification."""
    actions = []
    while True:
        a = policy.act(obs, world)  # type: ignore[arg-type]
        actions.append(a)
        if policy.mode is not Mode.VERIFY:
            return actions


@pytest.mark.parametrize("strong", [False, True])
def test_weak_support_is_set_aside_until_nothing_is_left_to_explore(
    encoder: LabelEncoder, strong: bool
) -> None:
    """ "the bed near the lamp": a patch that scores the lamp between the spatial threshold and
    tau_l (a look-alike) next to a bed. Without ``strong_landmark_to_stop`` the map confirms the
    bed at once; with it, the agent sweeps and looks around, sets the bed aside as tentative,
    explores on, and settles for it only when no frontier is left."""
    vln = VLNConfig(strong_landmark_to_stop=strong, inspect_weak_landmarks=False)
    cfg = PolicyConfig(initial_spin=False, no_goal_turns=0)
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, cfg, vln_config=vln)
    policy.reset(understand_query("the bed near the lamp", instruction=True))
    weak_tau, full_tau = (
        policy.verification.spatial_verifier.config.tau_l,
        policy.verification.verifier.config.tau_l,
    )
    weak = 0.5 * (weak_tau + full_tau)
    lm = policy.verification.landmark_map
    k = lm.add_target_points(_blob((0.0, 0.5, -2.0)))[0]
    lm.add_landmark_points(0, np.array([[1.2, 1.0, -2.0]]), np.array([weak]))
    assert policy.verification.support.supported(k).confirmed  # the spatial threshold admits it
    obs, fm = _frame(encoder, [["bed", "wall"], ["wall", "floor"]])
    world = _vln_world(encoder, fm, "bed", {0: np.array([0.0, 0.0, 8.0])})  # one frontier behind
    policy.verification.current_instance = k
    policy.begin_approach(lm.instances[k].anchor(), True)
    action = policy.verification.at_target(obs, world, "target reached")  # type: ignore[arg-type]
    if not strong:
        assert action is Action.STOP and policy.trace.stop_reason.endswith("landmarks verified")
        return
    assert action is not Action.STOP and policy.mode is Mode.VERIFY
    assert policy.verification.support.rank() == []  # weak support ranks no instance for an approach
    actions = [action, *_verify_until_done(policy, obs, world)]
    turns = len(policy.verification.verifier.sweep_plan()) + vln.look_around_turns
    assert len(actions) == turns + 1 and Action.STOP not in actions
    assert policy.mode is Mode.TRACK_GOAL  # exploring the frontier
    inst = lm.instances[k]
    assert inst.tentative and inst.rejected and not policy.verification.support.accept_weak
    assert "tentative" in policy.verification.verifications[-1].reason
    # A strong sighting elsewhere does not bring it back; nothing left to explore does.
    lm.add_landmark_points(0, np.array([[9.0, 1.0, 9.0]]), np.array([1.0]))
    assert policy.verification.support.rank() == []
    world.regions = {}
    policy.mode = Mode.SELECT_GOAL
    policy.act(obs, world)  # type: ignore[arg-type]
    assert (
        policy.mode is Mode.APPROACH
        and policy.verification.current_instance == k
        and policy.verification.support.accept_weak
    )
    action = policy.verification.at_target(obs, world, "target reached")  # type: ignore[arg-type]
    assert action is Action.STOP and policy.trace.stop_reason.endswith("landmarks verified")


def test_strong_support_stops_with_the_rule_on(encoder: LabelEncoder) -> None:
    """The exact landmark (similarity 1 >= tau_l), or two weakly supported landmarks, stop at once."""
    policy = r2f_vln_policy(
        StraightLinePlanner(),
        encoder,
        PolicyConfig(initial_spin=False),
        vln_config=VLNConfig(strong_landmark_to_stop=True),
    )
    policy.reset(understand_query("the bed near the lamp and the dresser", instruction=True))
    weak = 0.5 * (
        policy.verification.spatial_verifier.config.tau_l + policy.verification.verifier.config.tau_l
    )
    lm = policy.verification.landmark_map
    a = lm.add_target_points(_blob((0.0, 0.5, -2.0)))[0]
    b = lm.add_target_points(_blob((0.0, 0.5, -9.0)))[0]
    c = lm.add_target_points(_blob((9.0, 0.5, -9.0)))[0]
    lm.add_landmark_points(0, np.array([[1.0, 1.0, -2.0]]), np.array([1.0]))  # the lamp at a
    lm.add_landmark_points(0, np.array([[1.0, 1.0, -9.0]]), np.array([weak]))  # look-alikes at b
    lm.add_landmark_points(1, np.array([[-1.0, 1.0, -9.0]]), np.array([weak]))
    lm.add_landmark_points(0, np.array([[9.0, 1.0, -8.0]]), np.array([weak]))  # one at c
    assert all(policy.verification.support.supported(k).confirmed for k in (a, b, c))
    assert sorted(policy.verification.support.rank()) == [a, b]  # c's single weak landmark is not enough
    obs, fm = _frame(encoder, [["bed", "wall"], ["wall", "floor"]])
    world = _vln_world(encoder, fm, "bed", {})
    policy.verification.current_instance = a
    policy.begin_approach(lm.instances[a].anchor(), True)
    assert policy.verification.at_target(obs, world, "target reached") is Action.STOP  # type: ignore[arg-type]


@pytest.mark.parametrize("spacing", [0.0, 1.5])
def test_no_second_look_around_next_to_an_earlier_one(encoder: LabelEncoder, spacing: float) -> None:
    """A dining set: two chairs 1 m apart, no lamp around. After the look-around at the first,
    with ``revisit_spacing`` the detector firing on the second does not send the agent there
    (its surroundings were just looked at), and at an instance next to the look-around spot the
    sweep alone decides; a lamp seen next to the second chair later brings it back."""
    vln = VLNConfig(revisit_spacing=spacing)
    policy = r2f_vln_policy(
        StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False, no_goal_turns=0), vln_config=vln
    )
    policy.reset(understand_query("the chair near the lamp", instruction=True))
    lm = policy.verification.landmark_map
    first = lm.add_target_points(_blob((0.0, 0.5, -1.0), spread=0.1))[0]
    (second,) = lm.add_target_points(_blob((1.0, 0.5, -1.0), spread=0.1))
    (far,) = lm.add_target_points(_blob((0.0, 0.5, -8.0), spread=0.1))
    assert len(lm.instances) == 3
    obs, fm = _frame(encoder, [["chair", "wall"], ["wall", "floor"]])  # the agent at the origin
    world = _vln_world(encoder, fm, "chair", {0: np.array([0.0, 0.0, 8.0])})
    policy.verification.current_instance = first
    policy.begin_approach(lm.instances[first].anchor(), True)
    actions = [
        policy.verification.at_target(obs, world, "target reached"),
        *_verify_until_done(policy, obs, world),
    ]  # type: ignore[arg-type]
    sweep = len(policy.verification.verifier.sweep_plan())
    assert len(actions) == sweep + vln.look_around_turns + 1  # the first look-around is always done
    assert lm.instances[first].rejected
    # A beyond-range detection sent the agent off; its target, once measured, is the second chair.
    policy.verification.current_instance = None
    policy.begin_approach(lm.instances[second].anchor(), True)
    policy.act(obs, world)  # type: ignore[arg-type]
    assert (policy.mode is Mode.APPROACH) is (spacing == 0.0)
    assert lm.instances[second].rejected is (spacing > 0.0)
    lm.instances[second].rejected = False
    policy.approach.rejected.clear()
    policy.mode = Mode.TRACK_GOAL
    policy.verification.on_detection(obs, world, lm.instances[second].anchor(), True)  # type: ignore[arg-type]
    if spacing == 0.0:
        assert policy.mode is Mode.APPROACH and policy.verification.current_instance == second
        return
    assert policy.mode is not Mode.APPROACH and lm.instances[second].rejected
    policy.verification.on_detection(obs, world, lm.instances[far].anchor(), True)  # type: ignore[arg-type]
    assert policy.mode is Mode.APPROACH and policy.verification.current_instance == far  # far from the spot
    # Back next to the spot (an instance the map does not support): the sweep alone decides.
    policy.verification.current_instance = second
    lm.instances[second].rejected = False
    policy.begin_approach(lm.instances[second].anchor(), True)
    policy.verification.looked_around = False
    actions = [
        policy.verification.at_target(obs, world, "target reached"),
        *_verify_until_done(policy, obs, world),
    ]  # type: ignore[arg-type]
    assert len(actions) == sweep + 1
    # A lamp seen 1 m from the second chair: the map now supports it, it ranks for an approach.
    lm.add_landmark_points(0, np.array([[2.0, 1.0, -1.0]]), np.array([1.0]))
    assert second in policy.verification.support.rank()


@pytest.mark.parametrize("by_voxels", [False, True])
def test_equally_supported_instances_rank_by_target_voxels(encoder: LabelEncoder, by_voxels: bool) -> None:
    """A real bed and a 2-voxel "bed" seen later, both next to the plant: with
    ``prefer_more_target_voxels`` the real one goes first; without it the later one does."""
    vln = VLNConfig(prefer_more_target_voxels=by_voxels)
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False), vln_config=vln)
    policy.reset(understand_query("the bed near the plant", instruction=True))
    lm = policy.verification.landmark_map
    (bed,) = lm.add_target_points(_blob((0.0, 0.5, -3.0), n=6, spread=0.25))
    (speck,) = lm.add_target_points(np.array([[2.5, 0.5, -3.0], [2.6, 0.5, -3.0]]))
    lm.add_landmark_points(0, np.array([[1.2, 0.8, -3.0]]), np.array([1.0]))
    assert len(lm.instances[bed].points) > 4 and len(lm.instances[speck].points) == 2
    assert policy.verification.support.rank() == ([bed, speck] if by_voxels else [speck, bed])


@pytest.mark.parametrize("seen_close", [True, False])
def test_weak_landmark_is_looked_at_from_closer(encoder: LabelEncoder, seen_close: bool) -> None:
    """``inspect_weak_landmarks``: after the look-around at a weakly supported bed the agent walks
    to the weak lamp sighting; seen there as a lamp (a patch of its own), it goes back to the bed
    and stops; still weak when it arrives, the bed is set aside as tentative (the landmark's place
    is not rejected: the detector may still fire on the bed)."""
    vln = VLNConfig(strong_landmark_to_stop=True, inspect_weak_landmarks=True)
    cfg = PolicyConfig(initial_spin=False, no_goal_turns=0)
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, cfg, vln_config=vln)
    policy.reset(understand_query("the bed near the lamp", instruction=True))
    weak = 0.5 * (
        policy.verification.spatial_verifier.config.tau_l + policy.verification.verifier.config.tau_l
    )
    lm = policy.verification.landmark_map
    (k,) = lm.add_target_points(_blob((0.0, 0.5, -2.0), spread=0.2))
    lamp = np.array([2.0, 1.0, -2.0])
    lm.add_landmark_points(0, lamp[None], np.array([weak]))
    obs, fm = _frame(encoder, [["bed", "wall"], ["wall", "floor"]])
    world = _vln_world(encoder, fm, "bed", {0: np.array([0.0, 0.0, 8.0])})
    policy.verification.current_instance = k
    policy.begin_approach(lm.instances[k].anchor(), True)
    policy.verification.at_target(obs, world, "target reached")  # type: ignore[arg-type]
    _verify_until_done(policy, obs, world)
    assert (
        policy.mode is Mode.APPROACH
        and policy.verification.inspecting
        and policy.verification.current_instance == k
    )
    assert policy.target_point is not None and np.allclose(policy.target_point, lamp)
    assert lm.instances[k].inspected and not lm.instances[k].tentative
    if seen_close:
        lm.add_landmark_points(0, lamp[None], np.array([1.0]))  # the lamp, from close by
        policy.act(obs, world)  # type: ignore[arg-type]
        assert (
            not policy.verification.inspecting
            and policy.mode is Mode.APPROACH
            and policy.verification.current_instance == k
        )
        assert policy.target_point is not None
        assert np.linalg.norm((policy.target_point - lm.instances[k].centroid)[[0, 2]]) < 0.5
        action = policy.verification.at_target(obs, world, "target reached")  # type: ignore[arg-type]
        assert action is Action.STOP and policy.trace.stop_reason.endswith("landmarks verified")
        return
    policy.verification.at_target(obs, world, "target reached")  # type: ignore[arg-type]  # at the lamp's place
    assert not policy.verification.inspecting and policy.mode is Mode.TRACK_GOAL
    assert lm.instances[k].tentative and lm.instances[k].rejected
    assert not any(np.linalg.norm((q - lamp)[[0, 2]]) < 1.0 for q in policy.approach.rejected)
    assert not policy.verification.begin_inspection(
        policy.verification.support.supported(k)
    )  # once per instance
