"""R2F-VLN landmark verification (pure logic, no simulator).

Protocol (paper, "R2F-VLN policy"; the authors' code for the sweep):

1. The dense detector reports a candidate once the target similarity stays above
   ``tau_g`` for ``N_cons`` consecutive frames (:mod:`r2f.world.detector`).
2. The policy ignores a candidate near an earlier rejected one
   (``PolicyConfig.rejected_radius``), then performs a short rotational sweep: the actions
   of :meth:`LandmarkVerifier.sweep_plan` (turn right ``k``, left ``2k``, right
   ``k``, with ``k = ceil(sweep_deg / turn_deg)``: +/-20 deg in the authors' code).
3. For the candidate frame and every sweep frame it calls
   :meth:`LandmarkVerifier.observe`, which accumulates, for each landmark, the
   maximum cosine similarity between any patch feature and any of the landmark's
   variant embeddings.
4. :meth:`LandmarkVerifier.decide` confirms when enough landmarks reach
   ``tau_l`` (rule ``"any"``: at least one, the paper; rule ``"fraction"``:
   ``ceil(min_fraction * n)``, the authors' code). An instruction without
   landmarks is always confirmed. On rejection the policy remembers the candidate's
   location as rejected and keeps exploring.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.types import Action, FeatureMap

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class VerificationConfig(Checked):
    """Parameters of landmark verification.

    Attributes:
        tau_l: landmark similarity threshold (paper: 0.11 in SigLIP space; the
            authors' code 0.10; all-MiniLM-L6-v2 label features need about 0.7,
            since unrelated household words already score 0.2-0.5 there).
        rule: ``"any"`` = confirm when at least one landmark reaches ``tau_l``
            (paper); ``"fraction"`` = at least ``ceil(min_fraction * n)`` of the
            ``n`` landmarks (authors' code).
        min_fraction: fraction of landmarks required by rule ``"fraction"`` (0.6).
        sweep_deg: half-width of the rotational sweep in degrees (20, authors' code).
        turn_deg: the agent's turn angle in degrees (15 in the paper, 10 in the
            authors' code).
    """

    tau_l: float = ranged(0.11, ge=-1.0, le=1.0)
    rule: Literal["any", "fraction"] = "any"
    min_fraction: float = ranged(0.6, ge=0.0, le=1.0)
    sweep_deg: float = ranged(20.0, ge=0.0, le=360.0)
    turn_deg: float = ranged(15.0, gt=0.0, le=180.0)

    @classmethod
    def authors_code(cls) -> VerificationConfig:
        """The authors' released-code preset: tau_l 0.10, ceil(0.6 n) landmarks, 10 deg turns."""
        return cls(tau_l=0.10, rule="fraction", min_fraction=0.6, turn_deg=10.0)


@dataclass(frozen=True)
class VerificationResult:
    """Outcome of :meth:`LandmarkVerifier.decide`.

    Attributes:
        confirmed: whether the candidate is accepted.
        scores: (n,) maximum similarity of each landmark over the sweep.
        passed: (n,) whether each landmark reached ``tau_l``.
        required: number of landmarks that had to pass.
        frames: number of frames observed.
        reason: a short human-readable explanation.
    """

    confirmed: bool
    scores: NDArray[np.float32]
    passed: NDArray[np.bool_]
    required: int
    frames: int
    reason: str


def sweep_actions(turn_deg: float, sweep_deg: float) -> list[Action]:
    """Actions of a +/-``sweep_deg`` rotational sweep that ends at the start heading.

    ``k = ceil(sweep_deg / turn_deg)`` turns right, ``2k`` left, ``k`` right
    (e.g. 15 deg turns, 20 deg sweep: R R L L L L R R). ``sweep_deg <= 0`` gives
    an empty plan.
    """
    if turn_deg <= 0:
        raise ValueError(f"turn_deg must be positive, got {turn_deg}")
    if sweep_deg <= 0:
        return []
    k = math.ceil(sweep_deg / turn_deg - 1e-9)
    return [Action.TURN_RIGHT] * k + [Action.TURN_LEFT] * (2 * k) + [Action.TURN_RIGHT] * k


def _features(feature_map: FeatureMap | NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    feats = feature_map.features if isinstance(feature_map, FeatureMap) else feature_map
    arr = np.asarray(feats, dtype=np.float32)
    if arr.ndim != 3:
        raise ValueError(f"feature map must be (h, w, D), got shape {arr.shape}")
    flat = arr.reshape(-1, arr.shape[-1])
    finite = np.all(np.isfinite(flat), axis=1)
    return flat if finite.all() else flat[finite]


class LandmarkVerifier:
    """Accumulates landmark evidence over a sweep and decides; see the module docstring.

    Usage::

        v = LandmarkVerifier(config)
        v.begin(landmark_embeddings)          # list of (k_i, D) arrays, one per landmark
        for action in v.sweep_plan(): ...     # the policy executes these
            v.observe(feature_map)            # every sweep frame (and the candidate frame)
        result = v.decide()
    """

    def __init__(self, config: VerificationConfig | None = None) -> None:
        self.config = config or VerificationConfig()
        if self.config.rule not in ("any", "fraction"):
            raise ValueError(f"unknown verification rule {self.config.rule!r}")
        self._emb: NDArray[np.float32] | None = None  # (sum k_i, D)
        self._owner: NDArray[np.int64] = np.zeros(0, dtype=np.int64)  # (sum k_i,) landmark index
        self._n = 0
        self._scores = np.zeros(0, dtype=np.float32)
        self._frames = 0

    # ----------------------------------------------------------------- set-up
    def begin(self, landmark_embeddings: Sequence[NDArray[np.floating[Any]]]) -> None:
        """Start a verification for landmarks given as (k_i, D) variant embeddings."""
        mats = []
        owner = []
        dim: int | None = None
        for i, e in enumerate(landmark_embeddings):
            m = np.asarray(e, dtype=np.float32)
            if m.ndim == 1:
                m = m[None, :]
            if m.ndim != 2 or m.shape[0] == 0:
                raise ValueError(f"landmark {i}: embeddings must be (k, D) with k >= 1, got {m.shape}")
            if dim is not None and m.shape[1] != dim:
                raise ValueError(f"landmark {i}: dimension {m.shape[1]} differs from {dim}")
            dim = m.shape[1]
            mats.append(m)
            owner.append(np.full(m.shape[0], i, dtype=np.int64))
        self._n = len(mats)
        self._emb = np.concatenate(mats, axis=0) if mats else None
        self._owner = np.concatenate(owner) if owner else np.zeros(0, dtype=np.int64)
        self._scores = np.full(self._n, -np.inf, dtype=np.float32)
        self._frames = 0

    def reset(self) -> None:
        """Forget the current verification (landmarks and scores)."""
        self.begin([])

    def sweep_plan(self) -> list[Action]:
        """The rotational sweep to perform (see :func:`sweep_actions`)."""
        return sweep_actions(self.config.turn_deg, self.config.sweep_deg)

    # --------------------------------------------------------------- evidence
    @property
    def num_landmarks(self) -> int:
        return self._n

    @property
    def frames(self) -> int:
        return self._frames

    @property
    def scores(self) -> NDArray[np.float32]:
        """(n,) maximum similarity of each landmark so far (``-inf`` before any frame)."""
        return self._scores.copy()

    def observe(
        self,
        feature_map: FeatureMap | NDArray[np.floating[Any]],
        landmark_embeddings: Sequence[NDArray[np.floating[Any]]] | None = None,
    ) -> NDArray[np.float32]:
        """Accumulate one frame.

        Args:
            feature_map: (h, w, D) unit-norm patch features (``FeatureMap`` or array).
            landmark_embeddings: optional list of (k_i, D) arrays; given on the
                first frame it starts the verification (as :meth:`begin`); given
                later it must describe the same landmarks.

        Returns:
            (n,) this frame's maximum similarity per landmark.
        """
        if landmark_embeddings is not None:
            if self._frames == 0:
                self.begin(landmark_embeddings)
            elif len(landmark_embeddings) != self._n:
                raise ValueError(
                    f"observe got {len(landmark_embeddings)} landmarks, verification has {self._n}"
                )
        self._frames += 1
        if self._n == 0 or self._emb is None:
            return np.zeros(0, dtype=np.float32)
        feats = _features(feature_map)
        if feats.shape[0] == 0:
            return np.full(self._n, -np.inf, dtype=np.float32)
        if feats.shape[1] != self._emb.shape[1]:
            raise ValueError(f"feature dimension {feats.shape[1]} != landmark dimension {self._emb.shape[1]}")
        per_variant = (feats @ self._emb.T).max(axis=0)  # (sum k_i,)
        frame = np.full(self._n, -np.inf, dtype=np.float32)
        np.maximum.at(frame, self._owner, per_variant.astype(np.float32))
        np.maximum(self._scores, frame, out=self._scores)
        return frame

    # --------------------------------------------------------------- decision
    def required(self, n: int | None = None) -> int:
        """Landmarks that must pass for ``n`` landmarks under the configured rule."""
        n = self._n if n is None else n
        if n == 0:
            return 0
        if self.config.rule == "any":
            return 1
        return min(n, max(1, math.ceil(self.config.min_fraction * n - 1e-9)))

    def decide(self) -> VerificationResult:
        """Confirm or reject the candidate from the evidence accumulated so far."""
        return self.decide_scores(self._scores, self._frames)

    def decide_scores(self, scores: NDArray[np.floating[Any]], frames: int) -> VerificationResult:
        """Confirm or reject from given (n,) per-landmark scores over ``frames`` frames (the
        spatial evidence of :class:`LandmarkMap` goes through the same rule)."""
        cfg = self.config
        scores = np.asarray(scores, dtype=np.float32).reshape(-1)
        if len(scores) != self._n:
            raise ValueError(f"got {len(scores)} landmark scores, verification has {self._n}")
        need = self.required()
        passed = scores >= cfg.tau_l
        if self._n == 0:
            return VerificationResult(True, scores.copy(), passed, 0, frames, "no landmarks")
        if frames == 0:
            return VerificationResult(False, scores.copy(), passed, need, 0, "no frames observed")
        n_pass = int(passed.sum())
        ok = n_pass >= need
        reason = f"{n_pass}/{self._n} landmarks >= tau_l={cfg.tau_l:g} (need {need}, rule {cfg.rule})"
        logger.debug("verification %s: %s", "confirmed" if ok else "rejected", reason)
        return VerificationResult(ok, scores.copy(), passed, need, frames, reason)


# ----------------------------------------------------------------------------- spatial evidence


@dataclass(frozen=True)
class LandmarkMapConfig(Checked):
    """Where landmarks were seen: the spatial side of R2F-VLN's verification.

    Attributes:
        relation_radius: a landmark supports a candidate when one of its seen surface points lies
            within this planar distance (m) of the centroid of the candidate's seen surface
            points. Every proximity relation ("near", "next to", "by", "beside", "close to",
            "in front of") is read as this one test. The episode generator names a landmark
            when the two objects' centres are within 2.0 m (``EpisodeGenConfig.landmark_radius``)
            and no other instance of the category has one within 3.5 m; a landmark's surface
            reaches up to about half its size (0.5 m for furniture) beyond its centre, hence 2.5.
        voxel_size: seen points are kept once per cube of this side (m).
        instance_radius: target points within this planar distance (m) of a known target
            instance's centroid belong to it; farther ones start a new instance (0.8: the chairs
            of a dining set, about 0.6 m apart, still merge; two beds do not).
        max_points: at most this many points are kept per landmark (the strongest).
    """

    relation_radius: float = ranged(2.5, gt=0.0, le=100.0)
    voxel_size: float = ranged(0.2, gt=0.0, le=10.0)
    instance_radius: float = ranged(0.8, gt=0.0, le=100.0)
    max_points: int = ranged(4000, ge=1, le=10**8)


def _voxel_keys(points: NDArray[np.float64], voxel: float) -> NDArray[np.int64]:
    """(K,) one int64 key per voxel of (K, 3) points (21 bits per axis, offset to stay positive)."""
    idx = np.floor(points / voxel).astype(np.int64) + (1 << 20)
    return (idx[:, 0] << 42) | (idx[:, 1] << 21) | idx[:, 2]


class PointEvidence:
    """A voxel-deduplicated set of world points, each with the best similarity seen there."""

    def __init__(self, voxel: float, max_points: int) -> None:
        self.voxel = voxel
        self.max_points = max_points
        self.keys = np.zeros(0, dtype=np.int64)
        self.points = np.zeros((0, 3))
        self.scores = np.zeros(0, dtype=np.float32)

    def __len__(self) -> int:
        return len(self.keys)

    def add(self, points: NDArray[np.float64], scores: NDArray[np.floating[Any]]) -> int:
        """Merge (K, 3) points with their (K,) similarities; returns how many voxels are new."""
        if len(points) == 0:
            return 0
        before = len(self.keys)
        keys = np.concatenate([self.keys, _voxel_keys(points, self.voxel)])
        pts = np.concatenate([self.points, points])
        sc = np.concatenate([self.scores, np.asarray(scores, dtype=np.float32)])
        order = np.lexsort((-sc, keys))  # per key, the best score first
        keys, pts, sc = keys[order], pts[order], sc[order]
        first = np.ones(len(keys), dtype=bool)
        first[1:] = keys[1:] != keys[:-1]
        self.keys, self.points, self.scores = keys[first], pts[first], sc[first]
        if len(self.keys) > self.max_points:
            keep = np.sort(np.argsort(-self.scores, kind="stable")[: self.max_points])
            self.keys, self.points, self.scores = self.keys[keep], self.points[keep], self.scores[keep]
        return max(0, len(self.keys) - before)

    def best_near(self, anchors: NDArray[np.float64], radius: float) -> float:
        """Best score of a point within planar ``radius`` of any of the (M, 3) ``anchors``
        (``-inf`` when none)."""
        if len(self.keys) == 0 or len(anchors) == 0:
            return -math.inf
        xz, a = self.points[:, [0, 2]], anchors[:, [0, 2]]
        box = np.all((xz >= a.min(axis=0) - radius) & (xz <= a.max(axis=0) + radius), axis=1)
        if not box.any():
            return -math.inf
        d = np.linalg.norm(xz[box][:, None, :] - a[None, :, :], axis=2).min(axis=1)
        near = d <= radius
        return float(self.scores[box][near].max()) if near.any() else -math.inf

    def best_point_near(self, anchors: NDArray[np.float64], radius: float) -> NDArray[np.float64] | None:
        """(3,) the best-scoring point within planar ``radius`` of any of the (M, 3) ``anchors``
        (the point :meth:`best_near` scores), or None."""
        if len(self.keys) == 0 or len(anchors) == 0:
            return None
        d = np.linalg.norm(self.points[:, None, [0, 2]] - anchors[None, :, [0, 2]], axis=2).min(axis=1)
        near = np.flatnonzero(d <= radius)
        if not len(near):
            return None
        return np.asarray(self.points[near[int(np.argmax(self.scores[near]))]], dtype=np.float64)


@dataclass
class TargetInstance:
    """A place where the target category was seen: its surface points (voxelised, (K, 3)).

    ``tentative``: verified with only weak landmark support and set aside (R2F-VLN's
    ``VLNConfig.strong_landmark_to_stop``); the agent may come back to it when nothing is left to
    explore."""

    points: NDArray[np.float64]
    rejected: bool = False
    visits: int = 0
    evidence_at_rejection: int = 0
    tentative: bool = False
    inspected: bool = False
    """Its weak landmark sighting was already looked at from close by (``inspect_weak_landmarks``)."""

    @property
    def centroid(self) -> NDArray[np.float64]:
        return self.points.mean(axis=0)

    def anchor(self) -> NDArray[np.float64]:
        """(3,) the seen surface point nearest the centroid (a measured point to approach)."""
        c = self.centroid
        return self.points[int(np.argmin(np.linalg.norm(self.points - c, axis=1)))]


class LandmarkMap:
    """Landmark and target sightings in the world frame, to verify candidates spatially.

    Every frame, each landmark's patches at or above ``tau_l`` and the target's patches at or
    above ``tau_g`` (with valid depth) are added as world points. A candidate (a
    :class:`TargetInstance`) is supported by landmark ``i`` when a point of ``i`` lies within
    ``relation_radius`` of its centroid; :meth:`support` gives the best such similarity
    per landmark. Sightings from far away and from close by count alike, so a landmark seen once
    on the way is remembered, and an instance rejected early is supported later when the
    landmark shows up (the retry).
    """

    def __init__(self, config: LandmarkMapConfig | None = None) -> None:
        self.config = config or LandmarkMapConfig()
        self.begin(0)

    def begin(self, n_landmarks: int) -> None:
        cfg = self.config
        self.landmarks = [PointEvidence(cfg.voxel_size, cfg.max_points) for _ in range(n_landmarks)]
        self.instances: list[TargetInstance] = []
        self.version = 0  # bumped whenever a landmark voxel is added

    def add_landmark_points(
        self, i: int, points: NDArray[np.float64], scores: NDArray[np.floating[Any]]
    ) -> None:
        """Points (K, 3) where landmark ``i`` was seen, with their (K,) similarities."""
        if self.landmarks[i].add(points, scores):
            self.version += 1

    def add_target_points(self, points: NDArray[np.float64]) -> list[int]:
        """Merge (K, 3) target points into the instances; returns the indices they touched."""
        if len(points) == 0:
            return []
        cfg = self.config
        touched: set[int] = set()
        rest = np.asarray(points, dtype=np.float64)
        while len(rest):
            if self.instances:
                cents = np.stack([t.centroid for t in self.instances])
                d = np.linalg.norm(rest[:, None, [0, 2]] - cents[None, :, [0, 2]], axis=2)
                nearest = d.argmin(axis=1)
                close = d[np.arange(len(rest)), nearest] <= cfg.instance_radius
            else:
                close = np.zeros(len(rest), dtype=bool)
                nearest = np.zeros(len(rest), dtype=np.int64)
            for k in np.unique(nearest[close]).tolist():
                inst = self.instances[k]
                merged = np.concatenate([inst.points, rest[close & (nearest == k)]])
                _, first = np.unique(_voxel_keys(merged, cfg.voxel_size), return_index=True)
                inst.points = merged[np.sort(first)]
                touched.add(k)
            rest = rest[~close]
            if len(rest):
                # Seed a new instance with the points near the first leftover one.
                seed = np.linalg.norm((rest - rest[0])[:, [0, 2]], axis=1) <= cfg.instance_radius
                _, first = np.unique(_voxel_keys(rest[seed], cfg.voxel_size), return_index=True)
                self.instances.append(TargetInstance(rest[seed][np.sort(first)]))
                touched.add(len(self.instances) - 1)
                rest = rest[~seed]
        return sorted(touched)

    def instance_at(self, point: NDArray[np.float64]) -> int:
        """Index of the instance nearest ``point`` (3,) within ``instance_radius``; a new one if none."""
        p = np.asarray(point, dtype=np.float64).reshape(1, 3)
        if self.instances:
            d = [float(np.linalg.norm((t.points - p)[:, [0, 2]], axis=1).min()) for t in self.instances]
            k = int(np.argmin(d))
            if d[k] <= self.config.instance_radius:
                return k
        self.instances.append(TargetInstance(p.copy()))
        return len(self.instances) - 1

    def support(self, anchors: NDArray[np.float64], radius: float | None = None) -> NDArray[np.float32]:
        """(n,) best similarity of each landmark within ``radius`` (default ``relation_radius``)
        of any of the (M, 3) ``anchors`` (``-inf`` where none was seen there)."""
        r = self.config.relation_radius if radius is None else radius
        a = np.asarray(anchors, dtype=np.float64).reshape(-1, 3)
        return np.array([lm.best_near(a, r) for lm in self.landmarks], dtype=np.float32)

    def instance_support(self, k: int) -> NDArray[np.float32]:
        """(n,) :meth:`support` of instance ``k`` (at its centroid)."""
        return self.support(self.instances[k].centroid[None, :])
