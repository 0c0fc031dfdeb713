"""The one-call frame kernel (`K.integrate_frame`) against the kernel-by-kernel pipeline it
replaced, and the bad-input outcomes it reports."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from r2f.mapping import _kernels as K
from r2f.mapping.config import OccupancyConfig
from r2f.mapping.occupancy import OccupancyMap
from r2f.types import CameraIntrinsics
from tests.mapping.scenes import render_box_room
from tests.mapping.test_occupancy import _pose


def integrate_by_kernels(m: OccupancyMap, depth, intr: CameraIntrinsics, pose) -> int:
    """`OccupancyMap.integrate` as the map did it before the one-call kernel, with the config
    read afresh every frame: pose check, frame setup, a zeroed volume and evidence array and
    the sensor model by their own kernels (allocating their work arrays; a deeper second try
    when returns land outside), then the commit in numpy (:func:`commit_by_numpy`)."""
    c = m.config
    d = np.ascontiguousarray(depth, dtype=np.float32)
    p = np.asarray(pose, dtype=np.float64)
    finite, ortho, det, last_row = K.pose_defects(p)
    assert finite and ortho <= 1e-4 and det >= 0 and last_row <= 1e-9
    rot, t = np.ascontiguousarray(p[:3, :3]), np.ascontiguousarray(p[:3, 3])
    max_range = math.inf if c.max_integration_range is None else float(c.max_integration_range)
    free_range = min(c.r_max, max_range)
    us, vs = np.array([-0.5, intr.width - 0.5]), np.array([-0.5, intr.height - 0.5])
    uu, vv = np.meshgrid(us, vs)
    rays = np.stack([(uu.ravel() - intr.cx) / intr.fx, (vv.ravel() - intr.cy) / intr.fy], axis=-1)
    shift = c.block_size.bit_length() - 1
    zmax = free_range
    for attempt in range(2):
        lo, _hi, shape, ev_shape, in_range = K.frame_setup(
            rays, rot, t, float(zmax), float(c.voxel_size), shift
        )
        assert in_range
        vol = np.zeros(shape, dtype=np.uint8)
        ev = np.zeros(ev_shape, dtype=np.uint8)
        geo = (
            d,
            float(intr.fx),
            float(intr.fy),
            float(intr.cx),
            float(intr.cy),
            rot,
            t,
            float(c.voxel_size),
            float(free_range),
            float(max_range),
            float(zmax),
        )
        if c.method == "raycast":
            neg, outside = K.frame_raycast(*geo, int(c.ray_stride), vol, lo, ev, shift)
        elif c.parallel:
            neg, outside = K.frame_projective_threads(
                *geo, int(c.hit_stride), vol, lo, ev, shift, numba.get_num_threads()
            )
        else:
            neg, outside = K.frame_projective(*geo, int(c.hit_stride), vol, lo, ev, shift)
        assert neg == 0
        if not outside:
            break
        assert attempt == 0
        dmax = float(K.scan_depth(d)[1])
        zmax = max(free_range, min(dmax, max_range)) * (1.0 + 1e-6) + c.voxel_size
    return commit_by_numpy(m, vol, lo, ev)


def commit_by_numpy(m: OccupancyMap, vol, lo, ev) -> int:
    """The commit in numpy: blocks with evidence get slots (new ones from n_blocks on, in C
    order of the frame's block grid; the pool grown first when they do not fit), the block
    table re-sorted, each voxel with evidence gets the hit or miss log-odds added in float32
    and clamped, each block holding one is stamped."""
    c = m.config
    shift = c.block_size.bit_length() - 1
    b0 = lo >> shift
    blocks = np.argwhere(ev)
    slots = m.block_slots(blocks + b0)
    missing = slots < 0
    n_missing = int(missing.sum())
    if m._n + n_missing > m._logodds.shape[0]:
        m._reserve(n_missing)
    first = m._n
    slots[missing] = first + np.arange(n_missing)
    m._coords[first : first + n_missing] = (blocks + b0)[missing]
    n = first + n_missing
    q = m._coords[:n] + K.CODE_OFFSET
    codes = (q[:, 0] << (2 * K.CODE_BITS)) | (q[:, 1] << K.CODE_BITS) | q[:, 2]
    order = np.argsort(codes, kind="stable")
    m._codes[:n], m._cslots[:n] = codes[order], order
    m._n = n
    grid_slot = np.full(ev.shape, -1, dtype=np.int64)
    grid_slot[tuple(blocks.T)] = slots
    idx = np.argwhere(vol)
    vox = idx + lo
    s = grid_slot[tuple(((vox >> shift) - b0).T)]
    assert np.all(s >= 0)
    mask = c.block_size - 1
    loc = (((vox[:, 0] & mask) << shift) + (vox[:, 1] & mask) << shift) + (vox[:, 2] & mask)
    add = np.where(vol[tuple(idx.T)] == 1, np.float32(c.log_odds_hit), np.float32(c.log_odds_miss))
    value = m._logodds[s, loc] + add.astype(np.float32)
    m._logodds[s, loc] = np.minimum(np.maximum(value, np.float32(c.log_odds_min)), np.float32(c.log_odds_max))
    if len(idx):
        m.update_count += 1
        m._stamp[np.unique(s)] = m.update_count
    return len(idx)


def _state(m: OccupancyMap):
    n = m.n_blocks
    return (
        n,
        m.update_count,
        m._codes[:n].tolist(),
        m._cslots[:n].tolist(),
        m._coords[:n].tolist(),
        m._logodds[:n].tobytes(),
        m._stamp[:n].tolist(),
        m._logodds.shape[0],
    )


def _frames(n: int, seed: int, one_camera: bool = False):
    """Frames in a box room and beyond it (new blocks every frame: pool growth), some with
    returns far beyond r_max (the deeper second volume), two image sizes alternating (one
    intrinsics object with ``one_camera``)."""
    rng = np.random.default_rng(seed)
    sizes = [CameraIntrinsics.from_hfov(48, 36, 79.0), CameraIntrinsics.from_hfov(40, 29, 66.0)]
    out = []
    for k in range(n):
        intr = sizes[0 if one_camera else k % 2]
        x0 = 1.7 * k
        pose = _pose(
            [x0 + rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.4), rng.uniform(-0.3, 0.3)],
            yaw=rng.uniform(-math.pi, math.pi),
            pitch=rng.uniform(-0.3, 0.3),
            roll=rng.uniform(-0.1, 0.1),
        )
        r_max = 9.0 if k % 3 == 1 else 1.5
        d = render_box_room(
            intr,
            pose,
            (x0 - 2.3, 0.0, -4.1),
            (x0 + 2.9, 2.5, 3.6),
            r_max=r_max,
            obstacles=[((x0 + 0.2, 0.0, -0.9), (x0 + 0.6, 0.8, -0.5))],
        )
        d.reshape(-1)[rng.choice(d.size, size=d.size // 25, replace=False)] = np.nan
        out.append((intr, d, pose))
    return out


CONFIGS = {
    "projective": dict(r_max=1.5),
    "projective_stride2_range": dict(r_max=1.5, hit_stride=2, max_integration_range=2.5),
    "raycast": dict(r_max=1.5, method="raycast", ray_stride=2),
    "threads": dict(r_max=1.5, parallel=True),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_one_call_kernel_builds_the_kernel_by_kernel_map(name, monkeypatch):
    """Frame by frame: the same voxel counts and, after every frame, the same map state (block
    table, slots, coordinates, log-odds bytes, stamps, update count, pool capacity)."""
    cfg = OccupancyConfig(**CONFIGS[name])
    new, ref = OccupancyMap(cfg), OccupancyMap(OccupancyConfig(**CONFIGS[name]))
    deeper_tries = []
    scan = K.scan_depth
    monkeypatch.setattr(K, "scan_depth", lambda d: deeper_tries.append(1) or scan(d))
    grew = 0
    for intr, d, pose in _frames(7, seed=len(name)):
        cap = new._logodds.shape[0]
        tries = len(deeper_tries)
        n_ref = integrate_by_kernels(ref, d, intr, pose)
        assert new.integrate(d, intr, pose) == n_ref > 0
        assert _state(new) == _state(ref)
        grew += new._logodds.shape[0] > cap
        assert len(deeper_tries) == tries + 2 or len(deeper_tries) == tries  # both or neither retried
    assert grew >= 2  # the pool-full outcome and its resume ran
    assert deeper_tries  # some frames had returns beyond the first volume


def test_config_changes_between_frames_are_followed():
    """The kernel's constant arguments are kept per config state: a changed field takes effect
    on the next frame, as when the config was read every frame."""
    frames = _frames(4, seed=9, one_camera=True)
    new, ref = OccupancyMap(OccupancyConfig(r_max=1.5)), OccupancyMap(OccupancyConfig(r_max=1.5))
    changes = [{}, {"r_max": 1.1}, {"max_integration_range": 1.3, "log_odds_hit": 0.5}, {"method": "raycast"}]
    for (intr, d, pose), change in zip(frames, changes, strict=True):
        for m in (new, ref):
            for key, value in change.items():
                setattr(m.config, key, value)
        assert new.integrate(d, intr, pose) == integrate_by_kernels(ref, d, intr, pose)
        assert _state(new) == _state(ref)


def test_scratch_beyond_the_kept_buffer_and_other_input_layouts():
    """A frame whose scratch exceeds the kept buffer gets a fresh one; float64, strided and
    list inputs give the float32 contiguous result."""
    frames = _frames(3, seed=3, one_camera=True)
    small = OccupancyMap(OccupancyConfig(r_max=1.5))
    small._KEEP_FRAME_VOXELS = 1000  # every frame's scratch is larger
    ref = OccupancyMap(OccupancyConfig(r_max=1.5))
    for intr, d, pose in frames:
        assert small.integrate(d, intr, pose) == integrate_by_kernels(ref, d, intr, pose)
    assert small._frame_buffer.size == 0
    assert _state(small) == _state(ref)
    odd = OccupancyMap(OccupancyConfig(r_max=1.5))
    for intr, d, pose in frames:
        wide = np.zeros((d.shape[0], 2 * d.shape[1]), dtype=np.float64)
        wide[:, ::2] = d
        odd.integrate(wide[:, ::2], intr, pose.tolist())
    assert _state(odd) == _state(ref)


def _room_frame():
    intr = CameraIntrinsics.from_hfov(32, 24, 70.0)
    pose = _pose([0.2, 1.2, 0.1])
    return intr, pose, render_box_room(intr, pose, (-2, 0, -2), (2, 2.5, 2))


@pytest.mark.parametrize(
    "mutate, message",
    [
        # beyond +-2**20 blocks of 0.8 m
        (
            lambda d, p, i: (d, p + np.pad([[0.0], [0.0], [1.01 * 0.8 * 2**20]], ((0, 1), (3, 0))), i),
            "too far from the origin",
        ),
        (lambda d, p, i: (np.where(np.isfinite(d), np.float32(1e4), d), p, i), "max_integration_range"),
        (
            lambda d, p, i: (d, p, CameraIntrinsics(i.width, i.height, math.nan, i.fy, i.cx, i.cy)),
            "positive focal lengths",
        ),
        (
            lambda d, p, i: (d, p, CameraIntrinsics(i.width, i.height, i.fx, -i.fy, i.cx, i.cy)),
            "positive focal lengths",
        ),
        (
            lambda d, p, i: (d, p, CameraIntrinsics(i.width + 1, i.height, i.fx, i.fy, i.cx, i.cy)),
            "does not match",
        ),
    ],
)
def test_more_bad_input_raises_and_leaves_map_untouched(mutate, message):
    """Outcomes of the one-call kernel and checks behind the per-intrinsics cache (the map has
    integrated a good frame first, so the cache is warm)."""
    intr, pose, d0 = _room_frame()
    m = OccupancyMap()
    m.integrate(d0, intr, pose)
    before = _state(m)
    d, p, i = mutate(d0.copy(), pose.copy(), intr)
    with pytest.raises(ValueError, match=message):
        m.integrate(d, i, p)
    assert _state(m) == before
    assert m.integrate(d0, intr, pose) > 0  # a good frame after the error is integrated


def test_frame_kernel_outcomes_directly():
    """The outcome codes themselves, with the map's constant arguments: a non-finite pose, a
    scaled (non-rigid) one, negative depth, too small a scratch, deep returns, then a full
    pool and the resumed commit."""
    intr, pose, d = _room_frame()
    m = OccupancyMap()
    m.integrate(d, intr, pose)
    scratch = np.zeros(m._frame_buffer.size, dtype=np.uint8)

    def run(depth, p, zmax=m._free_range, buf=scratch, resume=False):
        return K.integrate_frame(
            depth,
            np.ascontiguousarray(p, dtype=np.float64),
            zmax,
            buf,
            resume,
            m._codes,
            m._cslots,
            m._coords,
            m._n,
            m._logodds,
            m._stamp,
            m.update_count + 1,
            *m._frame_args,
        )[:3]

    assert run(d, np.where(np.eye(4, dtype=bool), np.nan, pose)) == (K.FRAME_POSE_NOT_FINITE, 0, 0)
    assert run(d, pose * 2.0) == (K.FRAME_POSE_NOT_RIGID, 0, 0)
    neg = np.where(d > 2.5, np.float32(-1.0), d)
    assert run(neg, pose) == (K.FRAME_NEGATIVE_DEPTH, int((d > 2.5).sum()), 0)
    outcome, need, _ = run(d, pose, buf=np.zeros(10, dtype=np.uint8))
    assert outcome == K.FRAME_NEEDS_SCRATCH and 10 < need <= scratch.size
    deep = np.full_like(d, 6.0)
    assert run(deep, pose)[0] == K.FRAME_RETURNS_OUTSIDE
    big = np.zeros(8 * scratch.size, dtype=np.uint8)
    before = _state(m)
    outcome, _, n_new = run(deep, pose, zmax=6.2, buf=big)
    assert outcome == K.FRAME_POOL_FULL and m._n + n_new > m._logodds.shape[0]
    assert _state(m) == before
    m._reserve(n_new)
    outcome, n, n_done = run(deep, pose, zmax=6.2, buf=big, resume=True)
    assert outcome == K.FRAME_OK and n > 0 and n_done == n_new


_HEAP_PROBE = """
import ctypes, gc, sys
from r2f.mapping.occupancy import OccupancyMap
from r2f.types import CameraIntrinsics
from tests.mapping.scenes import render_box_room
from tests.mapping.test_occupancy import _pose

libc = ctypes.CDLL(None)
if not hasattr(libc, "mallinfo2"):
    print("skip")
    sys.exit(0)

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]

