"""Numba z-buffer rasteriser: the fast path of :class:`r2f.sim.renderer.Renderer`.

It produces the same images as the ray caster: pixel ``(u, v)`` samples the
camera ray through ``((u - cx) / fx, (v - cy) / fy, 1)`` (the pixel centres of
:func:`r2f.geometry.pixel_rays_camera`), every triangle is two-sided, and the
nearest triangle along that ray wins. Results differ from a ray cast only for
pixel centres within floating-point rounding of a triangle edge.

Per frame, :func:`rasterize_frame` (one numba kernel, one signature):

1. transforms the vertices into the camera frame (OpenCV axes: x right, y
   down, z forward) with the inverse of the camera-to-world pose;
2. clips each triangle against the near plane ``z = near`` (Sutherland-Hodgman:
   a triangle becomes a convex polygon of at most 4 vertices), because walls
   and floors pass behind the camera all the time and a vertex behind the
   camera has no meaningful projection;
3. fills the projected convex polygon row by row: on each pixel row the
   covered pixel span is the intersection of the polygon's edge half-planes,
   so no pixel outside the polygon is ever tested; polygons that provably
   cover no pixel because they lie wholly beside the image are skipped
   (:func:`_off_screen_sideways`; above / below the image the row range is empty);
4. keeps, per pixel, the largest inverse depth ``1 / z`` and the triangle that
   gave it. ``1 / z`` of a planar triangle is an affine function of the pixel
   coordinates, so it is evaluated exactly from the triangle's camera-frame
   plane (perspective-correct interpolation, with no error from clipping).
   The z-test of a span is written so that LLVM vectorises it;
5. writes rgb, depth and semantics from the triangle index through the
   renderer's lookup tables, with ``r_max`` / ``r_min`` applied to depth only,
   and clears the z-buffer behind it for the next frame (:func:`_write_frame`).

The speed-ups (vectorised span test, cull, branch-free final write, folded
z-buffer reset) change no pixel: ``benchmarks/side_by_side.py --what raster`` asserts
identical frames against the older kernel and ``tests/sim/test_raster_exact.py`` checks the
cull against the unculled fill.

Shared edges are rasterised consistently: an edge's crossing with a pixel row
is computed from its two end points in a canonical order (smaller ``(v, u)``
first) and clipped vertices are interpolated from the vertex in front of the
near plane, so two triangles sharing an edge compute bit-identical boundaries
and, with inclusive bounds, leave no cracks.
"""

from __future__ import annotations

import math
import sys

import numba as nb
import numpy as np
from numpy.typing import NDArray

from r2f.types import CameraIntrinsics

_jit = nb.njit(cache=True, nogil=True)
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")

_CULL_MARGIN = 1e-9
"""Relative margin (times ``1 + max |u|`` of a polygon, pixels) by which a polygon must lie
beyond the image's side columns, past the edge tolerance, to be culled: it only has to exceed
the few-ulp rounding of an edge crossing (about ``1e-15`` relative), so it changes no pixel."""


@_jit_inline
def _off_screen_sideways(
    pu: NDArray[np.float64],
    pv: NDArray[np.float64],
    n: int,
    vmin: float,
    vmax: float,
    r0: int,
    r1: int,
    w: int,
    tol: float,
) -> bool:
    """True where the row loop of :func:`_fill_polygon` would provably find every span empty
    because the polygon lies wholly left of column 0 or right of column ``w - 1``.

    Why it is exact: take a row ``v`` with ``vmin <= v <= vmax`` (``vmin < vmax``). The closed
    vertex loop climbs from ``vmin`` to ``vmax`` and comes back, so ``v`` lies in the
    closed v-range of an edge with ``dv > 0`` and of one with ``dv < 0``: one of them
    bounds the span on the right (``hi``), the other on the left (``lo``). Its crossing
    ``x = ou + (v - ov) * slope`` has ``0 <= v - ov <= ev - ov``, so in floating point it lies
    within a few ulps of its two end points' u (at most ``8 eps max|pu|`` outside them). So if
    every vertex has ``u < -(tol + margin)``, ``hi = min(.., x + tol) < 0 <= lo``; if every
    vertex has ``u > w - 1 + tol + margin``, ``lo > w - 1 >= hi``; the margin
    ``_CULL_MARGIN * (1 + max|pu|)`` is far above that rounding. Rows within ``tol`` beyond the
    extreme vertices extrapolate the edges (a near-horizontal edge's crossing can land
    anywhere), so a polygon with such a row, a flat one (``vmin == vmax``: no edges bound its
    span) or one with a non-finite vertex is never culled here.
    """
    if not (vmin < vmax and r0 >= vmin and r1 <= vmax):
        return False
    umin = math.inf
    umax = -math.inf
    big = 0.0
    for i in range(n):
        if not (math.isfinite(pu[i]) and math.isfinite(pv[i])):
            return False
        umin = min(umin, pu[i])
        umax = max(umax, pu[i])
        big = max(big, abs(pu[i]))
    margin = tol + _CULL_MARGIN * (1.0 + big)
    return umax < -margin or umin > (w - 1) + margin


