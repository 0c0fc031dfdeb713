"""TargetEstimate keeping the instance it approaches (TargetConfig.keep_instance)."""

from __future__ import annotations

import numpy as np
import pytest

from r2f.geometry import camera_pose
from r2f.types import CameraIntrinsics, FeatureMap, Observation
from r2f.world.detector import Detection, DetectorConfig, GoalDetector
from r2f.world.target import TargetConfig, TargetEstimate, connected_blob, connected_mask

TAU = 0.723  # the label encoder's tau_g
CAM = np.array([0.0, 1.25, 0.0])


def _chair(x: float, z: float) -> np.ndarray:
    """(9, 3) target points on a 0.4 m chair seat centred at (x, z)."""
    g = np.linspace(-0.2, 0.2, 3)
    xx, zz = np.meshgrid(g + x, g + z)
    return np.stack([xx.ravel(), np.full(xx.size, 0.45), zz.ravel()], axis=1)


def _det(points: np.ndarray, scores: np.ndarray, argmax: int) -> Detection:
    p = points[argmax]
    return Detection(
        score=float(scores.max()), consecutive=3, fired=True, goal_point=p.copy(), pixel=(0.0, 0.0),
        patch=(0, 0), direction=(p - CAM) / np.linalg.norm(p - CAM), distance=float(np.linalg.norm(p - CAM)),
        depth_valid=True, camera_position=CAM, target_points=points, target_scores=scores, tau_g=TAU,
    )  # fmt: skip


LEFT, RIGHT = _chair(-0.6, 2.0), _chair(0.6, 2.0)  # two dining chairs 1.2 m apart
BOTH = np.vstack([LEFT, RIGHT])


def _approaching_right(keep: bool) -> TargetEstimate:
    est = TargetEstimate(TargetConfig(keep_instance=keep))
    first = _det(RIGHT, np.ones(len(RIGHT)), 0)
    est.begin(first.goal_point, True)
    est.refine(first)
    assert np.allclose(est.point[[0, 2]], [0.6, 2.0])
    return est


def test_a_tie_on_another_instance_does_not_move_the_anchor() -> None:
    est = _approaching_right(keep=True)
    # Both chairs in view, every patch at 1.0: the raster-first argmax is on the left chair.
    est.refine(_det(BOTH, np.ones(len(BOTH)), 0))
    assert np.linalg.norm(est.anchor[[0, 2]] - [0.6, 2.0]) < 0.3
    assert np.allclose(est.point[[0, 2]], [0.6, 2.0])


def test_without_the_option_the_anchor_jumps_to_the_argmax_instance() -> None:
    est = _approaching_right(keep=False)
    est.refine(_det(BOTH, np.ones(len(BOTH)), 0))
    assert np.allclose(est.point[[0, 2]], [-0.6, 2.0])


def test_a_strictly_better_instance_takes_the_anchor() -> None:
    est = _approaching_right(keep=True)
    scores = np.concatenate([np.full(len(LEFT), 1.0), np.full(len(RIGHT), 0.95)])
    est.refine(_det(BOTH, scores, 0))
    assert np.allclose(est.point[[0, 2]], [-0.6, 2.0])


def test_the_other_instance_alone_in_view_takes_the_anchor() -> None:
    est = _approaching_right(keep=True)
    est.refine(_det(LEFT, np.ones(len(LEFT)), 0))
    assert np.allclose(est.point[[0, 2]], [-0.6, 2.0])


def test_the_argmax_on_the_anchored_object_refines_as_before() -> None:
    """One instance in view: the rule changes nothing (the argmax is on the anchor's object)."""
    kept, plain = _approaching_right(keep=True), _approaching_right(keep=False)
    for est in (kept, plain):
        est.refine(_det(RIGHT, np.ones(len(RIGHT)), 4))
    # Exact: with one instance in view the rule is never consulted, so the arithmetic is the same.
    np.testing.assert_array_equal(kept.anchor, plain.anchor)
    np.testing.assert_array_equal(kept.point, plain.point)


def test_mismatched_scores_are_refused() -> None:
    est = _approaching_right(keep=True)
    with pytest.raises(ValueError, match="target scores"):
        est.refine(_det(BOTH, np.ones(3), 0))


def test_connected_mask_selects_what_connected_blob_keeps() -> None:
    rng = np.random.default_rng(3)
    pts = np.vstack([BOTH, rng.uniform(-2, 2, (40, 3))])
    for seed in (np.array([0.6, 0.0, 2.0]), np.array([-0.6, 0.0, 2.0]), np.zeros(3)):
        mask = connected_mask(pts, seed, 0.3, 0.1)
        np.testing.assert_array_equal(pts[mask], connected_blob(pts, seed, 0.3, 0.1))
    assert connected_mask(np.zeros((0, 3)), np.zeros(3), 0.3, 0.1).shape == (0,)


def test_detector_scores_align_with_target_points() -> None:
    intr = CameraIntrinsics.from_hfov(64, 48, 79.0)
    depth = np.full((48, 64), 2.0)
    depth[:16, 48:] = np.inf  # a target patch without depth: no point, no score
    obs = Observation(np.zeros((48, 64, 3), np.uint8), depth.astype(np.float32),
                      camera_pose([0.0, 0.0, 0.0], 0.0, 1.25), intr, np.zeros(3), 0.0)  # fmt: skip
    feats = np.zeros((3, 4, 2), np.float32)
    feats[..., 1] = 1.0
    strengths = {(0, 3): 0.9, (1, 0): 0.8, (2, 2): 0.95}
    for (r, c), a in strengths.items():
        feats[r, c] = [a, np.sqrt(1 - a * a)]
    det = GoalDetector(DetectorConfig(n_cons=1), tau_g=0.7).update(
        obs, FeatureMap(feats, 48, 64), np.array([1.0, 0.0])
    )
    assert det.target_points.shape == (2, 3) and det.target_scores.shape == (2,)
    np.testing.assert_allclose(det.target_scores, [0.8, 0.95], atol=1e-6)  # raster order, (0, 3) dropped
    np.testing.assert_allclose(det.target_points[1], det.goal_point)
