"""OccupancyMap against plain-Python references, known geometry and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.geometry import camera_pose
from r2f.mapping.config import OccupancyConfig
from r2f.mapping.occupancy import OccupancyMap, VoxelClass
from r2f.types import CameraIntrinsics
from tests.mapping.scenes import render_box_room

S = 0.1


def _rot(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """A generic camera-to-world rotation (columns: right, down, forward)."""
    base = camera_pose([0, 0, 0], yaw, 0.0)[:3, :3]
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])  # about camera x
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])  # about camera z
    return base @ rx @ rz


def _pose(t, yaw=0.3, pitch=0.1, roll=0.05) -> np.ndarray:
    p = np.eye(4)
    p[:3, :3] = _rot(yaw, pitch, roll)
    p[:3, 3] = t
    return p


def _ray_dirs_cam(intr: CameraIntrinsics, u: int, v: int) -> np.ndarray:
    return np.array([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, 1.0])


def _vox(p) -> tuple[int, int, int]:
    return tuple(math.floor(c / S) for c in p)


def reference_projective(depth, intr, pose, cfg: OccupancyConfig) -> dict:
    """Plain-Python projective model: {voxel: +1 hit | -1 miss} for one frame."""
    rot, t = pose[:3, :3], pose[:3, 3]
    ev: dict = {}
    h, w = depth.shape
    for v in range(h):
        for u in range(w):
            d = float(depth[v, u])
            if math.isfinite(d) and d > 0:
                ev[_vox(rot @ (_ray_dirs_cam(intr, u, v) * d) + t)] = 1
    reach = cfg.r_max + 2 * S
    lo = [math.floor((t[k] - reach) / S) for k in range(3)]
    hi = [math.floor((t[k] + reach) / S) for k in range(3)]
    for ix in range(lo[0], hi[0] + 1):
        for iy in range(lo[1], hi[1] + 1):
            for iz in range(lo[2], hi[2] + 1):
                c = (np.array([ix, iy, iz]) + 0.5) * S
                pc = rot.T @ (c - t)
                if pc[2] <= 1e-6:
                    continue
                ui = math.floor(intr.fx * pc[0] / pc[2] + intr.cx + 0.5)
                vi = math.floor(intr.fy * pc[1] / pc[2] + intr.cy + 0.5)
                if not (0 <= ui < w and 0 <= vi < h):
                    continue
                d = float(depth[vi, ui])
                if not d > 0:
                    continue
                if math.isinf(d):
                    if np.linalg.norm(pc) > cfg.r_max:
                        continue
                elif pc[2] >= d:
                    continue
                ev.setdefault((ix, iy, iz), -1)
    return ev


def reference_raycast(depth, intr, pose, cfg: OccupancyConfig, step: float = 2e-4) -> dict:
    """Ray-by-ray traversal by dense sampling along each ray (plain Python per ray)."""
    rot, t = pose[:3, :3], pose[:3, 3]
    ev: dict = {}
    rays = []
    h, w = depth.shape
    for v in range(0, h, cfg.ray_stride):
        for u in range(0, w, cfg.ray_stride):
            d = float(depth[v, u])
            if not d > 0:
                continue
            dc = _ray_dirs_cam(intr, u, v)
            if math.isfinite(d):
                end = rot @ (dc * d) + t
                ev[_vox(end)] = 1
                rays.append((t, end))
            else:
                dw = rot @ (dc / np.linalg.norm(dc))
                rays.append((t, t + dw * cfg.r_max))
    for a, b in rays:  # one ray at a time, densely sampled
        end = _vox(b)
        n = int(np.linalg.norm(b - a) / step) + 1
        samples = np.floor((a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]) / S).astype(int)
        change = np.ones(len(samples), dtype=bool)
        change[1:] = np.any(samples[1:] != samples[:-1], axis=1)
        for k in map(tuple, samples[change].tolist()):
            if k != end:
                ev.setdefault(k, -1)
    return ev


def apply_reference(frames_ev: list[dict], cfg: OccupancyConfig) -> dict:
    lo: dict = {}
    for ev in frames_ev:
        for k, e in ev.items():
            val = np.float32(lo.get(k, np.float32(0)))
            val = val + np.float32(cfg.log_odds_hit if e > 0 else cfg.log_odds_miss)
            lo[k] = np.float32(min(max(val, np.float32(cfg.log_odds_min)), np.float32(cfg.log_odds_max)))
    return lo


def map_as_dict(m: OccupancyMap) -> dict:
    idx, lo = m.observed_voxels()
    return {tuple(int(c) for c in i): float(v) for i, v in zip(idx, lo, strict=True)}


def small_scene(n_frames: int = 2):
    intr = CameraIntrinsics.from_hfov(16, 12, 70.0)
    frames = []
    for k in range(n_frames):
        pose = _pose([0.013 + 0.17 * k, 1.1037, -0.021 * k], yaw=0.31 + 0.4 * k, pitch=0.12, roll=0.03)
        d = render_box_room(intr, pose, (-1.23, 0.0, -1.57), (1.31, 2.4, 1.12), r_max=1.5,
                            obstacles=[((0.2, 0.0, -0.9), (0.6, 0.7, -0.5))])
        d[3, 4] = np.nan
        frames.append((d, pose))
    return intr, frames


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("n_frames", [1, 3])
def test_projective_matches_plain_python_reference(n_frames, parallel):
    cfg = OccupancyConfig(r_max=1.5, parallel=parallel)
    intr, frames = small_scene(n_frames)
    m = OccupancyMap(cfg)
    for d, p in frames:
        m.integrate(d, intr, p)
    ref = apply_reference([reference_projective(d, intr, p, cfg) for d, p in frames], cfg)
    got = map_as_dict(m)
    assert set(got) == set(ref)
    for k, v in ref.items():
        assert got[k] == pytest.approx(float(v), abs=1e-6)


def test_raycast_matches_ray_by_ray_traversal():
    cfg = OccupancyConfig(r_max=1.5, method="raycast", ray_stride=1)
    intr, frames = small_scene(2)
    m = OccupancyMap(cfg)
    for d, p in frames:
        m.integrate(d, intr, p)
    ref = apply_reference([reference_raycast(d, intr, p, cfg) for d, p in frames], cfg)
    got = map_as_dict(m)
    # Dense sampling can miss a voxel a ray clips by less than the sampling step:
    # every sampled voxel must be in the map, and almost nothing else.
    assert set(ref) <= set(got)
    assert len(set(got) - set(ref)) <= 0.002 * len(ref) + 2
    for k, v in ref.items():
        assert got[k] == pytest.approx(float(v), abs=1e-6)


def test_wall_at_known_distance_gives_exact_voxels():
    """A fronto-parallel wall 1.93 m ahead of a camera at the centre of voxel (0, 12, 0)."""
    intr = CameraIntrinsics.from_hfov(40, 30, 60.0)
    pose = camera_pose([0.05, 0.0, 0.05], 0.0, 1.25)  # looks along -Z, camera at y = 1.25
    depth = np.full((30, 40), 1.93, dtype=np.float32)  # wall plane z = 0.05 - 1.93 = -1.88
    for method in ("projective", "raycast"):
        m = OccupancyMap(OccupancyConfig(method=method, ray_stride=1))
        m.integrate(depth, intr, pose)
        got = map_as_dict(m)
        occ = {k for k, v in got.items() if v > 0}
        free = {k for k, v in got.items() if v < 0}
        # Occupied: exactly the voxels of the layer iz = -19 ([-1.9, -1.8)) that pixel rays hit.
        exp_occ = set()
        for v in range(30):
            for u in range(40):
                p = pose[:3, :3] @ (_ray_dirs_cam(intr, u, v) * 1.93) + pose[:3, 3]
                exp_occ.add(_vox(p))
        assert {k[2] for k in exp_occ} == {-19}
        assert occ == exp_occ
        assert all(v == pytest.approx(math.log(0.7 / 0.3), abs=1e-6) for k, v in got.items() if k in occ)
        # Free: only voxels strictly in front of the wall, between camera and wall.
        assert free and all(-18 <= k[2] <= 0 for k in free)
        assert all(v == pytest.approx(math.log(0.4 / 0.6), abs=1e-6) for k, v in got.items() if k in free)
        # Every voxel on the optical axis between the camera and the wall is free.
        axis = {(0, 12, iz) for iz in range(-18, 0)}
        assert axis <= free
        # Nothing behind the wall.
        assert all(k[2] >= -19 for k in got)
        if method == "projective":
            exp_free = set()
            for ix in range(-15, 16):
                for iy in range(0, 25):
                    for iz in range(-18, 1):
                        c = (np.array([ix, iy, iz]) + 0.5) * S
                        pc = pose[:3, :3].T @ (c - pose[:3, 3])
                        if pc[2] <= 0:
                            continue
                        ui = math.floor(intr.fx * pc[0] / pc[2] + intr.cx + 0.5)
                        vi = math.floor(intr.fy * pc[1] / pc[2] + intr.cy + 0.5)
                        if 0 <= ui < 40 and 0 <= vi < 30 and (ix, iy, iz) not in exp_occ:
                            exp_free.add((ix, iy, iz))
            assert free == exp_free


def test_projective_agrees_with_full_raycast_on_room_stream():
    intr = CameraIntrinsics.from_hfov(160, 120, 79.0)
    maps = {
        "proj": OccupancyMap(OccupancyConfig(method="projective")),
        "ray": OccupancyMap(OccupancyConfig(method="raycast", ray_stride=1)),
    }
    for k in range(6):
        pose = camera_pose([0.3 * math.sin(k), 0.0, 0.4 * k - 1.0], 0.7 * k, 1.25)
        d = render_box_room(intr, pose, (-3, 0, -4), (3, 2.5, 4), obstacles=[((1, 0, 0), (1.5, 1, 0.5))])
        for m in maps.values():
            m.integrate(d, intr, pose)
    idx, lo = maps["ray"].observed_voxels()
    ref = maps["ray"].classify_log_odds(lo)
    got = maps["proj"].classify_index(idx)
    both = got != VoxelClass.UNKNOWN
    assert both.mean() > 0.9
    assert (got[both] == ref[both]).mean() > 0.99


def test_out_of_range_rays_free_up_to_r_max_only():
    intr = CameraIntrinsics.from_hfov(160, 120, 60.0)
    pose = camera_pose([0.05, 0.0, 0.05], 0.0, 1.25)
    depth = np.full((120, 160), np.inf, dtype=np.float32)
    for method in ("projective", "raycast"):
        m = OccupancyMap(OccupancyConfig(method=method, ray_stride=1))
        m.integrate(depth, intr, pose)
        idx, lo = m.observed_voxels()
        assert len(idx) and np.all(lo < 0)  # nothing occupied
        rng = np.linalg.norm(m.index_to_world(idx) - pose[:3, 3], axis=1)
        assert rng.max() <= 3.5 + math.sqrt(3) * S
        axis = m.classify(np.array([[0.05, 1.25, 0.05 - r] for r in (0.5, 1.5, 3.3)]))
        assert np.all(axis == VoxelClass.FREE)
        assert m.classify(np.array([[0.05, 1.25, 0.05 - 3.8]]))[0] == VoxelClass.UNKNOWN


def test_nan_and_zero_pixels_are_ignored():
    intr = CameraIntrinsics.from_hfov(32, 24, 60.0)
    pose = camera_pose([0.0, 0.0, 0.0], 0.4, 1.25)
    m = OccupancyMap()
    assert m.integrate(np.full((24, 32), np.nan, np.float32), intr, pose) == 0
    assert m.integrate(np.zeros((24, 32), np.float32), intr, pose) == 0
    assert m.observed_voxel_count() == 0 and m.update_count == 0
    d = np.full((24, 32), 2.0, np.float32)
    d[:, :16] = np.nan
    m.integrate(d, intr, pose)
    full = OccupancyMap()
    full.integrate(np.where(np.isnan(d), np.float32(2.0), d), intr, pose)
    assert 0 < m.observed_voxel_count() < full.observed_voxel_count()


def _snapshot(m: OccupancyMap):
    return m.n_blocks, m.update_count, map_as_dict(m)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d, p, i: (d[:0], p, i), "empty"),
        (lambda d, p, i: (d[:, :-1], p, i), "does not match"),
        (lambda d, p, i: (d[..., None], p, i), "(H, W)"),
        (lambda d, p, i: (d.astype(np.int32), p, i), "floating"),
        (lambda d, p, i: (d, np.where(np.eye(4, dtype=bool), np.nan, p), i), "non-finite"),
        (lambda d, p, i: (d, p * 2.0, i), "rigid"),
        (lambda d, p, i: (d, p[:3], i), "4x4"),
        (lambda d, p, i: (np.where(d > 2.5, -1.0, d).astype(np.float32), p, i), "negative"),
        (lambda d, p, i: (np.where(d > 2.5, -np.inf, d).astype(np.float32), p, i), "negative"),
        (lambda d, p, i: (d, p, "not intrinsics"), "CameraIntrinsics"),
    ],
)
def test_bad_input_raises_and_leaves_map_untouched(mutate, message):
    intr = CameraIntrinsics.from_hfov(32, 24, 70.0)
    pose = camera_pose([0.2, 0.0, 0.1], 0.5, 1.25)
    d0 = render_box_room(intr, pose, (-2, 0, -2), (2, 2.5, 2))
    m = OccupancyMap()
    m.integrate(d0, intr, pose)
    before = _snapshot(m)
    d, p, i = mutate(d0.copy(), pose.copy(), intr)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        m.integrate(d, i, p)
    assert _snapshot(m) == before


def test_clamping_and_repeated_frames():
    intr = CameraIntrinsics.from_hfov(32, 24, 70.0)
    pose = camera_pose([0.2, 0.0, 0.1], 0.5, 1.25)
    d = render_box_room(intr, pose, (-2, 0, -2), (2, 2.5, 2))
    cfg = OccupancyConfig()
    m = OccupancyMap(cfg)
    for _ in range(20):
        m.integrate(d, intr, pose)
    _, lo = m.observed_voxels()
    assert lo.min() == pytest.approx(cfg.log_odds_min, abs=1e-6)
    assert lo.max() == pytest.approx(cfg.log_odds_max, abs=1e-6)
    assert np.all((lo >= cfg.log_odds_min - 1e-6) & (lo <= cfg.log_odds_max + 1e-6))


def test_unbounded_world_memory_follows_observed_space():
    intr = CameraIntrinsics.from_hfov(64, 48, 79.0)
    m = OccupancyMap()
    per_frame = []
    for x in (0.0, 1000.0, -2500.0):
        pose = camera_pose([x, 0.0, -x], 1.0, 1.25)
        d = render_box_room(intr, pose, (x - 2, 0, -x - 2), (x + 2, 2.5, -x + 2))
        m.integrate(d, intr, pose)
        per_frame.append(m.n_blocks)
        c = m.classify(np.array([[x + 0.5, 1.25, -x + 0.5], [x + 0.5, 5.25, -x + 0.5]]))
        assert c[1] == VoxelClass.UNKNOWN
    # Blocks grow per observed place, not with the distance between places.
    assert per_frame[2] < 4 * per_frame[0]
    assert m.nbytes < 40 * m.observed_voxel_count() + 4 * 10**6
    idx = m.world_to_index(np.array([[1000.05, 1.25, -999.95]]))
    np.testing.assert_allclose(m.index_to_world(idx), [[1000.05, 1.25, -999.95]], atol=1e-9)


def test_max_integration_range_truncates_far_returns():
    intr = CameraIntrinsics.from_hfov(32, 24, 60.0)
    pose = camera_pose([0.05, 0.0, 0.05], 0.0, 1.25)
    depth = np.full((24, 32), 3.0, dtype=np.float32)
    m = OccupancyMap(OccupancyConfig(max_integration_range=2.0))
    m.integrate(depth, intr, pose)
    idx, lo = m.observed_voxels()
    assert np.all(lo < 0)
    assert np.linalg.norm(m.index_to_world(idx) - pose[:3, 3], axis=1).max() <= 2.0 + math.sqrt(3) * S


def test_navigability_2d_marks_obstacles_free_and_unknown():
    intr = CameraIntrinsics.from_hfov(160, 120, 79.0)
    m = OccupancyMap()
    box = ((0.8, 0.0, -0.6), (1.2, 0.9, -0.2))
    for k in range(12):
        pose = camera_pose([0.0, 0.0, 0.0], k * math.pi / 6, 1.25)
        m.integrate(render_box_room(intr, pose, (-2, 0, -2), (2, 2.5, 2), obstacles=[box]), intr, pose)
    nav = m.navigability_2d(0.0)
    assert nav.resolution == S
    cells = nav.world_to_cell(np.array([[1.0, 0, -0.4], [0.0, 0, 0.5], [-1.5, 0, 1.0], [1.95, 0, 0.0],
                                        [9.0, 0, 9.0]]))
    inside = (cells >= 0).all(1) & (cells < nav.grid.shape).all(1)
    vals = [nav.grid[c[0], c[1]] if ok else VoxelClass.UNKNOWN for c, ok in zip(cells, inside, strict=True)]
    assert vals[0] == VoxelClass.OCCUPIED  # the box
    assert vals[1] == VoxelClass.FREE
    assert vals[2] == VoxelClass.FREE
    assert vals[3] == VoxelClass.OCCUPIED  # the wall at x = 2
    assert vals[4] == VoxelClass.UNKNOWN
    np.testing.assert_allclose(nav.cell_to_world(cells[:1])[0, [0, 2]], [1.05, -0.35], atol=1e-9)
    # A window: same classes where it overlaps the full grid, UNKNOWN outside the map.
    win = m.navigability_2d(0.0, xz_bounds=(0.5, -1.0, 3.0, 0.5))
    assert win.grid.shape == (26, 16)
    np.testing.assert_allclose(win.origin, [0.5, -1.0], atol=1e-9)
    wc = win.world_to_cell(np.array([[1.0, 0, -0.4], [2.9, 0, 0.0]]))
    assert win.grid[wc[0, 0], wc[0, 1]] == VoxelClass.OCCUPIED
    assert win.grid[wc[1, 0], wc[1, 1]] == VoxelClass.UNKNOWN
    full_cells = nav.world_to_cell(win.cell_to_world(np.argwhere(np.ones(win.grid.shape, bool))))
    ok = (full_cells >= 0).all(1) & (full_cells < nav.grid.shape).all(1)
    np.testing.assert_array_equal(win.grid.ravel()[ok], nav.grid[full_cells[ok, 0], full_cells[ok, 1]])


def test_set_log_odds_and_classify():
    m = OccupancyMap()
    idx = np.array([[0, 0, 0], [100, -3, 7], [-50, 2, -9]])
    m.set_log_odds(idx, [-1.0, 2.0, 0.0])
    np.testing.assert_array_equal(m.classify_index(idx), [VoxelClass.FREE, VoxelClass.OCCUPIED,
                                                         VoxelClass.UNKNOWN])
    assert m.observed_voxel_count() == 2
    with pytest.raises(ValueError):
        m.set_log_odds(idx, [1.0])


@pytest.mark.parametrize("hit_stride", [1, 3])
def test_threaded_integration_builds_the_serial_map(hit_stride):
    """The threaded kernel (rows, then volume slabs, over numba's threads) gives the serial
    map exactly: values, block slot order, change stamps and update counts; also with a hit
    stride that does not divide the image height, and with returns beyond r_max (the
    enlarged second volume)."""
    import numba

    intr = CameraIntrinsics.from_hfov(64, 47, 80.0)
    cfgs = {p: OccupancyConfig(r_max=1.5, hit_stride=hit_stride, parallel=p) for p in (False, True)}
    maps = {p: OccupancyMap(c) for p, c in cfgs.items()}
    threads = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        for k in range(6):
            pose = _pose([0.05 + 0.2 * k, 1.1, -0.1 * k], yaw=0.4 * k, pitch=0.1, roll=0.02)
            d = render_box_room(intr, pose, (-1.9, 0.0, -2.3), (2.1, 2.4, 1.7), r_max=1.5 if k % 2 else 10.0,
                                obstacles=[((0.2, 0.0, -0.9), (0.6, 0.7, -0.5))])
            counts = [maps[p].integrate(d, intr, pose) for p in (False, True)]
            assert counts[0] == counts[1] > 0
    finally:
        numba.set_num_threads(threads)
    a, b = maps[False], maps[True]
    assert a.update_count == b.update_count
    np.testing.assert_array_equal(a.block_coords(), b.block_coords())
    np.testing.assert_array_equal(a.block_log_odds(), b.block_log_odds())
    np.testing.assert_array_equal(a.changed_blocks(2), b.changed_blocks(2))


def test_frame_bounds_equal_the_numpy_frustum_corners():
    """The numba frustum AABB equals the plain numpy one (camera centre and the four image
    corners at depth zmax, floored, widened by one voxel) on random poses and depths."""
    from scipy.spatial.transform import Rotation

    intr = CameraIntrinsics.from_hfov(640, 480, 79.0)
    m = OccupancyMap()
    rng = np.random.default_rng(11)
    for k in range(300):
        rot = Rotation.random(random_state=k).as_matrix()
        t = rng.normal(0.0, 30.0, 3)
        zmax = float(rng.uniform(0.2, 12.0))
        uu, vv = np.meshgrid([-0.5, intr.width - 0.5], [-0.5, intr.height - 0.5])
        x = (uu.ravel() - intr.cx) / intr.fx * zmax
        y = (vv.ravel() - intr.cy) / intr.fy * zmax
        pts = np.vstack([np.stack([x, y, np.full(4, zmax)], axis=-1) @ rot.T + t, t[None]])
        lo = np.floor(pts.min(axis=0) / S).astype(np.int64) - 1
        hi = np.floor(pts.max(axis=0) / S).astype(np.int64) + 1
        got_lo, got_hi = m._frustum_voxel_bounds(intr, np.ascontiguousarray(rot), t, zmax)
        np.testing.assert_array_equal(got_lo, lo)
        np.testing.assert_array_equal(got_hi, hi)
