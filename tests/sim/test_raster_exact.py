"""The rasteriser's speed-ups change no pixel: off-screen culling, the final write, the z-buffer reset.

References are the unculled fill (``cull=False``, the row loop alone decides coverage), a numpy
lookup for the final write, and the Open3D ray cast for whole frames.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

from r2f.scene.model import MeshBuilder
from r2f.sim import rasterizer as R
from r2f.sim.config import RenderConfig
from r2f.sim.rasterizer import Rasterizer, _fill_polygon, _off_screen_sideways, _write_frame, pack_rgb
from r2f.sim.renderer import Renderer
from tests.sim.houses import mesh_scene

H, W, TOL = 48, 64, 1e-6


def _fill(pu: list[float], pv: list[float], cull: bool) -> tuple[np.ndarray, np.ndarray]:
    """One polygon filled into a fresh z-buffer with a constant inverse depth of 1."""
    inv_z = np.zeros((H, W))
    tri_id = np.full((H, W), 99, np.int32)
    u, v = np.asarray(pu, np.float64), np.asarray(pv, np.float64)
    _fill_polygon(u, v, len(u), 0.0, 0.0, 1.0, 0, TOL, inv_z, tri_id, np.empty((4, 4)), cull)
    return inv_z, tri_id


def _culled(pu: list[float], pv: list[float]) -> bool:
    """What the cull decides for a polygon, with the row range _fill_polygon gives it."""
    u, v = np.asarray(pu, np.float64), np.asarray(pv, np.float64)
    vmin, vmax = float(v.min()), float(v.max())
    r0 = max(int(np.ceil(vmin - TOL)), 0)
    r1 = min(int(np.floor(vmax + TOL)), H - 1)
    return bool(_off_screen_sideways(u, v, len(u), vmin, vmax, r0, r1, W, TOL))


def _assert_same_fill(pu: list[float], pv: list[float]) -> None:
    a, b = _fill(pu, pv, True), _fill(pu, pv, False)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]), (pu, pv)


# Polygons in pixel coordinates (u right, v down) on a 64 x 48 image: name, u, v, culled?
CASES = [
    ("left", [-30.0, -2.0, -10.0], [5.0, 20.5, 40.2], True),
    ("right", [70.0, 90.0, 66.0], [3.3, 10.0, 30.7], True),
    ("left, huge", [-1e7, -3.0, -2e5], [-100.0, 1e6, 20.0], True),
    ("above", [10.0, 50.0, 30.0], [-9.0, -4.0, -1.5], False),  # rejected by the row range
    ("below", [10.0, 50.0, 30.0], [49.0, 60.0, 52.5], False),
    ("straddling the left border", [-20.0, 5.0, -3.0], [4.0, 20.0, 30.0], False),
    ("straddling a corner", [-20.0, 8.0, 70.0], [-8.0, 3.0, -2.0], False),
    ("covering the image", [-1e3, 1e3, 0.0], [-1e3, -1e3, 1e3], False),
    ("vertex exactly at -tol", [-TOL, -30.0, -40.0], [10.5, 2.5, 30.5], False),
    ("vertex exactly at w - 1 + tol", [W - 1 + TOL, 80.0, 90.0], [10.5, 2.5, 30.5], False),
    ("vertex just inside the margin", [-TOL - 1e-12, -30.0, -40.0], [10.5, 2.5, 30.5], False),
    ("vertex just past the margin", [-TOL - 1e-7, -30.0, -40.0], [10.5, 2.5, 30.5], True),
    ("quad from near-plane clipping, left", [-200.0, -1.5, -1.2, -900.0], [10.0, 11.0, 35.0, 40.0], True),
    ("flat (all v equal)", [-30.0, -20.0, -10.0], [12.0, 12.0, 12.0], False),
    ("vertex row within tol above an integer", [-30.0, -2.0, -10.0], [7.0 + 0.5e-6, 20.0, 30.0], False),
    ("non-finite vertex", [-30.0, -np.inf, -10.0], [5.0, 20.0, 30.0], False),
]


@pytest.mark.parametrize(("name", "pu", "pv", "culled"), CASES, ids=[c[0] for c in CASES])
def test_cull_decision_and_the_same_pixels_as_the_unculled_fill(
    name: str, pu: list[float], pv: list[float], culled: bool
) -> None:
    assert _culled(pu, pv) == culled, name
    _assert_same_fill(pu, pv)
    if culled:
        assert (_fill(pu, pv, False)[1] == 99).all(), name  # the row loop finds nothing either


def test_a_sliver_beside_the_image_that_the_row_loop_paints_is_not_culled() -> None:
    # Every vertex lies 5+ pixels left of column 0, but the apex sits 0.5e-6 below row 10
    # (within the edge tolerance), so row 10 extrapolates both near-horizontal edges from
    # the apex and their crossing lands on column 20: the row loop paints one pixel there.
    # A cull on the vertices' u alone would lose it; the extrapolated-row guard keeps it.
    av, au, dv = 10.0 + 0.5e-6, -5.0, 1e-3
    slope = (20.0 - au) / (10.0 - av)
    pu = [au, au + slope * dv, au + (slope + 2.0) * dv]
    pv = [av, av + dv, av + dv]
    assert max(pu) < -TOL - 1.0
    _, painted = _fill(pu, pv, False)
    assert np.argwhere(painted == 0).tolist() == [[10, 20]]
    assert not _culled(pu, pv)
    _assert_same_fill(pu, pv)


def test_random_polygons_around_the_borders_fill_the_same_pixels_culled_or_not() -> None:
    rng = np.random.default_rng(7)
    n_culled = 0
    for i in range(3000):
        n = 3 if i % 3 else 4
        side = rng.integers(4)
        # Centres around each border, spreads from slivers to huge, some snapped near the
        # tolerance band of the border columns and near integer rows.
        cu = [
            -rng.exponential(8.0),
            W - 1 + rng.exponential(8.0),
            rng.uniform(-5, W + 5),
            rng.uniform(-5, W + 5),
        ][side]
        cv = rng.uniform(-10, H + 10)
        spread = 10.0 ** rng.uniform(-7, 4)
        pu = cu + spread * rng.standard_normal(n)
        pv = cv + spread * rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 1)
        if rng.random() < 0.2:
            pu[rng.integers(n)] = rng.choice([-TOL, W - 1 + TOL, -TOL - 2e-9, W - 1 + TOL + 2e-9])
        if rng.random() < 0.2:
            pv[rng.integers(n)] = np.round(pv[0]) + rng.choice([-0.5e-6, 0.5e-6, 0.0])
        if n == 4:  # keep the quad convex: sort its vertices by angle around the centre
            order = np.argsort(np.arctan2(pv - pv.mean(), pu - pu.mean()))
            pu, pv = pu[order], pv[order]
        n_culled += _culled(list(pu), list(pv))
        _assert_same_fill(list(pu), list(pv))
    assert n_culled > 500  # the cull was exercised


# ----------------------------------------------------------------------------- whole frames


def _cam_point(u: float, v: float, z: float, r: Renderer) -> list[float]:
    """The camera-frame (= world, identity pose) point at depth ``z`` on pixel ``(u, v)``'s ray."""
    k = r.intrinsics
    return [(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z]


@pytest.mark.parametrize(("width", "height"), [(64, 48), (61, 47)])
def test_constructed_triangles_beside_behind_and_across_the_image(width: int, height: int) -> None:
    cfg = RenderConfig(width=width, height=height, r_max=6.0)
    probe = Renderer(mesh_scene(MeshBuilder(), "cull"), cfg)
    w, h = width, height
    tris = [
        [(-40, 5, 2.0), (-3, 20, 2.5), (-15, 40, 3.0)],  # fully left
        [(w + 3, 5, 2.0), (w + 40, 20, 2.5), (w + 9, 40, 3.0)],  # fully right
        [(10, -30, 2.0), (50, -3, 2.5), (30, -10, 3.0)],  # fully above
        [(10, h + 3, 2.0), (50, h + 30, 2.5), (30, h + 9, 3.0)],  # fully below
        [(-20, 4, 1.5), (15, 25, 2.0), (-5, 44, 1.8)],  # straddling the left border
        [(w - 10, -8, 2.2), (w + 30, 20, 4.0), (w - 4, h + 5, 2.6)],  # across the right border
        [(-0.5, 10, 2.0), (-0.5, 30, 2.0), (-30, 20, 2.0)],  # edge on the pixel-centre column -0.5
        [(w - 0.5, 10, 2.0), (w - 0.5, 30, 2.0), (w + 30, 20, 2.0)],
        [(5, 5, 3.0), (w - 5, 10, 5.0), (20, h - 5, 4.0)],  # inside
        [(-1e4, h / 2, 2.0), (1e4, h / 2 - 1, 2.0), (0, 1e4, 2.0)],  # covering most of it
    ]
    b = MeshBuilder()
    for i, tri in enumerate(tris):
        b.add([_cam_point(u, v, z, probe) for u, v, z in tri], [[0, 1, 2]], i + 1, (20 * i, 100, 200))
    # Behind the camera, partly behind (clipped to a quad that leaves the image sideways),
    # and crossing the camera plane beside the image.
    b.add([[-1, -1, -2], [1, -1, -2], [0, 1, -3]], [[0, 1, 2]], 20, (1, 2, 3))
    b.add([[-3.0, -0.2, -1.0], [-2.0, 0.3, 1.0], [-2.5, 0.5, 0.5]], [[0, 1, 2]], 21, (4, 5, 6))
    b.add([[2.0, -0.5, -1.0], [2.5, 0.5, 1.5], [0.2, 0.1, 1.0]], [[0, 1, 2]], 22, (7, 8, 9))
    scene = mesh_scene(b, "cull")
    r = Renderer(scene, cfg)._rasterizer
    assert r is not None
    unculled = Rasterizer(
        r._vertices,
        r._triangles,
        r._rgb_table,
        r._sem_table,
        r.intrinsics,
        r._near,
        r._tol,
        0.0,
        r._r_max,
        cull=False,
    )
    raycast = Renderer(scene, dataclasses.replace(cfg, backend="raycast"))
    for pose in (np.eye(4), _rot_y(0.2), _rot_y(-0.35)):
        culled_frame, unculled_frame = r.render(pose), unculled.render(pose)
        for x, y in zip(culled_frame, unculled_frame, strict=True):
            assert np.array_equal(x, y, equal_nan=True)
        assert (culled_frame[2] == raycast.render(pose).semantic).mean() > 0.99
    sem = r.render(np.eye(4))[2]
    assert not np.isin([1, 2, 3, 4, 20, 21], sem).any()  # beside / behind: nothing drawn
    assert np.isin([5, 6, 9, 10], sem).all()


def _rot_y(a: float) -> np.ndarray:
    """Camera-to-world pose at the origin turned by ``a`` about the camera's y axis."""
    p = np.eye(4)
    p[0, 0], p[0, 2], p[2, 0], p[2, 2] = np.cos(a), np.sin(a), -np.sin(a), np.cos(a)
    return p


# ----------------------------------------------------------------------------- final write


@pytest.mark.parametrize(("h", "w"), [(48, 64), (7, 13), (1, 3)])
@pytest.mark.parametrize("little_endian", [True, False])
def test_final_write_matches_a_numpy_lookup_and_clears_the_z_buffer(
    h: int, w: int, little_endian: bool
) -> None:
    if little_endian and sys.byteorder != "little":
        pytest.skip("the word path needs a little-endian machine")
    rng = np.random.default_rng(3)
    n_tri = 50
    rgb_table = rng.integers(0, 256, (n_tri + 1, 3)).astype(np.uint8)
    sem_table = rng.integers(-1, 30, n_tri + 1).astype(np.int32)
    tri_id = rng.integers(0, n_tri + 1, (h, w)).astype(np.int32)
    inv_z = np.where(tri_id == n_tri, 0.0, 10.0 ** rng.uniform(-2, 2, (h, w)))
    inv_z.flat[:3] = [np.inf, 1 / 3.5, 1 / 0.5]  # depth 0, exactly r_max, exactly r_min
    tri_id.flat[:3] = 0
    r_min, r_max = 0.5, 3.5
    z = 1.0 / np.where(inv_z > 0, inv_z, 1.0)
    want_depth = np.where(
        tri_id == n_tri, np.inf, np.where(z > r_max, np.inf, np.where(z < r_min, np.nan, z))
    )
    rgb = np.empty((h, w, 3), np.uint8)
    depth = np.empty((h, w), np.float32)
    sem = np.empty((h, w), np.int32)
    iz, ti = inv_z.copy(), tri_id.copy()
    _write_frame(
        iz, ti, r_min, r_max, rgb_table, pack_rgb(rgb_table), little_endian, sem_table, rgb, depth, sem
    )
    np.testing.assert_array_equal(rgb, rgb_table[tri_id])
    np.testing.assert_array_equal(sem, sem_table[tri_id])
    # Exact: one IEEE division and one float32 rounding on both sides, on any x86-64 CPU.
    np.testing.assert_array_equal(depth, want_depth.astype(np.float32))
    assert (iz == 0).all() and (ti == n_tri).all()


def test_scratch_is_cleared_after_every_frame_and_after_a_failed_one(monkeypatch: pytest.MonkeyPatch) -> None:
    b = MeshBuilder()
    b.add([[-1, -1, 2], [1, -1, 2], [0, 1, 2]], [[0, 1, 2]], 3, (9, 9, 9))
    r = Renderer(mesh_scene(b, "cull"), RenderConfig(width=32, height=24))._rasterizer
    assert r is not None
    first = r.render(np.eye(4))
    assert (first[2] == 3).any()
    assert (r._inv_z == 0).all() and (r._tri_id == 1).all()

    def fails_part_way(*args: object) -> None:
        inv_z, tri_id = args[16], args[17]
        assert isinstance(inv_z, np.ndarray) and isinstance(tri_id, np.ndarray)
        inv_z[3:9] = 0.7
        tri_id[3:9] = 0
        raise ZeroDivisionError("stopped part-way")

    monkeypatch.setattr(R, "rasterize_frame", fails_part_way)
    with pytest.raises(ZeroDivisionError, match="part-way"):
        r.render(np.eye(4))
    monkeypatch.undo()
    assert (r._inv_z == 0).all() and (r._tri_id == 1).all()
    again = r.render(np.eye(4))
    for x, y in zip(first, again, strict=True):
        assert np.array_equal(x, y, equal_nan=True)
