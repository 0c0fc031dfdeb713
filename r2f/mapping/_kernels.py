"""Numba kernels of the block-hashed log-odds voxel map (private to :mod:`r2f.mapping`).

Storage layout shared by every kernel:

* ``grid``: (gx, gy, gz) int32 dense index of blocks, ``-1`` = not allocated; entry
  ``grid[i, j, k]`` is the pool slot of block ``origin + (i, j, k)`` (block coords).
* ``logodds``: (capacity, B**3) float32 pool; voxel ``(ix, iy, iz)`` lives in block
  ``(ix >> s, iy >> s, iz >> s)`` (``B = 2**s``) at local index
  ``((ix & m) * B + (iy & m)) * B + (iz & m)`` with ``m = B - 1``.
* ``coords``: (capacity, 3) int64 block coordinates of each slot.
* ``stamp``: (capacity,) int64 map update counter of each slot's last change.
* ``n_used``: (1,) int64 number of allocated slots (the kernels allocate on demand;
  the caller guarantees capacity and grid coverage beforehand).

Integration first writes one frame's evidence into a dense uint8 scratch volume
over the frustum's bounding box (1 = hit, 2 = passed; hit wins) and then applies
it block by block, so the hot loops never touch the hash index.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")


@_jit_inline
def _slot_of(grid, origin, bx, by, bz):
    gx = bx - origin[0]
    gy = by - origin[1]
    gz = bz - origin[2]
    if gx < 0 or gy < 0 or gz < 0 or gx >= grid.shape[0] or gy >= grid.shape[1] or gz >= grid.shape[2]:
        return -1
    return grid[gx, gy, gz]


@_jit_inline
def _slot_alloc(grid, origin, coords, n_used, bx, by, bz):
    gx = bx - origin[0]
    gy = by - origin[1]
    gz = bz - origin[2]
    if gx < 0 or gy < 0 or gz < 0 or gx >= grid.shape[0] or gy >= grid.shape[1] or gz >= grid.shape[2]:
        return -1
    s = grid[gx, gy, gz]
    if s < 0:
        s = n_used[0]
        if s >= coords.shape[0]:
            return -1
        n_used[0] = s + 1
        grid[gx, gy, gz] = s
        coords[s, 0] = bx
        coords[s, 1] = by
        coords[s, 2] = bz
    return s


@_jit_inline
def _local(ix, iy, iz, shift, mask):
    return (((ix & mask) << shift) + (iy & mask) << shift) + (iz & mask)


@_jit_inline
def _value(grid, origin, logodds, shift, mask, ix, iy, iz):
    s = _slot_of(grid, origin, ix >> shift, iy >> shift, iz >> shift)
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
def _hits(depth, fx, fy, cx, cy, rot, t, inv_voxel, max_range, stride, vol, lo):
    """Mark the voxels holding the surface points of every ``stride``-th pixel with 1 in
    the frame volume ``vol`` (voxel ``lo + (i, j, k)`` at ``vol[i, j, k]``)."""
    h, w = depth.shape
    nx, ny, nz = vol.shape
    for v in range(0, h, stride):
        yc = (v - cy) / fy
        for u in range(0, w, stride):
            d = depth[v, u]
            if not (d > 0.0 and d < np.inf):
                continue
            xc = (u - cx) / fx
            px = xc * d
            py = yc * d
            if px * px + py * py + d * d > max_range * max_range:
                continue
            wx = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * d + t[0]
            wy = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * d + t[1]
            wz = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * d + t[2]
            i = math.floor(wx * inv_voxel) - lo[0]
            j = math.floor(wy * inv_voxel) - lo[1]
            k = math.floor(wz * inv_voxel) - lo[2]
            if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
                vol[i, j, k] = 1


@_jit
def _projective_free(depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, vol, lo):
    """Mark with 2 the not-hit voxels of the frame volume whose centre lies in front of
    the surface of the pixel it projects to (or within r_max of an out-of-range pixel)."""
    h, w = depth.shape
    nx, ny, nz = vol.shape
    r2max = r_max * r_max
    m2max = max_range * max_range
    for i in range(nx):
        cxw = (lo[0] + i + 0.5) * voxel - t[0]
        for j in range(ny):
            cyw = (lo[1] + j + 0.5) * voxel - t[1]
            # World -> camera: pc = rot^T (c - t).
            ax = rot[0, 0] * cxw + rot[1, 0] * cyw
            ay = rot[0, 1] * cxw + rot[1, 1] * cyw
            az = rot[0, 2] * cxw + rot[1, 2] * cyw
            for k in range(nz):
                czw = (lo[2] + k + 0.5) * voxel - t[2]
                z = az + rot[2, 2] * czw
                if z <= 1e-6:
                    continue
                x = ax + rot[2, 0] * czw
                ui = math.floor(fx * x / z + cx + 0.5)
                if ui < 0 or ui >= w:
                    continue
                y = ay + rot[2, 1] * czw
                vi = math.floor(fy * y / z + cy + 0.5)
                if vi < 0 or vi >= h:
                    continue
                d = depth[vi, ui]
                if not (d > 0.0):
                    continue  # nan or zero: no measurement
                r2 = x * x + y * y + z * z
                if d < np.inf:
                    if z >= d or r2 > m2max:
                        continue  # behind the surface, or beyond the integration range
                elif r2 > r2max:
                    continue  # out-of-range ray: free only up to r_max
                if vol[i, j, k] == 0:
                    vol[i, j, k] = 2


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
def _apply(vol, lo, grid, origin, logodds, coords, stamp, n_used, stamp_value, shift,
           l_hit, l_miss, lmin, lmax):
    """Apply the frame volume (1 = hit, 2 = miss) to the block pool, allocating blocks
    that receive evidence. Returns the number of voxels updated."""
    b = 1 << shift
    mask = b - 1
    nx, ny, nz = vol.shape
    b0x = lo[0] >> shift
    b0y = lo[1] >> shift
    b0z = lo[2] >> shift
    b1x = (lo[0] + nx - 1) >> shift
    b1y = (lo[1] + ny - 1) >> shift
    b1z = (lo[2] + nz - 1) >> shift
    n = 0
    for bx in range(b0x, b1x + 1):
        i0 = max(bx * b - lo[0], 0)
        i1 = min((bx + 1) * b - lo[0], nx)
        for by in range(b0y, b1y + 1):
            j0 = max(by * b - lo[1], 0)
            j1 = min((by + 1) * b - lo[1], ny)
            for bz in range(b0z, b1z + 1):
                k0 = max(bz * b - lo[2], 0)
                k1 = min((bz + 1) * b - lo[2], nz)
                s = -1
                for i in range(i0, i1):
                    for j in range(j0, j1):
                        for k in range(k0, k1):
                            f = vol[i, j, k]
                            if f == 0:
                                continue
                            if s < 0:
                                s = _slot_alloc(grid, origin, coords, n_used, bx, by, bz)
                                if s < 0:
                                    return -1  # caller did not reserve enough (a bug)
                                stamp[s] = stamp_value
                            loc = ((((lo[0] + i) & mask) << shift) + ((lo[1] + j) & mask) << shift) + (
                                (lo[2] + k) & mask
                            )
                            lv = logodds[s, loc] + (l_hit if f == 1 else l_miss)
                            logodds[s, loc] = min(max(lv, lmin), lmax)
                            n += 1
    return n


@_jit
def integrate_projective(depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, hit_stride,
                         grid, origin, logodds, coords, stamp, n_used, stamp_value,
                         shift, lo, vol, l_hit, l_miss, lmin, lmax):
    """Projective inverse sensor model; returns the number of voxels updated."""
    _hits(depth, fx, fy, cx, cy, rot, t, 1.0 / voxel, max_range, hit_stride, vol, lo)
    _projective_free(depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, vol, lo)
    return _apply(vol, lo, grid, origin, logodds, coords, stamp, n_used, stamp_value, shift,
                  l_hit, l_miss, lmin, lmax)


@_jit
def integrate_raycast(depth, fx, fy, cx, cy, rot, t, voxel, r_max, max_range, stride,
                      grid, origin, logodds, coords, stamp, n_used, stamp_value,
                      shift, lo, vol, l_hit, l_miss, lmin, lmax):
    """3D-DDA ray traversal of every ``stride``-th pixel; returns the number of voxels updated."""
    _hits(depth, fx, fy, cx, cy, rot, t, 1.0 / voxel, max_range, stride, vol, lo)
    _raycast_free(depth, fx, fy, cx, cy, rot, t, 1.0 / voxel, r_max, max_range, stride, vol, lo)
    return _apply(vol, lo, grid, origin, logodds, coords, stamp, n_used, stamp_value, shift,
                  l_hit, l_miss, lmin, lmax)


@_jit
def lookup(grid, origin, logodds, shift, idx):
    """Log-odds (N,) float32 of voxel indices ``idx`` (N, 3); 0 where not allocated."""
    mask = (1 << shift) - 1
    n = idx.shape[0]
    out = np.zeros(n, dtype=np.float32)
    for k in range(n):
        out[k] = _value(grid, origin, logodds, shift, mask, idx[k, 0], idx[k, 1], idx[k, 2])
    return out


@_jit
def frontier_mask(slots, grid, origin, logodds, coords, shift, iy_lo, iy_hi, tau_free, tau_occ,
                  k_unknown, k_free):
    """(len(slots), B**3) uint8: 1 where the voxel is a frontier voxel (see frontiers.py)."""
    b = 1 << shift
    mask = b - 1
    out = np.zeros((slots.shape[0], b * b * b), dtype=np.uint8)
    for k in range(slots.shape[0]):
        s = slots[k]
        bx0 = coords[s, 0] << shift
        by0 = coords[s, 1] << shift
        bz0 = coords[s, 2] << shift
        ly0 = max(iy_lo - by0, 0)
        ly1 = min(iy_hi - by0, b - 1)
        if ly0 > ly1:
            continue
        for lx in range(b):
            for ly in range(ly0, ly1 + 1):
                for lz in range(b):
                    loc = ((lx << shift) + ly << shift) + lz
                    lv = logodds[s, loc]
                    if not lv < tau_free:
                        continue
                    ix = bx0 + lx
                    iy = by0 + ly
                    iz = bz0 + lz
                    nu = 0
                    nf = 0
                    for a in range(6):
                        jx = ix
                        jy = iy
                        jz = iz
                        if a == 0:
                            jx -= 1
                        elif a == 1:
                            jx += 1
                        elif a == 2:
                            jy -= 1
                        elif a == 3:
                            jy += 1
                        elif a == 4:
                            jz -= 1
                        else:
                            jz += 1
                        # Fast path inside the block.
                        if (jx >> shift) == coords[s, 0] and (jy >> shift) == coords[s, 1] and (
                            jz >> shift
                        ) == coords[s, 2]:
                            nv = logodds[s, _local(jx, jy, jz, shift, mask)]
                        else:
                            nv = _value(grid, origin, logodds, shift, mask, jx, jy, jz)
                        if nv < tau_free:
                            nf += 1
                        elif not nv > tau_occ:
                            nu += 1
                    if nu >= k_unknown and nf >= k_free:
                        out[k, loc] = 1
    return out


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
            for lz in range(b):
                j = bz0 + lz - cz0
                if out[i, j] == 2:
                    continue
                for ly in range(ly0, ly1 + 1):
                    lv = logodds[s, ((lx << shift) + ly << shift) + lz]
                    if lv > tau_occ:
                        out[i, j] = 2
                        break
                    if lv < tau_free:
                        out[i, j] = 1
    return out