@_jit_inline
def _fill_polygon(
    pu: NDArray[np.float64],
    pv: NDArray[np.float64],
    n: int,
    a_u: float,
    a_v: float,
    a_c: float,
    tri: int,
    tol: float,
    inv_z: NDArray[np.float64],
    tri_id: NDArray[np.int32],
    edges: NDArray[np.float64],
    cull: bool,
) -> None:
    """Z-test and write every pixel centre inside the convex polygon ``(pu, pv)[:n]``.

    ``1 / z = a_u * u + a_v * v + a_c`` over the polygon; a pixel takes the
    triangle ``tri`` where that exceeds the stored inverse depth. ``edges`` is (4, 4)
    scratch for the polygon's non-horizontal edges. ``cull``: skip polygons that
    :func:`_off_screen_sideways` proves cover no pixel (the same pixels either way).
    """
    h, w = inv_z.shape
    area2 = 0.0
    vmin = math.inf
    vmax = -math.inf
    for i in range(n):
        j = (i + 1) % n
        area2 += pu[i] * pv[j] - pu[j] * pv[i]
        vmin = min(vmin, pv[i])
        vmax = max(vmax, pv[i])
    if area2 == 0.0 or not (vmax >= -tol and vmin <= h - 1 + tol):
        return
    s = 1.0 if area2 > 0.0 else -1.0
    r0 = max(math.ceil(vmin - tol), 0)
    r1 = min(math.floor(vmax + tol), h - 1)
    if cull and _off_screen_sideways(pu, pv, n, vmin, vmax, r0, r1, w, tol):
        return
    # Per edge, once per polygon (not per row): start point, slope and side. Horizontal
    # edges bound the row range, not the span, and are left out.
    m = 0
    for i in range(n):
        j = (i + 1) % n
        dv = pv[j] - pv[i]
        if dv == 0.0:
            continue
        # Canonical end-point order so both triangles sharing the edge get the same crossing.
        if pv[i] < pv[j] or (pv[i] == pv[j] and pu[i] < pu[j]):
            ou, ov, eu, ev = pu[i], pv[i], pu[j], pv[j]
        else:
            ou, ov, eu, ev = pu[j], pv[j], pu[i], pv[i]
        edges[m, 0] = ou
        edges[m, 1] = ov
        edges[m, 2] = (eu - ou) / (ev - ov)
        # Interior: s * cross(edge, p - start) >= 0; its u coefficient is -s * dv.
        edges[m, 3] = 1.0 if s * dv < 0.0 else 0.0
        m += 1
    for v in range(r0, r1 + 1):
        lo = 0.0
        hi = float(w - 1)
        for e in range(m):
            x = edges[e, 0] + (v - edges[e, 1]) * edges[e, 2]
            if edges[e, 3] != 0.0:
                lo = max(lo, x - tol)
            else:
                hi = min(hi, x + tol)
        if lo > hi:
            continue
        u0 = math.ceil(lo)
        u1 = math.floor(hi)
        row = a_v * v + a_c
        # The span as row slices indexed from 0: with ``inv_z[v, u]`` and u from u0 (sign
        # unknown to LLVM) numba's negative-index wraparound kept the loop scalar; from 0
        # LLVM vectorises it (the z-test becomes a mask, the writes masked stores), with
        # the scalar arithmetic and comparison.
        z_span = inv_z[v, u0 : u1 + 1]
        t_span = tri_id[v, u0 : u1 + 1]
        for k in range(z_span.shape[0]):
            iz = a_u * (u0 + k) + row
            if iz > z_span[k]:
                z_span[k] = iz
                t_span[k] = tri


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _write_frame(
    inv_z: NDArray[np.float64],
    tri_id: NDArray[np.int32],
    r_min: float,
    r_max: float,
    rgb_table: NDArray[np.uint8],
    rgb_packed: NDArray[np.uint32],
    little_endian: bool,
    sem_table: NDArray[np.int32],
    rgb: NDArray[np.uint8],
    depth: NDArray[np.float32],
    semantic: NDArray[np.int32],
) -> None:
    """Depth, semantics and rgb of every pixel from the z-buffer and the triangle index;
    clears the z-buffer behind it (while its lines are in cache) for the next frame.

    Written so that LLVM vectorises it: one pass per output over the flat image (a loop that
    mixed the division, the table lookups and the byte stores stayed scalar: 1.4 ms against
    0.7 ms per 640x480 frame), and no no-hit branch: where no triangle was drawn the inverse
    depth is exactly 0 (it starts at 0 and is only replaced by larger values), so
    ``1 / 0 = inf`` (``error_model="numpy"``: no division check) lands in the ``z > r_max``
    case, or stays ``inf`` when ``r_max`` is ``inf``: the value of the explicit branch.
    """
    h, w = inv_z.shape
    n_pix = h * w
    ids = tri_id.reshape(n_pix)
    done = 0
    if little_endian:
        # Four pixels are 12 bytes, three little-endian words: r0 g0 b0 r1 | g1 b1 r2 g2 | b2 r3 g3 b3.
        quads = n_pix // 4
        words = rgb.reshape(n_pix * 3)[: 12 * quads].view(np.uint32)
        for q in range(quads):
            c0 = rgb_packed[ids[4 * q]]
            c1 = rgb_packed[ids[4 * q + 1]]
            c2 = rgb_packed[ids[4 * q + 2]]
            c3 = rgb_packed[ids[4 * q + 3]]
            words[3 * q] = c0 | (c1 << np.uint32(24))
            words[3 * q + 1] = (c1 >> np.uint32(8)) | (c2 << np.uint32(16))
            words[3 * q + 2] = (c2 >> np.uint32(16)) | (c3 << np.uint32(8))
        done = 4 * quads
    flat_rgb = rgb.reshape(n_pix, 3)
    for p in range(done, n_pix):
        k = ids[p]
        flat_rgb[p, 0] = rgb_table[k, 0]
        flat_rgb[p, 1] = rgb_table[k, 1]
        flat_rgb[p, 2] = rgb_table[k, 2]
    flat_inv_z = inv_z.reshape(n_pix)
    flat_depth = depth.reshape(n_pix)
    for p in range(n_pix):
        z = 1.0 / flat_inv_z[p]
        out = z
        if z < r_min:
            out = np.nan
        if z > r_max:  # after r_min: it wins, as in ``inf if z > r_max else (nan if ...)``
            out = np.inf
        flat_depth[p] = out
        flat_inv_z[p] = 0.0
    flat_sem = semantic.reshape(n_pix)
    no_hit = rgb_table.shape[0] - 1
    for p in range(n_pix):
        flat_sem[p] = sem_table[ids[p]]
        ids[p] = no_hit


