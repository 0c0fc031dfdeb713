"""R2F-VLN's spatial verification (issue 12): the landmark map on constructed scenes.

Real components throughout: the parser, WordNet, the all-MiniLM-L6-v2 text model behind the
label encoder, :class:`LandmarkMap` and the policy's ranking and retry logic.
"""

from __future__ import annotations

import numpy as np
import pytest

from r2f.language.query import understand_query
from r2f.perception.label import LabelEncoder
from r2f.policy.base import Mode
from r2f.policy.config import PolicyConfig
from r2f.policy.verification import LandmarkMap, LandmarkMapConfig, LandmarkVerifier, VerificationConfig
from r2f.policy.vln import R2FVLNPolicy
from tests.policy.test_state_machine import StraightLinePlanner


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
    policy = R2FVLNPolicy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query(instruction, instruction=True))
    assert len(policy.landmark_embeddings) == 1
    patch = encoder.encode_text([label])[0]
    score = float((policy.landmark_embeddings[0] @ patch).max())
    assert (score >= policy.spatial_verifier.config.tau_l) is passes, score
    if label in ("house plant", "shelving unit"):
        # These two pass only with the spatial threshold: the sweep's tau_l alone misses them.
        assert score < policy.verifier.config.tau_l


def test_rejected_candidate_is_retried_when_new_landmark_evidence_arrives(encoder: LabelEncoder) -> None:
    policy = R2FVLNPolicy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query("the bed near the lamp", instruction=True))
    lm = policy.landmark_map
    target = np.array([3.0, 0.5, -4.0])
    k = lm.add_target_points(_blob(tuple(target)))[0]
    policy.current_instance = k
    policy.reject_candidate(target)  # verified without a lamp in sight: rejected
    assert lm.instances[k].rejected and policy.mode is Mode.SELECT_GOAL
    assert any(np.allclose(q, target) for q in policy.rejected)
    assert policy._rank_instances() == []
    assert not policy._approach_supported_instance()
    # A lamp seen elsewhere does not bring it back ...
    lm.add_landmark_points(0, np.array([[12.0, 1.0, 5.0]]), np.array([1.0]))
    assert not policy._approach_supported_instance()
    # ... a lamp seen 1.5 m from it does: the agent goes back, the detector may fire there again.
    lm.add_landmark_points(0, np.array([[4.5, 1.0, -4.0]]), np.array([1.0]))
    assert policy._rank_instances() == [k]
    assert policy._approach_supported_instance()
    assert policy.mode is Mode.APPROACH and policy.current_instance == k
    assert not lm.instances[k].rejected and lm.instances[k].visits == 2
    assert not any(np.linalg.norm((q - target)[[0, 2]]) < 1.0 for q in policy.rejected)
    # After max_visits (2) it is never retried again.
    policy.reject_candidate(target)
    lm.add_landmark_points(0, np.array([[2.0, 1.0, -3.0]]), np.array([1.0]))
    assert policy._rank_instances() == []


def test_ranking_prefers_the_instance_the_map_supports(encoder: LabelEncoder) -> None:
    policy = R2FVLNPolicy(StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False))
    policy.reset(understand_query("the bed near the lamp and the dresser", instruction=True))
    lm = policy.landmark_map
    a = lm.add_target_points(_blob((0.0, 0.5, -3.0)))[0]
    b = lm.add_target_points(_blob((0.0, 0.5, -9.0)))[0]
    lm.add_landmark_points(0, np.array([[1.0, 1.0, -9.5]]), np.array([1.0]))
    assert policy._rank_instances() == [b]
    lm.add_landmark_points(0, np.array([[1.0, 1.0, -3.5]]), np.array([1.0]))
    lm.add_landmark_points(1, np.array([[-1.0, 0.6, -3.0]]), np.array([1.0]))
    assert policy._rank_instances() == [a, b]  # two landmarks beat one
    # The detector fires at b: the agent goes to a, which the map supports better.
    world_point = lm.instances[b].anchor()
    policy.on_candidate(None, None, world_point, True)  # type: ignore[arg-type]
    assert policy.mode is Mode.APPROACH and policy.current_instance == a
