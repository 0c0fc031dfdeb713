"""Dense goal detector (paper Section III-E).

Every step the detector takes the maximum cosine similarity between the query
embedding and the patches of the current feature map. The goal is declared
found once that maximum is ``>= tau_g`` for ``N_cons`` consecutive frames (a
frame below the threshold resets the counter). The argmax patch's centre pixel
is reprojected with the depth inside that patch to a 3D world goal point.

Depth of a patch: the median of the finite, in-range (``< r_max``) depth values
of the pixels the patch covers, when at least ``min_valid_fraction`` of them are
valid. Depth is z-depth (along the optical axis), so the point is
``pose @ (K^-1 (u, v, 1) * z)``. When the patch has too little valid depth (the
object is beyond ``r_max``, or the depth is invalid) there is no goal point:
the detection carries the world ray direction through the patch centre and a
distance estimate ``beyond_range_distance`` (default ``r_max``: a lower bound
on the range of an out-of-range object), measured along the ray.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.geometry import world_directions
from r2f.similarity import max_similarity
from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)

__all__ = [
    "Detection",
    "DetectorConfig",
    "GoalDetector",
    "patch_depth",
    "patch_points",
    "patch_points_and_cells",
]


@dataclass
class DetectorConfig(Checked):
    """Settings of :class:`GoalDetector`. The detection threshold ``tau_g`` is not here: it
    travels with the encoder (:class:`r2f.perception.base.EncoderThresholds`), since a cosine
    threshold means nothing outside one embedding space."""

    n_cons: int = ranged(3, ge=1, le=10**6)
    """Consecutive frames at or above ``tau_g`` needed to fire (paper and authors' code: 3)."""

    r_max: float = ranged(3.5, gt=0.0, le=1000.0)
    """Depth range (m); depths ``>= r_max`` (or ``inf``) are out of range."""

    min_valid_fraction: float = ranged(0.5, ge=0.0, le=1.0)
    """Fraction of a patch's pixels that must have finite in-range depth for the patch
    depth to be trusted (ours; the paper does not say). At most half in range, the patch is
    mostly a target beyond range over a sliver of something nearer, and its median depth would
    put the target on that sliver, metres short of it (wrong-place stops; benchmarks/RESULTS.md)."""

    target_min_valid_fraction: float = ranged(0.5, ge=0.0, le=1.0)
    """Fraction of valid depth pixels a target patch needs to contribute a ``target_points``
    entry (ours): a patch of a far object with a sliver of a nearer occluder must not
    place the target on the occluder."""

    beyond_range_distance: float | None = ranged(None, gt=0.0, le=1000.0)
    """Distance (m, along the ray) reported for a patch without valid depth; ``None`` = ``r_max``."""

    @classmethod
    def paper(cls) -> DetectorConfig:
        return cls()

    @classmethod
    def authors_code(cls) -> DetectorConfig:
        """The authors' code: 3 frames in a row at or above tau_g (0.14 in their SigLIP space)."""
        return cls(n_cons=3, r_max=3.5)


@dataclass
class Detection:
    """The detector's output for one frame.

    Attributes:
        score: max patch similarity of this frame.
        consecutive: frames in a row (this one included) with ``score >= tau_g``.
        fired: ``consecutive >= n_cons``: the goal is declared found.
        goal_point: (3,) world point of the argmax patch, or ``None`` when the
            patch has no valid depth (see ``distance``).
        pixel: (u, v) image pixel at the argmax patch's centre.
        patch: (row, col) of the argmax patch in the feature grid.
        direction: (3,) unit world direction of the ray through ``pixel``.
        distance: metres along ``direction`` from the camera to ``goal_point``, or
            the estimate ``beyond_range_distance`` when there is no valid depth.
        depth_valid: whether ``goal_point`` comes from measured depth.
        camera_position: (3,) ray origin.
        target_points: (K, 3) world points of every patch at or above ``tau_g`` that has
            valid depth (empty when this frame is not a hit): the visible extent of the
            target, whose centre is a better approach goal for large objects than the
            argmax patch on their near edge.
        target_scores: (K,) the similarity of each of ``target_points``' patches.
        tau_g: the threshold the frame was judged with (scores mean something only
            relative to it: it travels with the encoder).
    """

    score: float
    consecutive: int
    fired: bool
    goal_point: NDArray[np.float64] | None
    pixel: tuple[float, float]
    patch: tuple[int, int]
    direction: NDArray[np.float64]
    distance: float
    depth_valid: bool
    camera_position: NDArray[np.float64]
    target_points: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    target_scores: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    tau_g: float = math.nan

    @property
    def hit(self) -> bool:
        """Whether this frame was above the threshold."""
        return self.consecutive > 0

    def estimated_point(self) -> NDArray[np.float64]:
        """``goal_point``, or the point ``distance`` along the ray when there is none."""
        if self.goal_point is not None:
            return self.goal_point
        return self.camera_position + self.distance * self.direction


def patch_depth(
    depth: NDArray[np.floating[Any]], feature_map: FeatureMap, row: int, col: int, r_max: float
) -> tuple[float, float]:
    """Median finite in-range depth of the pixels covered by patch (row, col).

    Args:
        depth: (H, W) metres.
        feature_map: gives the patch tiling (``cells_of_pixels``).
        row, col: the patch.
        r_max: values ``>= r_max`` are out of range and ignored.

    Returns:
        (median depth or ``nan`` when none is valid, fraction of valid pixels).
    """
    h, w = feature_map.grid_shape
    H, W = feature_map.image_height, feature_map.image_width
    # Pixels v with floor(v * h / H) == row: v in [ceil(row H / h), ceil((row + 1) H / h)).
    v0, v1 = -(-row * H // h), -(-(row + 1) * H // h)
    u0, u1 = -(-col * W // w), -(-(col + 1) * W // w)
    block = np.asarray(depth[v0:v1, u0:u1], dtype=np.float64)
    if block.size == 0:
        return math.nan, 0.0
    ok = np.isfinite(block) & (block < r_max)
    frac = float(np.count_nonzero(ok)) / block.size
    if not ok.any():
        return math.nan, frac
    return float(np.median(block[ok])), frac


def patch_points(
    obs: Observation,
    feature_map: FeatureMap,
    mask: NDArray[np.bool_],
    r_max: float,
    min_valid_fraction: float,
) -> NDArray[np.float64]:
    """World points (K, 3) of the patch centres selected by ``mask`` (h, w), at their median depth.

    Patches with fewer than ``min_valid_fraction`` finite in-range depth pixels are left out.
    When the image does not tile evenly into the grid, each patch's centre pixel depth is used.
    """
    return patch_points_and_cells(obs, feature_map, mask, r_max, min_valid_fraction)[0]


def patch_points_and_cells(
    obs: Observation,
    feature_map: FeatureMap,
    mask: NDArray[np.bool_],
    r_max: float,
    min_valid_fraction: float,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """:func:`patch_points` with the (row, col) grid cell of each point: (K, 3), (K,), (K,),
    in the raster order of ``mask``."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return np.zeros((0, 3)), rows.astype(np.int64), cols.astype(np.int64)
    h, w = feature_map.grid_shape
    H, W = obs.depth.shape
    depth = np.asarray(obs.depth, dtype=np.float64)
    if H % h == 0 and W % w == 0:
        blocks = depth.reshape(h, H // h, w, W // w).transpose(0, 2, 1, 3)[rows, cols].reshape(len(rows), -1)
        ok = np.isfinite(blocks) & (blocks < r_max)
        frac = ok.mean(axis=1)
        keep = (frac >= max(min_valid_fraction, 1e-9)) & ok.any(axis=1)
        rows, cols, blocks, ok = rows[keep], cols[keep], blocks[keep], ok[keep]
        z = np.nanmedian(np.where(ok, blocks, np.nan), axis=1) if len(rows) else np.zeros(0)
        keep = np.ones(len(rows), dtype=bool)
    else:
        u, v = feature_map.cell_center_pixel(rows, cols)  # type: ignore[arg-type]
        z = depth[np.clip(np.round(v).astype(int), 0, H - 1), np.clip(np.round(u).astype(int), 0, W - 1)]
        keep = np.isfinite(z) & (z < r_max)
    rows, cols, z = rows[keep], cols[keep], z[keep]
    u, v = feature_map.cell_center_pixel(rows, cols)
    k = obs.intrinsics
    p_cam = np.stack([(np.asarray(u) - k.cx) / k.fx * z, (np.asarray(v) - k.cy) / k.fy * z, z], axis=1)
    points = p_cam @ obs.pose[:3, :3].T + obs.pose[:3, 3]
    return points, rows.astype(np.int64), cols.astype(np.int64)


class GoalDetector:
    """Max-patch-similarity goal detector with an ``N_cons`` consecutive-frame rule."""

    def __init__(self, config: DetectorConfig | None = None, *, tau_g: float):
        """``tau_g``: threshold on the max patch cosine similarity (the encoder's calibrated value;
        paper: 0.14 in SigLIP space)."""
        self.config = config or DetectorConfig()
        self.tau_g = tau_g
        self.consecutive = 0
        self.last: Detection | None = None

    def reset(self) -> None:
        """New episode / new query: clear the counter."""
        self.consecutive = 0
        self.last = None

    @staticmethod
    def similarity_map(
        feature_map: FeatureMap, text_embedding: NDArray[np.floating[Any]]
    ) -> NDArray[np.float32]:
        """(h, w) cosine similarity of every patch with the query (D,), or with the best of its
        forms (K, D) (normalised here)."""
        return max_similarity(feature_map.features, text_embedding)

    def update(
        self, obs: Observation, feature_map: FeatureMap, text_embedding: NDArray[np.floating[Any]]
    ) -> Detection:
        """Process one frame.

        Args:
            obs: the frame (depth (H, W), pose, intrinsics).
            feature_map: its dense features (h, w, D).
            text_embedding: (D,) query embedding, or (K, D) forms of it (the best form counts).
        """
        cfg = self.config
        sim = self.similarity_map(feature_map, text_embedding)
        flat = int(np.argmax(sim))
        row, col = divmod(flat, sim.shape[1])
        score = float(sim[row, col])
        self.consecutive = self.consecutive + 1 if score >= self.tau_g else 0
        fired = self.consecutive >= cfg.n_cons
        if (feature_map.image_height, feature_map.image_width) != obs.depth.shape:
            raise ValueError(
                f"feature map of a {feature_map.image_height}x{feature_map.image_width} image "
                f"does not match depth {obs.depth.shape}"
            )
        u_img, v_img = feature_map.cell_center_pixel(row, col)
        direction = world_directions(np.array([u_img]), np.array([v_img]), obs.intrinsics, obs.pose)[0]
        origin = np.asarray(obs.pose[:3, 3], dtype=np.float64)
        z, frac = patch_depth(obs.depth, feature_map, row, col, cfg.r_max)
        goal: NDArray[np.float64] | None = None
        valid = bool(np.isfinite(z)) and frac >= cfg.min_valid_fraction and frac > 0.0
        if valid:
            k = obs.intrinsics
            p_cam = np.array([(u_img - k.cx) / k.fx * z, (v_img - k.cy) / k.fy * z, z])
            goal = obs.pose[:3, :3] @ p_cam + origin
            distance = float(np.linalg.norm(goal - origin))
        else:
            est = cfg.beyond_range_distance
            distance = float(cfg.r_max if est is None else est)
        if self.consecutive > 0:
            points, prow, pcol = patch_points_and_cells(
                obs, feature_map, sim >= self.tau_g, cfg.r_max, cfg.target_min_valid_fraction
            )
            point_scores = sim[prow, pcol].astype(np.float64)
        else:
            points, point_scores = np.zeros((0, 3)), np.zeros(0)
        det = Detection(
            target_points=points,
            target_scores=point_scores,
            score=score,
            consecutive=self.consecutive,
            fired=fired,
            goal_point=goal,
            pixel=(float(u_img), float(v_img)),
            patch=(int(row), int(col)),
            direction=direction,
            distance=distance,
            depth_valid=valid,
            camera_position=origin,
            tau_g=self.tau_g,
        )
        if fired and (self.last is None or not self.last.fired):
            log.debug("goal detector fired: score %.3f at patch %s, point %s", score, det.patch, goal)
        self.last = det
        return det
