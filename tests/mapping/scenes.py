"""Analytic test scenes for the mapping tests: depth images of boxes rendered exactly."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from r2f.geometry import pixel_rays_camera
from r2f.types import CameraIntrinsics


def render_box_room(
    intr: CameraIntrinsics,
    pose: NDArray[np.float64],
    lo: tuple[float, float, float],
    hi: tuple[float, float, float],
    r_max: float = 3.5,
    obstacles: list[tuple[tuple[float, float, float], tuple[float, float, float]]] | None = None,
) -> NDArray[np.float32]:
    """Z-depth (H, W) float32 of the inside of the box [lo, hi] seen from ``pose``.

    Optional solid axis-aligned boxes ``obstacles`` (lo, hi) stand inside the room.
    Depth beyond ``r_max`` (z-depth) is ``inf``, as the simulator writes it.
    """
    rays = pixel_rays_camera(intr).reshape(-1, 3).astype(np.float64)  # z = 1: t is z-depth
    dirs = rays @ pose[:3, :3].T
    o = pose[:3, 3]
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t1 = (lo_a - o) * inv
        t2 = (hi_a - o) * inv
    t_exit = np.nanmin(np.maximum(t1, t2), axis=1)  # leaving the room from inside
    t = t_exit
    for blo, bhi in obstacles or []:
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (np.asarray(blo, float) - o) * inv
            b = (np.asarray(bhi, float) - o) * inv
        tn = np.nanmax(np.minimum(a, b), axis=1)
        tf = np.nanmin(np.maximum(a, b), axis=1)
        hit = (tn <= tf) & (tn > 0)
        t = np.where(hit & (tn < t), tn, t)
    d = t.reshape(intr.height, intr.width).astype(np.float32)
    d[d > r_max] = np.inf
    return d
