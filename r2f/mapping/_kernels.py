"""Numba kernels of the block-hashed log-odds voxel map (private to :mod:`r2f.mapping`).

Storage layout shared by the kernels:

* ``codes`` / ``cslots``: (capacity,) int64; their first n entries (n = allocated blocks)
  are the sorted block codes (:func:`block_code`) and the pool slot of each: the block
  hash table (binary search; it grows only when a frame observes new blocks, in place:
  :func:`add_frame_blocks`). Kernels that only read it take the n-entry prefix.
* ``logodds``: (capacity, B**3) float32 pool; voxel ``(ix, iy, iz)`` lives in block
  ``(ix >> s, iy >> s, iz >> s)`` (``B = 2**s``) at local index
  ``((ix & m) * B + (iy & m)) * B + (iz & m)`` with ``m = B - 1``.
* ``coords``: (capacity, 3) int64 block coordinates of each slot.
* ``stamp``: (capacity,) int64 map update counter of each slot's last change.

Integration first writes one frame's evidence into a dense uint8 scratch volume
over the frustum's bounding box (1 = hit, 2 = passed; hit wins), the caller then
allocates the blocks that received evidence, and :func:`apply_frame_blocks` adds it
block by block, so the hot loops never touch the hash table.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")
_jit_parallel = nb.njit(cache=True, nogil=True, parallel=True)
# Float division without the zero-divisor branch, which keeps a loop from being vectorised
# (the kernels using it never divide by zero).
_jit_vector_div = nb.njit(cache=True, nogil=True, error_model="numpy")

CODE_BITS = 21
CODE_OFFSET = 1 << (CODE_BITS - 1)
"""Block coordinates must lie in [-2**20, 2**20) (with 0.8 m blocks: +-838 km)."""


@_jit_inline
def block_code(bx, by, bz):
    return ((bx + CODE_OFFSET) << (2 * CODE_BITS)) | ((by + CODE_OFFSET) << CODE_BITS) | (bz + CODE_OFFSET)


@_jit_inline
def _find_slot(codes, cslots, bx, by, bz):
    c = block_code(bx, by, bz)
    i = np.searchsorted(codes, c)
    if i < codes.shape[0] and codes[i] == c:
        return cslots[i]
    return -1


@_jit_inline
def _local(ix, iy, iz, shift, mask):
    return (((ix & mask) << shift) + (iy & mask) << shift) + (iz & mask)


@_jit_inline
def _value(codes, cslots, logodds, shift, mask, ix, iy, iz):
    s = _find_slot(codes, cslots, ix >> shift, iy >> shift, iz >> shift)
    if s < 0:
        return np.float32(0.0)
    return logodds[s, _local(ix, iy, iz, shift, mask)]


@_jit
def scan_depth(depth):
    """(number of negative or -inf pixels, largest finite depth or 0) of a C-contiguous image."""
    neg = 0
    dmax = np.float32(0.0)
    flat = depth.ravel()
    for k in range(flat.size):
        x = flat[k]
        neg += x < 0
        dmax = max(dmax, x if x < np.inf else np.float32(0.0))  # nan never wins
    return neg, dmax


@_jit
def hit_work_bytes(width, stride):
    """Bytes of the work buffer of :func:`_hits_into` for images ``width`` pixels wide (a
    multiple of 8: every array carved from it stays 8-byte aligned)."""
    nu = (width + stride - 1) // stride
    return 8 * nu + 8 * ((nu + 7) // 8) + 4 * 6 * ((nu + 1) // 2 * 2)


@_jit
def _hits(
    depth, fx, fy, cx, cy, rot, t, inv_voxel, max_range, z_inside, stride, vol, lo, ev, shift, v_first, v_stop
):
    """:func:`_hits_into` with a work buffer of its own."""
    work = np.empty(hit_work_bytes(depth.shape[1], stride), dtype=np.uint8)
    return _hits_into(
        depth, fx, fy, cx, cy, rot, t, inv_voxel, max_range, z_inside, stride, vol, lo, ev, shift,
        v_first, v_stop, work,
    )


@_jit
def _hits_into(
    depth, fx, fy, cx, cy, rot, t, inv_voxel, max_range, z_inside, stride, vol, lo, ev, shift,
    v_first, v_stop, work,
):
    """Mark the voxels holding the surface points of every ``stride``-th pixel with 1 in
    the frame volume ``vol`` (voxel ``lo + (i, j, k)`` at ``vol[i, j, k]``), and their
    blocks with 1 in ``ev`` (see :func:`evidence_shape`).

    ``z_inside``: the depth the volume was built for (:func:`frame_bounds`); a surface point
    at depth ``d <= z_inside`` lies in the convex hull of the camera centre and the image
    corners at that depth, at least one voxel inside the volume's faces, so only deeper
    returns need the bounds test. Only rows ``range(v_first, v_stop, stride)`` are visited.

    Each row runs in passes the compiler vectorises (the largest depth; the voxel of every
    pixel, or -1 without a hit; where the voxel differs from the previous pixel's), then
    writes only where it changes (neighbouring pixels mostly share a voxel). The float
    arithmetic is the scalar kernel's, operation for operation, so the voxels are the same.

    ``work``: uint8 scratch of at least :func:`hit_work_bytes` bytes, 8-byte aligned, for the
    per-row arrays (no allocation here: after other code freed many small blocks, the first
    allocation above 1 kB makes glibc's malloc consolidate them, measured at ~0.5 ms right
    after an OctoMap insertion).

    Returns (number of negative or -inf pixels, number of hits outside the volume,
    largest finite depth of the pixels visited, 0 if none)."""
    w = depth.shape[1]
    nx, ny, nz = vol.shape
    ny32 = np.int32(ny)
    nz32 = np.int32(nz)
    one32 = np.int32(1)
    none32 = np.int32(-1)
    flat = vol.reshape(-1)
    ev_flat = ev.reshape(-1)
    ev_ny = np.int32(ev.shape[1])
    ev_nz = np.int32(ev.shape[2])
    # Voxel indices fit int32: block coordinates lie in [-2**20, 2**20) (CODE_BITS) and a
    # block is at most 64 voxels wide (config.MAX_BLOCK_SIZE; the map checks both).
    lo0 = np.int32(lo[0])
    lo1 = np.int32(lo[1])
    lo2 = np.int32(lo[2])
    shift32 = np.int32(shift)
    b0x32 = lo0 >> shift32
    b0y32 = lo1 >> shift32
    b0z32 = lo2 >> shift32
    # Without a range limit m2 is inf and the range test below always passes.
    m2 = max_range * max_range
    # Rows whose largest valid depth is at most z_inside need no bounds test (compared as
    # bits, like the row maximum: the largest float32 not above z_inside), and without a
    # range limit no range test either.
    fast_rows = m2 == np.inf
    z_inside_bits = np.int32(-1)
    if z_inside > 0.0:
        z_in32 = np.float32(z_inside)
        if np.float64(z_in32) > z_inside:  # rounded up: the float32 below is the largest not above
            z_in32 = np.nextafter(z_in32, np.float32(0.0))
        z_inside_bits = np.array([z_in32], dtype=np.float32).view(np.int32)[0]
    nu = (w + stride - 1) // stride
    n_words = (nu + 7) // 8
    nu_even = (nu + 1) // 2 * 2  # int32 arrays of an even length keep the next one 8-aligned
    xs = work[: 8 * nu].view(np.float64)
    for q in range(nu):
        xs[q] = (q * stride - cx) / fx
    at = 8 * nu
    starts_words = work[at : at + 8 * n_words].view(np.uint64)
    starts_words[:] = 0
    starts = starts_words.view(np.uint8)
    at += 8 * n_words
    vi_ = work[at : at + 4 * nu].view(np.int32)
    vj_ = work[at + 4 * nu_even : at + 4 * nu_even + 4 * nu].view(np.int32)
    vk_ = work[at + 8 * nu_even : at + 8 * nu_even + 4 * nu].view(np.int32)
    # The previous visited row's voxels (-1: none), swapped with the current row's after each.
    up_i = work[at + 12 * nu_even : at + 12 * nu_even + 4 * nu].view(np.int32)
    up_j = work[at + 16 * nu_even : at + 16 * nu_even + 4 * nu].view(np.int32)
    up_k = work[at + 20 * nu_even : at + 20 * nu_even + 4 * nu].view(np.int32)
    up_i[:] = -1
    up_j[:] = 0
    up_k[:] = 0
    # Voxel coordinates relative to the volume, plus 1 so that truncation toward zero
    # is a floor for every coordinate inside (and maps everything below it outside).
    r0 = rot[0, 0] * inv_voxel
    r1 = rot[1, 0] * inv_voxel
    r2 = rot[2, 0] * inv_voxel
    o0 = t[0] * inv_voxel - lo[0] + 1.0
    o1 = t[1] * inv_voxel - lo[1] + 1.0
    o2 = t[2] * inv_voxel - lo[2] + 1.0
    fnx = nx + 1.0
    fny = ny + 1.0
    fnz = nz + 1.0
    neg = 0
    outside = 0
    dmax = np.int32(0)
    for v in range(v_first, v_stop, stride):
        row = depth[v] if stride == 1 else np.ascontiguousarray(depth[v, ::stride])
        yc = (v - cy) / fy
        yc2 = yc * yc
        # World direction of pixel (u, v) is rot[:, 0] * xc + b (camera z = 1).
        b0 = (rot[0, 1] * yc + rot[0, 2]) * inv_voxel
        b1 = (rot[1, 1] * yc + rot[1, 2]) * inv_voxel
        b2 = (rot[2, 1] * yc + rot[2, 2]) * inv_voxel
        row_neg = 0
        row_out = 0
        # The largest valid depth from the bit patterns: positive finite float32s order
        # as their int32 bits, inf and nan lie above 0x7f7fffff, negatives below 0. (A
        # float max in the loop below would keep the compiler from vectorising it.)
        row_bits = row.view(np.int32)
        row_max = np.int32(0)
        for q in range(nu):
            bits = row_bits[q]
            # d < 0 holds for the patterns from the smallest negative subnormal (0x80000001)
            # to -inf (0xff800000), as int32 [-2**31 + 1, -2**23]; -0 and negative nans lie outside.
            row_neg += (bits > np.int32(-0x7FFFFFFF - 1)) & (bits <= np.int32(-0x800000))
            bits = bits if (bits > 0) & (bits < np.int32(0x7F800000)) else np.int32(0)
            row_max = bits if bits > row_max else row_max
        if fast_rows and row_max <= z_inside_bits:
            # Every return of the row is at most z_inside deep, so inside the volume, and
            # there is no range limit: a pixel hits exactly when its depth is valid.
            for q in range(nu):
                d = np.float64(row[q])
                xc = xs[q]
                ok = (d > 0.0) & (d < np.inf)
                fi = (r0 * xc + b0) * d + o0
                fj = (r1 * xc + b1) * d + o1
                fk = (r2 * xc + b2) * d + o2
                ii = np.int32(fi if ok else 1.0) - one32
                jj = np.int32(fj if ok else 1.0) - one32
                kk = np.int32(fk if ok else 1.0) - one32
                vi_[q] = ii if ok else none32
                vj_[q] = jj
                vk_[q] = kk
        else:
            for q in range(nu):
                d = np.float64(row[q])
                xc = xs[q]
                valid = (d > 0.0) & (d < np.inf)
                in_range = valid & ((xc * xc + yc2 + 1.0) * d * d <= m2)
                fi = (r0 * xc + b0) * d + o0
                fj = (r1 * xc + b1) * d + o1
                fk = (r2 * xc + b2) * d + o2
                # Bounds on the floats (int() of a huge value is undefined): 1 <= f < n + 1.
                inside = (d <= z_inside) | (
                    (fi >= 1.0) & (fi < fnx) & (fj >= 1.0) & (fj < fny) & (fk >= 1.0) & (fk < fnz)
                )
                ok = in_range & inside
                row_out += in_range & ~inside
                ii = np.int32(fi if ok else 1.0) - one32
                jj = np.int32(fj if ok else 1.0) - one32
                kk = np.int32(fk if ok else 1.0) - one32
                vi_[q] = ii if ok else none32
                vj_[q] = jj
                vk_[q] = kk
        neg += row_neg
        outside += row_out
        dmax = max(dmax, row_max)
        # Where the voxel differs from both the left pixel's and the one above (vectorised),
        # then only those pixels, found eight at a time: neighbouring pixels mostly share a
        # voxel. A skipped pixel's voxel is written anyway: by the left or upper pixel, or by
        # the one that pixel in turn shares it with, back to a start.
        starts[0] = (vi_[0] >= 0) & ((vi_[0] != up_i[0]) | (vj_[0] != up_j[0]) | (vk_[0] != up_k[0]))
        for q in range(1, nu):
            starts[q] = (
                (vi_[q] >= 0)
                & ((vi_[q] != vi_[q - 1]) | (vj_[q] != vj_[q - 1]) | (vk_[q] != vk_[q - 1]))
                & ((vi_[q] != up_i[q]) | (vj_[q] != up_j[q]) | (vk_[q] != up_k[q]))
            )
        for word in range(n_words):
            bits_left = starts_words[word]
            # Visit only the set bytes (one per start; bytes past nu stay 0): the lowest set
            # bit is 2**(8 j) for byte j, and 2**(8 j) * 0x0001020304050607 has j in its top
            # byte. Little-endian byte order of the uint8 view, as on every platform numba targets.
            while bits_left != 0:
                low = bits_left & (~bits_left + np.uint64(1))
                bits_left ^= low
                q_set = 8 * word + int((low * np.uint64(0x0001020304050607)) >> np.uint64(56))
                ii = vi_[q_set]
                jj = vj_[q_set]
                kk = vk_[q_set]
                flat[(ii * ny32 + jj) * nz32 + kk] = 1
                bx = ((lo0 + ii) >> shift32) - b0x32
                by = ((lo1 + jj) >> shift32) - b0y32
                ev_flat[(bx * ev_ny + by) * ev_nz + ((lo2 + kk) >> shift32) - b0z32] = 1
        vi_, up_i = up_i, vi_
        vj_, up_j = up_j, vj_
        vk_, up_k = up_k, vk_
    return neg, outside, float(np.array([dmax], dtype=np.int32).view(np.float32)[0])


@_jit_inline
def _clip(lo_k, hi_k, g0, gk):
    """Intersect [lo_k, hi_k] with {k : g0 + gk * k >= 0} (conservatively, +-1)."""
    if gk > 0.0:
        lo_k = max(lo_k, math.floor(-g0 / gk) - 1)
    elif gk < 0.0:
        hi_k = min(hi_k, math.floor(g0 / -gk) + 1)
    elif g0 < 0.0:
        hi_k = lo_k - 1
    return lo_k, hi_k


@_jit
def _projective_free(
    depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_far, vol, lo, ev, shift, i_first, i_stop
):
    """:func:`_projective_free_into` with a work buffer of its own."""
    work = np.empty(24 * vol.shape[2], dtype=np.uint8)
    _projective_free_into(
        depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_far, vol, lo, ev, shift,
        i_first, i_stop, work,
    )


@_jit_vector_div
def _projective_free_into(
    depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_far, vol, lo, ev, shift, i_first, i_stop, work
):
    """Mark with 2 the not-hit voxels of the frame volume whose centre lies in front of
    the surface of the pixel it projects to (or within r_max of an out-of-range pixel),
    and their blocks with 1 in ``ev``.

    ``z_far`` bounds the camera depth of a free voxel centre (the largest finite depth or
    ``r_max``, whichever is larger; ``inf`` when unknown): a voxel is free only in front
    of a finite return, or within ``r_max`` (so ``z <= r_max``) of an out-of-range pixel,
    so the columns are clipped there before any projection. Only the volume's slabs
    ``vol[i_first:i_stop]`` are visited.

    Each column runs in two passes: the pixel index and camera depth of every centre,
    without branches (the compiler vectorises it, divisions included), then the depth
    tests on those. The arithmetic is the per-voxel test's, operation for operation:
    ``floor(u)`` lies in [0, w) exactly when ``0 <= u < w``, and there it is the truncation.

    ``work``: uint8 scratch of at least ``24 * vol.shape[2]`` bytes, 8-byte aligned, for the
    column arrays (see :func:`_hits_into` on why not allocated here)."""
    h, w = depth.shape
    ny, nz = vol.shape[1], vol.shape[2]
    b0x = lo[0] >> shift
    b0y = lo[1] >> shift
    b0z = lo[2] >> shift
    clip_far = z_far < np.inf
    r2max = r_max * r_max
    m2max = max_range * max_range
    c0 = (lo[2] + 0.5) * voxel - t[2]
    xk = rot[2, 0] * voxel
    yk = rot[2, 1] * voxel
    zk = rot[2, 2] * voxel
    fw = np.float64(w)
    fh = np.float64(h)
    flat_depth = depth.reshape(-1)
    col_pixel = work[: 8 * nz].view(np.int64)  # flat pixel index of each centre, -1: none
    col_z = work[8 * nz : 16 * nz].view(np.float64)
    col_r2 = work[16 * nz : 24 * nz].view(np.float64)
    for i in range(i_first, i_stop):
        cxw = (lo[0] + i + 0.5) * voxel - t[0]
        for j in range(ny):
            cyw = (lo[1] + j + 0.5) * voxel - t[1]
            # World -> camera: pc = rot^T (c - t); along k the camera coords are linear.
            x0 = rot[0, 0] * cxw + rot[1, 0] * cyw + rot[2, 0] * c0
            y0 = rot[0, 1] * cxw + rot[1, 1] * cyw + rot[2, 1] * c0
            z0 = rot[0, 2] * cxw + rot[1, 2] * cyw + rot[2, 2] * c0
            # k range where the centre can be in front of the camera and inside the image.
            k0, k1 = _clip(0, nz - 1, z0, zk)
            k0, k1 = _clip(k0, k1, fx * x0 + (cx + 0.5) * z0, fx * xk + (cx + 0.5) * zk)
            k0, k1 = _clip(k0, k1, -(fx * x0 + (cx + 0.5 - w) * z0), -(fx * xk + (cx + 0.5 - w) * zk))
            k0, k1 = _clip(k0, k1, fy * y0 + (cy + 0.5) * z0, fy * yk + (cy + 0.5) * zk)
            k0, k1 = _clip(k0, k1, -(fy * y0 + (cy + 0.5 - h) * z0), -(fy * yk + (cy + 0.5 - h) * zk))
            if clip_far:
                k0, k1 = _clip(k0, k1, z_far - z0, -zk)  # z0 + zk * k <= z_far
            bi = ((lo[0] + i) >> shift) - b0x
            bj = ((lo[1] + j) >> shift) - b0y
            k_first = max(k0, 0)
            n_k = min(k1, nz - 1) + 1 - k_first
            for q in range(n_k):
                k = k_first + q
                z = z0 + zk * k
                x = x0 + xk * k
                y = y0 + yk * k
                front = z > 1e-6
                z_div = z if front else 1.0
                uf = fx * x / z_div + cx + 0.5
                vf = fy * y / z_div + cy + 0.5
                ok = front & (uf >= 0.0) & (uf < fw) & (vf >= 0.0) & (vf < fh)
                ui = np.int64(uf if ok else 0.0)
                vi = np.int64(vf if ok else 0.0)
                col_pixel[q] = vi * w + ui if ok else -1
                col_z[q] = z
                col_r2[q] = x * x + y * y + z * z
            for q in range(n_k):
                p = col_pixel[q]
                if p < 0:
                    continue  # behind the camera or outside the image
                d = flat_depth[p]
                if not (d > 0.0):
                    continue  # nan or zero: no measurement
                z = col_z[q]
                r2 = col_r2[q]
                if d < np.inf:
                    if z >= d or r2 > m2max:
                        continue  # behind the surface, or beyond the integration range
                elif r2 > r2max:
                    continue  # out-of-range ray: free only up to r_max
                k = k_first + q
                if vol[i, j, k] == 0:
                    vol[i, j, k] = 2
                    ev[bi, bj, ((lo[2] + k) >> shift) - b0z] = 1


@_jit
def _raycast_free(depth, fx, fy, cx, cy, rot, t, inv_voxel, r_max, max_range, stride, vol, lo):
    """Mark with 2 the not-hit voxels every ``stride``-th pixel's ray passes through before
    the voxel of its end point (3D-DDA, Amanatides & Woo)."""
    h, w = depth.shape
    ox = t[0] * inv_voxel
    oy = t[1] * inv_voxel
    oz = t[2] * inv_voxel
    for v in range(0, h, stride):
        yc = (v - cy) / fy
        for u in range(0, w, stride):
            d = depth[v, u]
            if not (d > 0.0):
                continue  # nan or zero: no ray
            xc = (u - cx) / fx
            norm = math.sqrt(xc * xc + yc * yc + 1.0)
            length = norm * d if d < np.inf else r_max
            if length > max_range:
                length = max_range
            dx = (rot[0, 0] * xc + rot[0, 1] * yc + rot[0, 2]) / norm * length * inv_voxel
            dy = (rot[1, 0] * xc + rot[1, 1] * yc + rot[1, 2]) / norm * length * inv_voxel
            dz = (rot[2, 0] * xc + rot[2, 1] * yc + rot[2, 2]) / norm * length * inv_voxel
            _traverse(ox, oy, oz, ox + dx, oy + dy, oz + dz, vol, lo)


@_jit
def _traverse(ox, oy, oz, ex, ey, ez, vol, lo):
    """Mark (0 -> 2) the voxels from the one holding (ox, oy, oz) up to, excluding, the one
    holding (ex, ey, ez) (coordinates in voxel units)."""
    nx, ny, nz = vol.shape
    ix = math.floor(ox)
    iy = math.floor(oy)
    iz = math.floor(oz)
    jx = math.floor(ex)
    jy = math.floor(ey)
    jz = math.floor(ez)
    dx = ex - ox
    dy = ey - oy
    dz = ez - oz
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    sz = 1 if dz > 0 else -1
    big = 1e30
    tdx = abs(1.0 / dx) if dx != 0.0 else big
    tdy = abs(1.0 / dy) if dy != 0.0 else big
    tdz = abs(1.0 / dz) if dz != 0.0 else big
    tmx = (((ix + 1 - ox) if dx > 0 else (ox - ix)) * tdx) if dx != 0.0 else big
    tmy = (((iy + 1 - oy) if dy > 0 else (oy - iy)) * tdy) if dy != 0.0 else big
    tmz = (((iz + 1 - oz) if dz > 0 else (oz - iz)) * tdz) if dz != 0.0 else big
    n_steps = abs(jx - ix) + abs(jy - iy) + abs(jz - iz)
    for _ in range(n_steps):
        i = ix - lo[0]
        j = iy - lo[1]
        k = iz - lo[2]
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz and vol[i, j, k] == 0:
            vol[i, j, k] = 2
        if tmx < tmy:
            if tmx < tmz:
                ix += sx
                tmx += tdx
            else:
                iz += sz
                tmz += tdz
        elif tmy < tmz:
            iy += sy
            tmy += tdy
        else:
            iz += sz
            tmz += tdz
        if ix == jx and iy == jy and iz == jz:
            break


@_jit
def evidence_blocks(vol, lo, shift):
    """(nbx, nby, nbz) uint8: 1 for the blocks of the frame volume holding any evidence.
    Block (i, j, k) is block ``(lo >> shift) + (i, j, k)``."""
    b0x = lo[0] >> shift
    b0y = lo[1] >> shift
    b0z = lo[2] >> shift
    nx, ny, nz = vol.shape
    out = np.zeros(
        (((lo[0] + nx - 1) >> shift) - b0x + 1, ((lo[1] + ny - 1) >> shift) - b0y + 1,
         ((lo[2] + nz - 1) >> shift) - b0z + 1),
        dtype=np.uint8,
    )
    for i in range(nx):
        bi = ((lo[0] + i) >> shift) - b0x
        for j in range(ny):
            bj = ((lo[1] + j) >> shift) - b0y
            for k in range(nz):
                if vol[i, j, k] != 0:
                    out[bi, bj, ((lo[2] + k) >> shift) - b0z] = 1
    return out


@_jit
def frame_work_bytes(width, hit_stride, nz):
    """Bytes of the work buffer of :func:`frame_projective_into` (a multiple of 8)."""
    return max(hit_work_bytes(width, hit_stride), 24 * nz)


@_jit
def frame_projective(
    depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_inside, hit_stride, vol, lo, ev, shift
):
    """:func:`frame_projective_into` with a work buffer of its own."""
    work = np.empty(frame_work_bytes(depth.shape[1], hit_stride, vol.shape[2]), dtype=np.uint8)
    return frame_projective_into(
        depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_inside, hit_stride, vol, lo, ev, shift, work
    )


@_jit
def frame_projective_into(
    depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_inside, hit_stride, vol, lo, ev, shift, work
):
    """Projective inverse sensor model of one frame into the frame volume, and the
    volume's blocks with evidence into ``ev`` (:func:`evidence_shape`, zeros on entry);
    ``work``: uint8 scratch of :func:`frame_work_bytes`, 8-byte aligned.

    Returns (negative pixels, hits outside the volume); when either is non-zero the
    volume is incomplete and must be discarded."""
    neg, outside, dmax = _hits_into(
        depth, fx, fy, cx, cy, rot, t, 1.0 / voxel, max_range, z_inside, hit_stride, vol, lo, ev, shift,
        0, depth.shape[0], work,
    )
    if neg == 0 and outside == 0:
        # dmax covers every pixel only with stride 1; otherwise no far clip.
        z_far = max(dmax, r_max) if hit_stride == 1 else np.inf
        _projective_free_into(
            depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_far, vol, lo, ev, shift,
            0, vol.shape[0], work,
        )
    return neg, outside


@_jit_parallel
def frame_projective_threads(
    depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_inside, hit_stride, vol, lo, ev, shift, n_chunks
):
    """:func:`frame_projective` with the pixel rows and then the volume's slabs split into
    ``n_chunks`` parts run on numba's threads. Every write stores a constant (1 or 2)
    into a voxel or block flag, each thread's slabs are its own in the second pass, and the
    second pass starts after the first has finished, so the volume is the serial one."""
    h = depth.shape[0]
    n_rows = (h + hit_stride - 1) // hit_stride
    res = np.zeros((n_chunks, 3))
    for c in nb.prange(n_chunks):
        v_first = (c * n_rows // n_chunks) * hit_stride
        v_stop = min(((c + 1) * n_rows // n_chunks) * hit_stride, h)
        neg_c, out_c, dmax_c = _hits(
            depth, fx, fy, cx, cy, rot, t, 1.0 / voxel, max_range, z_inside, hit_stride, vol, lo, ev, shift,
            v_first, v_stop,
        )
        res[c, 0] = neg_c
        res[c, 1] = out_c
        res[c, 2] = dmax_c
    neg = int(res[:, 0].sum())
    outside = int(res[:, 1].sum())
    if neg == 0 and outside == 0:
        z_far = max(res[:, 2].max(), r_max) if hit_stride == 1 else np.inf
        nx = vol.shape[0]
        for c in nb.prange(n_chunks):
            _projective_free(
                depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_far, vol, lo, ev, shift,
                c * nx // n_chunks, (c + 1) * nx // n_chunks,
            )
    return neg, outside


@_jit
def frame_raycast(
    depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, z_inside, stride, vol, lo, ev, shift
):
    """3D-DDA ray traversal of every ``stride``-th pixel of one frame into the frame volume,
    and the blocks with evidence into ``ev`` as :func:`frame_projective`.

    Returns (negative pixels, hits outside the volume) as :func:`frame_projective`."""
    neg, outside, _ = _hits(
        depth, fx, fy, cx, cy, rot, t, 1.0 / voxel, max_range, z_inside, stride, vol, lo, ev, shift,
        0, depth.shape[0],
    )
    if neg == 0 and outside == 0:
        _raycast_free(depth, fx, fy, cx, cy, rot, t, 1.0 / voxel, r_max, max_range, stride, vol, lo)
        ev[:] = evidence_blocks(vol, lo, shift)
    return neg, outside


@_jit
def pose_defects(pose):
    """(all finite, max |R^T R - I|, det R, max |last row - (0, 0, 0, 1)|) of a (4, 4) pose."""
    for a in range(4):
        for b in range(4):
            if not math.isfinite(pose[a, b]):
                return False, np.inf, 0.0, np.inf
    ortho = 0.0
    for a in range(3):
        for b in range(3):
            g = pose[0, a] * pose[0, b] + pose[1, a] * pose[1, b] + pose[2, a] * pose[2, b]
            ortho = max(ortho, abs(g - (1.0 if a == b else 0.0)))
    det = (
        pose[0, 0] * (pose[1, 1] * pose[2, 2] - pose[1, 2] * pose[2, 1])
        - pose[0, 1] * (pose[1, 0] * pose[2, 2] - pose[1, 2] * pose[2, 0])
        + pose[0, 2] * (pose[1, 0] * pose[2, 1] - pose[1, 1] * pose[2, 0])
    )
    last = max(abs(pose[3, 0]), abs(pose[3, 1]), abs(pose[3, 2]), abs(pose[3, 3] - 1.0))
    return True, ortho, det, last


@_jit
def frame_bounds(corner_rays, rot, t, zmax, voxel):
    """Inclusive voxel-index AABB (lo, hi) of the view frustum truncated at depth ``zmax``:
    the camera centre and the four image corners ``corner_rays`` (4, 2) (camera x / z,
    y / z) at depth ``zmax``, widened by one voxel on every side."""
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        pmin = t[a]
        pmax = t[a]
        for c in range(4):
            x = corner_rays[c, 0] * zmax
            y = corner_rays[c, 1] * zmax
            p = x * rot[a, 0] + y * rot[a, 1] + zmax * rot[a, 2] + t[a]
            pmin = min(pmin, p)
            pmax = max(pmax, p)
        lo[a] = math.floor(pmin / voxel) - 1
        hi[a] = math.floor(pmax / voxel) + 1
    return lo, hi


@_jit
def frame_setup(corner_rays, rot, t, zmax, voxel, shift):
    """:func:`frame_bounds` with what the caller checks and allocates from them, in one call:
    (lo, hi, volume shape, evidence shape (:func:`evidence_shape`), whether every block
    coordinate lies in the code range)."""
    lo, hi = frame_bounds(corner_rays, rot, t, zmax, voxel)
    in_code_range = True
    for a in range(3):
        if (lo[a] >> shift) < -CODE_OFFSET or (hi[a] >> shift) >= CODE_OFFSET:
            in_code_range = False
    shape = (hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1)
    ev_shape = (
        (hi[0] >> shift) - (lo[0] >> shift) + 1,
        (hi[1] >> shift) - (lo[1] >> shift) + 1,
        (hi[2] >> shift) - (lo[2] >> shift) + 1,
    )
    return lo, hi, shape, ev_shape, in_code_range


def evidence_shape(lo, hi, shift):
    """Shape of the per-block evidence array of a frame volume over voxels [lo, hi]."""
    return tuple(int((b >> shift) - (a >> shift) + 1) for a, b in zip(lo, hi, strict=True))


@_jit
def merge_block_codes(codes, cslots, bcoords, first_slot):
    """The block table (sorted codes, their slots) with the blocks ``bcoords`` (N, 3), none
    of them in it yet, added at slots ``first_slot + row``: one merge, as a stable sort of
    the concatenation orders it (new blocks after an equal code, were there one)."""
    n_new = bcoords.shape[0]
    new_codes = np.empty(n_new, dtype=np.int64)
    for r in range(n_new):
        new_codes[r] = block_code(bcoords[r, 0], bcoords[r, 1], bcoords[r, 2])
    order = np.argsort(new_codes, kind="mergesort")
    n = codes.shape[0]
    out_codes = np.empty(n + n_new, dtype=np.int64)
    out_slots = np.empty(n + n_new, dtype=np.int64)
    i = 0
    j = 0
    for o in range(n + n_new):
        if j >= n_new or (i < n and codes[i] <= new_codes[order[j]]):
            out_codes[o] = codes[i]
            out_slots[o] = cslots[i]
            i += 1
        else:
            out_codes[o] = new_codes[order[j]]
            out_slots[o] = first_slot + order[j]
            j += 1
    return out_codes, out_slots


@_jit
def add_frame_blocks(fslots, b0, n_new, first_slot, codes, cslots, coords):
    """Give the ``n_new`` blocks marked -2 in ``fslots`` (:func:`frame_slots`) the slots from
    ``first_slot`` on, in C order of the frame's block grid, write their coordinates into
    ``coords``, and merge them into the block table in place: ``codes`` / ``cslots`` hold
    ``first_slot`` sorted entries (one per allocated block) and room for ``n_new`` more
    (capacity checked by the caller). The table is the one :func:`merge_block_codes` gives:
    C order of the grid is ascending code order (:func:`block_code` orders block
    coordinates lexicographically), so the new codes arrive sorted and one merge from the
    back places them."""
    r = 0
    for i in range(fslots.shape[0]):
        for j in range(fslots.shape[1]):
            for k in range(fslots.shape[2]):
                if fslots[i, j, k] == -2:
                    fslots[i, j, k] = first_slot + r
                    coords[first_slot + r, 0] = b0[0] + i
                    coords[first_slot + r, 1] = b0[1] + j
                    coords[first_slot + r, 2] = b0[2] + k
                    r += 1
    # Merge from the back: old entry at ia, new block at first_slot + jb, output at o.
    ia = first_slot - 1
    jb = n_new - 1
    new_code = np.int64(0)
    if jb >= 0:
        s = first_slot + jb
        new_code = block_code(coords[s, 0], coords[s, 1], coords[s, 2])
    for o in range(first_slot + n_new - 1, -1, -1):
        if jb < 0:
            break  # the old entries below o are in place already
        if ia >= 0 and codes[ia] > new_code:
            codes[o] = codes[ia]
            cslots[o] = cslots[ia]
            ia -= 1
        else:
            codes[o] = new_code
            cslots[o] = first_slot + jb
            jb -= 1
            if jb >= 0:
                s = first_slot + jb
                new_code = block_code(coords[s, 0], coords[s, 1], coords[s, 2])


@_jit
def frame_slots(ev, b0, codes, cslots, out):
    """Pool slots of the frame's blocks into ``out`` (int64, ev.shape): -1 without evidence, -2
    with evidence but not allocated yet; block (i, j, k) of ``ev`` is block ``b0 + (i, j, k)``.
    Returns the number of -2 entries."""
    out[:] = -1
    n_missing = 0
    for i in range(ev.shape[0]):
        for j in range(ev.shape[1]):
            for k in range(ev.shape[2]):
                if ev[i, j, k]:
                    s = _find_slot(codes, cslots, b0[0] + i, b0[1] + j, b0[2] + k)
                    if s < 0:
                        s = -2
                        n_missing += 1
                    out[i, j, k] = s
    return n_missing


@_jit
def apply_frame_blocks(vol, lo, fslots, logodds, stamp, stamp_value, shift, l_hit, l_miss, lmin, lmax):
    """Add the frame volume's evidence (1 = hit, 2 = miss) to the pool, visiting only the
    blocks with a slot in ``fslots`` (the blocks with evidence; -1 elsewhere), and stamp them.
    Returns the number of voxels updated (-1 if a slot is invalid)."""
    b = 1 << shift
    mask = b - 1
    nx, ny, nz = vol.shape
    n = 0
    for bi in range(fslots.shape[0]):
        i0 = max((((lo[0] >> shift) + bi) << shift) - lo[0], 0)
        i1 = min((((lo[0] >> shift) + bi + 1) << shift) - lo[0], nx)
        for bj in range(fslots.shape[1]):
            j0 = max((((lo[1] >> shift) + bj) << shift) - lo[1], 0)
            j1 = min((((lo[1] >> shift) + bj + 1) << shift) - lo[1], ny)
            for bk in range(fslots.shape[2]):
                s = fslots[bi, bj, bk]
                if s == -1:
                    continue
                if s < 0:
                    return -1
                k0 = max((((lo[2] >> shift) + bk) << shift) - lo[2], 0)
                k1 = min((((lo[2] >> shift) + bk + 1) << shift) - lo[2], nz)
                touched = False
                for i in range(i0, i1):
                    ix = lo[0] + i
                    for j in range(j0, j1):
                        iy = lo[1] + j
                        for k in range(k0, k1):
                            f = vol[i, j, k]
                            if f == 0:
                                continue
                            loc = _local(ix, iy, lo[2] + k, shift, mask)
                            lv = logodds[s, loc] + (l_hit if f == 1 else l_miss)
                            logodds[s, loc] = min(max(lv, lmin), lmax)
                            n += 1
                            touched = True
                if touched:
                    stamp[s] = stamp_value
    return n


@_jit
def commit_frame(
    vol, lo, ev, fslots, codes, cslots, coords, n_used, logodds, stamp, stamp_value, shift,
    l_hit, l_miss, lmin, lmax,
):
    """Apply a frame volume to the map in one call: the slots of its blocks with evidence
    (:func:`frame_slots`, into ``fslots``: int64, ev.shape), new blocks from slot ``n_used``
    on (:func:`add_frame_blocks`), then the evidence (:func:`apply_frame_blocks`).

    ``codes`` / ``cslots`` / ``coords`` / ``logodds`` / ``stamp`` are the pool's arrays, of
    equal length (its capacity); the block table is their first ``n_used`` entries.

    Returns (voxels updated, 0 without evidence, -1 for a bug; new blocks). When the pool
    lacks room for the new blocks nothing is changed and the first value is -2: grow it
    and call again."""
    b0 = np.empty(3, dtype=np.int64)
    for a in range(3):
        b0[a] = lo[a] >> shift
    n_missing = frame_slots(ev, b0, codes[:n_used], cslots[:n_used], fslots)
    if n_missing:
        if n_used + n_missing > coords.shape[0]:
            return -2, n_missing
        add_frame_blocks(fslots, b0, n_missing, n_used, codes, cslots, coords)
    n = apply_frame_blocks(vol, lo, fslots, logodds, stamp, stamp_value, shift, l_hit, l_miss, lmin, lmax)
    return n, n_missing


# Outcomes of :func:`integrate_frame` (its first return value).
FRAME_OK = 0
"""Committed; the second value is the number of voxels updated (-1: a block had no slot, a bug)."""
FRAME_POSE_NOT_FINITE = 1
FRAME_POSE_NOT_RIGID = 2
FRAME_BEYOND_CODE_RANGE = 3
FRAME_TOO_MANY_VOXELS = 4
"""The frame volume would exceed ``max_voxels``; the second value is its voxel count."""
FRAME_NEEDS_SCRATCH = 5
"""``scratch`` is too small; the second value is the number of bytes needed."""
FRAME_NEGATIVE_DEPTH = 6
"""The second value is the number of negative (or -inf) pixels."""
FRAME_RETURNS_OUTSIDE = 7
"""Finite returns lie beyond ``zmax``: call again with a deeper ``zmax``."""
FRAME_POOL_FULL = 8
"""The pool lacks room for the new blocks (the third value): grow it and call again with
``resume`` (the frame is kept in ``scratch``; nothing else was changed)."""

METHOD_PROJECTIVE = 0
METHOD_RAYCAST = 1


@_jit_inline
def _frame_scratch(
    pose, corner_rays, zmax, voxel, shift, width, stride, ortho_tol, last_row_tol, max_voxels, scratch, resume
):
    """First part of :func:`integrate_frame`: (outcome, its value, rot, t, lo, frame volume,
    evidence flags, their slots, the sensor model's work buffer); the others are meaningful
    only when the outcome is ``FRAME_OK``. ``scratch`` holds the work buffer (8-byte
    aligned at its start), the slots (int64), the volume and the flags, in this order."""
    rot = np.empty((3, 3))
    t = np.empty(3)
    lo = np.zeros(3, dtype=np.int64)
    no_volume = np.empty((0, 0, 0), dtype=np.uint8)
    no_slots = np.empty((0, 0, 0), dtype=np.int64)
    if not resume:
        finite, ortho, det, last_row = pose_defects(pose)
        if not finite:
            return FRAME_POSE_NOT_FINITE, 0, rot, t, lo, no_volume, no_volume, no_slots, scratch
        if ortho > ortho_tol or det < 0 or last_row > last_row_tol:
            return FRAME_POSE_NOT_RIGID, 0, rot, t, lo, no_volume, no_volume, no_slots, scratch
    rot[:, :] = pose[:3, :3]
    t[:] = pose[:3, 3]
    lo, _hi, shape, ev_shape, in_code_range = frame_setup(corner_rays, rot, t, zmax, voxel, shift)
    if not in_code_range:
        return FRAME_BEYOND_CODE_RANGE, 0, rot, t, lo, no_volume, no_volume, no_slots, scratch
    n_vox = shape[0] * shape[1] * shape[2]
    if n_vox > max_voxels:
        return FRAME_TOO_MANY_VOXELS, n_vox, rot, t, lo, no_volume, no_volume, no_slots, scratch
    n_ev = ev_shape[0] * ev_shape[1] * ev_shape[2]
    n_work = frame_work_bytes(width, stride, shape[2])
    at_vol = n_work + 8 * n_ev
    if at_vol + n_vox + n_ev > scratch.shape[0]:
        return FRAME_NEEDS_SCRATCH, at_vol + n_vox + n_ev, rot, t, lo, no_volume, no_volume, no_slots, scratch
    if not resume:
        scratch[at_vol : at_vol + n_vox + n_ev] = 0
    vol = scratch[at_vol : at_vol + n_vox].reshape(shape)
    ev = scratch[at_vol + n_vox : at_vol + n_vox + n_ev].reshape(ev_shape)
    fslots = scratch[n_work:at_vol].view(np.int64).reshape(ev_shape)
    return FRAME_OK, 0, rot, t, lo, vol, ev, fslots, scratch[:n_work]


@_jit_inline
def _frame_commit(
    neg, outside, vol, lo, ev, fslots, codes, cslots, coords, n_used, logodds, stamp, stamp_value,
    shift, l_hit, l_miss, lmin, lmax,
):
    """Last part of :func:`integrate_frame`: the sensor model's bad outcomes (``neg`` negative
    pixels, ``outside`` returns beyond the volume; 0 and 0 on resume), else :func:`commit_frame`
    with the log-odds rounded to float32, and its outcome."""
    if neg:
        return FRAME_NEGATIVE_DEPTH, neg, 0
    if outside:
        return FRAME_RETURNS_OUTSIDE, outside, 0
    n, n_new = commit_frame(
        vol, lo, ev, fslots, codes, cslots, coords, n_used, logodds, stamp, stamp_value, shift,
        np.float32(l_hit), np.float32(l_miss), np.float32(lmin), np.float32(lmax),
    )
    if n == -2:
        return FRAME_POOL_FULL, 0, n_new
    return FRAME_OK, n, n_new


@_jit
def integrate_frame(
    depth, pose, zmax, scratch, resume, codes, cslots, coords, n_used, logodds, stamp, stamp_value,
    corner_rays, fx, fy, cx, cy, voxel, r_max, max_range, stride, method, shift,
    ortho_tol, last_row_tol, max_voxels, l_hit, l_miss, lmin, lmax,
):
    """One frame of :meth:`OccupancyMap.integrate` in one call, allocating nothing above a few
    hundred bytes: the pose checks (:func:`pose_defects`, ``ortho_tol`` on ``R^T R - I``,
    ``last_row_tol``), :func:`frame_setup`, the frame volume, its evidence flags, their slots
    and the work buffers carved from ``scratch`` (uint8; the volume and flags zeroed here),
    the inverse sensor model (``method``: :func:`frame_projective_into` or
    :func:`frame_raycast`), then :func:`commit_frame` with the log-odds rounded to float32.

    Why one call: after other work (OctoMap's insertion in the benchmark, a render in a step)
    every call into numba costs ~25 us and returning arrays ~20 us more; why no allocations:
    see :func:`_hits_into`.

    ``pose`` is the (4, 4) camera-to-world transform; ``codes`` ... ``stamp`` the pool's
    arrays with ``n_used`` blocks (:func:`commit_frame`, changed in place); the others are as
    in the kernels named (the arguments from ``corner_rays`` on are the same for every frame
    of a camera and map). With ``resume`` the pose checks and the sensor model are skipped:
    ``scratch`` still holds the frame of the previous call with the same arguments (after
    ``FRAME_POOL_FULL``).

    Returns (outcome ``FRAME_*``, its value, new blocks); the map is changed only when the
    outcome is ``FRAME_OK``."""
    outcome, value, rot, t, lo, vol, ev, fslots, work = _frame_scratch(
        pose, corner_rays, zmax, voxel, shift, depth.shape[1], stride, ortho_tol, last_row_tol, max_voxels,
        scratch, resume,
    )
    if outcome != FRAME_OK:
        return outcome, value, 0
    neg = outside = 0
    if not resume:
        if method == METHOD_PROJECTIVE:
            neg, outside = frame_projective_into(
                depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, zmax, stride, vol, lo, ev, shift, work
            )
        else:
            neg, outside = frame_raycast(
                depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, zmax, stride, vol, lo, ev, shift
            )
    return _frame_commit(
        neg, outside, vol, lo, ev, fslots, codes, cslots, coords, n_used, logodds, stamp, stamp_value,
        shift, l_hit, l_miss, lmin, lmax,
    )


@_jit
def integrate_frame_threads(
    depth, pose, zmax, scratch, resume, codes, cslots, coords, n_used, logodds, stamp, stamp_value,
    corner_rays, fx, fy, cx, cy, voxel, r_max, max_range, stride, n_chunks, shift,
    ortho_tol, last_row_tol, max_voxels, l_hit, l_miss, lmin, lmax,
):
    """:func:`integrate_frame` with :func:`frame_projective_threads` over ``n_chunks`` (in its
    own kernel: linking the threaded one into :func:`integrate_frame` would start numba's
    threading layer in every process that integrates; its threads allocate their work)."""
    outcome, value, rot, t, lo, vol, ev, fslots, _work = _frame_scratch(
        pose, corner_rays, zmax, voxel, shift, depth.shape[1], stride, ortho_tol, last_row_tol, max_voxels,
        scratch, resume,
    )
    if outcome != FRAME_OK:
        return outcome, value, 0
    neg = outside = 0
    if not resume:
        neg, outside = frame_projective_threads(
            depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, zmax, stride, vol, lo, ev, shift, n_chunks
        )
    return _frame_commit(
        neg, outside, vol, lo, ev, fslots, codes, cslots, coords, n_used, logodds, stamp, stamp_value,
        shift, l_hit, l_miss, lmin, lmax,
    )


@_jit
def lookup(codes, cslots, logodds, shift, idx):
    """Log-odds (N,) float32 of voxel indices ``idx`` (N, 3); 0 where not allocated."""
    mask = (1 << shift) - 1
    n = idx.shape[0]
    out = np.zeros(n, dtype=np.float32)
    for k in range(n):
        out[k] = _value(codes, cslots, logodds, shift, mask, idx[k, 0], idx[k, 1], idx[k, 2])
    return out


@_jit_inline
def _free_unknown(v, tau_free, tau_occ):
    """(1 if free, 1 if unknown) of a log-odds value; NaN (unallocated) is unknown."""
    return (1 if v < tau_free else 0), (0 if (v < tau_free or v > tau_occ) else 1)


@_jit
def frontier_mask(slots, nbr, logodds, coords, shift, iy_lo, iy_hi, tau_free, tau_occ, k_unknown, k_free):
    """Frontier voxels (see frontiers.py) of blocks ``slots``: (row in ``slots``, local index)
    pairs, grouped by row in increasing order.

    ``nbr`` (len(slots), 6) holds the slots of each block's face neighbours in the order
    -x, +x, -y, +y, -z, +z (-1: not allocated, all unknown)."""
    b = 1 << shift
    mask = b - 1
    bb = b * b
    b3 = bb * b
    flat = logodds.reshape(-1)
    nan = np.float32(np.nan)
    # Upper bound on the output: no growth (reallocating inside the loop slows it 3x).
    rows = np.empty(slots.shape[0] * b3, dtype=np.int32)
    locs = np.empty(slots.shape[0] * b3, dtype=np.int32)
    n = 0
    for k in range(slots.shape[0]):
        s = slots[k]
        base = s * b3
        by0 = coords[s, 1] << shift
        ly0 = max(iy_lo - by0, 0)
        ly1 = min(iy_hi - by0, b - 1)
        if ly0 > ly1:
            continue
        n0, n1, n2, n3, n4, n5 = nbr[k, 0], nbr[k, 1], nbr[k, 2], nbr[k, 3], nbr[k, 4], nbr[k, 5]
        for lx in range(b):
            for ly in range(ly0, ly1 + 1):
                for lz in range(b):
                    loc = ((lx << shift) + ly << shift) + lz
                    g = base + loc
                    if not flat[g] < tau_free:
                        continue
                    # Face neighbours; across the block face they live in the neighbour block.
                    if lx > 0:
                        v0 = flat[g - bb]
                    elif n0 >= 0:
                        v0 = flat[n0 * b3 + loc + mask * bb]
                    else:
                        v0 = nan
                    if lx < mask:
                        v1 = flat[g + bb]
                    elif n1 >= 0:
                        v1 = flat[n1 * b3 + loc - mask * bb]
                    else:
                        v1 = nan
                    if ly > 0:
                        v2 = flat[g - b]
                    elif n2 >= 0:
                        v2 = flat[n2 * b3 + loc + mask * b]
                    else:
                        v2 = nan
                    if ly < mask:
                        v3 = flat[g + b]
                    elif n3 >= 0:
                        v3 = flat[n3 * b3 + loc - mask * b]
                    else:
                        v3 = nan
                    if lz > 0:
                        v4 = flat[g - 1]
                    elif n4 >= 0:
                        v4 = flat[n4 * b3 + loc + mask]
                    else:
                        v4 = nan
                    if lz < mask:
                        v5 = flat[g + 1]
                    elif n5 >= 0:
                        v5 = flat[n5 * b3 + loc - mask]
                    else:
                        v5 = nan
                    f0, u0 = _free_unknown(v0, tau_free, tau_occ)
                    f1, u1 = _free_unknown(v1, tau_free, tau_occ)
                    f2, u2 = _free_unknown(v2, tau_free, tau_occ)
                    f3, u3 = _free_unknown(v3, tau_free, tau_occ)
                    f4, u4 = _free_unknown(v4, tau_free, tau_occ)
                    f5, u5 = _free_unknown(v5, tau_free, tau_occ)
                    if u0 + u1 + u2 + u3 + u4 + u5 >= k_unknown and f0 + f1 + f2 + f3 + f4 + f5 >= k_free:
                        rows[n] = k
                        locs[n] = loc
                        n += 1
    return rows[:n].astype(np.int64), locs[:n].astype(np.int64)


@_jit
def navigability(n_used, coords, logodds, shift, iy_lo, iy_hi, tau_free, tau_occ, cx0, cz0, nx, nz):
    """(nx, nz) int8 columns: 2 obstacle (an occupied voxel in the band), 1 free (a free
    voxel in the band, none occupied), 0 unknown. Cell (i, j) is voxel column
    (cx0 + i, cz0 + j)."""
    b = 1 << shift
    out = np.zeros((nx, nz), dtype=np.int8)
    for s in range(n_used):
        bx0 = coords[s, 0] << shift
        by0 = coords[s, 1] << shift
        bz0 = coords[s, 2] << shift
        ly0 = max(iy_lo - by0, 0)
        ly1 = min(iy_hi - by0, b - 1)
        if ly0 > ly1:
            continue
        for lx in range(b):
            i = bx0 + lx - cx0
            if i < 0 or i >= nx:
                continue
            for lz in range(b):
                j = bz0 + lz - cz0
                if j < 0 or j >= nz or out[i, j] == 2:
                    continue
                for ly in range(ly0, ly1 + 1):
                    lv = logodds[s, ((lx << shift) + ly << shift) + lz]
                    if lv > tau_occ:
                        out[i, j] = 2
                        break
                    if lv < tau_free:
                        out[i, j] = 1
    return out
