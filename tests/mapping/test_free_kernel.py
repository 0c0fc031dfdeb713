"""The two-pass projective free kernel and the block-table merge against one-pass references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.mapping import _kernels as K
from r2f.mapping.config import OccupancyConfig
from r2f.mapping.occupancy import OccupancyMap
from r2f.types import CameraIntrinsics
from tests.mapping.scenes import render_box_room
from tests.mapping.test_occupancy import _pose


def reference_free(depth, intr, rot, t, voxel, r_max, max_range, lo, shape):
    """Boolean (shape) volume of the free voxel centres, every voxel tested on its own with the
    per-voxel arithmetic of the one-pass kernel (the code before the two-pass split), in numpy."""
    h, w = depth.shape
    i, j, k = (np.arange(n, dtype=np.float64) for n in shape)
    cxw = ((lo[0] + i + 0.5) * voxel - t[0])[:, None, None]
    cyw = ((lo[1] + j + 0.5) * voxel - t[1])[None, :, None]
    c0 = (lo[2] + 0.5) * voxel - t[2]
    kk = k[None, None, :]
    x = (rot[0, 0] * cxw + rot[1, 0] * cyw + rot[2, 0] * c0) + (rot[2, 0] * voxel) * kk
    y = (rot[0, 1] * cxw + rot[1, 1] * cyw + rot[2, 1] * c0) + (rot[2, 1] * voxel) * kk
    z = (rot[0, 2] * cxw + rot[1, 2] * cyw + rot[2, 2] * c0) + (rot[2, 2] * voxel) * kk
    front = z > 1e-6
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u = np.floor(intr.fx * x / z + intr.cx + 0.5)
        v = np.floor(intr.fy * y / z + intr.cy + 0.5)
    inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    d = np.zeros(shape, dtype=np.float64)
    d[inside] = depth[v[inside].astype(np.int64), u[inside].astype(np.int64)]
    r2 = x * x + y * y + z * z
    finite = inside & (d > 0) & (d < np.inf) & (z < d) & (r2 <= max_range * max_range)
    beyond = inside & (d == np.inf) & (r2 <= r_max * r_max)
    return finite | beyond


def _scene(seed: int, h: int, w: int, r_max: float):
    intr = CameraIntrinsics.from_hfov(w, h, 79.0)
    rng = np.random.default_rng(seed)
    pose = _pose(
        [rng.uniform(-0.4, 0.4), rng.uniform(0.9, 1.4), rng.uniform(-0.4, 0.4)],
        yaw=rng.uniform(-math.pi, math.pi), pitch=rng.uniform(-0.3, 0.3), roll=rng.uniform(-0.1, 0.1),
    )
    depth = render_box_room(
        intr, pose, (-1.7, 0.0, -2.9), (2.3, 2.5, 1.6), r_max=r_max,
        obstacles=[((0.2, 0.0, -0.9), (0.6, 0.8, -0.5)), ((-1.0, 0.0, 0.4), (-0.5, 1.6, 0.9))],
    )
    flat = depth.reshape(-1)
    pos = rng.choice(flat.size, size=flat.size // 20, replace=False)
    flat[pos] = np.array([np.nan, 0.0, np.inf, 0.3], dtype=np.float32)[np.arange(pos.size) % 4]
    return intr, pose, depth


@pytest.mark.parametrize(
    ("seed", "hit_stride", "max_range"), [(0, 1, None), (1, 1, None), (2, 2, None), (3, 1, 1.7)]
)
def test_projective_free_pass_equals_the_per_voxel_test(seed, hit_stride, max_range):
    """Every voxel of the frame volume: free (2) exactly where the per-voxel reference says so
    and no hit is; blocks with evidence exactly those holding a non-zero voxel. Stride 1 also
    clips the columns at the far plane; stride 2 does not."""
    h, w = 45, 61
    r_max = 2.2
    intr, pose, depth = _scene(seed, h, w, r_max)
    cfg = OccupancyConfig(r_max=r_max, hit_stride=hit_stride, max_integration_range=max_range)
    shift = cfg.block_size.bit_length() - 1
    rot, t = np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3])
    mr = math.inf if max_range is None else max_range
    free_range = min(r_max, mr)
    m = OccupancyMap(cfg)
    lo, hi = m._frustum_voxel_bounds(intr, rot, t, free_range)
    shape = tuple(int(b - a + 1) for a, b in zip(lo, hi, strict=True))
    vol = np.zeros(shape, dtype=np.uint8)
    ev = np.zeros(K.evidence_shape(lo, hi, shift), dtype=np.uint8)
    neg, outside = K.frame_projective(
        depth, intr.fx, intr.fy, intr.cx, intr.cy, rot, t, cfg.voxel_size, free_range, mr, free_range,
        hit_stride, vol, lo, ev, shift,
    )
    assert (neg, outside) == (0, 0)
    free = reference_free(depth, intr, rot, t, cfg.voxel_size, free_range, mr, lo, shape)
    hit = vol == 1
    assert hit.sum() > 50 and (free & ~hit).sum() > 500  # the case is not trivial
    np.testing.assert_array_equal(vol == 2, free & ~hit)
    b = 1 << shift
    pad = [(int(a & (b - 1)), int(-(a + n) % b)) for a, n in zip(lo, shape, strict=True)]
    blocks = np.pad(vol != 0, pad).reshape(ev.shape[0], b, ev.shape[1], b, ev.shape[2], b).any(axis=(1, 3, 5))
    np.testing.assert_array_equal(ev == 1, blocks)


def test_block_table_merge_equals_a_stable_sort_of_the_concatenation():
    """New blocks (any order, none present yet) enter the sorted block table as a stable sort
    of old + new codes would put them, at slots first_slot + row."""
    rng = np.random.default_rng(4)
    cells = rng.choice(40**3, size=500, replace=False)
    coords = np.stack(np.unravel_index(cells, (40, 40, 40)), axis=-1).astype(np.int64) - 20
    old, new = coords[:300], coords[300:]
    q = old + K.CODE_OFFSET
    old_codes = (q[:, 0] << (2 * K.CODE_BITS)) | (q[:, 1] << K.CODE_BITS) | q[:, 2]
    order = np.argsort(old_codes, kind="stable")
    codes, cslots = old_codes[order], np.arange(300, dtype=np.int64)[order]
    got_codes, got_slots = K.merge_block_codes(codes, cslots, new, 300)
    qn = new + K.CODE_OFFSET
    new_codes = (qn[:, 0] << (2 * K.CODE_BITS)) | (qn[:, 1] << K.CODE_BITS) | qn[:, 2]
    all_codes = np.concatenate([codes, new_codes])
    all_slots = np.concatenate([cslots, np.arange(300, 500, dtype=np.int64)])
    ref = np.argsort(all_codes, kind="stable")
    np.testing.assert_array_equal(got_codes, all_codes[ref])
    np.testing.assert_array_equal(got_slots, all_slots[ref])


def test_new_frame_blocks_get_slots_in_c_order_and_merge_in_place():
    """New blocks of a frame get the slots from n_blocks on in C order of its block grid, their
    coordinates, and enter the block table in place as the general merge puts them (old
    blocks inside the grid and on both sides of it in code order)."""
    rng = np.random.default_rng(6)
    fslots = np.where(rng.random((5, 4, 6)) < 0.3, -2, -1).astype(np.int64)
    b0 = np.array([-3, 7, 2], dtype=np.int64)
    inside = np.argwhere(fslots == -1)[rng.choice(int((fslots == -1).sum()), size=9, replace=False)]
    around = np.array([[-1, 0, 0], [0, -2, 9], [5, 0, 0], [2, 4, -1], [9, 9, 9]], dtype=np.int64)
    old = np.concatenate([inside, around]) + b0
    n_old = len(old)
    fslots[tuple(inside.T)] = np.arange(len(inside))  # allocated blocks keep their slots
    q = old + K.CODE_OFFSET
    old_codes = (q[:, 0] << (2 * K.CODE_BITS)) | (q[:, 1] << K.CODE_BITS) | q[:, 2]
    order = np.argsort(old_codes, kind="stable")
    marked = np.argwhere(fslots == -2)
    cap = n_old + len(marked) + 3
    codes, cslots = np.zeros(cap, dtype=np.int64), np.zeros(cap, dtype=np.int64)
    codes[:n_old], cslots[:n_old] = old_codes[order], order
    ref_codes, ref_slots = K.merge_block_codes(codes[:n_old], cslots[:n_old], marked + b0, n_old)
    coords = np.zeros((cap, 3), dtype=np.int64)
    coords[:n_old] = old
    K.add_frame_blocks(fslots, b0, len(marked), n_old, codes, cslots, coords)
    np.testing.assert_array_equal(fslots[tuple(marked.T)], n_old + np.arange(len(marked)))
    np.testing.assert_array_equal(coords[n_old : n_old + len(marked)], marked + b0)
    np.testing.assert_array_equal(codes[: n_old + len(marked)], ref_codes)
    np.testing.assert_array_equal(cslots[: n_old + len(marked)], ref_slots)
    assert np.all(np.diff(ref_codes) > 0)


def test_frame_setup_equals_bounds_shapes_and_range_check():
    """The one-call frame setup: frame_bounds, the volume and evidence shapes, and the code
    range check the map made from them in Python."""
    from scipy.spatial.transform import Rotation

    intr = CameraIntrinsics.from_hfov(640, 480, 79.0)
    m = OccupancyMap()
    rays = m._corner_rays_of(intr)
    rng = np.random.default_rng(8)
    shift = 3
    for k in range(50):
        rot = np.ascontiguousarray(Rotation.random(random_state=k).as_matrix())
        t = rng.normal(0.0, 30.0, 3)
        if k % 10 == 9:
            t[k % 3] = (1 << 20) * 0.8 * (1 if k % 20 == 9 else -1)  # beyond +-2**20 blocks of 0.8 m
        zmax = float(rng.uniform(0.2, 12.0))
        lo, hi, shape, ev_shape, in_range = K.frame_setup(rays, rot, t, zmax, 0.1, shift)
        ref_lo, ref_hi = K.frame_bounds(rays, rot, t, zmax, 0.1)
        np.testing.assert_array_equal(lo, ref_lo)
        np.testing.assert_array_equal(hi, ref_hi)
        assert shape == tuple(int(b - a + 1) for a, b in zip(ref_lo, ref_hi, strict=True))
        assert ev_shape == K.evidence_shape(ref_lo, ref_hi, shift)
        ref_in = (ref_lo.min() >> shift) >= -K.CODE_OFFSET and (ref_hi.max() >> shift) < K.CODE_OFFSET
        assert in_range == ref_in
        assert in_range == (k % 10 != 9)
