"""R2F-VLN's spatial evidence: which known target instances the landmark map supports.

Every frame, the patches of each landmark at or above the spatial threshold and of the target
are kept as world points (:class:`r2f.policy.verification.LandmarkMap`); an instance is
*supported* when a landmark was seen within ``LandmarkMapConfig.relation_radius`` of it. The
ranking rules of :class:`r2f.policy.vln.VLNConfig` read that support.

State (per episode, :meth:`InstanceSupport.reset`):

* ``landmark_map``: landmark sightings and target instances;
* ``accept_weak``: the agent settled for a weakly supported (tentative) instance;
* ``look_around_spots``: where look-arounds were done (3,) (``revisit_spacing``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from r2f.policy.verification import LandmarkMap, LandmarkVerifier, VerificationResult
from r2f.policy.vln import VLNConfig
from r2f.types import FeatureMap, Observation
from r2f.world import WorldModel


class InstanceSupport:
    """Landmark support of the known target instances (see the module docstring)."""

    def __init__(
        self, config: VLNConfig, verifier: LandmarkVerifier, spatial_verifier: LandmarkVerifier
    ) -> None:
        self.config = config
        self.verifier = verifier
        """At the full ``tau_l``: a landmark at or above it is strong support."""
        self.spatial_verifier = spatial_verifier
        """At ``spatial_tau_l_scale * tau_l``: what the map counts as a sighting."""
        self.landmark_map = LandmarkMap(config.landmark_map)
        self.reset(0)

    def reset(self, n_landmarks: int) -> None:
        self.landmark_map.begin(n_landmarks)
        self.accept_weak = False
        self.look_around_spots: list[NDArray[np.float64]] = []

    def update(
        self,
        obs: Observation,
        world: WorldModel,
        landmarks: NDArray[np.float32],
        owner: NDArray[np.int64],
        n_landmarks: int,
    ) -> None:
        """Add this frame's landmark and target sightings (world points) to the map; ``landmarks``
        (V, D) are the variant embeddings of all landmarks, ``owner`` (V,) the landmark of each."""
        fm = world.features
        assert fm is not None
        sims = np.asarray(fm.features, dtype=np.float32) @ landmarks.T  # (h, w, V)
        h, w = fm.grid_shape
        per = np.full((h * w, n_landmarks), -np.inf, dtype=np.float32)
        flat = sims.reshape(h * w, -1)
        for i in range(n_landmarks):
            per[:, i] = flat[:, owner == i].max(axis=1)
        seen = per >= self.spatial_verifier.config.tau_l
        if seen.any():
            points, valid = patch_world_points(
                obs, fm, world.detector.config.r_max, self.config.min_valid_depth_fraction
            )
            for i in np.nonzero(seen.any(axis=0))[0].tolist():
                keep = seen[:, i] & valid
                if keep.any():
                    self.landmark_map.add_landmark_points(i, points[keep], per[keep, i])
        det = world.detection
        if det is not None and det.hit and len(det.target_points):
            self.landmark_map.add_target_points(det.target_points)

    def supported(self, k: int) -> VerificationResult:
        """The verification decision for instance ``k`` from the landmarks seen around it."""
        scores = self.landmark_map.instance_support(k)
        return self.spatial_verifier.decide_scores(scores, 1)

    def strong(self, res: VerificationResult) -> bool:
        """Whether a confirmed support is enough to stop (``strong_landmark_to_stop``): a landmark
        at or above the full ``tau_l``, or two landmarks above the spatial threshold; always true
        with the rule off or once the agent settles for a tentative instance."""
        if not res.confirmed:
            return False
        if not self.config.strong_landmark_to_stop or self.accept_weak:
            return True
        strong = bool((res.scores >= self.verifier.config.tau_l).any())
        return strong or int(res.passed.sum()) >= 2

    def near_look_around(self, point: NDArray[np.float64]) -> bool:
        """``revisit_spacing``: whether ``point`` (3,) lies within the spacing of a spot where a
        look-around was done."""
        r = self.config.revisit_spacing
        if r <= 0.0 or not self.look_around_spots:
            return False
        spots = np.asarray(self.look_around_spots)
        return bool((np.linalg.norm((spots - point)[:, [0, 2]], axis=1) <= r).any())

    def support_key(self, res: VerificationResult) -> tuple[int, float]:
        """Ranking key of an instance's support (larger is better): landmarks passing, then their
        summed similarity."""
        finite = res.scores[np.isfinite(res.scores)]
        return int(res.passed.sum()), float(finite.sum()) if finite.size else 0.0

    def rank(self) -> list[int]:
        """Known target instances the map's landmark evidence supports and that may still be
        visited, best supported first."""
        lm = self.landmark_map
        out: list[tuple[tuple[int, float], int, int]] = []
        by_voxels = self.config.prefer_more_target_voxels
        for k, inst in enumerate(lm.instances):
            if inst.visits >= self.config.max_visits:
                continue
            if inst.rejected and inst.evidence_at_rejection == lm.version:
                continue
            res = self.supported(k)
            if self.strong(res):
                out.append((self.support_key(res), len(inst.points) if by_voxels else 0, k))
        out.sort(reverse=True)
        return [k for *_, k in out]


def patch_world_points(
    obs: Observation, feature_map: FeatureMap, r_max: float, min_valid_fraction: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """World point (h*w, 3) of every patch centre at its median in-range depth, and (h*w,)
    whether the patch had at least ``min_valid_fraction`` valid depth pixels (row-major)."""
    h, w = feature_map.grid_shape
    H, W = obs.depth.shape
    depth = np.asarray(obs.depth, dtype=np.float64)
    rows, cols = np.divmod(np.arange(h * w), w)
    if H % h == 0 and W % w == 0:
        blocks = depth.reshape(h, H // h, w, W // w).transpose(0, 2, 1, 3).reshape(h * w, -1)
        ok = np.isfinite(blocks) & (blocks < r_max)
        valid = ok.mean(axis=1) >= max(min_valid_fraction, 1e-9)
        z = np.full(h * w, np.nan)
        if valid.any():
            z[valid] = np.nanmedian(np.where(ok[valid], blocks[valid], np.nan), axis=1)
    else:
        u, v = feature_map.cell_center_pixel(rows, cols)  # type: ignore[arg-type]
        vi = np.clip(np.round(np.asarray(v)).astype(int), 0, H - 1)
        ui = np.clip(np.round(np.asarray(u)).astype(int), 0, W - 1)
        z = depth[vi, ui]
        valid = np.isfinite(z) & (z < r_max)
    u, v = feature_map.cell_center_pixel(rows, cols)  # type: ignore[arg-type]
    k = obs.intrinsics
    zz = np.where(valid, z, 0.0)
    p_cam = np.stack([(np.asarray(u) - k.cx) / k.fx * zz, (np.asarray(v) - k.cy) / k.fy * zz, zz], axis=1)
    return p_cam @ obs.pose[:3, :3].T + obs.pose[:3, 3], valid
