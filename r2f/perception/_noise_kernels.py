"""Compiled kernels of the label encoder's error model (imported on first use: numba loads only
when the model runs)."""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray


@nb.njit(cache=True, nogil=True)
def grow_edges(
    rows: NDArray[np.int64],
    inst: NDArray[np.int64],
    is_object: NDArray[np.bool_],
    dilate: NDArray[np.bool_],
    erode: NDArray[np.bool_],
    width: int,
) -> NDArray[np.int64]:
    """``rows`` (H, W) after ``width`` passes of 4-neighbour mask growth: a pixel that is no object
    takes the label of a neighbouring dilating object; a pixel of an eroding object takes the
    label of a neighbouring other instance that is not eroding. ``inst`` (H, W) is each pixel's
    index into the per-instance flags ``is_object``, ``dilate``, ``erode``; neighbours are tried
    up, down, left, right, and each pass reads the previous pass's labels."""
    h, w = rows.shape
    src_r, src_i = rows.copy(), inst.copy()
    dst_r, dst_i = rows.copy(), inst.copy()
    dv = (-1, 1, 0, 0)
    du = (0, 0, -1, 1)
    for _ in range(width):
        for v in range(h):
            for u in range(w):
                me = src_i[v, u]
                dst_r[v, u] = src_r[v, u]
                dst_i[v, u] = me
                for k in range(4):
                    vv, uu = v + dv[k], u + du[k]
                    if vv < 0 or vv >= h or uu < 0 or uu >= w:
                        continue
                    nb_i = src_i[vv, uu]
                    if nb_i == me:
                        continue
                    if (not is_object[me] and dilate[nb_i]) or (erode[me] and not erode[nb_i]):
                        dst_r[v, u] = src_r[vv, uu]
                        dst_i[v, u] = nb_i
                        break
        src_r, dst_r = dst_r, src_r
        src_i, dst_i = dst_i, src_i
    return src_r
