"""Top-down 2D value map for the VLFM-style ``value-map`` baseline.

Each step one image-level query similarity (by default the maximum over the
feature map's patches of ``f . t_q``; optionally the mean of the top-k
patches) is painted over the part of the floor plane the camera saw:

* the horizontal field-of-view cone, up to ``r_max`` (planar distance);
* limited per image column by the visible range: the largest planar distance of
  the column's pixels (out-of-range pixels count as ``r_max``; ``nan`` pixels are
  ignored), so cells behind the farthest surface seen in that direction are not
  painted. A cell is looked up in the column whose azimuth is nearest to the
  cell's azimuth.

Confidence of a painted cell: ``cos^2(a / (hfov / 2) * pi / 2)`` with ``a`` the
horizontal angle between the cell and the optical axis (1 on the axis, 0 at the
edge of the field of view), as in VLFM. Fusion with what the cell held:

    v = (c_old v_old + c_new v_new) / (c_old + c_new)
    c = (c_old^2 + c_new^2) / (c_old + c_new)

The grid is indexed ``[i, j]`` with ``i`` along world X and ``j`` along world Z
(Y is up); cell ``(i, j)`` covers ``[x0 + i res, x0 + (i + 1) res) x [z0 + j res, ...)``.
It either grows to whatever is painted or has fixed bounds.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.geometry import pixel_rays_camera, world_directions
from r2f.similarity import max_similarity
from r2f.types import CameraIntrinsics, FeatureMap, Observation

log = logging.getLogger(__name__)

__all__ = ["ValueMap", "ValueMapConfig", "image_score"]


@dataclass
class ValueMapConfig(Checked):
    """Settings of :class:`ValueMap`."""

    resolution: float = ranged(0.1, gt=0.0, le=10.0)
    """Cell size (m); the paper's voxel size."""

    r_max: float = ranged(3.5, gt=0.0, le=1000.0)
    """Depth range (m): the painted cone ends at this planar distance."""

    score: Literal["max", "topk_mean"] = "max"
    """Image-level similarity: ``max`` over patches of ``f . t_q`` (as the detector) or
    ``topk_mean``, the mean of the ``top_k`` largest patch similarities."""

    top_k: int = ranged(5, ge=1, le=10**6)
    """Patches averaged by ``score = "topk_mean"``."""

    confidence_power: float = ranged(2.0, ge=0.0, le=100.0)
    """Exponent of the cosine in the confidence (VLFM: 2)."""

    growth_margin: float = ranged(5.0, ge=0.0, le=1000.0)
    """When a growable map must grow, it adds this much (m) beyond what is needed."""

    row_stride: int = ranged(1, ge=1, le=10**4)
    """Use every ``row_stride``-th image row for the per-column visible range (speed)."""


def image_score(
    feature_map: FeatureMap, text_embedding: NDArray[np.floating[Any]], mode: str = "max", top_k: int = 5
) -> float:
    """Image-level similarity of a feature map (h, w, D) with a query (D,) or the best of its
    forms (K, D) (normalised here)."""
    sim = max_similarity(feature_map.features, text_embedding).reshape(-1)
    if mode == "max":
        return float(sim.max())
    k = min(int(top_k), sim.size)
    return float(np.partition(sim, sim.size - k)[sim.size - k :].mean())


