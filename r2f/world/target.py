"""The approach target: where the agent believes the detected object is.

The detector reports, per frame, the argmax patch and every patch above ``tau_g``
reprojected with depth (:class:`r2f.world.detector.Detection`). During an approach
those points accumulate; the target is the middle of the robust visible extent of the
blob of points connected to the anchor (the latest measured argmax patch), so large
objects are approached at their centre, and a neighbouring instance of the same
category (the next dining chair) does not stretch the estimate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from r2f.checks import Checked, ranged
from r2f.world.detector import Detection
from r2f.world.footprint_prior import FootprintPrior, FootprintPriors

__all__ = [
    "TargetConfig",
    "TargetEstimate",
    "connected_blob",
    "connected_mask",
    "footprint_prior_centre",
    "map_footprint",
    "square_footprint_centre",
    "wall_behind",
]

OccupiedAt = Callable[[NDArray[np.float64]], NDArray[np.bool_]]
"""World points (N, 3) -> (N,) whether the own map holds an occupied voxel there."""


@dataclass
class TargetConfig(Checked):
    """Settings of :class:`TargetEstimate`."""

    cluster_radius: float = ranged(2.0, gt=0.0, le=100.0)
    """Target patches seen during the approach within this planar distance (m) of the anchor
    (the last measured argmax patch) refine the target to the centre of their extent: large
    objects are approached at their centre rather than at the edge the first detection saw."""
    link_distance: float = ranged(0.3, gt=0.0, le=100.0)
    """Target points within ``cluster_radius`` are further restricted to the planar blob
    connected to the anchor at this linkage (m): two chairs 0.5 m apart are two objects, a bed
    is one. 0 keeps every point within the radius."""
    cell: float = ranged(0.1, gt=0.0, le=10.0)
    """Planar cell size (m) the target points are binned into for the blob linkage."""
    extent_percentile: float = ranged(2.0, ge=0.0, le=50.0)
    """The visible extent of the target points runs from this percentile to ``100 -`` it, per
    axis; the approach target is its middle. Small: the hidden far side of a large object
    already makes the visible extent an underestimate; not 0, so stray boundary patches do not
    stretch it."""
    max_points: int = ranged(4000, ge=1, le=10**8)
    """The refinement keeps at most this many most recent target points."""
    strongest_evidence: float | None = ranged(0.5, ge=0.0, le=1.0)
    """Follow the strongest sighting of the approach. With a value ``f`` in [0, 1], a frame's
    argmax patch moves the target (a measured patch re-anchors it, a beyond-range one sends
    the approach back along its ray) only when its score is at least
    ``tau_g + f * (best - tau_g)``, ``best`` being the highest score of this approach. A
    half-covered patch of a far target over a near surface scores well below a fully covered
    one, and without this rule the near surface it has depth for becomes the "measured" target,
    metres short. Scaled between the encoder's own ``tau_g`` and the best score, ``f`` means the
    same for any encoder. None: the latest measured argmax patch anchors the target, whatever
    its score. 0.5: halfway, so a half-covered patch never outranks a fully covered one
    (benchmarks/RESULTS.md)."""
    footprint_min_height: float = ranged(0.2, ge=0.0, le=100.0)
    """Voxels this far (m) or less above the floor are not part of a grown footprint (floor
    voxels would join everything)."""
    footprint_clear_above: float = ranged(0.8, ge=0.0, le=100.0)
    """A column is joined to a grown footprint only when nothing is occupied from 0.2 m to this
    far (m) above the target blob's top."""
    square_footprint_prior: bool = True
    """Estimate the part of the object hidden behind its visible face: seen from the camera, the
    object is assumed at least as deep as its visible extent is wide (a square footprint), so
    :attr:`TargetEstimate.hidden_centre` lies half the missing depth behind the visible centre.
    A bed whose top is above the camera shows only its near face; the visible centre then lies
    on that face, ~1.2 m in front of the centre that success counts from. False: no estimate."""
    category_footprint_prior: bool = False
    """Estimate the hidden part from the target category's footprint statistics instead
    (:mod:`r2f.world.footprint_prior`, :attr:`TargetEstimate.footprint_prior` set by the policy
    from the query; categories without one keep the square prior): a face narrower than nearly
    every long side of the category is an end, so the long side lies behind it (a bed seen from
    its foot, a sofa from its arm); a wider face is a long side, and the short side lies behind
    (the square prior gets both wrong). A king-size bed seen from its foot looks like a single
    bed's side and is still placed short. Off here; on in the ``ours`` preset
    (benchmarks/RESULTS.md)."""
    footprint_priors: str | None = None
    """Path of a footprint table (``scripts/build_footprint_priors.py``) for
    ``category_footprint_prior``; None: the table shipped with the package."""

    deep_wall_low: float | None = ranged(None, ge=0.0, le=100.0)
    """With the own map, :meth:`TargetEstimate.deep_centre` ends the object at the first *wall*
    behind its visible part (:func:`wall_behind`): a column occupied from this far (m) above the
    object's top to ``deep_wall_high`` (a wall; a headboard is lower), on the visible face's middle
    line or a quarter of its width to either side. None (the default): the category's deep
    footprint alone; with 0.8 it removed most needless last legs but also a success
    (benchmarks/RESULTS.md, "Tried and not adopted")."""
    deep_wall_high: float = ranged(1.2, ge=0.0, le=100.0)
    """Top (m above the object's top) of the band ``deep_wall_low`` starts."""

    keep_instance: bool = False
    """Once measured, the anchor stays on the object it is on while a frame shows that object as
    well as any other: a strong frame whose argmax patch lies on another blob (not joined to the
    anchor at ``link_distance`` through this frame's and the approach's target points) re-anchors
    on the anchor's own object when one of its patches scores as high as the argmax, and moves
    to the other object only when that one scores strictly higher. Two instances of the category
    in view score alike (the label encoder: exactly alike, and the argmax is the first in raster
    order), so without this the anchor jumps between them as the view turns (two dining chairs).
    False: the latest strong argmax patch anchors the target. Off here; on in the ``ours``
    preset (benchmarks/RESULTS.md)."""

    def check(self) -> None:
        low, high = self.deep_wall_low, self.deep_wall_high
        if low is not None and low > high:
            raise ValueError(
                f"TargetConfig.deep_wall_low must be None or in [0, deep_wall_high], got {low} (high {high})"
            )
        if self.footprint_priors is not None:
            # Read once here, so a missing or corrupt table is one error before any episode.
            FootprintPriors.load(self.footprint_priors)


