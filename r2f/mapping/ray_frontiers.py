"""Semantic Ray Frontiers: language features of out-of-range rays stored at frontier regions.

Paper Section III-D. Every step, camera rays whose depth is out of range
(``inf`` or ``>= r_max``) carry the dense feature of their pixel towards the
unexplored space they point into. Each such ray is associated with at most one
frontier region and accumulated into that region's spherical direction bin as
a weighted running average. Regions are scored against a text query by the
best bin: ``S_m = max_b f_mb . t_q``.

Association (per ray with unit world direction ``d`` from camera position
``p``, per region centroid ``c_m``, ``v_m = c_m - p``):

* in front: ``d . v_m > 0``;
* perpendicular distance ``d_perp = |v_m - (d . v_m) d| <= tau_perp``;
* radial distance ``|v_m| <= tau_r``;
* among the compatible regions the ray goes to the argmin of the normalised
  cost ``w_perp * d_perp / tau_perp + w_r * |v_m| / tau_r`` (each term in
  [0, 1] on the compatible set, so the weights say how many "tolerances" of
  one are worth one of the other; ties go to the lowest region index).

Storage is sparse over (region, bin) pairs: one row per occupied pair holding
the weighted feature sum (float64 running sum; each frame's contribution of
at most ``max_rays`` unit vectors is summed in float32 first, relative error
~1e-6), the weight sum (float64) and the weighted sum of ray directions. A row is
looked up through a dense ``(slots, n_bins)`` table, where a slot is an
internal index given to a region id the first time it is seen. Region ids are
the mapping module's stable ids; :meth:`SemanticRayFrontiers.sync` keeps the
memory of surviving ids, folds vanished ids into the ids named by
``merged_into`` and drops the rest (or, with ``handover``, passes each of their
bins on to the region its rays reach next).

Beyond the paper, ``pooling="max"`` scores a bin by its single most query-like
ray (each ray scored on arrival against the episode's query, optionally as a
relevancy against canonical phrases), and ``min_score`` gates what counts as
evidence, so a policy can fall back to geometry where no bin stands out.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.geometry import bin_center_direction, direction_bins, n_direction_bins, world_directions
from r2f.mapping._ray_kernels import eroded_out_of_range_pixels, group_ray_sums
from r2f.similarity import query_matrix
from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)

__all__ = [
    "AccumulateStats",
    "RayFrontierConfig",
    "RegionScores",
    "SemanticRayFrontiers",
    "associate_rays",
    "out_of_range_mask",
]


@dataclass
class RayFrontierConfig(Checked):
    """Settings of :class:`SemanticRayFrontiers` (defaults: the paper, else the authors' code)."""

    r_max: float = ranged(3.5, gt=0.0, le=1000.0)
    """Depth range (m): a pixel is out of range when its depth is ``inf`` or ``>= r_max``
    (paper III-D and III-F). ``nan`` (invalid) pixels are never out of range."""

    erosion_px: int = ranged(3, ge=0, le=1000)
    """Radius (pixels) of the image-plane erosion of the out-of-range mask: a pixel
    survives when every pixel within Chebyshev distance ``erosion_px`` (a square
    window of side ``2 * erosion_px + 1``) is out of range. Pixels outside the image
    count as out of range. 0 disables it. The paper gives no value; 3 is the
    authors' code."""

    max_rays: int = ranged(500, ge=0, le=10**7)
    """At most this many rays per frame, drawn uniformly without replacement from
    the eroded mask with the seeded generator. The paper says "a bounded subset";
    500 is the authors' code."""

    tau_perp: float = ranged(1.0, gt=0.0, le=1000.0)
    """Maximum perpendicular distance (m) between a ray and a region centroid (paper)."""

    tau_r: float = ranged(14.0, gt=0.0, le=1000.0)
    """Maximum radial distance (m) from the camera to a region centroid (paper)."""

    w_perp: float = ranged(1.0, ge=0.0, le=1000.0)
    """Weight of ``d_perp / tau_perp`` in the association cost."""

    w_r: float = ranged(1.0, ge=0.0, le=1000.0)
    """Weight of ``|v| / tau_r`` in the association cost."""

    bin_deg: float = ranged(30.0, gt=0.0, le=360.0)
    """Angular size (degrees) of the spherical direction bins (paper: 30 deg, 72 bins);
    binned with :func:`r2f.geometry.direction_bins` on the world ray direction."""

    ray_weight: Literal["uniform", "cost"] = "uniform"
    """Weight of one ray in its bin's running average: ``uniform`` = 1 per ray;
    ``cost`` = ``max(1 - cost / (w_perp + w_r), min_ray_weight)``, so rays that pass
    close to a near centroid count more."""

    min_ray_weight: float = ranged(0.05, ge=0.0, le=1.0)
    """Floor of the ``cost`` ray weight (keeps every associated ray counted)."""

    min_evidence_weight: float = ranged(0.0, ge=0.0, le=1e9)
    """A (region, bin) counts as evidence when its weight sum is ``> min_evidence_weight``
    (0 = any associated ray)."""

    pooling: Literal["mean", "max"] = "mean"
    """How a bin's rays become its score. ``mean`` (paper): the cosine of the normalised bin
    mean with the query, so a few rays that saw the target are averaged away by the walls and
    floors around them. ``max``: the score of the bin's single most query-like ray (each ray
    scored when it arrives, against the query given to :meth:`SemanticRayFrontiers.set_query`),
    so one glimpse of the target beyond the depth range is remembered at full strength."""

    handover: bool = False
    """When a region vanishes without merging into another (its frontier was explored, or it
    moved on as the map grew), hand each of its bins to the current region that the bin's rays
    reach next: the best-cost region (same association rule) lying farther along the bin's mean
    ray, from the bin's mean camera position. What those rays saw lies beyond the known map, so it
    is still ahead along them; without this, a glimpse at the end of a corridor is forgotten as
    soon as the corridor's frontier advances. False: the paper (the memory is dropped)."""

    relevancy: Literal["ray", "query", "auto"] = "ray"
    """How canonical phrases turn a ray's query similarity into a relevancy (``max`` pooling).
    ``ray`` (LERF): minus the ray's own best canonical similarity, so a ray counts only where it
    looks more like the query than like a wall or a floor (scale-free for any encoder, but a
    "bathroom floor" ray never counts for "toilet"). ``query``: minus the query's best similarity
    to the canonical phrases, so a ray counts where it is more query-like than plain structure
    would be; room context ("bathroom floor") then counts. Only meaningful where image features
    live in the text space (the ``label`` encoder). ``auto``: ``query`` for such encoders, else
    ``ray`` (resolved by the world model from the encoder)."""

    min_score: float | None = ranged(None, ge=-2.0, le=2.0)
    """A (region, bin) counts as evidence only when its score exceeds this (None: any bin with
    rays, the paper). With canonical phrases the score is a relevancy (query similarity minus the
    best canonical similarity), and 0 means "more like the query than like any canonical phrase",
    a threshold that needs no calibration per encoder."""

    seed: int = ranged(0, ge=0, le=2**32 - 1)
    """Seed of the ray-subset generator when none is given to the constructor."""

    def check(self) -> None:
        if self.w_perp + self.w_r <= 0:
            raise ValueError("the cost weights w_perp and w_r must not both be zero")

    @classmethod
    def paper(cls) -> RayFrontierConfig:
        """The paper's values (erosion and ray budget, unspecified there, from the authors' code)."""
        return cls()

    @classmethod
    def authors_code(cls) -> RayFrontierConfig:
        """The authors' released code: depth >= 3.5 m, 3 px erosion, 500 rays, per-ray normalised cost."""
        return cls(r_max=3.5, erosion_px=3, max_rays=500, tau_perp=1.0, tau_r=14.0, bin_deg=30.0)


@dataclass
class AccumulateStats:
    """What one :meth:`SemanticRayFrontiers.accumulate` call did."""

    n_out_of_range: int
    """Out-of-range pixels before erosion."""
    n_eroded: int
    """Out-of-range pixels left after erosion (the candidate rays)."""
    n_sampled: int
    """Rays drawn (``min(n_eroded, max_rays)``)."""
    n_assigned: int
    """Rays associated with a region."""
    n_new_bins: int
    """(region, bin) pairs that received their first ray."""
    elapsed_ms: float
    """Wall time of the call."""


@dataclass
class RegionScores:
    """Query scores of the current regions, all arrays aligned with ``ids`` (M,).

    Attributes:
        ids: (M,) int64 region ids, in the order of the last :meth:`sync` / accumulate.
        score: (M,) float64 ``S_m = max_b f_mb . t_q`` over the region's bins with
            evidence (``f_mb`` the normalised bin mean); ``nan`` without evidence.
        best_bin: (M,) int64 maximising bin index; -1 without evidence.
        direction: (M, 3) float64 unit preferred direction: the weighted mean
            direction of the rays in the best bin (inside that bin, more precise
            than its centre); ``nan`` without evidence.
        bin_center: (M, 3) float64 centre direction of the best bin; ``nan`` without evidence.
        has_evidence: (M,) bool.
        weight: (M,) float64 total ray weight accumulated in the region.
    """

    ids: NDArray[np.int64]
    score: NDArray[np.float64]
    best_bin: NDArray[np.int64]
    direction: NDArray[np.float64]
    bin_center: NDArray[np.float64]
    has_evidence: NDArray[np.bool_]
    weight: NDArray[np.float64]

    def as_dict(self) -> dict[int, tuple[float, int, NDArray[np.float64]]]:
        """``{region id: (S_m, best bin, direction (3,))}`` for the regions with evidence."""
        return {
            int(i): (float(s), int(b), d.copy())
            for i, s, b, d, e in zip(
                self.ids, self.score, self.best_bin, self.direction, self.has_evidence, strict=True
            )
            if e
        }

    def ranked(self) -> NDArray[np.int64]:
        """Region ids with evidence by descending score."""
        idx = np.flatnonzero(self.has_evidence)
        order = idx[np.argsort(-self.score[idx], kind="stable")]
        return self.ids[order]


def _window_and(a: NDArray[np.bool_], r: int, axis: int) -> NDArray[np.bool_]:
    """AND over a window of ``2 r + 1`` along ``axis`` (outside = True), by doubling."""
    n = 2 * r + 1
    pad = [(0, 0), (0, 0)]
    pad[axis] = (r, r)
    arr = np.pad(a, pad, constant_values=True)
    w = 1
    while w < n:
        s = min(w, n - w)
        arr = arr[:-s] & arr[s:] if axis == 0 else arr[:, :-s] & arr[:, s:]
        w += s
    return arr


def out_of_range_mask(
    depth: NDArray[np.floating[Any]], r_max: float, erosion_px: int = 0
) -> tuple[NDArray[np.bool_], int]:
    """Eroded out-of-range mask of a depth image.

    Args:
        depth: (H, W) metres; ``inf`` = no return, ``nan`` = invalid (never out of range).
        r_max: pixels with ``depth >= r_max`` (``inf`` included) are out of range.
        erosion_px: erosion radius r: a pixel survives when all pixels of the
            ``(2 r + 1)`` square around it are out of range; pixels outside the
            image count as out of range. Separable, each axis by window doubling
            (about 0.2 ms at 640x480).

    Returns:
        (mask (H, W) bool, number of out-of-range pixels before erosion).
    """
    oor = np.asarray(depth >= r_max)  # nan compares False
    n_oor = int(np.count_nonzero(oor))
    if erosion_px <= 0 or n_oor == 0:
        return oor, n_oor
    return _window_and(_window_and(oor, erosion_px, 0), erosion_px, 1), n_oor


def associate_rays(
    origin: NDArray[np.floating[Any]],
    directions: NDArray[np.floating[Any]],
    centroids: NDArray[np.floating[Any]],
    tau_perp: float,
    tau_r: float,
    w_perp: float = 1.0,
    w_r: float = 1.0,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Region index of each ray (vectorised over rays x regions).

    Args:
        origin: (3,) ray origin (camera position).
        directions: (N, 3) unit ray directions.
        centroids: (M, 3) region centroids.
        tau_perp, tau_r, w_perp, w_r: see :class:`RayFrontierConfig`.

    Returns:
        (index (N,) int64 into ``centroids`` or -1 when no region is compatible,
        cost (N,) float64 of the chosen region, ``inf`` when none).
    """
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
    n = d.shape[0]
    if n == 0 or c.shape[0] == 0:
        return np.full(n, -1, dtype=np.int64), np.full(n, np.inf)
    v = c - np.asarray(origin, dtype=np.float64).reshape(1, 3)  # (M, 3)
    r2 = np.einsum("mi,mi->m", v, v)  # (M,)
    r = np.sqrt(r2)
    proj = d @ v.T  # (N, M)
    perp = np.sqrt(np.maximum(r2[None, :] - proj * proj, 0.0))
    ok = (proj > 0.0) & (perp <= tau_perp) & (r <= tau_r)[None, :]
    cost = np.where(ok, w_perp * perp / tau_perp + (w_r * r / tau_r)[None, :], np.inf)
    idx = np.argmin(cost, axis=1)
    best = cost[np.arange(n), idx]
    idx = np.where(np.isfinite(best), idx, -1).astype(np.int64)
    return idx, best


def _same(a: NDArray[np.float64] | None, b: NDArray[np.float64] | None, *, exact: bool) -> bool:
    """Whether two optional unit-row matrices are the same query (bitwise, or to float noise)."""
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and bool(np.array_equal(a, b) if exact else np.allclose(a, b))


class SemanticRayFrontiers:
    """Direction-binned language memory at frontier regions (see the module docstring).

    Usage per step: ``accumulate(obs, feature_map, ids, centroids)``; on every region
    recomputation: ``sync(ids, centroids[, merged_into])``; for the policy:
    ``scores(text_embedding)``.
    """

    def __init__(self, config: RayFrontierConfig | None = None, rng: np.random.Generator | int | None = None):
        self.config = config or RayFrontierConfig()
        if isinstance(rng, np.random.Generator):
            self._rng = rng
        else:
            self._rng = np.random.default_rng(self.config.seed if rng is None else rng)
        self.n_bins = n_direction_bins(self.config.bin_deg)
        # Output buffer of the out-of-range pixel kernel, kept between frames.
        self._pixel_scratch = np.zeros(0, dtype=np.int64)
        self._query: NDArray[np.float64] | None = None
        self._canonical: NDArray[np.float64] | None = None
        self._clear()

    def set_query(
        self,
        text_embedding: NDArray[np.floating[Any]],
        canonical: NDArray[np.floating[Any]] | None = None,
    ) -> None:
        """The query (D,) or forms (K, D), and optional canonical phrases (C, D), that rays are
        scored against as they arrive (``max`` pooling); :meth:`scores` must then be asked for
        the same query. Setting a different query forgets the ray scores gathered so far."""
        q = query_matrix(text_embedding)
        c = query_matrix(canonical) if canonical is not None and len(canonical) else None
        same = self._query is not None and _same(q, self._query, exact=True)
        if not (same and _same(c, self._canonical, exact=True)):
            self._best[:] = -np.inf
        self._query, self._canonical = q, c

    def _ray_scores(self, feats: NDArray[np.float32]) -> NDArray[np.float64]:
        """(N,) score of each ray feature (N, D): best query form, minus the best canonical
        phrase when there are canonical phrases (LERF-style relevancy)."""
        assert self._query is not None
        f = np.asarray(feats, dtype=np.float64)
        q = query_matrix(self._query, f.shape[1])
        if self._canonical is None:
            return (f @ q.T).max(axis=1)
        if self.config.relevancy == "auto":
            raise ValueError("relevancy 'auto' is resolved from the encoder (WorldModel); pass ray or query")
        c = query_matrix(self._canonical, f.shape[1])
        if self.config.relevancy == "query":
            return (f @ q.T - (q @ c.T).max(axis=1)[None, :]).max(axis=1)
        return (f @ q.T).max(axis=1) - (f @ c.T).max(axis=1)

    def _clear(self) -> None:
        self._dim: int | None = None
        # Current regions.
        self._ids = np.zeros(0, dtype=np.int64)
        self._centroids = np.zeros((0, 3), dtype=np.float64)
        # Region id -> slot; slot tables.
        self._slot_of: dict[int, int] = {}
        self._free_slots: list[int] = []
        self._row_of = np.full((0, self.n_bins), -1, dtype=np.int64)  # (S, n_bins)
        # Rows (one per occupied (slot, bin)); rows >= self._n_rows are unused capacity.
        self._n_rows = 0
        self._row_slot = np.zeros(0, dtype=np.int64)  # (K,), -1 = dead row
        self._row_bin = np.zeros(0, dtype=np.int64)  # (K,)
        self._sums = np.zeros((0, 0), dtype=np.float64)  # (K, D)
        self._weights = np.zeros(0, dtype=np.float64)  # (K,)
        self._dir_sums = np.zeros((0, 3), dtype=np.float64)  # (K, 3)
        self._best = np.zeros(0, dtype=np.float64)  # (K,) best ray score (``max`` pooling)
        self._origin_sums = np.zeros((0, 3), dtype=np.float64)  # (K, 3) weighted camera positions
        # Room-type channel (feature maps with ``room_ids``): ray weight per row and room type.
        self.room_types: tuple[str, ...] = ()
        self._room_weights = np.zeros((0, 0), dtype=np.float64)  # (K, R)
        self._n_dead = 0

    # ------------------------------------------------------------------ regions

    @property
    def region_ids(self) -> NDArray[np.int64]:
        """(M,) ids of the current regions."""
        return self._ids.copy()

    @property
    def n_rows(self) -> int:
        """Occupied (region, bin) pairs (live rows)."""
        return self._n_rows - self._n_dead

    def _slot(self, region_id: int) -> int:
        s = self._slot_of.get(region_id)
        if s is not None:
            return s
        if self._free_slots:
            s = self._free_slots.pop()
        else:
            s = self._row_of.shape[0]
            grow = max(16, s)
            self._row_of = np.concatenate(
                [self._row_of, np.full((grow, self.n_bins), -1, dtype=np.int64)], axis=0
            )
            self._free_slots.extend(range(s + grow - 1, s, -1))
        self._slot_of[region_id] = s
        return s

    def _release(self, region_id: int) -> None:
        s = self._slot_of.pop(region_id)
        rows = self._row_of[s][self._row_of[s] >= 0]
        if rows.size:
            self._row_slot[rows] = -1
            self._weights[rows] = 0.0
            self._n_dead += int(rows.size)
        self._row_of[s] = -1
        self._free_slots.append(s)

    def _set_regions(
        self, region_ids: NDArray[np.integer[Any]], centroids: NDArray[np.floating[Any]]
    ) -> None:
        ids = np.asarray(region_ids, dtype=np.int64).reshape(-1)
        cen = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
        if ids.shape[0] != cen.shape[0]:
            raise ValueError(f"{ids.shape[0]} region ids but {cen.shape[0]} centroids")
        if np.unique(ids).size != ids.size:
            raise ValueError("region ids must be unique")
        self._ids = ids.copy()
        self._centroids = cen.copy()

    def sync(
        self,
        region_ids: NDArray[np.integer[Any]],
        centroids: NDArray[np.floating[Any]],
        merged_into: dict[int, int] | None = None,
    ) -> None:
        """Adopt a recomputed region set.

        Args:
            region_ids: (M,) int ids of the new regions (unique).
            centroids: (M, 3) their centroids.
            merged_into: optional ``{old id: new id}`` for vanished ids whose memory
                should be folded into a surviving/new region (bin-wise sums of the
                weighted feature sums and weights). Entries whose old id is still
                present, or whose new id is not in ``region_ids``, are ignored.

        The memory of ids present in ``region_ids`` is kept unchanged; the memory of
        every other id is dropped (after folding, when ``merged_into`` says so).
        """
        before = dict(zip(self._ids.tolist(), self._centroids, strict=True))
        self._set_regions(region_ids, centroids)
        keep = set(self._ids.tolist())
        vanished = [i for i in self._slot_of if i not in keep]
        folded = set()
        if merged_into:
            for old in vanished:
                new = merged_into.get(old)
                if new is None or int(new) not in keep:
                    continue
                self._fold(old, int(new))
                folded.add(old)
        if self.config.handover and self._ids.size:
            for old in vanished:
                if old not in folded and old in before:
                    self._hand_over(old, before[old])
        for old in vanished:
            self._release(old)
        if self._n_dead > 64 and self._n_dead * 2 > self._n_rows:
            self._compact()

    def _fold(self, old: int, new: int) -> None:
        """Add the bins of region ``old`` into region ``new`` (``old`` is released later)."""
        so = self._slot_of[old]
        src = self._row_of[so]
        bins = np.flatnonzero(src >= 0)
        if bins.size == 0:
            return
        sn = self._slot(new)
        src_rows = src[bins]
        dst_rows = self._row_of[sn, bins]
        have = dst_rows >= 0
        # Bins the target already has: add.
        a, b = dst_rows[have], src_rows[have]
        self._sums[a] += self._sums[b]
        self._weights[a] += self._weights[b]
        self._dir_sums[a] += self._dir_sums[b]
        self._origin_sums[a] += self._origin_sums[b]
        self._room_weights[a] += self._room_weights[b]
        self._best[a] = np.maximum(self._best[a], self._best[b])
        # Bins the target lacks: hand the row over.
        moved = src_rows[~have]
        self._row_of[sn, bins[~have]] = moved
        self._row_slot[moved] = sn
        self._row_of[so, bins[~have]] = -1

    def _hand_over(self, old: int, old_centroid: NDArray[np.float64]) -> None:
        """Move each bin of vanished region ``old`` to the region its mean ray reaches next
        (:attr:`RayFrontierConfig.handover`); bins with no such region stay for release."""
        so = self._slot_of[old]
        bins = np.flatnonzero(self._row_of[so] >= 0)
        rows = self._row_of[so, bins]
        wts = self._weights[rows]
        live = wts > 0
        bins, rows, wts = bins[live], rows[live], wts[live]
        if rows.size == 0:
            return
        cfg = self.config
        origins = self._origin_sums[rows] / wts[:, None]  # (R, 3)
        dirs = self._dir_sums[rows]
        dirs = dirs / np.maximum(np.linalg.norm(dirs, axis=1, keepdims=True), 1e-12)
        v = self._centroids[None, :, :] - origins[:, None, :]  # (R, M, 3)
        proj = np.einsum("rmi,ri->rm", v, dirs)
        r = np.linalg.norm(v, axis=2)
        perp = np.sqrt(np.maximum(r * r - proj * proj, 0.0))
        past = np.einsum("ri,ri->r", old_centroid[None, :] - origins, dirs)  # old region along the ray
        ok = (proj > past[:, None]) & (perp <= cfg.tau_perp) & (r <= cfg.tau_r)
        cost = np.where(ok, cfg.w_perp * perp / cfg.tau_perp + cfg.w_r * r / cfg.tau_r, np.inf)
        target = np.argmin(cost, axis=1)
        found = np.isfinite(cost[np.arange(rows.size), target])
        for b, row, m in zip(bins[found].tolist(), rows[found].tolist(), target[found].tolist(), strict=True):
            sn = self._slot(int(self._ids[m]))
            dst = int(self._row_of[sn, b])
            if dst >= 0:
                self._sums[dst] += self._sums[row]
                self._weights[dst] += self._weights[row]
                self._dir_sums[dst] += self._dir_sums[row]
                self._origin_sums[dst] += self._origin_sums[row]
                self._room_weights[dst] += self._room_weights[row]
                self._best[dst] = max(self._best[dst], self._best[row])
            else:
                self._row_of[sn, b] = row
                self._row_slot[row] = sn
                self._row_of[so, b] = -1

    def _compact(self) -> None:
        live = np.flatnonzero(self._row_slot[: self._n_rows] >= 0)
        k = live.size
        self._sums[:k] = self._sums[live]
        self._weights[:k] = self._weights[live]
        self._dir_sums[:k] = self._dir_sums[live]
        self._best[:k] = self._best[live]
        self._origin_sums[:k] = self._origin_sums[live]
        self._room_weights[:k] = self._room_weights[live]
        self._row_slot[:k] = self._row_slot[live]
        self._row_bin[:k] = self._row_bin[live]
        self._weights[k : self._n_rows] = 0.0
        self._row_slot[k : self._n_rows] = -1
        self._n_rows = k
        self._n_dead = 0
        self._row_of[:] = -1
        self._row_of[self._row_slot[:k], self._row_bin[:k]] = np.arange(k)

    def _ensure_rows(self, extra: int) -> None:
        need = self._n_rows + extra
        cap = self._sums.shape[0]
        if need <= cap:
            return
        new_cap = max(need, 2 * cap, 256)
        d = self._dim or 0

        def grow(a: NDArray[Any], shape: tuple[int, ...], fill: float) -> NDArray[Any]:
            out = np.full(shape, fill, dtype=a.dtype)
            out[: a.shape[0]] = a
            return out

        self._sums = grow(self._sums, (new_cap, d), 0.0)
        self._weights = grow(self._weights, (new_cap,), 0.0)
        self._dir_sums = grow(self._dir_sums, (new_cap, 3), 0.0)
        self._best = grow(self._best, (new_cap,), -np.inf)
        self._origin_sums = grow(self._origin_sums, (new_cap, 3), 0.0)
        self._room_weights = grow(self._room_weights, (new_cap, len(self.room_types)), 0.0)
        self._row_slot = grow(self._row_slot, (new_cap,), -1)
        self._row_bin = grow(self._row_bin, (new_cap,), 0)

    # ------------------------------------------------------------------ accumulation

    def sample_rays(self, obs: Observation) -> tuple[NDArray[np.int64], NDArray[np.int64], int, int]:
        """Pixel columns ``u`` (N,) and rows ``v`` (N,) of this frame's rays, plus the
        out-of-range pixel counts before and after erosion."""
        cfg = self.config
        depth = np.asarray(obs.depth)
        if depth.ndim == 2 and depth.dtype in (np.float32, np.float64):
            # One numba pass, the same indices as np.flatnonzero(out_of_range_mask(...)); r_max
            # in the image's dtype, as numpy compares a float32 image with a Python float.
            if self._pixel_scratch.size < depth.size:
                self._pixel_scratch = np.empty(depth.size, dtype=np.int64)
            n_er, n_oor = eroded_out_of_range_pixels(
                depth, depth.dtype.type(cfg.r_max), cfg.erosion_px, self._pixel_scratch
            )
            flat = self._pixel_scratch[:n_er]  # a view: only copies of it leave this method
        else:
            mask, n_oor = out_of_range_mask(depth, cfg.r_max, cfg.erosion_px)
            flat = np.flatnonzero(mask)
        n_er = int(flat.size)
        if n_er > cfg.max_rays:
            flat = flat[self._rng.choice(n_er, size=cfg.max_rays, replace=False)]
        w = obs.depth.shape[1]
        return (flat % w).astype(np.int64), (flat // w).astype(np.int64), n_oor, n_er

    def accumulate(
        self,
        obs: Observation,
        feature_map: FeatureMap,
        region_ids: NDArray[np.integer[Any]],
        region_centroids: NDArray[np.floating[Any]],
    ) -> AccumulateStats:
        """Associate this frame's out-of-range rays with regions and add their features.

        Args:
            obs: the frame (depth (H, W), pose, intrinsics).
            feature_map: its dense features (h, w, D), unit norm.
            region_ids: (M,) current region ids (the region set is adopted as by
                :meth:`sync` without merges, so ids missing here lose their memory).
            region_centroids: (M, 3) their centroids.
        """
        t0 = time.perf_counter()
        if not np.array_equal(np.asarray(region_ids, dtype=np.int64).reshape(-1), self._ids):
            self.sync(region_ids, region_centroids)
        else:
            self._set_regions(region_ids, region_centroids)
        u, v, n_oor, n_er = self.sample_rays(obs)
        n = int(u.size)
        if n == 0 or self._ids.size == 0:
            return AccumulateStats(n_oor, n_er, n, 0, 0, (time.perf_counter() - t0) * 1e3)
        cfg = self.config
        dirs = world_directions(u.astype(np.float64), v.astype(np.float64), obs.intrinsics, obs.pose)
        idx, cost = associate_rays(
            obs.pose[:3, 3], dirs, self._centroids, cfg.tau_perp, cfg.tau_r, cfg.w_perp, cfg.w_r
        )
        sel = np.flatnonzero(idx >= 0)
        if sel.size == 0:
            return AccumulateStats(n_oor, n_er, n, 0, 0, (time.perf_counter() - t0) * 1e3)
        feats = np.asarray(feature_map.at_pixels(u[sel], v[sel]), dtype=np.float32)  # (n_a, D)
        dim = feats.shape[1]
        if self._dim is None:
            self._dim = dim
            self._sums = np.zeros((self._sums.shape[0], dim), dtype=np.float64)
        elif dim != self._dim:
            raise ValueError(f"feature dimension changed from {self._dim} to {dim}")
        d_sel = dirs[sel]
        bins = direction_bins(d_sel, cfg.bin_deg)
        if cfg.ray_weight == "uniform":
            w = np.ones(sel.size)
        else:
            w = np.maximum(1.0 - cost[sel] / (cfg.w_perp + cfg.w_r), cfg.min_ray_weight)
        slots_cur = np.fromiter((self._slot(int(i)) for i in self._ids), dtype=np.int64, count=self._ids.size)
        slots = slots_cur[idx[sel]]
        # Group rays by (slot, bin); per-group sums in float32 for the features (within one
        # frame, added into the float64 running sums), float64 for weights and directions.
        ukeys, inv, feat_sums, row_weights, dir_sums = group_ray_sums(
            slots * self.n_bins + bins, w, w.astype(np.float32), np.ascontiguousarray(feats), d_sel
        )
        us, ub = ukeys // self.n_bins, ukeys % self.n_bins
        rows = self._row_of[us, ub]
        new = rows < 0
        n_new = int(np.count_nonzero(new))
        if n_new:
            self._ensure_rows(n_new)
            fresh = np.arange(self._n_rows, self._n_rows + n_new)
            self._n_rows += n_new
            rows[new] = fresh
            self._row_of[us[new], ub[new]] = fresh
            self._row_slot[fresh] = us[new]
            self._row_bin[fresh] = ub[new]
            self._sums[fresh] = 0.0
            self._weights[fresh] = 0.0
            self._dir_sums[fresh] = 0.0
            self._best[fresh] = -np.inf
            self._origin_sums[fresh] = 0.0
            self._room_weights[fresh] = 0.0
        self._sums[rows] += feat_sums
        self._weights[rows] += row_weights
        self._dir_sums[rows] += dir_sums
        if cfg.handover:  # the mean camera position of a bin is only needed to hand it over
            self._origin_sums[rows] += row_weights[:, None] * obs.pose[:3, 3]
        if cfg.pooling == "max":
            if self._query is None:
                raise RuntimeError("max pooling scores rays as they arrive: call set_query first")
            np.maximum.at(self._best, rows[inv], self._ray_scores(feats))
        if feature_map.room_ids is not None:
            self._add_room_weights(feature_map, u[sel], v[sel], rows[inv], w)
        return AccumulateStats(n_oor, n_er, n, int(sel.size), n_new, (time.perf_counter() - t0) * 1e3)

    def _add_room_weights(
        self,
        feature_map: FeatureMap,
        u: NDArray[np.int64],
        v: NDArray[np.int64],
        ray_rows: NDArray[np.int64],
        weights: NDArray[np.float64],
    ) -> None:
        """Add each associated ray's weight (N,) to its row's count of the room type its pixel
        (``u``, ``v``, each (N,)) shows, where it shows one."""
        if not self.room_types:
            self.room_types = tuple(feature_map.room_types)
            self._room_weights = np.zeros((self._sums.shape[0], len(self.room_types)), dtype=np.float64)
        elif tuple(feature_map.room_types) != self.room_types:
            raise ValueError(f"room types changed from {self.room_types} to {tuple(feature_map.room_types)}")
        rooms = feature_map.rooms_at_pixels(u, v).astype(np.int64)
        has = rooms >= 0
        np.add.at(self._room_weights, (ray_rows[has], rooms[has]), weights[has])

    # ------------------------------------------------------------------ queries

    def region_room_weights(self) -> NDArray[np.float64]:
        """(M, R) ray weight of each current region (``region_ids`` order) that landed in each of
        :attr:`room_types` (all bins together); (M, 0) before a feature map with a room channel."""
        m, n_types = self._ids.size, len(self.room_types)
        out = np.zeros((m, n_types))
        if n_types == 0:
            return out
        for i, rid in enumerate(self._ids.tolist()):
            s = self._slot_of.get(int(rid))
            if s is not None:
                rows = self._row_of[s][self._row_of[s] >= 0]
                out[i] = self._room_weights[rows].sum(axis=0)
        return out

    def has_evidence(self, region_id: int) -> bool:
        """Whether region ``region_id`` has a bin with weight above ``min_evidence_weight``."""
        s = self._slot_of.get(int(region_id))
        if s is None:
            return False
        rows = self._row_of[s][self._row_of[s] >= 0]
        return bool(np.any(self._weights[rows] > self.config.min_evidence_weight))

    def bin_means(self, region_id: int) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Occupied bins of a region: (bins (B,), weighted mean features (B, D), weights (B,)).

        The means are the plain weighted means (not normalised).
        """
        s = self._slot_of.get(int(region_id))
        d = self._dim or 0
        if s is None:
            return np.zeros(0, dtype=np.int64), np.zeros((0, d)), np.zeros(0)
        bins = np.flatnonzero(self._row_of[s] >= 0)
        rows = self._row_of[s, bins]
        wts = self._weights[rows]
        return bins, self._sums[rows] / wts[:, None], wts.copy()

    def scores(
        self,
        text_embedding: NDArray[np.floating[Any]],
        canonical: NDArray[np.floating[Any]] | None = None,
    ) -> RegionScores:
        """Score the current regions against a query.

        Args:
            text_embedding: (D,) query embedding, or (K, D) forms of it: a bin scores its best
                form (normalised here).
            canonical: optional (C, D) embeddings of canonical phrases: a bin then scores its
                relevancy, its query similarity minus its best canonical similarity (LERF's
                relevancy is a monotone function of this margin), so bins that merely look like
                "wall" or "floor" to every query stop outscoring bins with objects in them.

        Returns:
            :class:`RegionScores` over the current regions (M,).
        """
        m = self._ids.size
        out = RegionScores(
            ids=self._ids.copy(),
            score=np.full(m, np.nan),
            best_bin=np.full(m, -1, dtype=np.int64),
            direction=np.full((m, 3), np.nan),
            bin_center=np.full((m, 3), np.nan),
            has_evidence=np.zeros(m, dtype=np.bool_),
            weight=np.zeros(m),
        )
        if m == 0 or self._n_rows == 0 or self._dim is None:
            return out
        t = query_matrix(text_embedding, self._dim)
        slots_cur = np.array([self._slot_of.get(int(i), -1) for i in self._ids], dtype=np.int64)
        valid = slots_cur >= 0
        if not np.any(valid):
            return out
        table = np.full((m, self.n_bins), -1, dtype=np.int64)
        table[valid] = self._row_of[slots_cur[valid]]
        ri, bi = np.nonzero(table >= 0)  # region index, bin of every occupied pair
        rows = table[ri, bi]
        wts = self._weights[rows]
        np.add.at(out.weight, ri, wts)
        ev = wts > self.config.min_evidence_weight
        ri, bi, rows = ri[ev], bi[ev], rows[ev]
        if rows.size == 0:
            return out
        if self.config.pooling == "max":
            self._check_scored_query(t, canonical)
            sim = self._best[rows].copy()
        else:
            s = self._sums[rows]
            norms = np.maximum(np.linalg.norm(s, axis=1), 1e-12)
            sim = (s @ t.T).max(axis=1) / norms
            if canonical is not None and len(canonical):
                sim = sim - (s @ query_matrix(canonical, self._dim).T).max(axis=1) / norms
        if self.config.min_score is not None:
            keep = sim > self.config.min_score
            ri, bi, rows, sim = ri[keep], bi[keep], rows[keep], sim[keep]
            if rows.size == 0:
                return out
        # Per-region max: sort by (region, -sim) and take the first of each region.
        order = np.lexsort((-sim, ri))
        first = order[np.r_[True, ri[order][1:] != ri[order][:-1]]]
        reg = ri[first]
        out.score[reg] = sim[first]
        out.best_bin[reg] = bi[first]
        ds = self._dir_sums[rows[first]]
        out.direction[reg] = ds / np.maximum(np.linalg.norm(ds, axis=1, keepdims=True), 1e-12)
        out.bin_center[reg] = np.stack([bin_center_direction(int(b), self.config.bin_deg) for b in bi[first]])
        out.has_evidence[reg] = True
        return out

    def _check_scored_query(
        self, t: NDArray[np.float64], canonical: NDArray[np.floating[Any]] | None
    ) -> None:
        """``max`` pooling holds ray scores for the query of :meth:`set_query` only."""
        c = query_matrix(canonical) if canonical is not None and len(canonical) else None
        ok = self._query is not None and _same(t, self._query, exact=False)
        if not (ok and _same(c, self._canonical, exact=False)):
            raise ValueError(
                "max pooling scores only the query (and canonical phrases) given to set_query; "
                "call set_query with this query first (its ray scores start empty)"
            )

    def reset(self) -> None:
        """Forget everything (new episode); the random generator keeps its state and the query
        set by :meth:`set_query` stays."""
        self._clear()

    def __repr__(self) -> str:
        return (
            f"SemanticRayFrontiers(regions={self._ids.size}, rows={self.n_rows}, "
            f"dim={self._dim}, bins={self.n_bins}, bin_deg={self.config.bin_deg:g})"
        )
