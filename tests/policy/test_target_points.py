"""Reprojection of every target patch (the detector's ``target_points``) against a per-patch loop."""

from __future__ import annotations

import numpy as np

from r2f.geometry import camera_pose
from r2f.policy.detector import DetectorConfig, GoalDetector, patch_points
from r2f.types import CameraIntrinsics, FeatureMap, Observation


def _obs(depth: np.ndarray, intr: CameraIntrinsics) -> Observation:
    h, w = depth.shape
    return Observation(np.zeros((h, w, 3), np.uint8), depth.astype(np.float32),
                       camera_pose([1.0, 0.0, 2.0], 0.7, 1.25), intr, np.array([1.0, 0.0, 2.0]), 0.7)


def test_patch_points_equal_a_per_patch_reference() -> None:
    rng = np.random.default_rng(0)
    intr = CameraIntrinsics.from_hfov(64, 48, 79.0)
    depth = rng.uniform(0.5, 3.0, (48, 64))
    depth[:16, :16] = np.inf  # one patch fully out of range
    obs = _obs(depth, intr)
    fmap = FeatureMap(np.zeros((3, 4, 8), np.float32), 48, 64)
    mask = rng.random((3, 4)) < 0.6
    mask[0, 0] = True
    got = patch_points(obs, fmap, mask, r_max=3.5, min_valid_fraction=0.1)
    expected = []
    for r, c in zip(*np.nonzero(mask), strict=True):
        block = obs.depth[r * 16:(r + 1) * 16, c * 16:(c + 1) * 16].astype(np.float64)
        ok = np.isfinite(block) & (block < 3.5)
        if ok.mean() < 0.1:
            continue
        z = float(np.median(block[ok]))
        u, v = (c + 0.5) * 16 - 0.5, (r + 0.5) * 16 - 0.5
        p = np.array([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z])
        expected.append(obs.pose[:3, :3] @ p + obs.pose[:3, 3])
    assert len(expected) == int(mask.sum()) - 1  # the out-of-range patch is dropped
    np.testing.assert_allclose(got, np.array(expected), atol=1e-9)


def test_detector_reports_target_points_only_on_hits() -> None:
    intr = CameraIntrinsics.from_hfov(64, 48, 79.0)
    obs = _obs(np.full((48, 64), 2.0), intr)
    feats = np.zeros((3, 4, 2), np.float32)
    feats[..., 1] = 1.0
    feats[1, 2] = [1.0, 0.0]
    fmap = FeatureMap(feats, 48, 64)
    det = GoalDetector(DetectorConfig(tau_g=0.5, n_cons=1)).update(obs, fmap, np.array([1.0, 0.0]))
    assert det.fired and det.target_points.shape == (1, 3)
    np.testing.assert_allclose(det.target_points[0], det.goal_point)
    miss = GoalDetector(DetectorConfig(tau_g=0.5)).update(obs, fmap, np.array([-1.0, 0.0]))
    assert miss.target_points.shape == (0, 3)