class ValueMap:
    """Confidence-weighted top-down map of image-level query similarity (see the module docstring).

    Args:
        config: settings.
        bounds: ``(x_min, z_min, x_max, z_max)`` world metres for a fixed-size map
            (painting outside is dropped); ``None`` = grow as needed.
    """

    def __init__(
        self, config: ValueMapConfig | None = None, bounds: tuple[float, float, float, float] | None = None
    ):
        self.config = config or ValueMapConfig()
        self.fixed = bounds is not None
        res = self.config.resolution
        if bounds is not None:
            x0, z0, x1, z1 = (float(b) for b in bounds)
            if x1 <= x0 or z1 <= z0:
                raise ValueError(f"empty bounds {bounds}")
            self.origin = np.array([x0, z0])
            shape = (math.ceil((x1 - x0) / res - 1e-9), math.ceil((z1 - z0) / res - 1e-9))
        else:
            self.origin = np.zeros(2)
            shape = (0, 0)
        self.value = np.zeros(shape, dtype=np.float64)
        """(nx, nz) fused value (0 where never painted)."""
        self.confidence = np.zeros(shape, dtype=np.float64)
        """(nx, nz) fused confidence (0 where never painted)."""
        self._k_cache: tuple[tuple[Any, ...], NDArray[np.float32]] | None = None

    # ------------------------------------------------------------------ grid

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.value.shape[0]), int(self.value.shape[1])

    def cell_of(self, xz: NDArray[np.floating[Any]]) -> NDArray[np.int64]:
        """Cell indices (N, 2) of world (x, z) points (N, 2) (may be outside the grid)."""
        return np.floor((np.asarray(xz, dtype=np.float64) - self.origin) / self.config.resolution).astype(
            np.int64
        )

    def _ensure(self, lo: NDArray[np.int64], hi: NDArray[np.int64]) -> None:
        """Grow so that cells ``lo .. hi - 1`` (each (2,)) exist (growable maps only)."""
        nx, nz = self.shape
        if nx > 0 and lo[0] >= 0 and lo[1] >= 0 and hi[0] <= nx and hi[1] <= nz:
            return
        m = math.ceil(self.config.growth_margin / self.config.resolution)
        if nx == 0:
            new_lo, new_hi = lo - m, hi + m
        else:
            new_lo = np.minimum(lo - m * (lo < 0), 0)
            new_hi = np.maximum(hi + m * (hi > np.array([nx, nz])), [nx, nz])
        shape = (int(new_hi[0] - new_lo[0]), int(new_hi[1] - new_lo[1]))
        val = np.zeros(shape)
        conf = np.zeros(shape)
        if nx > 0:
            sx, sz = int(-new_lo[0]), int(-new_lo[1])
            val[sx : sx + nx, sz : sz + nz] = self.value
            conf[sx : sx + nx, sz : sz + nz] = self.confidence
        self.origin = self.origin + new_lo * self.config.resolution
        self.value, self.confidence = val, conf

    # ------------------------------------------------------------------ painting

    def _planar_factor(self, intr: CameraIntrinsics, rot: NDArray[np.float64]) -> NDArray[np.float32]:
        """(H', W) planar (XZ) length of the camera rays with z = 1, for the used rows."""
        up_cam = rot.T @ np.array([0.0, 1.0, 0.0])  # world up in camera axes
        key = (intr, self.config.row_stride, *np.round(up_cam, 6).tolist())
        if self._k_cache is not None and self._k_cache[0] == key:
            return self._k_cache[1]
        rays = pixel_rays_camera(intr)[:: self.config.row_stride]  # (H', W, 3), z = 1
        along_up = rays @ up_cam.astype(np.float32)
        k = np.sqrt(np.maximum(np.einsum("hwi,hwi->hw", rays, rays) - along_up**2, 0.0)).astype(np.float32)
        self._k_cache = (key, k)
        return k

    def visible_range(self, obs: Observation) -> NDArray[np.float64]:
        """(W,) planar visible range (m) per image column, clipped to ``r_max``."""
        r_max = self.config.r_max
        depth = obs.depth[:: self.config.row_stride]
        k = self._planar_factor(obs.intrinsics, obs.pose[:3, :3])
        planar = depth * k
        planar = np.where(depth >= r_max, r_max, planar)  # out of range (inf included)
        planar = np.where(np.isnan(planar), 0.0, planar)
        return np.minimum(planar.max(axis=0), r_max).astype(np.float64)

    def paint(self, obs: Observation, value: float) -> int:
        """Fuse ``value`` into the cells the camera saw in ``obs``; returns the cells updated."""
        cfg = self.config
        res = cfg.resolution
        pose = obs.pose
        intr = obs.intrinsics
        cam = np.array([pose[0, 3], pose[2, 3]])
        fwd = np.array([pose[0, 2], pose[2, 2]])
        nf = float(np.linalg.norm(fwd))
        if nf < 1e-6:
            log.debug("camera looks straight up or down: nothing painted")
            return 0
        fwd /= nf
        right = np.array([-fwd[1], fwd[0]])
        # Azimuths of the column boundaries u = -0.5 .. W - 0.5 (through the principal
        # row), increasing to the right: column c spans [edge[c], edge[c + 1]).
        edges_u = np.arange(intr.width + 1, dtype=np.float64) - 0.5
        d = world_directions(edges_u, np.full(intr.width + 1, intr.cy), intr, pose)
        d2 = d[:, [0, 2]]
        edges = np.arctan2(d2 @ right, d2 @ fwd)
        if np.any(np.diff(edges) <= 0):
            log.debug("column azimuths not monotonic (extreme tilt): nothing painted")
            return 0
        rng_col = self.visible_range(obs)
        half = math.radians(intr.hfov_deg) / 2.0
        # Cells within r_max of the camera.
        lo = self.cell_of((cam - cfg.r_max)[None])[0]
        hi = self.cell_of((cam + cfg.r_max)[None])[0] + 1
        if not self.fixed:
            self._ensure(lo, hi)  # may move the origin: recompute the window
            lo = self.cell_of((cam - cfg.r_max)[None])[0]
            hi = self.cell_of((cam + cfg.r_max)[None])[0] + 1
        nx, nz = self.shape
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [nx, nz])
        if np.any(hi <= lo):
            return 0
        xs = self.origin[0] + (np.arange(lo[0], hi[0]) + 0.5) * res
        zs = self.origin[1] + (np.arange(lo[1], hi[1]) + 0.5) * res
        dx = xs[:, None] - cam[0]
        dz = zs[None, :] - cam[1]
        r = np.hypot(dx, dz)
        a = np.arctan2(dx * right[0] + dz * right[1], dx * fwd[0] + dz * fwd[1])
        col = np.searchsorted(edges, a, side="right") - 1
        inside = (col >= 0) & (col < intr.width) & (np.abs(a) < half)
        col = np.clip(col, 0, intr.width - 1)
        vis = inside & (r <= rng_col[col]) & (r <= cfg.r_max)
        if not vis.any():
            return 0
        c_new = np.cos(a[vis] / half * (math.pi / 2.0)) ** cfg.confidence_power
        ii, jj = np.nonzero(vis)
        ii += lo[0]
        jj += lo[1]
        c_old = self.confidence[ii, jj]
        v_old = self.value[ii, jj]
        tot = c_old + c_new
        ok = tot > 0
        ii, jj, c_old, v_old, c_new, tot = ii[ok], jj[ok], c_old[ok], v_old[ok], c_new[ok], tot[ok]
        self.value[ii, jj] = (c_old * v_old + c_new * value) / tot
        self.confidence[ii, jj] = (c_old**2 + c_new**2) / tot
        return int(ii.size)

    def update(
        self, obs: Observation, feature_map: FeatureMap, text_embedding: NDArray[np.floating[Any]]
    ) -> float:
        """Paint this frame's image-level similarity with the query (D,) or its forms (K, D);
        returns the score painted."""
        s = image_score(feature_map, text_embedding, self.config.score, self.config.top_k)
        self.paint(obs, s)
        return s

    # ------------------------------------------------------------------ queries

    def _lookup(self, grid: NDArray[np.float64], points: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(p.shape[0])
        if grid.size == 0:
            return out
        ij = self.cell_of(p[:, [0, 2]])
        inside = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < grid.shape[0]) & (ij[:, 1] < grid.shape[1])
        out[inside] = grid[ij[inside, 0], ij[inside, 1]]
        return out

    def value_at(self, points: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        """Fused value (N,) at world points (N, 3) (Y ignored); 0 where never painted or outside."""
        return self._lookup(self.value, points)

    def confidence_at(self, points: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        """Fused confidence (N,) at world points (N, 3); 0 where never painted or outside."""
        return self._lookup(self.confidence, points)

    def reset(self) -> None:
        """Clear the values (fixed maps keep their bounds; growable maps shrink to empty)."""
        if self.fixed:
            self.value[:] = 0.0
            self.confidence[:] = 0.0
        else:
            self.origin = np.zeros(2)
            self.value = np.zeros((0, 0))
            self.confidence = np.zeros((0, 0))
