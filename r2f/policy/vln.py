"""R2F-VLN: R2F plus an instruction parse and landmark verification before stopping.

The instruction is parsed (spaCy) into a target phrase, which drives frontier
scoring and the detector exactly as an ObjectNav category would, and landmarks,
each expanded into WordNet variants filtered in the encoder's text space. When
the detector fires (N_confirm frames above tau_g), the agent sweeps left and
right, accumulating the best similarity of every landmark; the candidate is
confirmed if enough landmarks exceed tau_l (paper: one), else its location is
remembered as rejected and exploration continues.

Spatial verification (``VLNConfig.spatial``, default on; :class:`LandmarkMap`): every frame,
the patches of each landmark at or above tau_l and of the target at or above tau_g are kept as
world points, so verification asks whether a landmark was seen *within
``LandmarkMapConfig.relation_radius`` of the candidate* (near / next to / by / beside), from any
distance, at any time, rather than whether it shows up in the frames of a sweep. It also gives:

* look closer: a candidate whose landmarks are not found after the sweep gets a full turn on
  the spot before it is rejected (``look_around_turns``): small landmarks show up close by;
* ranking: when the detector fires, a known target instance that the landmark evidence
  already in the map supports is approached first, not the one just detected;
* retries: a rejected instance whose surroundings later show a landmark is approached again
  (at most ``max_visits`` times in all).

Optional rules, off by default (``VLNConfig``; benchmarks/RESULTS.md, "R2F-VLN on the whole
tuning split"): ``exclude_target_lookalikes``, ``prefer_better_supported``,
``prefer_nearest_to_landmarks``, ``min_instance_voxels``, ``clear_radius``,
``strong_landmark_to_stop``, ``inspect_weak_landmarks``, ``prefer_more_target_voxels`` and
``revisit_spacing``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from r2f.language.query import TargetQuery
from r2f.language.variants import VariantConfig, VariantGenerator
from r2f.perception.base import DenseEncoder
from r2f.planning.backends import PlannerBackend
from r2f.planning.config import ControllerConfig
from r2f.policy.base import Mode
from r2f.policy.config import PolicyConfig
from r2f.policy.r2f_policy import R2FPolicy
from r2f.policy.verification import (
    LandmarkMap,
    LandmarkMapConfig,
    LandmarkVerifier,
    VerificationConfig,
    VerificationResult,
)
from r2f.types import Action, FeatureMap, Observation
from r2f.world import WorldModel
from r2f.world.detector import Detection

log = logging.getLogger(__name__)


@dataclass
class VLNConfig:
    """R2F-VLN settings beyond R2F's."""

    verification: VerificationConfig = field(default_factory=VerificationConfig)
    """Verification rule and sweep; ``tau_l`` (below) overrides its threshold when set."""
    variants: VariantConfig = field(default_factory=VariantConfig)
    """WordNet variant generation; ``tau_syn`` (below) overrides its threshold when set."""
    tau_l: float | None = None
    """Landmark threshold; None takes the encoder's calibrated value (paper: 0.11 in SigLIP space)."""
    tau_syn: float | None = None
    """Synonym threshold; None takes the encoder's calibrated value (paper: 0.60 in SigLIP space)."""
    room_prior: bool = False
    """Use R2F's room-prior tier (``PolicyConfig.room_prior``, on in the ``ours`` preset) in R2F-VLN
    too. Off: on the VLN tuning split it changed SPL +0.2 points [-2.6, +3.0] and SR -0.7 [-5.6,
    +4.2] (benchmarks/RESULTS.md, session 9): every VLN target has a same-category distractor,
    usually in a room of the same type, and the instruction's landmarks, not the room type, say
    which instance is meant."""
    final_leg: bool = False
    """Take the last leg before STOP (``PolicyConfig.final_leg``, on in the ``ours`` preset) in
    R2F-VLN too. Off: R2F-VLN stops at a candidate before its landmarks are verified, and a leg
    beside a distractor that verification then rejects only moves the agent; on the VLN tuning
    split it changed SR -0.7 points (1 loss, a chair whose 3 m leg led the search elsewhere),
    SPL -0.6 (benchmarks/RESULTS.md, session 11)."""
    keep_instance: bool = False
    """Keep the approach anchor on its instance (``TargetConfig.keep_instance``, on in the ``ours``
    preset) in R2F-VLN too. Off: on the VLN tuning split it changed SR -2.1 points [-4.9, +0.0]
    (3 chairs lost, none won) and SPL -1.5 [-3.5, -0.0] (benchmarks/RESULTS.md, session 12):
    the instruction names one of several instances, and the anchor held on the first one seen
    is not the one its landmarks single out."""
    verify: bool = True
    """False: parse the instruction (target phrase drives scoring and detection) but never verify
    landmarks; this is what ``--policy r2f`` runs on VLN episodes (the paper's ablation)."""
    verify_at_detection: bool = False
    """True: sweep for landmarks where the detector fires, then approach (the paper). False
    (default): approach at once, accumulating landmark evidence on every frame of the approach,
    and sweep at the target before STOP: landmarks seen from afar and from close by both count."""
    landmark_weight: float = 0.0
    """Frontier score bonus per unit of mean landmark similarity (paper: none, 0; the authors' code
    adds 0.3 x the mean over landmarks of each landmark's best bin similarity)."""
    spatial: bool = True
    """Verify with the landmark map (module docstring): a landmark counts only when seen within
    ``landmark_map.relation_radius`` of the candidate. False: the sweep's frames decide (paper)."""
    landmark_map: LandmarkMapConfig = field(default_factory=LandmarkMapConfig)
    """Radius of the proximity relations and the map's resolution."""
    look_around_turns: int = 24
    """Spatial verification: a candidate the sweep does not confirm gets this many more turns on
    the spot (24 x 15 deg = a full turn) before it is rejected; 0 rejects after the sweep."""
    max_visits: int = 2
    """Spatial verification: an instance is approached at most this many times (the first visit
    and retries after new landmark evidence)."""
    spatial_tau_l_scale: float = 0.9
    """Spatial verification counts a landmark patch at or above ``spatial_tau_l_scale * tau_l``:
    the proximity test already rules out most look-alikes elsewhere, and label texts differ from
    instruction words ("plant" ~ "house plant" 0.726, "shelf" ~ "shelving unit" 0.690 in
    all-MiniLM-L6-v2 space, both under the label encoder's tau_l 0.758; 0.9 x 0.758 = 0.682;
    pairs still below it: "tv" ~ "tv stand" 0.629, "decor" ~ "table top decor" 0.619). In SigLIP
    space 0.9 x 0.11 = 0.099 is the authors' code's 0.10."""
    min_valid_depth_fraction: float = 0.5
    """A patch enters the landmark map only when this fraction of its pixels has in-range depth
    (a patch on a far object's edge must not put the landmark on the wall behind it)."""
    exclude_target_lookalikes: bool = False
    """Spatial verification: a patch is landmark evidence only when it is more similar to the
    landmark than to the target phrase. A landmark word close to the target's ("stool" ~ "chair"
    0.82 in all-MiniLM-L6-v2 space, and WordNet's variant "toilet" of "stool") otherwise finds
    its landmark on every instance of the target, so any distractor is "next to" it."""
    prefer_better_supported: bool = False
    """Spatial verification: before stopping at a confirmed instance, approach another known
    instance that strictly more landmarks support (and that has visits left): the instruction
    describes one instance, and the one with more of its landmarks around it is that one more
    likely."""
    prefer_nearest_to_landmarks: bool = False
    """Spatial verification: among instances that the same number of landmarks supports, the one
    whose supporting landmark sightings are nearest (summed planar distance from its centroid)
    ranks first (instead of the summed similarity, which ties at 1.0 for exact label matches),
    and before stopping, a known instance within ``landmark_map.relation_radius`` of the
    confirmed one that is as well supported and nearer its landmarks is approached instead: the
    chairs of a dining set all lie within the radius of a laptop on the table; "the chair next
    to the laptop" is the one nearest it."""
    min_instance_voxels: int = 0
    """Spatial verification: a confirmed instance is stopped at only when the map holds at least
    this many target voxels (``landmark_map.voxel_size`` cubes) of it by then; fewer, after the
    approach and the sweep at it, means the detector fired on something the target phrase only
    resembles (a stop where no instance of the category stands), and it is rejected. Found on the
    tuning split: the wrong stops with no target instance near them were at instances of 1-3
    voxels. 0 turns it off. With 5 (with rules exclude/prefer, whole tuning split): wrong stops 34
    -> 21 but step-budget runs 48 -> 60, SR +0.7 points [-4.2, +5.6] (benchmarks/RESULTS.md)."""
    strong_landmark_to_stop: bool = True
    """Spatial verification: stop at a confirmed instance only when its support is *strong*: at
    least one landmark at or above the full ``tau_l`` (not only the spatial threshold
    ``spatial_tau_l_scale * tau_l``), or at least two landmarks above the spatial threshold. An
    instance supported only weakly gets the sweep and the look-around (the real landmark may show
    up close by) and is then set aside as *tentative*: exploration goes on, and the agent goes back
    to the best tentative instance only when no frontier is left. Why: on the tuning split the
    wrong stops traced were mostly at weak support (0.687 "tv stand" on the television itself,
    "counter" 0.687, "side table" 0.702, "dining table" 0.739, "desk lamp" on a floor lamp 0.757;
    all-MiniLM-L6-v2, tau_l 0.758), while only 1 of the 142 instructions has no landmark word whose
    variants reach tau_l on the landmark's own label ("plant" ~ "house plant" 0.726). Measured
    with ``revisit_spacing`` 1.5 on the whole tuning split (benchmarks/RESULTS.md, session 6):
    false-positive stops 15 -> 8 of 142, SR +3.5 points [+0.0, +7.7]; the cost: a true landmark
    seen only blended (19-1) is set aside (``inspect_weak_landmarks`` is for that). On by default
    with the three rules below (together, whole tuning split: SR 0.451 -> 0.500, +4.9 points
    [+0.7, +9.9], false-positive stops 15 -> 9, -4.2 points [-8.5, -0.7]); False and the others
    off (``revisit_spacing`` 0) give the earlier verification."""
    prefer_more_target_voxels: bool = True
    """Spatial verification: among instances the landmark map supports equally (the same ranking
    key), the one with more target voxels goes first (without it, the most recently seen one):
    an instance of 1-3 voxels is mostly a patch that only resembles the target (a blend at an
    object's edge), and next to a landmark it ties with the real instance beside it (tuning
    split 13-1: "the bed near the house plant", a 2-voxel "bed" 1.4 m from the plant ranked
    before the 40-voxel bed 0.2 m from it). Measured only with ``inspect_weak_landmarks`` (see
    there); 13-1 itself is still lost (the tiny instance was the only supported one then)."""
    inspect_weak_landmarks: bool = True
    """With ``strong_landmark_to_stop``: before an instance with only weak support is set aside,
    the agent walks to its best weak landmark sighting (a look from closer: a small object blended
    into a patch at a distance is a patch of its own up close, scoring its own label) and then
    goes back to the instance if the support has become strong there, else sets it aside. Once
    per instance. Tuning split 19-1: "the large bed next to a candle and the chair", the candle
    seen from the bed's side only blended (0.730 < tau_l 0.758). Measured only together with
    ``prefer_more_target_voxels`` on top of the two rules above (whole tuning split, benchmarks/
    RESULTS.md session 6): SR +1.4 points [+0.0, +3.5] over them, 2 wins, no loss (19-1 itself
    still lost)."""
    revisit_spacing: float = 1.5
    """Spatial verification, step economy (m): no look-around within this planar distance of a
    spot where one was already done (it would see the same surroundings), and a detected
    instance that the map does not support and whose centroid lies within this distance of such a
    spot is not approached (it is set aside as rejected at the current evidence, so a landmark
    seen later around it still brings it back, like any rejection): the chairs of a dining set,
    0.6-0.7 m apart, are not visited one by one when the landmark is known to be absent around
    them. 0 turns it off. 1.5 (the chairs around one table, measured from where the agent stood)
    was chosen from traced episodes (6-1: chairs 1.55 m from the spot were still revisited with
    1.0) and measured only together with ``strong_landmark_to_stop`` (verifying steps -5.5 per
    episode [-9.4, -1.9] on the tuning split)."""
    clear_radius: float = 0.0
    """Spatial verification: when an instance is rejected after its sweep and look-around, the
    other known instances within this planar distance (m) of its centroid that the map does not
    support are rejected with it (the look-around already saw their surroundings: the chairs of a
    dining set share them); they are retried like any rejected instance when landmark evidence
    appears around them. 0 turns it off."""

    def __post_init__(self) -> None:
        for name in ("tau_l", "tau_syn"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"VLNConfig.{name} must be None or a finite number, got {value}")
        for name in ("landmark_weight", "revisit_spacing", "clear_radius"):
            value = getattr(self, name)
            if not 0.0 <= value < math.inf:
                raise ValueError(f"VLNConfig.{name} must be a finite number >= 0, got {value}")
        if not 0.0 < self.spatial_tau_l_scale < math.inf:
            raise ValueError(f"VLNConfig.spatial_tau_l_scale must be > 0, got {self.spatial_tau_l_scale}")
        if not 0.0 <= self.min_valid_depth_fraction <= 1.0:
            raise ValueError(
                f"VLNConfig.min_valid_depth_fraction must lie in [0, 1], got {self.min_valid_depth_fraction}"
            )
        for name in ("look_around_turns", "min_instance_voxels"):
            if getattr(self, name) < 0:
                raise ValueError(f"VLNConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.max_visits < 1:
            raise ValueError(f"VLNConfig.max_visits must be >= 1, got {self.max_visits}")


class R2FVLNPolicy(R2FPolicy):
    """R2F with an instruction parse and landmark verification (see module docstring)."""

    name = "r2f-vln"

    def __init__(
        self,
        planner: PlannerBackend,
        encoder: DenseEncoder,
        config: PolicyConfig | None = None,
        controller_config: ControllerConfig | None = None,
        vln_config: VLNConfig | None = None,
    ) -> None:
        self.encoder = encoder
        self.vln_config = vln = vln_config or VLNConfig()
        th = encoder.thresholds
        ctrl = controller_config or ControllerConfig()
        ver = dataclasses.replace(
            vln.verification,
            tau_l=vln.tau_l if vln.tau_l is not None else th.tau_l,
            turn_deg=ctrl.turn_angle_deg,
        )
        self.verifier = LandmarkVerifier(ver)
        self.spatial_verifier = LandmarkVerifier(
            dataclasses.replace(ver, tau_l=ver.tau_l * vln.spatial_tau_l_scale)
        )
        var = dataclasses.replace(
            vln.variants, tau_syn=vln.tau_syn if vln.tau_syn is not None else th.tau_syn
        )
        self.variant_generator = VariantGenerator(encoder.encode_text, var)
        self.landmark_embeddings: list[NDArray[np.float32]] = []
        self.verifications: list[VerificationResult] = []
        self.landmark_map = LandmarkMap(vln.landmark_map)
        cfg = config or PolicyConfig()
        if not vln.room_prior and cfg.room_prior.enabled:  # see VLNConfig.room_prior
            cfg = dataclasses.replace(cfg, room_prior=dataclasses.replace(cfg.room_prior, enabled=False))
        if not vln.final_leg and cfg.final_leg.enabled:  # see VLNConfig.final_leg
            cfg = dataclasses.replace(cfg, final_leg=dataclasses.replace(cfg.final_leg, enabled=False))
        if not vln.keep_instance and cfg.target.keep_instance:  # see VLNConfig.keep_instance
            cfg = dataclasses.replace(cfg, target=dataclasses.replace(cfg.target, keep_instance=False))
        super().__init__(planner, cfg, ctrl)

    def reset(self, query: TargetQuery | None = None) -> None:
        super().reset(query)
        self.candidate: NDArray[np.float64] | None = None
        self.candidate_measured = False
        self.verified_here = False
        self.stop_reason_pending = ""
        self.sweep: deque[Action] = deque()
        self.verifications = []
        self.landmark_embeddings = []
        self.current_instance: int | None = None
        self.looked_around = False
        self.accept_weak = False
        self.inspecting = False
        self.look_around_spots: list[NDArray[np.float64]] = []
        self._checked_version = -1
        self._all_landmarks = np.zeros((0, 0), dtype=np.float32)
        self._owner = np.zeros(0, dtype=np.int64)
        if query is not None and query.landmarks:
            variants = self.variant_generator.variants_many(list(query.landmarks))
            self.landmark_embeddings = [v.embeddings for v in variants]
            log.info(
                "instruction %r -> target %r, landmarks %s",
                query.text,
                query.target,
                [v.variants for v in variants],
            )
        self.landmark_map.begin(len(self.landmark_embeddings))
        self.verifier.begin(self.landmark_embeddings)
        self.spatial_verifier.begin(self.landmark_embeddings)
        if self.landmark_embeddings:
            self._all_landmarks = np.concatenate(self.landmark_embeddings, axis=0)
            self._owner = np.concatenate(
                [np.full(len(e), i, dtype=np.int64) for i, e in enumerate(self.landmark_embeddings)]
            )

    # -- frontier scoring -------------------------------------------------
    def region_bonus(self, world: WorldModel, region_ids: list[int]) -> NDArray[np.float64]:
        w = self.vln_config.landmark_weight
        if w == 0.0 or not self.landmark_embeddings or not region_ids:
            return np.zeros(len(region_ids))
        lm = np.concatenate(self.landmark_embeddings, axis=0)
        owner = np.concatenate([np.full(len(e), i) for i, e in enumerate(self.landmark_embeddings)])
        bonus = np.zeros(len(region_ids))
        for k, rid in enumerate(region_ids):
            if not world.ray_frontiers.has_evidence(rid):
                continue
            _, means, _ = world.ray_frontiers.bin_means(rid)
            means = means / np.maximum(np.linalg.norm(means, axis=1, keepdims=True), 1e-12)
            sims = (means @ lm.T).max(axis=0)  # best bin per variant
            per_landmark = np.full(len(self.landmark_embeddings), -np.inf)
            np.maximum.at(per_landmark, owner, sims)
            bonus[k] = w * float(per_landmark.mean())
        return bonus

    # -- spatial evidence -------------------------------------------------
    @property
    def _spatial(self) -> bool:
        return self.vln_config.verify and self.vln_config.spatial and bool(self.landmark_embeddings)

    def act(self, obs: Observation, world: WorldModel) -> Action:
        if self._spatial and self.mode is not Mode.DONE and world.features is not None:
            self._update_landmark_map(obs, world)
            if self.mode in (Mode.SELECT_GOAL, Mode.TRACK_GOAL) and not self.queue:
                self._approach_supported_instance()
            elif self.mode is Mode.APPROACH and self.current_instance is not None:
                k = self.current_instance
                if self.inspecting and self._strong(self._supported(k)):
                    self._begin_instance_approach(k, "its landmark confirmed on the way")
                else:
                    self._switch_to_supported_instance()
            elif self.mode is Mode.APPROACH:
                self._abandon_approach_near_look_around()
        return super().act(obs, world)

    def _update_landmark_map(self, obs: Observation, world: WorldModel) -> None:
        """Add this frame's landmark and target sightings (world points) to the map."""
        fm = world.features
        assert fm is not None
        sims = np.asarray(fm.features, dtype=np.float32) @ self._all_landmarks.T  # (h, w, sum k)
        h, w = fm.grid_shape
        per = np.full((h * w, len(self.landmark_embeddings)), -np.inf, dtype=np.float32)
        flat = sims.reshape(h * w, -1)
        for i in range(len(self.landmark_embeddings)):
            per[:, i] = flat[:, self._owner == i].max(axis=1)
        seen = per >= self.spatial_verifier.config.tau_l
        if self.vln_config.exclude_target_lookalikes and seen.any():
            q = np.asarray(world.query_embedding, dtype=np.float32)
            target_sim = (np.asarray(fm.features, dtype=np.float32).reshape(h * w, -1) @ q.T).max(axis=1)
            seen &= per > target_sim[:, None]
        if seen.any():
            points, valid = patch_world_points(
                obs, fm, world.detector.config.r_max, self.vln_config.min_valid_depth_fraction
            )
            for i in np.nonzero(seen.any(axis=0))[0].tolist():
                keep = seen[:, i] & valid
                if keep.any():
                    self.landmark_map.add_landmark_points(i, points[keep], per[keep, i])
        det = world.detection
        if det is not None and det.hit and len(det.target_points):
            self.landmark_map.add_target_points(det.target_points)

    def _supported(self, k: int) -> VerificationResult:
        scores = self.landmark_map.instance_support(k)
        return self.spatial_verifier.decide_scores(scores, 1)

    def _strong(self, res: VerificationResult) -> bool:
        """Whether a confirmed support is enough to stop (``strong_landmark_to_stop``): a landmark
        at or above the full ``tau_l``, or two landmarks above the spatial threshold; always true
        with the rule off or once the agent settles for a tentative instance."""
        if not res.confirmed:
            return False
        if not self.vln_config.strong_landmark_to_stop or self.accept_weak:
            return True
        strong = bool((res.scores >= self.verifier.config.tau_l).any())
        return strong or int(res.passed.sum()) >= 2

    def _near_look_around(self, point: NDArray[np.float64]) -> bool:
        """``revisit_spacing``: whether ``point`` (3,) lies within the spacing of a spot where a
        look-around was done."""
        r = self.vln_config.revisit_spacing
        if r <= 0.0 or not self.look_around_spots:
            return False
        spots = np.asarray(self.look_around_spots)
        return bool((np.linalg.norm((spots - point)[:, [0, 2]], axis=1) <= r).any())

    def _landmark_distance(self, k: int, passed: NDArray[np.bool_]) -> float:
        """Summed planar distance from instance ``k`` to its nearest sighting of each landmark in
        ``passed`` (those within the radius)."""
        d = self.landmark_map.instance_distances(k, self.spatial_verifier.config.tau_l)
        return float(d[passed].sum())

    def _support_key(self, k: int, res: VerificationResult) -> tuple[int, float]:
        """Ranking key of instance ``k`` (larger is better): landmarks passing, then nearness to
        them (``prefer_nearest_to_landmarks``) or their summed similarity."""
        if self.vln_config.prefer_nearest_to_landmarks:
            return int(res.passed.sum()), -self._landmark_distance(k, res.passed)
        finite = res.scores[np.isfinite(res.scores)]
        return int(res.passed.sum()), float(finite.sum()) if finite.size else 0.0

    def _nearer_instance(self, n_passed: int) -> int | None:
        """``prefer_nearest_to_landmarks``: a known instance within the relation radius of the
        current one, with visits left, at least ``n_passed`` landmarks supported and nearer to
        them than the current one (the nearest such), or None."""
        k = self.current_instance
        assert k is not None
        lm = self.landmark_map
        res_k = self._supported(k)
        own = self._landmark_distance(k, res_k.passed)
        centre = lm.instances[k].centroid
        best: tuple[float, int] | None = None
        for j, inst in enumerate(lm.instances):
            if j == k or inst.visits >= self.vln_config.max_visits:
                continue
            if float(np.linalg.norm((inst.centroid - centre)[[0, 2]])) > lm.config.relation_radius:
                continue
            res = self._supported(j)
            if int(res.passed.sum()) < n_passed:
                continue
            d = self._landmark_distance(j, res.passed & res_k.passed)
            if d < own and (best is None or d < best[0]):
                best = (d, j)
        return None if best is None else best[1]

    def _rank_instances(self) -> list[int]:
        """Known target instances the map's landmark evidence supports and that may still be
        visited, best supported first."""
        lm = self.landmark_map
        out: list[tuple[tuple[int, float], int, int]] = []
        by_voxels = self.vln_config.prefer_more_target_voxels
        for k, inst in enumerate(lm.instances):
            if inst.visits >= self.vln_config.max_visits:
                continue
            if inst.rejected and inst.evidence_at_rejection == lm.version:
                continue
            res = self._supported(k)
            if self._strong(res):
                out.append((self._support_key(k, res), len(inst.points) if by_voxels else 0, k))
        out.sort(reverse=True)
        return [k for *_, k in out]

    def _better_supported_instance(self, n_passed: int) -> int | None:
        """A known instance other than the current one with more than ``n_passed`` landmarks
        supported and visits left (the best such), or None."""
        best: tuple[int, float, int] | None = None
        for k, inst in enumerate(self.landmark_map.instances):
            if k == self.current_instance or inst.visits >= self.vln_config.max_visits:
                continue
            res = self._supported(k)
            n = int(res.passed.sum())
            if n > n_passed:
                key = (*self._support_key(k, res), k)
                if best is None or key[:2] > best[:2]:
                    best = key
        return None if best is None else int(best[2])

    def _too_few_target_voxels(self) -> bool:
        """``min_instance_voxels``: whether the current instance has too few target voxels."""
        k = self.current_instance
        n = self.vln_config.min_instance_voxels
        return n > 0 and k is not None and len(self.landmark_map.instances[k].points) < n

    def _reject_unsupported_neighbours(self) -> None:
        """``clear_radius``: reject, with the current instance, the unsupported known instances
        around it (their surroundings were just looked at)."""
        r = self.vln_config.clear_radius
        k = self.current_instance
        if r <= 0.0 or k is None:
            return
        lm = self.landmark_map
        centre = lm.instances[k].centroid
        for j, inst in enumerate(lm.instances):
            if j == k or inst.rejected:
                continue
            if float(np.linalg.norm((inst.centroid - centre)[[0, 2]])) > r or self._supported(j).confirmed:
                continue
            inst.rejected = True
            inst.evidence_at_rejection = lm.version
            inst.visits = max(inst.visits, 1)
            self.rejected.append(inst.anchor())
            log.debug("instance %d rejected with its neighbour %d", j, k)

    def _abandon_approach_near_look_around(self) -> None:
        """``revisit_spacing``: an approach that started from a detection without a known instance
        (a beyond-range estimate) is given up once its measured target lies on a known instance
        that the map does not support, next to an earlier look-around spot."""
        point = self.target_point
        if self.vln_config.revisit_spacing <= 0.0 or point is None or not self.target_measured:
            return
        lm = self.landmark_map
        if not lm.instances or not self.look_around_spots:
            return
        d = [float(np.linalg.norm((t.points - point)[:, [0, 2]], axis=1).min()) for t in lm.instances]
        k = int(np.argmin(d))
        if d[k] > lm.config.instance_radius or self._supported(k).confirmed:
            return
        if not self._near_look_around(lm.instances[k].centroid):
            return
        log.debug("approach to instance %d given up: next to an earlier look-around", k)
        self.current_instance = k
        self.reject_candidate(point)

    def _approach_supported_instance(self) -> bool:
        """While exploring: approach a known instance the map now supports (a retry of a rejected
        one when new landmark evidence arrived, or one seen but never approached)."""
        if self.landmark_map.version == self._checked_version:
            return False
        self._checked_version = self.landmark_map.version
        ranked = self._rank_instances()
        if not ranked:
            return False
        self._begin_instance_approach(ranked[0], "supported by the landmark map")
        return True

    def _switch_to_supported_instance(self) -> None:
        """While approaching an instance the map does not support: go to one it does instead."""
        if self.landmark_map.version == self._checked_version:
            return
        self._checked_version = self.landmark_map.version
        k = self.current_instance
        assert k is not None
        if self._strong(self._supported(k)):
            return
        ranked = self._rank_instances()
        if ranked and ranked[0] != k:
            self._begin_instance_approach(ranked[0], "supported while approaching another")

    def _select_goal(self, obs: Observation, world: WorldModel) -> Action:
        action = super()._select_goal(obs, world)
        if action is not Action.STOP or not self._spatial or self.accept_weak:
            return action
        # Nothing left to explore: settle for the best tentative instance (strong_landmark_to_stop).
        tentative = [k for k, inst in enumerate(self.landmark_map.instances) if inst.tentative]
        if not tentative:
            return action
        self.accept_weak = True
        best = max(tentative, key=lambda k: self._support_key(k, self._supported(k)))
        self._begin_instance_approach(best, "the best tentative instance, no frontier left")
        return self._approach(obs, world)

    def _begin_instance_approach(self, k: int, why: str) -> None:
        inst = self.landmark_map.instances[k]
        if inst.rejected:
            # A retry: the detector may fire near it again.
            r = self.config.rejected_radius
            self.rejected = [
                q for q in self.rejected if np.linalg.norm((inst.points - q)[:, [0, 2]], axis=1).min() > r
            ]
            inst.rejected = False
        inst.visits += 1
        self.current_instance = k
        self.inspecting = False
        self.looked_around = False
        self.verified_here = False
        log.debug("approach instance %d (%s), visit %d", k, why, inst.visits)
        self.begin_approach(inst.anchor(), True)
        self.verifier.begin(self.landmark_embeddings)

    def _refine_target(self, det: Detection) -> None:
        """Spatial verification: refine the approach target only from detections on the
        instance being approached (another instance of the category in view must not pull the
        target away from the one whose landmarks were checked)."""
        if self.inspecting:
            return  # walking to a landmark, not to the target
        if self._spatial and self.current_instance is not None:
            inst = self.landmark_map.instances[self.current_instance]
            p = det.estimated_point()
            d = float(np.linalg.norm((inst.points - p)[:, [0, 2]], axis=1).min())
            if d > self.landmark_map.config.instance_radius:
                return
        super()._refine_target(det)

    def reject_candidate(self, point: NDArray[np.float64]) -> None:
        if self.inspecting and self.current_instance is not None:
            # The landmark could not be reached: set the instance aside, not the landmark's place.
            self.inspecting = False
            inst = self.landmark_map.instances[self.current_instance]
            inst.tentative = True
            point = inst.anchor()
        if self._spatial:
            k = self.current_instance
            if k is None:
                k = self.landmark_map.instance_at(point)
            inst = self.landmark_map.instances[k]
            inst.rejected = True
            inst.evidence_at_rejection = self.landmark_map.version
            inst.visits = max(inst.visits, 1)
            self.current_instance = None
            self._checked_version = self.landmark_map.version
        super().reject_candidate(point)

    # -- verification -----------------------------------------------------
    def on_candidate(
        self, obs: Observation, world: WorldModel, point: NDArray[np.float64], measured: bool
    ) -> None:
        if not self.vln_config.verify:
            self.begin_approach(point, measured)
            return
        if self._spatial:
            k = self.landmark_map.instance_at(point) if measured else None
            if k is not None:
                inst = self.landmark_map.instances[k]
                if inst.rejected and (
                    inst.evidence_at_rejection == self.landmark_map.version
                    or inst.visits >= self.vln_config.max_visits
                ):
                    return  # nothing new around it: keep exploring
            # Step economy: an instance the map already supports goes first.
            ranked = self._rank_instances()
            if ranked and ranked[0] != k:
                self._begin_instance_approach(ranked[0], "better supported than the detection")
                return
            if (
                k is not None
                and self._near_look_around(self.landmark_map.instances[k].centroid)
                and not self._supported(k).confirmed
            ):
                # Its surroundings were looked at from close by and hold no landmark.
                inst = self.landmark_map.instances[k]
                inst.rejected = True
                inst.evidence_at_rejection = self.landmark_map.version
                log.debug("instance %d not approached: next to an earlier look-around", k)
                return
            if k is not None:
                self._begin_instance_approach(k, "detected")
                return
            self.current_instance = None
            self.looked_around = False
            self.verified_here = False
            self.begin_approach(point, measured)
            self.verifier.begin(self.landmark_embeddings)
            return
        if self.vln_config.verify_at_detection and self.landmark_embeddings:
            self._begin_verification(point)
            self.candidate_measured = measured
            return
        self.begin_approach(point, measured)
        # Landmark evidence accumulates over the whole approach, then the sweep at the target.
        self.verifier.begin(self.landmark_embeddings)

    def _approach(self, obs: Observation, world: WorldModel) -> Action:
        if (
            self.landmark_embeddings
            and not self.vln_config.verify_at_detection
            and world.features is not None
        ):
            self.verifier.observe(world.features)
        return super()._approach(obs, world)

    def _final_leg_allowed(self) -> bool:
        # An inspection walks to a landmark sighting, not to the target object.
        return not self.inspecting

    def at_target(self, obs: Observation, world: WorldModel, reason: str) -> Action:
        if (
            not self.vln_config.verify
            or self.vln_config.verify_at_detection
            or not self.landmark_embeddings
            or self.verified_here
        ):
            return super().at_target(obs, world, reason)
        assert self.target_point is not None
        if self.inspecting:
            return self._end_inspection(obs, world)
        self.stop_reason_pending = reason
        if self._spatial:
            # Verify the instance the agent actually stands at (the approach target follows the
            # detections, which may have moved it to another instance of the category).
            k = self.landmark_map.instance_at(self.target_point)
            if k != self.current_instance:
                self.current_instance = k
                self.landmark_map.instances[k].visits += 1
            if self._strong(self._supported(self.current_instance)) and not self._too_few_target_voxels():
                # The map already holds the evidence: no sweep needed.
                return self._finish_verification(obs, world, self.target_point)
        self._begin_verification(self.target_point, keep_evidence=True)
        return self._verify(obs, world)

    def _begin_inspection(self, result: VerificationResult) -> bool:
        """``inspect_weak_landmarks``: start walking to the best weak landmark sighting around the
        current instance (once per instance); whether it started."""
        k = self.current_instance
        if not self.vln_config.inspect_weak_landmarks or k is None:
            return False
        inst = self.landmark_map.instances[k]
        if inst.inspected:
            return False
        inst.inspected = True
        lm = self.landmark_map
        best: tuple[float, NDArray[np.float64]] | None = None
        for i in np.flatnonzero(result.passed).tolist():
            p = lm.landmarks[i].best_point_near(inst.centroid[None, :], lm.config.relation_radius)
            if p is not None and (best is None or result.scores[i] > best[0]):
                best = (float(result.scores[i]), p)
        if best is None:
            return False
        log.debug("instance %d: weak support, a closer look at the landmark at %s", k, best[1])
        self.inspecting = True
        self.begin_approach(best[1], True)
        return True

    def _end_inspection(self, obs: Observation, world: WorldModel) -> Action:
        """Back from a closer look at a weak landmark: to the instance if its support is strong
        now, else it is set aside as tentative."""
        self.inspecting = False
        k = self.current_instance
        assert k is not None
        inst = self.landmark_map.instances[k]
        if self._strong(self._supported(k)):
            self._begin_instance_approach(k, "its landmark confirmed from close by")
            return self._approach(obs, world)
        inst.tentative = True
        self.reject_candidate(inst.anchor())
        return self._select_goal(obs, world)

    def _begin_verification(self, point: NDArray[np.float64], keep_evidence: bool = False) -> None:
        self.queue.clear()
        self.candidate = point
        if not keep_evidence:
            self.verifier.begin(self.landmark_embeddings)
        self.sweep = deque(self.verifier.sweep_plan())
        self.mode = Mode.VERIFY

    def _verify(self, obs: Observation, world: WorldModel) -> Action:
        assert world.features is not None and self.candidate is not None
        self.verifier.observe(world.features)
        if self.sweep:
            return self.sweep.popleft()
        return self._finish_verification(obs, world, self.candidate)

    def _finish_verification(self, obs: Observation, world: WorldModel, point: NDArray[np.float64]) -> Action:
        weak = False
        if self._spatial:
            assert self.current_instance is not None
            result = self._supported(self.current_instance)
            weak = result.confirmed and not self._strong(result)
            if (
                (not result.confirmed or weak)
                and not self.looked_around
                and self.vln_config.look_around_turns > 0
                and not self._near_look_around(obs.agent_position)
            ):
                # Look closer before rejecting: small landmarks show up only from nearby.
                self.looked_around = True
                self.look_around_spots.append(np.array(obs.agent_position, dtype=np.float64))
                self.candidate = point
                self.mode = Mode.VERIFY
                self.sweep = deque([Action.TURN_LEFT] * self.vln_config.look_around_turns)
                return self.sweep.popleft()
        else:
            result = self.verifier.decide()
        if weak:
            result = dataclasses.replace(
                result, confirmed=False, reason=result.reason + ", only weak support: tentative"
            )
        if self._spatial and result.confirmed and self._too_few_target_voxels():
            result = dataclasses.replace(
                result, confirmed=False, reason=result.reason + ", too few target voxels"
            )
        self.verifications.append(result)
        log.debug("verification at %s: %s", point, result.reason)
        self.candidate = None
        world.detector.reset()
        if weak and self._begin_inspection(result):
            self.verifications.append(result)
            self.candidate = None
            world.detector.reset()
            return self._approach(obs, world)
        if not result.confirmed:
            if weak:
                assert self.current_instance is not None
                self.landmark_map.instances[self.current_instance].tentative = True
            elif self._spatial:
                self._reject_unsupported_neighbours()
            self.reject_candidate(point)
            return self._select_goal(obs, world)
        if self._spatial and self.vln_config.prefer_better_supported:
            better = self._better_supported_instance(int(result.passed.sum()))
            if better is not None:
                self._begin_instance_approach(better, "more landmarks than the confirmed one")
                return self._approach(obs, world)
        if self._spatial and self.vln_config.prefer_nearest_to_landmarks:
            nearer = self._nearer_instance(int(result.passed.sum()))
            if nearer is not None:
                self._begin_instance_approach(nearer, "nearer the landmarks than the confirmed one")
                return self._approach(obs, world)
        if self.vln_config.verify_at_detection:
            self.begin_approach(point, self.candidate_measured)
            return self._approach(obs, world)
        self.verified_here = True
        return super().at_target(obs, world, self.stop_reason_pending + ", landmarks verified")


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
