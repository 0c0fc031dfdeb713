"""Numba kernels of :class:`r2f.mapping.ray_frontiers.SemanticRayFrontiers` (private).

Both reproduce the numpy code they replace bit for bit (tests/mapping/test_ray_kernels.py
compares them with it):

* :func:`eroded_out_of_range_pixels` is ``np.flatnonzero`` of
  :func:`r2f.mapping.ray_frontiers.out_of_range_mask` in one pass over the depth image,
  without the padded copies of the window doubling: boolean logic, hence exact.
* :func:`group_ray_sums` is ``np.unique(keys, return_inverse=True)``, the float32 product of
  a sparse (groups x rays) one-hot of the weights with the features and the float64
  ``np.bincount`` sums of the weights and weighted directions. scipy's CSR product adds the
  rays of a group in increasing ray order, one rounded float32 product and one rounded float32
  add per element, and ``np.bincount`` adds in ray order too; the loops here add in the same
  order with the same roundings (numba contracts nothing into fused multiply-adds without
  ``fastmath``), so the sums are identical, not merely close.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)

_ALL_EIGHT = np.uint64(0x0101010101010101)
"""Eight uint8 ones read as one uint64 (any byte order)."""


@_jit
def eroded_out_of_range_pixels(depth, r_max, r, out):
    """Write to ``out`` ((H * W,) int64, reused between frames: a fresh buffer costs its page
    faults) the row-major flat indices of the pixels whose ``(2 r + 1)`` square window (outside the
    image counts as out of range) is all out of range (``depth >= r_max``; nan never is), and
    return their count and the number of out-of-range pixels before erosion.

    ``r_max`` must have ``depth``'s dtype: numpy compares a float32 image with a Python float
    in float32. The inner loops run over one row, branch-free, through 1-D views (2-D indexing
    keeps a loop scalar).
    """
    h, w = depth.shape
    # Per column: consecutive out-of-range rows ending at the current row, r virtual ones above.
    run = np.full(w, r, dtype=np.int32)
    padded = np.ones(w + 2 * r, dtype=np.uint8)  # a row's column-window result, True borders
    inner = padded[r : r + w]
    scratch_a = np.empty(w + 2 * r, dtype=np.uint8)
    scratch_b = np.empty(w + 2 * r, dtype=np.uint8)
    ok = np.empty(w, dtype=np.uint8)  # the row's eroded mask
    n_words = w // 8
    words = ok[: 8 * n_words].view(np.uint64)
    n = 0
    n_oor = np.int64(0)
    for e in range(h + r):
        if e < h:
            row = depth[e]
            row_oor = np.int32(0)
            for j in range(w):
                hit = np.int32(row[j] >= r_max)
                run[j] = (run[j] + 1) * hit
                row_oor += hit
            n_oor += row_oor
        c = e - r  # the row whose column windows are complete
        if c < 0:
            continue
        # Rows below the image count as out of range: row c's window needs this many
        # consecutive out-of-range rows ending at row min(c + r, h - 1).
        need = np.int32(min(c + r, h - 1) - (c - r) + 1)
        for j in range(w):
            inner[j] = np.uint8(run[j] >= need)
        # AND over the row window by doubling, between distinct buffers through views indexed
        # from 0, so that each loop vectorises (r is not a compile-time constant).
        src = padded
        span = 1
        step = 0
        while span < 2 * r + 1:
            shift = min(span, 2 * r + 1 - span)
            dst = scratch_a if step % 2 == 0 else scratch_b
            ahead = src[shift:]
            for j in range(w + 2 * r - span - shift + 1):
                dst[j] = src[j] & ahead[j]
            src = dst
            span += shift
            step += 1
        for j in range(w):
            ok[j] = src[j]
        # Compaction eight pixels at a time: whole chunks in or out skip the per-pixel step.
        base = c * w
        for q in range(n_words):
            x = words[q]
            if x == _ALL_EIGHT:
                for t in range(8):
                    out[n + t] = base + 8 * q + t
                n += 8
            elif x != 0:
                for t in range(8):
                    out[n] = base + 8 * q + t
                    n += ok[8 * q + t]
        for j in range(8 * n_words, w):
            out[n] = base + j
            n += ok[j]
    return n, n_oor


@_jit
def group_ray_sums(keys, weights, weights32, feats, dirs):
    """Per-group sums of rays grouped by ``keys``.

    Args:
        keys: (N,) int64 group key of each ray.
        weights: (N,) float64 ray weights; ``weights32`` the same as float32.
        feats: (N, D) float32 ray features (C-contiguous).
        dirs: (N, 3) float64 ray directions.

    Returns:
        (ukeys (U,) sorted distinct keys, inv (N,) index of each ray's key in ukeys,
        feature sums (U, D) float32, weight sums (U,) float64, direction sums (U, 3) float64).
    """
    n = keys.shape[0]
    d = feats.shape[1]
    srt = np.sort(keys)
    n_u = 0
    for i in range(n):
        if i == 0 or srt[i] != srt[i - 1]:
            srt[n_u] = srt[i]
            n_u += 1
    ukeys = srt[:n_u].copy()
    inv = np.searchsorted(ukeys, keys)
    fsum = np.zeros((n_u, d), dtype=np.float32)
    wsum = np.zeros(n_u, dtype=np.float64)
    dsum = np.zeros((n_u, 3), dtype=np.float64)
    for i in range(n):
        g = inv[i]
        a = weights32[i]
        for k in range(d):
            fsum[g, k] += a * feats[i, k]
        wi = weights[i]
        wsum[g] += wi
        for k in range(3):
            dsum[g, k] += wi * dirs[i, k]
    return ukeys, inv, fsum, wsum, dsum
