"""The vectorised surface-hit pass against a pixel-by-pixel plain-Python reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.mapping import _kernels as K
from r2f.mapping.config import OccupancyConfig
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


def test_block_size_is_bounded_for_the_int32_voxel_indices():
    with pytest.raises(ValueError, match="block_size must be <= 64"):
        OccupancyConfig(block_size=128)
    OccupancyConfig(block_size=64)
