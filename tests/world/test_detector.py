"""Goal detector: consecutive-frame rule and reprojection of the argmax patch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.geometry import camera_pose
from r2f.types import CameraIntrinsics, FeatureMap, Observation
from r2f.world.detector import DetectorConfig, GoalDetector, patch_depth

H, W, GH, GW, D = 48, 64, 4, 4, 8  # patches of 12 x 16 pixels
INTR = CameraIntrinsics.from_hfov(W, H, 90.0)


def _obs(depth: np.ndarray, pose: np.ndarray) -> Observation:
    return Observation(np.zeros((H, W, 3), np.uint8), depth.astype(np.float32), pose, INTR, pose[:3, 3], 0.0)


def _features(
    target_sim: float, cell: tuple[int, int] = (1, 2), seed: int = 0
) -> tuple[FeatureMap, np.ndarray]:
    """Feature map whose patch ``cell`` has similarity ``target_sim`` with the query, others ~0."""
    rng = np.random.default_rng(seed)
    t = np.zeros(D, np.float32)
    t[0] = 1.0
    f = rng.normal(size=(GH, GW, D)).astype(np.float32)
    f[..., 0] = 0.0
    f /= np.linalg.norm(f, axis=-1, keepdims=True)
    other = np.zeros(D, np.float32)
    other[1] = 1.0
    f[cell] = target_sim * t + math.sqrt(1 - target_sim**2) * other
    return FeatureMap(f, H, W), t


def _run(detector: GoalDetector, sims: list[float]) -> list[tuple[int, bool]]:
    pose = camera_pose([0.0, 0.0, 0.0], 0.0, 1.25)
    depth = np.full((H, W), 2.0)
    out = []
    for s in sims:
        fm, t = _features(s)
        det = detector.update(_obs(depth, pose), fm, t)
        assert det.score == pytest.approx(s, abs=1e-6)
        out.append((det.consecutive, det.fired))
    return out


def test_needs_n_cons_consecutive_frames() -> None:
    res = _run(GoalDetector(DetectorConfig(n_cons=3), tau_g=0.14), [0.2, 0.2, 0.2, 0.3])
    assert res == [(1, False), (2, False), (3, True), (4, True)]
    # At the threshold counts as a hit.
    res = _run(GoalDetector(DetectorConfig(n_cons=1), tau_g=0.2), [0.2])
    assert res == [(1, True)]


def test_counter_resets_on_miss() -> None:
    det = GoalDetector(DetectorConfig(n_cons=3), tau_g=0.14)
    res = _run(det, [0.2, 0.2, 0.1, 0.2, 0.2, 0.2])
    assert [c for c, _ in res] == [1, 2, 0, 1, 2, 3]
    assert [f for _, f in res] == [False, False, False, False, False, True]
    det.reset()
    assert _run(det, [0.2]) == [(1, False)]


def test_argmax_matches_brute_force() -> None:
    rng = np.random.default_rng(4)
    f = rng.normal(size=(GH, GW, D)).astype(np.float32)
    f /= np.linalg.norm(f, axis=-1, keepdims=True)
    t = rng.normal(size=D)
    best, best_rc = -2.0, (0, 0)
    for r in range(GH):
        for c in range(GW):
            s = float(f[r, c] @ (t / np.linalg.norm(t)))
            if s > best:
                best, best_rc = s, (r, c)
    det = GoalDetector(tau_g=0.14).update(_obs(np.full((H, W), 1.0), np.eye(4)), FeatureMap(f, H, W), t)
    assert det.patch == best_rc and det.score == pytest.approx(best, abs=1e-6)


@pytest.mark.parametrize("yaw", [0.0, -math.pi / 2, 2.0])
def test_reprojection_of_known_patch(yaw: float) -> None:
    row, col = 1, 2
    position = np.array([1.0, 0.0, 2.0])
    pose = camera_pose(position, yaw, 1.25)
    z = 2.5
    depth = np.full((H, W), 1.0)
    depth[row * 12 : (row + 1) * 12, col * 16 : (col + 1) * 16] = z
    depth[row * 12, col * 16] = np.inf  # out-of-range and invalid pixels are ignored
    depth[row * 12 + 1, col * 16] = np.nan
    fm, t = _features(0.9, (row, col))
    det = GoalDetector(tau_g=0.14).update(_obs(depth, pose), fm, t)
    assert det.patch == (row, col)
    u, v = (col + 0.5) * 16 - 0.5, (row + 0.5) * 12 - 0.5
    assert det.pixel == pytest.approx((u, v))
    # Expected point from the world-frame camera axes (right, down, forward).
    forward = np.array([-math.sin(yaw), 0.0, -math.cos(yaw)])
    right = np.array([math.cos(yaw), 0.0, -math.sin(yaw)])
    down = np.array([0.0, -1.0, 0.0])
    cam = position + np.array([0.0, 1.25, 0.0])
    x, y = (u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy
    expected = cam + z * (forward + x * right + y * down)
    assert det.depth_valid and det.goal_point is not None
    np.testing.assert_allclose(det.goal_point, expected, atol=1e-9)
    np.testing.assert_allclose(cam + det.distance * det.direction, expected, atol=1e-9)
    np.testing.assert_allclose(det.estimated_point(), expected, atol=1e-9)


def test_patch_depth_median_and_out_of_range_patch() -> None:
    fm, t = _features(0.9, (2, 3))
    depth = np.full((H, W), 1.0)
    block = np.full((12, 16), np.inf)
    block[:4] = 2.0
    block[4:6] = 3.0  # valid: 4 rows of 2.0 and 2 rows of 3.0 -> median 2.0
    block[6, :] = 3.6  # beyond r_max
    depth[24:36, 48:64] = block
    z, frac = patch_depth(depth, fm, 2, 3, 3.5)
    assert z == pytest.approx(2.0) and frac == pytest.approx(6 / 12)
    # Entirely out of range: no goal point, a ray and the r_max distance estimate.
    depth[24:36, 48:64] = np.inf
    pose = camera_pose([0.0, 0.0, 0.0], 0.3, 1.25)
    det = GoalDetector(tau_g=0.14).update(_obs(depth, pose), fm, t)
    assert det.goal_point is None and not det.depth_valid
    assert det.distance == pytest.approx(3.5)
    assert np.linalg.norm(det.direction) == pytest.approx(1.0)
    np.testing.assert_allclose(det.estimated_point(), pose[:3, 3] + 3.5 * det.direction)
    # Too few valid pixels (1 of 192 < 10 %) is treated the same; the estimate is configurable.
    depth[30, 50] = 2.0
    det = GoalDetector(DetectorConfig(beyond_range_distance=5.0), tau_g=0.14).update(_obs(depth, pose), fm, t)
    assert det.goal_point is None and det.distance == 5.0


def test_mismatched_feature_map_raises() -> None:
    fm, t = _features(0.9)
    bad = FeatureMap(fm.features, H * 2, W * 2)
    with pytest.raises(ValueError):
        GoalDetector(tau_g=0.14).update(_obs(np.full((H, W), 1.0), np.eye(4)), bad, t)


def test_a_mostly_out_of_range_patch_does_not_measure_the_target() -> None:
    """A far target over a sliver of a near door frame: a quarter of the argmax patch in range. Its
    median depth would put the target on the frame, so by default the detection is beyond range
    (``min_valid_fraction`` 0.5); with the old 0.1 it was "measured" at the frame."""
    pose = camera_pose([0.0, 0.0, 0.0], 0.0, 1.25)
    fm, t = _features(0.95)
    rows, cols = H // GH, W // GW
    depth = np.full((H, W), np.inf)
    r, c = 1, 2
    block = depth[r * rows : (r + 1) * rows, c * cols : (c + 1) * cols]
    block[:, : cols // 4] = 1.2  # the near frame's pixels
    default = GoalDetector(tau_g=0.5).update(_obs(depth, pose), fm, t)
    assert DetectorConfig().min_valid_fraction == 0.5
    assert not default.depth_valid and default.goal_point is None
    old = GoalDetector(DetectorConfig(min_valid_fraction=0.1), tau_g=0.5).update(_obs(depth, pose), fm, t)
    assert old.depth_valid and old.distance < 1.3