def pack_rgb(rgb_table: NDArray[np.uint8]) -> NDArray[np.uint32]:
    """(N, 3) uint8 colours as (N,) uint32 ``r | g << 8 | b << 16`` (``rasterize_frame``'s rgb_packed)."""
    t = np.asarray(rgb_table, dtype=np.uint32).reshape(-1, 3)
    return np.ascontiguousarray(t[:, 0] | (t[:, 1] << 8) | (t[:, 2] << 16), dtype=np.uint32)


@_jit
def rasterize_frame(
    vertices: NDArray[np.float64],
    triangles: NDArray[np.int32],
    world_to_cam: NDArray[np.float64],
    origin: NDArray[np.float64],
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    near: float,
    edge_tol: float,
    r_min: float,
    r_max: float,
    rgb_table: NDArray[np.uint8],
    rgb_packed: NDArray[np.uint32],
    little_endian: bool,
    sem_table: NDArray[np.int32],
    inv_z: NDArray[np.float64],
    tri_id: NDArray[np.int32],
    rgb: NDArray[np.uint8],
    depth: NDArray[np.float32],
    semantic: NDArray[np.int32],
    cull: bool,
) -> None:
    """Rasterise one frame into ``rgb``, ``depth`` and ``semantic`` (overwritten).

    Args:
        vertices: (V, 3) float64 world vertices.
        triangles: (T, 3) int32 vertex indices.
        world_to_cam: (3, 3) float64 inverse of the pose's rotation block.
        origin: (3,) float64 camera centre in the world.
        fx, fy, cx, cy: pinhole intrinsics (pixels).
        near: near clipping plane (m, camera z), > 0.
        edge_tol: pixels within this many pixels outside an edge still count as covered.
        r_min, r_max: depth range; ``nan`` below ``r_min`` (when > 0), ``inf`` above ``r_max``.
        rgb_table: (T + 1, 3) uint8 triangle colours; row T is the sky colour.
        rgb_packed: (T + 1,) uint32 the same colours as ``r | g << 8 | b << 16``
            (:func:`pack_rgb`).
        little_endian: the machine stores integers little-endian: rgb is then written
            four pixels (three uint32 words) at a time from ``rgb_packed``.
        sem_table: (T + 1,) int32 triangle instance ids; row T is -1.
        inv_z: (H, W) float64 z-buffer (inverse depth): all 0 on entry, and left so.
        tri_id: (H, W) int32 triangle index per pixel: all T on entry, and left so.
        rgb: (H, W, 3) uint8 output.
        depth: (H, W) float32 output z-depth (m).
        semantic: (H, W) int32 output instance ids.
        cull: skip polygons wholly beside the image (exact: the same frame either way).
    """
    n_tri = triangles.shape[0]
    nv = vertices.shape[0]
    cam = np.empty((nv, 3), np.float64)
    for k in range(nv):
        dx = vertices[k, 0] - origin[0]
        dy = vertices[k, 1] - origin[1]
        dz = vertices[k, 2] - origin[2]
        for r in range(3):
            cam[k, r] = world_to_cam[r, 0] * dx + world_to_cam[r, 1] * dy + world_to_cam[r, 2] * dz
    px = np.empty(3, np.float64)
    py = np.empty(3, np.float64)
    pz = np.empty(3, np.float64)
    pu = np.empty(4, np.float64)
    pv = np.empty(4, np.float64)
    edges = np.empty((4, 4), np.float64)
    for t in range(n_tri):
        i0, i1, i2 = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        z0, z1, z2 = cam[i0, 2], cam[i1, 2], cam[i2, 2]
        if z0 < near and z1 < near and z2 < near:
            continue  # entirely behind the near plane
        for k in range(3):
            idx = triangles[t, k]
            px[k] = cam[idx, 0]
            py[k] = cam[idx, 1]
            pz[k] = cam[idx, 2]
        # Camera-frame plane n . p = d of the unclipped triangle: 1/z along the pixel
        # ray r = ((u - cx)/fx, (v - cy)/fy, 1) is (n . r) / d, affine in (u, v).
        ax, ay, az = px[1] - px[0], py[1] - py[0], pz[1] - pz[0]
        bx, by, bz = px[2] - px[0], py[2] - py[0], pz[2] - pz[0]
        nx = ay * bz - az * by
        ny = az * bx - ax * bz
        nz = ax * by - ay * bx
        d = nx * px[0] + ny * py[0] + nz * pz[0]
        if d == 0.0:
            continue  # the plane contains the camera centre: seen edge-on, covers no pixel
        a_u = nx / (fx * d)
        a_v = ny / (fy * d)
        a_c = (nz - nx * cx / fx - ny * cy / fy) / d
        # Sutherland-Hodgman against z >= near, projecting the kept vertices.
        n = 0
        for k in range(3):
            j = (k + 1) % 3
            in_k = pz[k] >= near
            in_j = pz[j] >= near
            if in_k:
                pu[n] = fx * px[k] / pz[k] + cx
                pv[n] = fy * py[k] / pz[k] + cy
                n += 1
            if in_k != in_j:
                # Interpolate from the vertex in front so a shared edge clips identically.
                a, b = (k, j) if in_k else (j, k)
                f = (near - pz[a]) / (pz[b] - pz[a])
                xc = px[a] + f * (px[b] - px[a])
                yc = py[a] + f * (py[b] - py[a])
                pu[n] = fx * xc / near + cx
                pv[n] = fy * yc / near + cy
                n += 1
        _fill_polygon(pu, pv, n, a_u, a_v, a_c, t, edge_tol, inv_z, tri_id, edges, cull)
    _write_frame(
        inv_z, tri_id, r_min, r_max, rgb_table, rgb_packed, little_endian, sem_table, rgb, depth, semantic
    )