def connected_blob(
    points: NDArray[np.float64], seed: NDArray[np.float64], link: float, cell: float
) -> NDArray[np.float64]:
    """The points (K, 3) of ``points`` (N, 3) connected to ``seed`` (3,) in the floor plane.

    Points are binned into ``cell``-sized planar cells; cells closer than ``link`` (m, centre to
    centre) are linked; the component of the cell nearest ``seed`` is kept. Two chairs 0.5 m
    apart are two blobs at ``link`` 0.3 m; one bed stays one blob. Empty input gives empty output.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p[connected_mask(p, seed, link, cell)]


def connected_mask(
    points: NDArray[np.float64], seed: NDArray[np.float64], link: float, cell: float
) -> NDArray[np.bool_]:
    """(N,) which of ``points`` (N, 3) :func:`connected_blob` keeps."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=bool)
    ij = np.floor(p[:, [0, 2]] / cell).astype(np.int64)
    cells, inverse = np.unique(ij, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    centres = (cells + 0.5) * cell
    pairs = cKDTree(centres).query_pairs(link + 1e-9, output_type="ndarray")
    n = len(cells)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    labels = connected_components(graph, directed=False)[1]
    s = np.asarray(seed, dtype=np.float64).reshape(3)[[0, 2]]
    start = int(np.argmin(np.linalg.norm(centres - s, axis=1)))
    mask: NDArray[np.bool_] = labels[inverse] == labels[start]
    return mask


class TargetEstimate:
    """The approach target of one candidate (see module docstring).

    Attributes:
        point: (3,) current target estimate, or None when there is no candidate.
        measured: whether the target comes from measured depth (else it is a beyond-range
            estimate ``r_max`` along the detection ray, to be confirmed by depth).
        anchor: (3,) the latest argmax patch with measured depth, or None.
        anchor_score: the detection score of that patch (-inf before one).
        best_score: the highest detection score of this approach (-inf before one).
        cloud: (K, 3) target points seen since the candidate began (at most ``max_points``).
        blob: (K, 3) the points of ``cloud`` on the anchor's object (the last refinement's blob).
    """

    def __init__(self, config: TargetConfig | None = None) -> None:
        self.config = config or TargetConfig()
        self.footprint_prior: FootprintPrior | None = None
        """The target category's footprint (set by the policy) for
        :attr:`TargetConfig.category_footprint_prior`."""
        self.clear()

    def clear(self) -> None:
        """No candidate."""
        self.point: NDArray[np.float64] | None = None
        self.measured = False
        self.anchor: NDArray[np.float64] | None = None
        self.cloud: NDArray[np.float64] | None = None
        self.best_score = -math.inf
        self.anchor_score = -math.inf
        self.hidden_centre: NDArray[np.float64] | None = None
        self.blob: NDArray[np.float64] | None = None
        self.camera: NDArray[np.float64] | None = None

    def begin(self, point: NDArray[np.float64], measured: bool) -> None:
        """A new candidate at ``point`` (3,), from depth when ``measured``."""
        self.point = point
        self.measured = measured
        self.anchor = point if measured else None
        self.cloud = None
        self.hidden_centre = None
        self.blob = None
        self.camera = None
        self.best_score = -math.inf
        self.anchor_score = -math.inf

    def _strong_enough(self, det: Detection) -> bool:
        """Whether ``det``'s argmax may move the target (:attr:`TargetConfig.strongest_evidence`)."""
        f = self.config.strongest_evidence
        if f is None or not math.isfinite(det.tau_g):
            return True
        return det.score >= det.tau_g + f * (self.best_score - det.tau_g)

    def refine(self, det: Detection) -> None:
        """Update the target from a frame where the target is seen.

        The anchor is the latest argmax patch with measured depth (else the first beyond-range
        estimate). Once measured, the target is the centre of the visible extent of the target
        points connected to the anchor. With :attr:`TargetConfig.strongest_evidence`, only
        frames strong enough move it, and a beyond-range sighting stronger than the anchor
        sends the approach back along its ray.
        """
        self.best_score = max(self.best_score, det.score)
        strong = self._strong_enough(det)
        if det.depth_valid and det.goal_point is not None:
            if strong:
                self.anchor, self.anchor_score = self._next_anchor(det)
                self.measured = True
        elif not self.measured:
            # Still beyond range: follow the latest ray, r_max ahead, until depth measures it.
            if strong:
                self.point = det.estimated_point()
            return
        elif self.config.strongest_evidence is not None and strong and det.score > self.anchor_score:
            # A sighting beyond range beats the measured anchor, which was a weaker patch on
            # something nearer: follow the ray again until depth measures the target.
            self.measured = False
            self.anchor = None
            self.cloud = None
            self.hidden_centre = None
            self.blob = None
            self.point = det.estimated_point()
            return
        cfg = self.config
        if len(det.target_points):
            cloud = det.target_points if self.cloud is None else np.vstack([self.cloud, det.target_points])
            self.cloud = cloud[-cfg.max_points :]
        anchor = self.anchor if self.anchor is not None else self.point
        assert anchor is not None
        if not self.measured or self.cloud is None:
            self.point = anchor
            return
        near = self.cloud[np.linalg.norm((self.cloud - anchor)[:, [0, 2]], axis=1) <= cfg.cluster_radius]
        if len(near) and cfg.link_distance > 0:
            # Only the object the anchor is on: neighbouring instances (dining chairs) are other blobs.
            near = connected_blob(near, anchor, cfg.link_distance, cfg.cell)
        self.blob = near if len(near) else None
        self.camera = np.asarray(det.camera_position, dtype=np.float64)
        if len(near) == 0:
            self.point = anchor
            return
        self.point = self._extent_centre(near, anchor)
        self.hidden_centre = self._hidden_centre(near, det.camera_position)

    def _next_anchor(self, det: Detection) -> tuple[NDArray[np.float64], float]:
        """The anchor (3,) and its score after a strong measured frame: the frame's argmax patch,
        or with :attr:`TargetConfig.keep_instance` the best patch of the anchor's own object
        when that scores as high (ties go to the object already approached)."""
        assert det.goal_point is not None
        cfg = self.config
        points = det.target_points
        if not (cfg.keep_instance and self.measured and self.anchor is not None and len(points)):
            return det.goal_point, det.score
        scores = np.asarray(det.target_scores, dtype=np.float64)
        if len(scores) != len(points):
            raise ValueError(f"detection has {len(points)} target points but {len(scores)} target scores")
        anchor = self.anchor
        past = np.zeros((0, 3)) if self.cloud is None else self.cloud
        past = past[np.linalg.norm((past - anchor)[:, [0, 2]], axis=1) <= cfg.cluster_radius]
        pool = np.vstack([anchor[None, :], past, points, det.goal_point[None, :]])
        joined = connected_mask(pool, anchor, cfg.link_distance, cfg.cell)
        own = joined[1 + len(past) : -1]
        if joined[-1] or not own.any():
            return det.goal_point, det.score  # the argmax is on the anchor's object, or that is out of view
        best = int(np.flatnonzero(own)[np.argmax(scores[own])])
        if scores[best] >= det.score:
            return points[best].copy(), float(scores[best])
        return det.goal_point, det.score

    def _hidden_centre(
        self, blob: NDArray[np.float64], camera: NDArray[np.float64]
    ) -> NDArray[np.float64] | None:
        """The centre of the object's footprint with its hidden part, by the configured prior."""
        cfg = self.config
        if cfg.category_footprint_prior and self.footprint_prior is not None:
            return footprint_prior_centre(blob, camera, cfg.extent_percentile, self.footprint_prior)
        if cfg.square_footprint_prior:
            return square_footprint_centre(blob, camera, cfg.extent_percentile)
        return None

    def _footprint_cells(
        self, blob: NDArray[np.float64], anchor: NDArray[np.float64], occupied_at: OccupiedAt, floor_y: float
    ) -> NDArray[np.float64]:
        """:func:`map_footprint` of ``blob`` (K, 3) around ``anchor`` (3,) with this config's settings."""
        cfg = self.config
        return map_footprint(
            blob, anchor, occupied_at, cfg.cell, cfg.cluster_radius, floor_y,
            cfg.footprint_min_height, cfg.footprint_clear_above,
        )  # fmt: skip

    def _extent_centre(
        self,
        blob: NDArray[np.float64],
        anchor: NDArray[np.float64],
        occupied_at: OccupiedAt | None = None,
        floor_y: float = 0.0,
    ) -> NDArray[np.float64]:
        """The middle (3,) of the robust extent of ``blob`` (K, 3), grown with the own map's
        footprint (:func:`map_footprint`) when ``occupied_at`` is given."""
        cfg = self.config
        # Mid-range of the visible extent: nearer parts of an object cover more patches, so a
        # median would sit on the near side of a bed or sofa; the robust extent is centred.
        q = cfg.extent_percentile
        lo, hi = np.percentile(blob, [q, 100.0 - q], axis=0)
        if occupied_at is not None:
            cells = self._footprint_cells(blob, anchor, occupied_at, floor_y)
            if len(cells):
                lo[[0, 2]] = np.minimum(lo[[0, 2]], cells.min(axis=0))
                hi[[0, 2]] = np.maximum(hi[[0, 2]], cells.max(axis=0))
        return np.asarray((lo + hi) / 2.0)

    def footprint_centre(self, occupied_at: OccupiedAt, floor_y: float) -> NDArray[np.float64] | None:
        """The centre (3,) of the measured target's extent grown with the own map (occupied voxels
        joined to the target blob, :func:`map_footprint`; ``floor_y`` the floor height, m): the
        far half of a bed the detector saw only at a grazing angle. None without a measured blob."""
        if not self.measured or self.blob is None or self.anchor is None:
            return None
        return self._extent_centre(self.blob, self.anchor, occupied_at, floor_y)

    def deep_centre(self, occupied_at: OccupiedAt | None = None) -> NDArray[np.float64] | None:
        """The centre (3,) of the measured target were it as deep as a deep one of its category
        (:meth:`FootprintPrior.depth_behind` with ``high``, the table's 90th percentile) behind its
        visible face: with the visible centre (:attr:`point`), the range where the true centre
        lies along the view. With ``TargetConfig.deep_wall_low`` and the own map's
        ``occupied_at``, the object ends at the first wall behind it (:func:`wall_behind`).
        Without a category prior, :attr:`hidden_centre`; the visible centre when nothing is
        hidden; None without a measured blob."""
        if not self.measured or self.blob is None or self.camera is None or self.point is None:
            return None
        cfg = self.config
        deep: NDArray[np.float64] | None
        if cfg.category_footprint_prior and self.footprint_prior is not None:
            prior = self.footprint_prior
            blob = self.blob
            low = cfg.deep_wall_low

            def wall(frame: ViewFrame, hidden: float) -> float:
                assert occupied_at is not None and low is not None
                return wall_behind(blob, frame, hidden, occupied_at, (low, cfg.deep_wall_high), cfg.cell)

            deep = _centre_behind(
                blob, self.camera, cfg.extent_percentile, lambda width: prior.depth_behind(width, True),
                wall if occupied_at is not None and low is not None else None,
            )  # fmt: skip
        else:
            deep = self.hidden_centre
        return self.point.copy() if deep is None else deep

    def hidden_footprint_centre(self, occupied_at: OccupiedAt, floor_y: float) -> NDArray[np.float64] | None:
        """The centre (3,) of the measured target's extent grown only *behind* what the camera saw:
        in the floor frame of the last view (``along`` from the camera toward the blob, ``across``
        perpendicular), the own map's footprint cells (:func:`map_footprint`) within the blob's
        across extent (one ``cell`` of slack) and not in front of it push its far edge back; the
        across extent stays the blob's. The square-footprint prior's hidden depth, measured by the
        map instead of assumed; furniture beside the object (a nightstand, a sink) is not joined.
        None without a measured blob."""
        if not self.measured or self.blob is None or self.anchor is None or self.camera is None:
            return None
        cfg = self.config
        blob = self.blob
        frame = ViewFrame.of(blob, self.camera, cfg.extent_percentile)
        if frame is None:
            return None
        u, v = frame.along, frame.across
        along_lo, along_hi = frame.along_extent
        across_lo, across_hi = frame.across_extent
        cells = self._footprint_cells(blob, self.anchor, occupied_at, floor_y)
        far = float(along_hi)
        if len(cells):
            ca, cv = cells @ u, cells @ v
            behind = (ca >= along_lo) & (cv >= across_lo - cfg.cell) & (cv <= across_hi + cfg.cell)
            if behind.any():
                far = max(far, float(ca[behind].max()))
        centre_xz = u * (along_lo + far) / 2.0 + v * (across_lo + across_hi) / 2.0
        return np.array([centre_xz[0], float(np.median(blob[:, 1])), centre_xz[1]])


@dataclass(frozen=True)
class ViewFrame:
    """The floor frame of a view of some points: ``along`` (2,) the unit (x, z) direction from the
    camera toward their middle, ``across`` (2,) perpendicular to it, and the points' robust
    extents (lo, hi) in metres along each."""

    along: NDArray[np.float64]
    across: NDArray[np.float64]
    along_extent: tuple[float, float]
    across_extent: tuple[float, float]

    @staticmethod
    def of(points: NDArray[np.float64], camera: NDArray[np.float64], percentile: float) -> ViewFrame | None:
        """The frame of ``points`` (N >= 1, 3) seen from ``camera`` (3,), extents from
        ``percentile`` to ``100 - percentile``; None when the view direction is undefined."""
        view = (points.mean(axis=0) - np.asarray(camera, dtype=np.float64))[[0, 2]]
        norm = float(np.linalg.norm(view))
        if norm < 1e-6:
            return None
        u = view / norm
        v = np.array([-u[1], u[0]])
        xz = points[:, [0, 2]]
        along_lo, along_hi = np.percentile(xz @ u, [percentile, 100.0 - percentile])
        across_lo, across_hi = np.percentile(xz @ v, [percentile, 100.0 - percentile])
        return ViewFrame(u, v, (float(along_lo), float(along_hi)), (float(across_lo), float(across_hi)))


def square_footprint_centre(
    points: NDArray[np.float64], camera: NDArray[np.float64], percentile: float
) -> NDArray[np.float64] | None:
    """The centre (3,) of a square-footprint object whose visible points (N, 3) are ``points``.

    In the floor frame of the view (``along`` from ``camera`` (3,) toward the points' middle,
    ``across`` perpendicular), the robust extents run from ``percentile`` to ``100 - percentile``.
    When the object looks wider than deep, the missing depth is assumed hidden behind it: the
    centre is the middle of the extents moved ``(across - along) / 2`` away from the camera.
    None when nothing is hidden (as deep as wide already) or the view direction is undefined.
    """
    return _centre_behind(points, camera, percentile, lambda width: width)


def footprint_prior_centre(
    points: NDArray[np.float64], camera: NDArray[np.float64], percentile: float, prior: FootprintPrior
) -> NDArray[np.float64] | None:
    """The centre (3,) of an object of footprint ``prior`` whose visible points (N, 3) are ``points``.

    In the floor frame of the view (:class:`ViewFrame`), the visible face's width is the robust
    across extent; the object's depth along the view is :meth:`FootprintPrior.depth_behind` of
    it, and the part of that depth not seen is assumed hidden behind the visible points: the
    centre is the middle of the extents moved half of it away from the camera. None when
    nothing is hidden (the visible points are as deep already) or the view direction is undefined.
    """
    return _centre_behind(points, camera, percentile, prior.depth_behind)


def wall_behind(
    points: NDArray[np.float64],
    frame: ViewFrame,
    hidden: float,
    occupied_at: OccupiedAt,
    band: tuple[float, float],
    cell: float,
) -> float:
    """How far (m, at most ``hidden``) an object whose visible points (N, 3) are ``points`` can run
    on behind their far edge, in the floor frame ``frame`` of the view: up to the first *wall*
    column of the own map, a column with an occupied voxel from ``band[0]`` to ``band[1]`` m above
    the points' top (their 98th height percentile), on the visible face's middle line or a
    quarter of its width to either side, sampled every ``cell`` m."""
    if hidden <= 0.0:
        return 0.0
    top = float(np.percentile(np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, 1], 98.0))
    heights = np.arange(top + band[0], top + band[1] + 1e-9, cell)
    across_lo, across_hi = frame.across_extent
    steps = np.arange(0.0, hidden + 1e-9, cell)  # (T,) behind the far edge
    lines = (across_lo + across_hi) / 2.0 + np.array([-0.25, 0.0, 0.25]) * (across_hi - across_lo)
    xz = (frame.along_extent[1] + steps)[:, None, None] * frame.along + lines[None, :, None] * frame.across
    wall = _occupied_columns(xz[..., 0], xz[..., 1], heights, occupied_at).any(axis=1)  # (T,)
    return float(steps[int(np.argmax(wall))]) if wall.any() else hidden