libc.mallinfo2.restype = MallInfo2
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
intr = CameraIntrinsics.from_hfov(640, 480, 79.0)
pose = _pose([0.2, 1.2, 0.1])
d = render_box_room(intr, pose, (-2, 0, -2), (2, 2.5, 2))
m = OccupancyMap()
m.integrate(d, intr, pose)
m.integrate(d, intr, pose)  # the scratch and the pool are sized: a warm frame follows
blocks = [libc.malloc(48) for _ in range(20000)]
for b in blocks:
    libc.free(b)
gc.collect()
gc.disable()  # a collection freeing a large block would consolidate too
before = libc.mallinfo2().fsmblks
n = m.integrate(d, intr, pose)
after = libc.mallinfo2().fsmblks
print(n, before, after)
"""


def test_a_frame_leaves_freed_small_heap_blocks_alone() -> None:
    """A frame allocates nothing large: glibc's malloc consolidates all freed small blocks
    (fastbins) at the first allocation above 1 kB, ~0.5 ms after an OctoMap insertion, and
    a frame must not be the one to pay it. Measured with ``mallinfo2`` (glibc >= 2.33): the
    bytes in fastbins before and after a warm frame at 640x480. In a fresh process: threads
    left by other tests (Ray, torch, tqdm) share the main heap and consolidate it at random."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-c", _HEAP_PROBE], cwd=root, capture_output=True, text=True, timeout=120, check=True
    ).stdout.split()
    if out == ["skip"]:
        pytest.skip("needs glibc's mallinfo2")
    n, before, after = (int(v) for v in out[-3:])
    assert n > 0
    assert before > 500_000  # the freed blocks sit in fastbins
    assert after > before // 2  # not consolidated (the kernels before this gave 512 bytes)
