"""The vectorised surface-hit pass against a pixel-by-pixel plain-Python reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.mapping import _kernels as K
from r2f.mapping.config import OccupancyConfig
from r2f.mapping.occupancy import OccupancyMap
from r2f.types import CameraIntrinsics
from tests.mapping.test_occupancy import _pose


def reference_hits(depth, intr, rot, t, voxel, max_range, lo, shape, shift, stride, v_first, v_stop):
    """Pixel by pixel: (hit voxels as volume indices, evidence blocks, negatives, outside, dmax)."""
    hits, blocks = set(), set()
    neg = outside = 0
    dmax = 0.0
    b0 = [int(c) >> shift for c in lo]
    for v in range(v_first, v_stop, stride):
        for u in range(0, depth.shape[1], stride):
            d = float(depth[v, u])
            if d < 0:
                neg += 1
            if not (d > 0 and math.isfinite(d)):
                continue
            dmax = max(dmax, d)
            xc, yc = (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy
            if (xc * xc + yc * yc + 1.0) * d * d > max_range * max_range:
                continue
            p = rot @ (np.array([xc, yc, 1.0]) * d) + t
            idx = [math.floor(c / voxel) - int(lo[a]) for a, c in enumerate(p)]
            if not all(0 <= idx[a] < shape[a] for a in range(3)):
                outside += 1
                continue
            hits.add(tuple(idx))
            blocks.add(tuple(((int(lo[a]) + idx[a]) >> shift) - b0[a] for a in range(3)))
    return hits, blocks, neg, outside, dmax


def _depth(seed: int, h: int, w: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.3, 3.4, (h, w)).astype(np.float32)
    # Runs of equal depth, so that neighbouring pixels share voxels as in real frames.
    d[:, 1::2] = d[:, ::2][:, : d[:, 1::2].shape[1]]
    special = np.array([np.nan, np.inf, -np.inf, -1.0, -0.0, 0.0, 1e-42, 1e30, 9.0], dtype=np.float32)
    flat = d.reshape(-1)
    pos = rng.choice(flat.size, size=40, replace=False)
    flat[pos] = special[np.arange(40) % special.size]
    return d


@pytest.mark.parametrize(
    ("stride", "max_range", "rows"),
    [(1, math.inf, None), (1, 2.5, None), (2, math.inf, None), (1, math.inf, (5, 17))],
)
def test_hit_pass_matches_the_pixel_by_pixel_reference(stride, max_range, rows):
    h, w = 24, 37  # an odd width: the last 8-pixel word is partial
    intr = CameraIntrinsics.from_hfov(w, h, 80.0)
    pose = _pose([0.37, 1.21, -0.44], yaw=0.7, pitch=0.15, roll=0.04)
    rot, t = np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3])
    depth = _depth(3, h, w)
    cfg = OccupancyConfig()
    shift = cfg.block_size.bit_length() - 1
    # A volume smaller than the frustum, so some hits fall outside and count as such.
    lo = np.array([math.floor(c / cfg.voxel_size) for c in t], dtype=np.int64) - 20
    shape = (40, 28, 36)
    hi = lo + np.array(shape) - 1
    vol = np.zeros(shape, dtype=np.uint8)
    ev = np.zeros(K.evidence_shape(lo, hi, shift), dtype=np.uint8)
    v_first, v_stop = rows if rows else (0, h)
    neg, outside, dmax = K._hits(
        depth, intr.fx, intr.fy, intr.cx, intr.cy, rot, t, 1.0 / cfg.voxel_size, max_range, 0.0,
        stride, vol, lo, ev, shift, v_first, v_stop,
    )
    hits, blocks, r_neg, r_out, r_dmax = reference_hits(
        depth, intr, rot, t, cfg.voxel_size, max_range, lo, shape, shift, stride, v_first, v_stop
    )
    assert len(hits) > 50 and r_out > 0  # the case is not trivial
    assert set(map(tuple, np.argwhere(vol == 1).tolist())) == hits
    assert not np.any(vol > 1)
    assert set(map(tuple, np.argwhere(ev == 1).tolist())) == blocks
    assert (neg, outside) == (r_neg, r_out)
    assert dmax == r_dmax  # the largest valid float32 depth, exactly (1e30 included)


@pytest.mark.parametrize("max_range", [math.inf, 2.5])
def test_hit_pass_on_a_frustum_volume_matches_the_reference(max_range):
    """The volume the map builds (the frustum at z_inside): rows whose returns all lie within
    z_inside take the pass without bounds tests (with no range limit), the others the full
    one; both give the reference's voxels. Negative depths of every kind are counted from
    their bits (-0 and negative nans are not negative)."""
    h, w = 40, 53
    intr = CameraIntrinsics.from_hfov(w, h, 80.0)
    pose = _pose([0.37, 1.21, -0.44], yaw=2.2, pitch=-0.2, roll=0.03)
    rot, t = np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3])
    z_inside = 2.0
    rng = np.random.default_rng(5)
    depth = rng.uniform(0.2, z_inside, (h, w)).astype(np.float32)
    depth[:, 1::2] = depth[:, ::2][:, : depth[:, 1::2].shape[1]]
    depth[3, 7] = np.float32(z_inside)  # exactly z_inside: still the fast rows
    depth[5, :] = np.inf
    depth[6, 2] = np.nan
    depth[9, 11] = 0.0
    depth[12, 30] = 9.0  # far deeper than the volume was built for: the full pass, outside
    depth[15, 4] = 2.05  # a little deeper: the full pass, inside the box of the volume
    cfg = OccupancyConfig()
    shift = cfg.block_size.bit_length() - 1
    m = OccupancyMap(cfg)
    lo, hi = m._frustum_voxel_bounds(intr, rot, t, z_inside)
    shape = tuple(int(b - a + 1) for a, b in zip(lo, hi, strict=True))

    def run(d):
        vol = np.zeros(shape, dtype=np.uint8)
        ev = np.zeros(K.evidence_shape(lo, hi, shift), dtype=np.uint8)
        res = K._hits(
            d, intr.fx, intr.fy, intr.cx, intr.cy, rot, t, 1.0 / cfg.voxel_size, max_range, z_inside,
            1, vol, lo, ev, shift, 0, h,
        )
        return vol, ev, res

    vol, ev, (neg, outside, dmax) = run(depth)
    hits, blocks, r_neg, r_out, r_dmax = reference_hits(
        depth, intr, rot, t, cfg.voxel_size, max_range, lo, shape, shift, 1, 0, h
    )
    assert len(hits) > 100 and r_neg == 0
    assert set(map(tuple, np.argwhere(vol == 1).tolist())) == hits
    assert set(map(tuple, np.argwhere(ev == 1).tolist())) == blocks
    assert (neg, outside, dmax) == (r_neg, r_out, r_dmax)
    if max_range == math.inf:
        assert r_out > 0  # the return of row 12 falls outside
    # As bit patterns: the smallest negative subnormal, -1, -inf (the ends of the negative
    # range), -0, the negative nans next to -inf and at the top, and a tiny positive.
    patterns = [0x80000001, 0xBF800000, 0xFF7FFFFF, 0xFF800000, 0x80000000, 0xFF800001, 0xFFFFFFFF, 1]
    bad = depth.copy()
    bad[20, : len(patterns)] = np.array(patterns, dtype=np.uint32).view(np.float32)
    bad[33, -3:] = -2.0
    assert run(bad)[2][0] == 4 + 3  # the first four patterns and the three -2.0


def test_block_size_is_bounded_for_the_int32_voxel_indices():
    with pytest.raises(ValueError, match=r"block_size must be in \[1, 64\]"):
        OccupancyConfig(block_size=128)
    OccupancyConfig(block_size=64)