def _centre_behind(
    points: NDArray[np.float64],
    camera: NDArray[np.float64],
    percentile: float,
    depth_of_width: Callable[[float], float],
    limit: Callable[[ViewFrame, float], float] | None = None,
) -> NDArray[np.float64] | None:
    """The centre (3,) of an object ``depth_of_width(visible width)`` deep along the view whose
    visible points (N, 3) are ``points``: the middle of their robust extents moved half the
    depth not seen away from ``camera``; None when nothing is hidden or the view is undefined.
    ``limit(frame, hidden)`` may shorten the depth not seen (:func:`wall_behind`)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return None
    frame = ViewFrame.of(p, camera, percentile)
    if frame is None:
        return None
    u, v = frame.along, frame.across
    along_lo, along_hi = frame.along_extent
    across_lo, across_hi = frame.across_extent
    hidden = depth_of_width(across_hi - across_lo) - (along_hi - along_lo)
    if hidden <= 0.0:
        return None
    if limit is not None:
        hidden = min(hidden, limit(frame, hidden))
    centre_xz = u * ((along_lo + along_hi) / 2.0 + hidden / 2.0) + v * (across_lo + across_hi) / 2.0
    return np.array([centre_xz[0], float(np.median(p[:, 1])), centre_xz[1]])


def _occupied_columns(
    gx: NDArray[np.float64], gz: NDArray[np.float64], heights: NDArray[np.float64], occupied_at: OccupiedAt
) -> NDArray[np.bool_]:
    """Whether each grid column (gx, gz: (m, m)) has an occupied voxel at one of ``heights`` (h,)."""
    if len(heights) == 0:
        return np.zeros(gx.shape, dtype=bool)
    q = np.empty((gx.size, len(heights), 3))
    q[:, :, 0] = gx.reshape(-1, 1)
    q[:, :, 1] = heights[None, :]
    q[:, :, 2] = gz.reshape(-1, 1)
    hit = np.asarray(occupied_at(q.reshape(-1, 3)), dtype=bool).reshape(gx.size, len(heights))
    return np.asarray(hit.any(axis=1), dtype=bool).reshape(gx.shape)


def map_footprint(
    points: NDArray[np.float64],
    anchor: NDArray[np.float64],
    occupied_at: OccupiedAt,
    cell: float,
    radius: float,
    floor_y: float,
    min_height: float,
    clear_above: float,
) -> NDArray[np.float64]:
    """Planar cell centres (K, 2) (x, z) of the object whose visible points are ``points`` (N, 3),
    grown with the own map (the last leg's ``grown-centre`` rule, :meth:`TargetEstimate.footprint_centre`).

    On a ``cell`` grid within ``radius`` of ``anchor`` (3,): a cell is *solid* when some voxel at
    the points' heights (their 2nd to 98th percentile, from ``floor_y + min_height``) is occupied
    and none from 0.2 m to ``clear_above`` above their top is; the footprint is the solid cells
    8-connected to the cells that hold points. Empty when no cell holds a point.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros((0, 2))
    y_lo, y_hi = np.percentile(p[:, 1], [2.0, 98.0])
    y_lo = max(float(y_lo), floor_y + min_height)
    if y_hi < y_lo:
        return np.zeros((0, 2))
    n = math.ceil(radius / cell)
    offsets = (np.arange(-n, n + 1) * cell).astype(np.float64)
    a = np.asarray(anchor, dtype=np.float64).reshape(3)
    gx, gz = np.meshgrid(a[0] + offsets, a[2] + offsets, indexing="ij")  # (m, m)
    band = np.arange(y_lo, y_hi + 1e-9, cell)
    above = np.arange(y_hi + 0.2, y_hi + clear_above + 1e-9, cell)

    inside = np.hypot(gx - a[0], gz - a[2]) <= radius
    solid = _occupied_columns(gx, gz, band, occupied_at) & ~_occupied_columns(gx, gz, above, occupied_at)
    solid &= inside
    ij = np.round((p[:, [0, 2]] - a[[0, 2]]) / cell).astype(np.int64) + n
    ok = np.all((ij >= 0) & (ij <= 2 * n), axis=1)
    seeds = np.zeros(gx.shape, dtype=bool)
    seeds[ij[ok, 0], ij[ok, 1]] = True
    if not seeds.any():
        return np.zeros((0, 2))
    labels, _ = ndimage.label(solid | seeds, structure=np.ones((3, 3), dtype=bool))
    keep = np.isin(labels, np.unique(labels[seeds]))
    return np.stack([gx[keep], gz[keep]], axis=1)