class Rasterizer:
    """Renders one triangle mesh with :func:`rasterize_frame` (scratch buffers kept between frames).

    Not thread-safe: one z-buffer is reused by every call.
    """

    def __init__(
        self,
        vertices: NDArray[np.floating],
        triangles: NDArray[np.integer],
        rgb_table: NDArray[np.uint8],
        sem_table: NDArray[np.int32],
        intrinsics: CameraIntrinsics,
        near: float,
        edge_tolerance: float,
        r_min: float,
        r_max: float,
        cull: bool = True,
    ) -> None:
        """
        Args:
            vertices: (V, 3) world vertices (m).
            triangles: (T, 3) vertex indices.
            rgb_table: (T + 1, 3) uint8 colour per triangle, then the sky colour.
            sem_table: (T + 1,) int32 instance id per triangle, then -1.
            intrinsics: the camera.
            near: near clipping plane (m), > 0.
            edge_tolerance: coverage tolerance (pixels) that closes rounding cracks, >= 0.
            r_min, r_max: depth range (m), as in :class:`r2f.sim.config.RenderConfig`.
            cull: skip triangles that provably cover no pixel because they lie wholly
                beside the image (the frames are the same with False; for tests).
        """
        if not near > 0:
            raise ValueError(f"raster near plane must be positive, got {near}")
        if not edge_tolerance >= 0:
            raise ValueError(f"raster edge tolerance must be >= 0, got {edge_tolerance}")
        n_tri = len(triangles)
        if rgb_table.shape != (n_tri + 1, 3) or sem_table.shape != (n_tri + 1,):
            raise ValueError("rgb_table and sem_table need one row per triangle plus one for no hit")
        self._vertices = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
        self._triangles = np.ascontiguousarray(triangles, dtype=np.int32).reshape(-1, 3)
        self._rgb_table = np.ascontiguousarray(rgb_table, dtype=np.uint8)
        self._rgb_packed = pack_rgb(self._rgb_table)
        self._little_endian = sys.byteorder == "little"
        self._sem_table = np.ascontiguousarray(sem_table, dtype=np.int32)
        self.intrinsics = intrinsics
        self._near = float(near)
        self._tol = float(edge_tolerance)
        # r_min = 0 keeps every return: no z can be below -inf.
        self._r_min = float(r_min) if r_min > 0 else -math.inf
        self._r_max = float(r_max)
        self._cull = bool(cull)
        h, w = intrinsics.height, intrinsics.width
        # Cleared once here; every frame leaves them cleared (see rasterize_frame).
        self._inv_z = np.zeros((h, w), np.float64)
        self._tri_id = np.full((h, w), n_tri, np.int32)

    def render(
        self, pose: NDArray[np.float64]
    ) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.int32]]:
        """Render from a (4, 4) camera-to-world pose.

        Returns:
            rgb (H, W, 3) uint8, depth (H, W) float32 z-depth (m), semantic (H, W) int32.
        """
        k = self.intrinsics
        h, w = k.height, k.width
        rot = np.asarray(pose[:3, :3], dtype=np.float64)
        # The inverse, not the transpose: matches the ray caster's world rays R @ d_cam for any R.
        world_to_cam = np.ascontiguousarray(np.linalg.inv(rot))
        origin = np.ascontiguousarray(pose[:3, 3], dtype=np.float64)
        rgb = np.empty((h, w, 3), np.uint8)
        depth = np.empty((h, w), np.float32)
        semantic = np.empty((h, w), np.int32)
        try:
            self._rasterize(world_to_cam, origin, rgb, depth, semantic)
        except BaseException:
            # A frame that stopped part-way leaves the z-buffer dirty: clear it for the next.
            self._inv_z[:] = 0.0
            self._tri_id[:] = len(self._triangles)
            raise
        return rgb, depth, semantic

    def _rasterize(
        self,
        world_to_cam: NDArray[np.float64],
        origin: NDArray[np.float64],
        rgb: NDArray[np.uint8],
        depth: NDArray[np.float32],
        semantic: NDArray[np.int32],
    ) -> None:
        """One :func:`rasterize_frame` call into the given output arrays."""
        k = self.intrinsics
        rasterize_frame(
            self._vertices,
            self._triangles,
            world_to_cam,
            origin,
            float(k.fx),
            float(k.fy),
            float(k.cx),
            float(k.cy),
            self._near,
            self._tol,
            self._r_min,
            self._r_max,
            self._rgb_table,
            self._rgb_packed,
            self._little_endian,
            self._sem_table,
            self._inv_z,
            self._tri_id,
            rgb,
            depth,
            semantic,
            self._cull,
        )
