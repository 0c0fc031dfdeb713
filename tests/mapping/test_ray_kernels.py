"""The numba kernels of the ray frontiers against the numpy / scipy code they replace (bitwise)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse

from r2f.geometry import camera_pose
from r2f.mapping._ray_kernels import eroded_out_of_range_pixels, group_ray_sums
from r2f.mapping.ray_frontiers import RayFrontierConfig, SemanticRayFrontiers, out_of_range_mask
from r2f.types import CameraIntrinsics, Observation

R_MAX = 3.5


def _kernel_pixels(depth: np.ndarray, r_max: float, r: int) -> tuple[np.ndarray, int]:
    out = np.full(depth.size, -7, dtype=np.int64)
    n, n_oor = eroded_out_of_range_pixels(depth, depth.dtype.type(r_max), r, out)
    return out[:n], n_oor


def _reference_pixels(depth: np.ndarray, r_max: float, r: int) -> tuple[np.ndarray, int]:
    mask, n_oor = out_of_range_mask(depth, r_max, r)
    return np.flatnonzero(mask), n_oor


def _random_depth(rng: np.random.Generator, h: int, w: int, p_oor: float, dtype: type) -> np.ndarray:
    """Depths in range, out of range (>= R_MAX, inf, exactly R_MAX) and nan, plus out-of-range
    rectangles so that whole rows and eight-pixel chunks are all in or all out."""
    depth = rng.uniform(0.1, R_MAX * 0.999, (h, w))
    u = rng.random((h, w))
    depth[u < p_oor] = rng.uniform(R_MAX, 9.0, int(np.count_nonzero(u < p_oor)))
    depth[u < p_oor / 3] = np.inf
    depth[u < p_oor / 6] = R_MAX
    depth[u > 0.97] = np.nan
    for _ in range(3):
        r0, c0 = rng.integers(0, h), rng.integers(0, w)
        depth[r0 : r0 + rng.integers(1, h + 1), c0 : c0 + rng.integers(1, w + 1)] = np.inf
    return depth.astype(dtype)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_eroded_pixels_match_numpy_mask(dtype: type) -> None:
    rng = np.random.default_rng(11)
    shapes = [(1, 1), (1, 9), (9, 1), (2, 3), (5, 8), (7, 17), (13, 16), (31, 40), (48, 64)]
    checked = 0
    for h, w in shapes:
        for p_oor in (0.0, 0.3, 0.8, 0.97, 1.0):
            depth = _random_depth(rng, h, w, p_oor, dtype)
            for r in (0, 1, 2, 3, 5, 40):
                got, n_oor = _kernel_pixels(depth, R_MAX, r)
                want, want_oor = _reference_pixels(depth, R_MAX, r)
                assert n_oor == want_oor, (h, w, p_oor, r)
                np.testing.assert_array_equal(got, want, err_msg=f"{(h, w, p_oor, r)}")
                checked += int(want.size > 0)
    assert checked > 100  # most cases keep some pixels: the comparison is not of empty lists


def test_eroded_pixels_all_out_of_range_and_none() -> None:
    h, w = 24, 37
    for r in (0, 1, 3):
        got, n_oor = _kernel_pixels(np.full((h, w), np.inf, np.float32), R_MAX, r)
        np.testing.assert_array_equal(got, np.arange(h * w))  # the border counts as out of range
        assert n_oor == h * w
        got, n_oor = _kernel_pixels(np.full((h, w), np.nan, np.float32), R_MAX, r)
        assert got.size == 0 and n_oor == 0


def test_r_max_compared_in_the_image_dtype() -> None:
    """numpy compares a float32 image with a Python float in float32: a pixel at float32(3.3)
    is out of range for r_max = 3.3 although float32(3.3) < 3.3 in float64."""
    depth = np.full((6, 10), np.float32(3.3), dtype=np.float32)
    depth[0, 0] = 1.0
    cfg = RayFrontierConfig(r_max=3.3, erosion_px=1, max_rays=1000)
    sampler = SemanticRayFrontiers(cfg, rng=0)
    intr = CameraIntrinsics(10, 6, 5.0, 5.0, 4.5, 2.5)
    obs = Observation(
        np.zeros((6, 10, 3), np.uint8), depth, camera_pose([0.0, 0.0, 0.0], 0.0, 1.0), intr, np.zeros(3), 0.0
    )
    u, v, n_oor, n_er = sampler.sample_rays(obs)
    want, want_oor = _reference_pixels(depth, 3.3, 1)
    assert (n_oor, n_er) == (want_oor, want.size) == (59, 56)
    np.testing.assert_array_equal(v * 10 + u, want)


def test_sample_rays_draws_as_the_numpy_path() -> None:
    """Same pixels and the same generator draws as flatnonzero of the numpy mask + choice."""
    rng = np.random.default_rng(5)
    h, w = 60, 80
    intr = CameraIntrinsics(w, h, 40.0, 40.0, (w - 1) / 2, (h - 1) / 2)
    cfg = RayFrontierConfig(max_rays=50)
    sampler = SemanticRayFrontiers(cfg, rng=3)
    reference_rng = np.random.default_rng(3)
    for p_oor in (0.5, 0.95, 1.0, 0.99):
        depth = _random_depth(rng, h, w, p_oor, np.float32)
        obs = Observation(
            np.zeros((h, w, 3), np.uint8),
            depth,
            camera_pose([0.0, 0.0, 0.0], 0.3, 1.0),
            intr,
            np.zeros(3),
            0.0,
        )
        u, v, n_oor, n_er = sampler.sample_rays(obs)
        flat, want_oor = _reference_pixels(depth, cfg.r_max, cfg.erosion_px)
        if flat.size > cfg.max_rays:
            flat = flat[reference_rng.choice(flat.size, size=cfg.max_rays, replace=False)]
        assert (n_oor, n_er) == (want_oor, _reference_pixels(depth, cfg.r_max, cfg.erosion_px)[0].size)
        np.testing.assert_array_equal(u, flat % w)
        np.testing.assert_array_equal(v, flat // w)
    assert sampler._rng.bit_generator.state == reference_rng.bit_generator.state


def _reference_group_sums(keys, weights, feats, dirs):
    """The code the kernel replaced: np.unique, a sparse one-hot times the features, bincounts."""
    ukeys, inv = np.unique(keys, return_inverse=True)
    n = keys.size
    onehot = sparse.csr_matrix((weights.astype(np.float32), (inv, np.arange(n))), shape=(ukeys.size, n))
    fsum = onehot @ feats
    wsum = np.bincount(inv, weights=weights, minlength=ukeys.size)
    dsum = np.stack(
        [np.bincount(inv, weights=weights * dirs[:, k], minlength=ukeys.size) for k in range(3)], axis=1
    )
    return ukeys, inv, fsum, wsum, dsum


@pytest.mark.parametrize("uniform", [True, False])
def test_group_ray_sums_bitwise_as_scipy_and_bincount(uniform: bool) -> None:
    rng = np.random.default_rng(2)
    for n, dim, n_keys in [(1, 4, 1), (7, 3, 2), (500, 384, 40), (333, 17, 300), (500, 64, 3)]:
        keys = rng.integers(0, n_keys, n) * 72 + rng.integers(0, 72, n) % 5
        weights = np.ones(n) if uniform else np.maximum(1.0 - rng.random(n), 0.05)
        feats = rng.normal(size=(n, dim)).astype(np.float32)
        feats /= np.linalg.norm(feats, axis=1, keepdims=True)
        dirs = rng.normal(size=(n, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        got = group_ray_sums(keys, weights, weights.astype(np.float32), feats, dirs)
        want = _reference_group_sums(keys, weights, feats, dirs)
        for g, x in zip(got, want, strict=True):
            assert g.dtype == x.dtype and g.shape == x.shape
            assert g.tobytes() == x.tobytes()  # bit patterns, not a tolerance
        assert np.unique(keys).size < n or n == 1  # groups with several rays were summed
