"""Rasteriser backend: agreement with the Open3D ray cast on real houses, analytic scenes, clipping.

The Open3D ray cast (``backend="raycast"``) is the brute-force reference: the
rasteriser samples the same pixel centres, so the two must agree everywhere
except at triangle edges, where rounding decides which side a pixel centre
falls on.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest

from r2f.geometry import camera_pose, pixel_rays_camera
from r2f.housegen.house import generate_house
from r2f.scene.config import SceneConfig
from r2f.scene.model import MeshBuilder, Scene
from r2f.scene.procthor import load_scene
from r2f.sim.config import RENDER_BACKENDS, RenderConfig
from r2f.sim.navigation import NavGrid
from r2f.sim.renderer import Frame, Renderer
from tests.sim.houses import SHARED_HOUSES, mesh_scene

W, H = 320, 240
"""Test resolution: big enough for thin furniture edges, small enough for a fast ray-cast reference."""


# ----------------------------------------------------------------------------- helpers


def _pair(scene: Scene, cfg: RenderConfig) -> tuple[Renderer, Renderer]:
    return (
        Renderer(scene, dataclasses.replace(cfg, backend="raster")),
        Renderer(scene, dataclasses.replace(cfg, backend="raycast")),
    )


def _agreement(a: Frame, b: Frame, cfg: RenderConfig) -> dict[str, float]:
    """Fractions of pixels on which raster frame ``a`` agrees with ray-cast frame ``b``."""
    same = a.semantic == b.semantic
    both = np.isfinite(a.depth) & np.isfinite(b.depth)
    rel = np.abs(a.depth[both] - b.depth[both]) / b.depth[both]
    # Where the same instance is seen, inf / nan may differ only within rounding of r_max / r_min.
    ref = np.where(np.isfinite(b.depth), b.depth, np.where(np.isfinite(a.depth), a.depth, np.nan))
    near_limit = (np.abs(ref - cfg.r_max) < 1e-3 * cfg.r_max) | (np.abs(ref - cfg.r_min) < 1e-3 * cfg.r_max)
    mask_diff = (np.isinf(a.depth) != np.isinf(b.depth)) | (np.isnan(a.depth) != np.isnan(b.depth))
    return {
        "semantic": float(same.mean()),
        "depth": float((rel <= 1e-3).mean()) if both.any() else 1.0,
        "mask_same_instance": float(1.0 - (mask_diff & same & ~near_limit).mean()),
        "mask": float(1.0 - mask_diff.mean()),
        "rgb_same_instance": float((a.rgb[same] == b.rgb[same]).all(axis=1).mean()) if same.any() else 1.0,
    }


def _assert_agree(a: Frame, b: Frame, cfg: RenderConfig, what: str) -> dict[str, float]:
    ag = _agreement(a, b, cfg)
    assert a.rgb.shape == b.rgb.shape and a.rgb.dtype == np.uint8
    assert a.depth.dtype == np.float32 and a.semantic.dtype == np.int32
    assert ag["semantic"] >= 0.99, (what, ag)
    assert ag["depth"] >= 0.99, (what, ag)
    assert ag["mask"] >= 0.99, (what, ag)
    assert ag["mask_same_instance"] >= 0.999, (what, ag)
    assert ag["rgb_same_instance"] >= 0.999, (what, ag)
    return ag


def _yaw_facing(d_xz: np.ndarray) -> float:
    """Heading whose forward vector is the floor-plane direction ``d_xz`` (x, z)."""
    return math.atan2(-float(d_xz[0]), -float(d_xz[1]))


def _house_poses(scene: Scene, grid: NavGrid, cam_h: float) -> list[tuple[str, np.ndarray]]:
    """Named poses: turning at the start, hugging walls, inside the most furnished room."""
    poses: list[tuple[str, np.ndarray]] = []
    assert scene.start_position is not None
    start = grid.snap_to_navigable(scene.start_position)
    for k in range(4):
        poses.append((f"start yaw {k}", camera_pose(start, 2 * math.pi * k / 4 + 0.3, cam_h)))
    # Next to walls: 5 cm in front of the middle of a solid stretch of an interior wall
    # copy (inside its room), facing the wall, looking along it (grazing), and
    # diagonally into the wall.
    spots = []
    for w in sorted(scene.walls, key=lambda w: w.wall_id):
        solid = [r for r in w.solid_rectangles() if r[2] <= cam_h <= r[3] and r[1] - r[0] > 1.0]
        if solid and not w.is_exterior and np.linalg.norm(w.offset) > 0:
            u0, u1 = max(solid, key=lambda r: r[1] - r[0])[:2]
            spots.append((w, 0.5 * (u0 + u1)))
    assert len(spots) >= 3
    for w, u in spots[:3]:
        n = w.offset / np.linalg.norm(w.offset)  # towards the wall's own room
        mid = w.start + w.offset + w.direction * u
        p = np.array([mid[0] + 0.05 * n[0], w.floor_y, mid[1] + 0.05 * n[1]])
        poses.append((f"{w.wall_id} facing", camera_pose(p, _yaw_facing(-n), cam_h)))
        poses.append((f"{w.wall_id} along", camera_pose(p, _yaw_facing(w.direction), cam_h)))
        poses.append((f"{w.wall_id} corner", camera_pose(p, _yaw_facing(w.direction - n), cam_h)))
    # The room with the most objects, from its navigable point nearest the centroid.
    room_id, _ = Counter(o.room_id for o in scene.objects if o.room_id).most_common(1)[0]
    room = next(r for r in scene.rooms if r.room_id == room_id)
    c = room.polygon.mean(axis=0)
    p = grid.snap_to_navigable(np.array([c[0], room.floor_y, c[1]]))
    for k in range(4):
        poses.append((f"{room_id} furnished {k}", camera_pose(p, 2 * math.pi * k / 4, cam_h)))
    # Looking down at furniture from above (a tilted camera sees many box edges).
    tilt = camera_pose(p, 0.0, cam_h)
    a = math.radians(35.0)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])
    tilt[:3, :3] = tilt[:3, :3] @ rx
    poses.append((f"{room_id} tilted", tilt))
    return poses


# ----------------------------------------------------------------------------- real houses


@pytest.mark.parametrize(
    ("seed", "cfg"),
    [
        (0, RenderConfig(width=W, height=H)),
        (3, RenderConfig(width=W, height=H)),
        (5, RenderConfig(width=W, height=H, r_max=5.0, r_min=0.5)),  # habitat-like range: nan mask too
    ],
)
def test_raster_matches_raycast_on_generated_houses(seed: int, cfg: RenderConfig) -> None:
    scene = load_scene(generate_house(seed, n_rooms=6), config=SceneConfig())
    grid = NavGrid(scene)
    raster, raycast = _pair(scene, cfg)
    poses = _house_poses(scene, grid, 1.25)
    worst = 1.0
    for what, pose in poses:
        a, b = raster.render(pose), raycast.render(pose)
        ag = _assert_agree(a, b, cfg, what)
        worst = min(worst, ag["semantic"])
        if "facing" in what:
            # The wall fills the view, closer than 0.5 m (nan where that is below r_min).
            assert (np.isnan(a.depth) | (a.depth < 0.5)).mean() > 0.9, what
    if cfg.r_min > 0:
        assert any(np.isnan(raster.render(p).depth).any() for _, p in poses)
    assert worst >= 0.99


@pytest.mark.skipif(not SHARED_HOUSES.is_file(), reason="shared ProcTHOR houses not present")
def test_raster_matches_raycast_on_a_procthor_house() -> None:
    scene = load_scene(f"{SHARED_HOUSES}#0")
    cfg = RenderConfig(width=W, height=H)
    raster, raycast = _pair(scene, cfg)
    for what, pose in _house_poses(scene, NavGrid(scene), 1.25):
        _assert_agree(raster.render(pose), raycast.render(pose), cfg, what)


# ----------------------------------------------------------------------------- constructed scenes


def test_quad_facing_the_camera_has_its_analytic_depth_and_footprint() -> None:
    # Quad at world z = 2 in front of an identity pose (camera looks along +z). Its
    # edges sit between pixel centres, so coverage is unambiguous.
    cfg = RenderConfig(width=64, height=48, r_max=10.0)
    b = MeshBuilder()
    z = 2.0
    b.add(
        [[-0.5, -0.3, z], [0.6, -0.3, z], [0.6, 0.4, z], [-0.5, 0.4, z]],
        [[0, 1, 2], [0, 2, 3]],
        7,
        (100, 150, 200),
    )
    raster, raycast = _pair(mesh_scene(b), cfg)
    f = raster.render(np.eye(4))
    rays = pixel_rays_camera(raster.intrinsics).astype(np.float64)
    x, y = rays[..., 0] * z, rays[..., 1] * z
    inside = (x > -0.5) & (x < 0.6) & (y > -0.3) & (y < 0.4)
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(f.semantic, np.where(inside, 7, -1))
    np.testing.assert_allclose(f.depth[inside], z, rtol=1e-6)
    assert np.isinf(f.depth[~inside]).all()
    assert (f.rgb[~inside] == cfg.sky_color).all()
    assert (f.rgb[inside] == raster._rgb_table[0]).all()
    g = raycast.render(np.eye(4))
    np.testing.assert_array_equal(f.semantic, g.semantic)
    np.testing.assert_array_equal(f.rgb, g.rgb)


def test_slanted_plane_depth_is_perspective_correct() -> None:
    # Plane z = 2 + 0.8 x seen obliquely: depth along pixel ray r = (rx, ry, 1) is
    # z = 2 / (1 - 0.8 rx), not linear in the pixel coordinates.
    cfg = RenderConfig(width=80, height=60, r_max=50.0)
    b = MeshBuilder()
    xs = np.array([-2.0, 1.5])
    zs = 2.0 + 0.8 * xs
    b.add(
        [[xs[0], -2, zs[0]], [xs[1], -2, zs[1]], [xs[1], 2, zs[1]], [xs[0], 2, zs[0]]],
        [[0, 1, 2], [0, 2, 3]],
        3,
        (90, 90, 90),
    )
    raster, raycast = _pair(mesh_scene(b), cfg)
    f = raster.render(np.eye(4))
    rays = pixel_rays_camera(raster.intrinsics).astype(np.float64)
    expected = 2.0 / (1.0 - 0.8 * rays[..., 0])
    hit = f.semantic == 3
    assert hit.mean() > 0.5
    np.testing.assert_allclose(f.depth[hit], expected[hit], rtol=1e-5)
    _assert_agree(f, raycast.render(np.eye(4)), cfg, "slanted")


@pytest.mark.parametrize("yaw", [0.0, 0.4, -1.2, math.pi])
def test_geometry_straddling_the_camera_plane_is_clipped(yaw: float) -> None:
    # A floor 1.25 m below the camera and a side wall 0.3 m to the right, both
    # running from 5 m behind to 5 m in front: every triangle crosses z = 0.
    cfg = RenderConfig(width=96, height=72, r_max=100.0)
    b = MeshBuilder()
    b.add([[-5, 0, -5], [5, 0, -5], [5, 0, 5], [-5, 0, 5]], [[0, 1, 2], [0, 2, 3]], 1, (120, 120, 120))
    b.add(
        [[0.3, 0, -5], [0.3, 0, 5], [0.3, 2.5, 5], [0.3, 2.5, -5]], [[0, 1, 2], [0, 2, 3]], 2, (200, 80, 80)
    )
    scene = mesh_scene(b)
    raster, raycast = _pair(scene, cfg)
    pose = camera_pose([0.0, 0.0, 0.0], yaw, 1.25)
    f, g = raster.render(pose), raycast.render(pose)
    _assert_agree(f, g, cfg, f"straddle yaw {yaw}")
    # Analytic: first hit along each pixel ray of the two planes, bounded to the quads.
    rays = pixel_rays_camera(raster.intrinsics).reshape(-1, 3).astype(np.float64) @ pose[:3, :3].T
    o = pose[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = (0.0 - o[1]) / rays[:, 1]
        t_wall = (0.3 - o[0]) / rays[:, 0]
    pf, pw = o + t_floor[:, None] * rays, o + t_wall[:, None] * rays
    ok_f = (t_floor > 0) & (np.abs(pf[:, 0]) <= 5) & (np.abs(pf[:, 2]) <= 5) & (pf[:, 0] <= 0.3)
    ok_w = (t_wall > 0) & (np.abs(pw[:, 2]) <= 5) & (pw[:, 1] >= 0) & (pw[:, 1] <= 2.5)
    t = np.minimum(np.where(ok_f, t_floor, np.inf), np.where(ok_w, t_wall, np.inf)).reshape(f.depth.shape)
    hit = np.isfinite(t) & (f.semantic >= 0)
    assert hit.mean() > 0.3
    np.testing.assert_allclose(f.depth[hit], t[hit], rtol=1e-5)
    assert (np.isfinite(t) == (f.semantic >= 0)).mean() > 0.99


def test_triangle_with_vertices_behind_the_camera() -> None:
    # One vertex behind, two in front; then two behind, one in front (both clipping cases).
    cfg = RenderConfig(width=64, height=48, r_max=100.0)
    for tri in (
        [[-1.0, -0.5, -1.0], [1.5, -0.6, 3.0], [-1.2, 0.7, 2.5]],
        [[-1.0, -0.5, -1.0], [1.5, -0.6, -2.0], [0.1, 0.2, 2.5]],
    ):
        b = MeshBuilder()
        b.add(tri, [[0, 1, 2]], 5, (10, 200, 10))
        raster, raycast = _pair(mesh_scene(b), cfg)
        f, g = raster.render(np.eye(4)), raycast.render(np.eye(4))
        assert (f.semantic == 5).mean() > 0.05
        _assert_agree(f, g, cfg, "behind")


def test_a_finely_split_wall_has_no_cracks() -> None:
    # A 4 m x 3 m wall in front of the camera as a jittered 24 x 18 grid of triangles:
    # every pixel it covers must be drawn (shared edges rasterise consistently).
    cfg = RenderConfig(width=128, height=96, r_max=100.0)
    rng = np.random.default_rng(0)
    nx, ny = 24, 18
    gx, gy = np.meshgrid(np.linspace(-2, 2, nx + 1), np.linspace(-1.5, 1.5, ny + 1))
    jitter = rng.uniform(-0.04, 0.04, size=(2, *gx.shape))
    jitter[:, [0, -1], :] = 0
    jitter[:, :, [0, -1]] = 0
    x, y = gx + jitter[0], gy + jitter[1]
    v = np.stack([x, y, 1.0 + 0.3 * x], axis=-1).reshape(-1, 3)  # slanted, so depths vary
    idx = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
    a, b_, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    tris = np.concatenate([np.stack([a, b_, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    mb = MeshBuilder()
    mb.add(v, tris, 9, (50, 60, 70))
    raster, raycast = _pair(mesh_scene(mb), cfg)
    f = raster.render(np.eye(4))
    assert (f.semantic == 9).all() and np.isfinite(f.depth).all()
    _assert_agree(f, raycast.render(np.eye(4)), cfg, "split wall")


def test_empty_scene_and_geometry_behind_the_camera_give_sky() -> None:
    cfg = RenderConfig(width=40, height=30)
    behind = MeshBuilder()
    behind.add([[-1, -1, -2], [1, -1, -2], [0, 1, -2]], [[0, 1, 2]], 4, (1, 2, 3))
    for scene in (mesh_scene(MeshBuilder(), "empty"), mesh_scene(behind, "behind")):
        for backend in RENDER_BACKENDS:
            f = Renderer(scene, dataclasses.replace(cfg, backend=backend)).render(np.eye(4))
            assert (f.semantic == -1).all() and np.isinf(f.depth).all(), (scene.name, backend)
            assert (f.rgb == np.asarray(cfg.sky_color, np.uint8)).all()


def test_r_max_clips_depth_only_and_r_min_writes_nan() -> None:
    # A floor receding to 9 m (the lowest pixel row sees it at 1.65 m): near part nan
    # (r_min), far part inf (r_max), semantics everywhere.
    b = MeshBuilder()
    b.add([[-3, 1, 1], [3, 1, 1], [3, 1, 9], [-3, 1, 9]], [[0, 1, 2], [0, 2, 3]], 6, (5, 5, 5))
    cfg = RenderConfig(width=64, height=48, r_max=4.0, r_min=2.0)
    raster, raycast = _pair(mesh_scene(b), cfg)
    f, g = raster.render(np.eye(4)), raycast.render(np.eye(4))
    hit = f.semantic == 6
    assert np.isinf(f.depth[hit]).any() and np.isnan(f.depth[hit]).any() and np.isfinite(f.depth[hit]).any()
    d = f.depth[np.isfinite(f.depth)]
    assert d.min() >= 2.0 and d.max() <= 4.0
    _assert_agree(f, g, cfg, "range")


def test_backend_is_validated() -> None:
    scene = mesh_scene(MeshBuilder())
    with pytest.raises(ValueError, match="'opengl'"):
        Renderer(scene, RenderConfig(backend="opengl"))
    with pytest.raises(ValueError, match="raster_near must be in"):
        Renderer(scene, RenderConfig(raster_near=0.0))
    assert RenderConfig().backend in RENDER_BACKENDS
