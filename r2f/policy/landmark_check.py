"""R2F-VLN: R2F plus an instruction parse and landmark verification before stopping.

The instruction is parsed (spaCy) into a target phrase, which drives frontier scoring and the
detector exactly as an ObjectNav category would, and landmarks, each expanded into WordNet
variants filtered in the encoder's text space. When the detector fires (N_confirm frames above
tau_g), the agent sweeps left and right, accumulating the best similarity of every landmark;
the candidate is confirmed if enough landmarks exceed tau_l (paper: one), else its location is
remembered as rejected and exploration continues. :class:`LandmarkCheck` is that decision, a
:class:`r2f.policy.target_check.TargetCheck` the state machine calls.

Spatial verification (``VLNConfig.spatial``, default on; :mod:`r2f.policy.instance_support`)
asks whether a landmark was seen *within ``LandmarkMapConfig.relation_radius`` of the
candidate*, from any distance, at any time, rather than whether it shows up in the frames of a
sweep. It also gives:

* look closer: a candidate whose landmarks are not found after the sweep gets a full turn on
  the spot before it is rejected (``look_around_turns``): small landmarks show up close by;
* ranking: when the detector fires, a known target instance that the landmark evidence
  already in the map supports is approached first, not the one just detected;
* retries: a rejected instance whose surroundings later show a landmark is approached again
  (at most ``max_visits`` times in all).

State (per episode, :meth:`LandmarkCheck.reset`):

* ``landmark_embeddings``: the variant embeddings (k_i, D) of each landmark of the instruction;
* ``verifications``: every decision taken (:class:`r2f.policy.verification.VerificationResult`);
* ``candidate`` (3,), ``candidate_measured``, ``sweep``: the sweep under way in ``VERIFY``;
* ``verified_here``, ``stop_reason_pending``: the STOP the verification postponed;
* ``current_instance``, ``looked_around``, ``inspecting``: the instance being approached, and
  whether it got its look-around and whether the agent walks to one of its weak landmarks;
* ``checked_version``: the landmark map's version the ranking last looked at.
"""

from __future__ import annotations

import dataclasses
import logging
from collections import deque

import numpy as np
from numpy.typing import NDArray

from r2f.language.query import TargetQuery
from r2f.language.variants import VariantGenerator
from r2f.perception.base import DenseEncoder
from r2f.planning.backends import PlannerBackend
from r2f.planning.config import ControllerConfig
from r2f.policy.config import PolicyConfig
from r2f.policy.instance_support import InstanceSupport
from r2f.policy.r2f_policy import SemanticTiers
from r2f.policy.state_machine import FrontierNavigationPolicy
from r2f.policy.target_check import TargetCheck
from r2f.policy.types import Mode
from r2f.policy.verification import LandmarkMap, LandmarkVerifier, VerificationResult
from r2f.policy.vln import VLNConfig
from r2f.types import Action, Observation
from r2f.world import WorldModel
from r2f.world.detector import Detection

log = logging.getLogger(__name__)


class LandmarkCheck(TargetCheck):
    """Landmark verification of every candidate before STOP (see the module docstring)."""

    def __init__(self, encoder: DenseEncoder, config: VLNConfig, turn_deg: float) -> None:
        self.config = config
        th = encoder.thresholds
        ver = dataclasses.replace(
            config.verification,
            tau_l=config.tau_l if config.tau_l is not None else th.tau_l,
            turn_deg=turn_deg,
        )
        self.verifier = LandmarkVerifier(ver)
        self.spatial_verifier = LandmarkVerifier(
            dataclasses.replace(ver, tau_l=ver.tau_l * config.spatial_tau_l_scale)
        )
        var = dataclasses.replace(
            config.variants, tau_syn=config.tau_syn if config.tau_syn is not None else th.tau_syn
        )
        self.variant_generator = VariantGenerator(encoder.encode_text, var)
        self.support = InstanceSupport(config, self.verifier, self.spatial_verifier)
        self.reset(None)

    @property
    def landmark_map(self) -> LandmarkMap:
        """The support's landmark map."""
        return self.support.landmark_map

    def reset(self, query: TargetQuery | None) -> None:
        self.candidate: NDArray[np.float64] | None = None
        self.candidate_measured = False
        self.verified_here = False
        self.stop_reason_pending = ""
        self.sweep: deque[Action] = deque()
        self.verifications: list[VerificationResult] = []
        self.landmark_embeddings: list[NDArray[np.float32]] = []
        self.current_instance: int | None = None
        self.looked_around = False
        self.inspecting = False
        self.checked_version = -1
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
        self.support.reset(len(self.landmark_embeddings))
        self.verifier.begin(self.landmark_embeddings)
        self.spatial_verifier.begin(self.landmark_embeddings)
        if self.landmark_embeddings:
            self._all_landmarks = np.concatenate(self.landmark_embeddings, axis=0)
            self._owner = np.concatenate(
                [np.full(len(e), i, dtype=np.int64) for i, e in enumerate(self.landmark_embeddings)]
            )

    # -- frontier scoring -------------------------------------------------
    def region_bonus(self, world: WorldModel, region_ids: list[int]) -> NDArray[np.float64]:
        """(R,) ``landmark_weight`` x the mean over landmarks of each landmark's best bin
        similarity, per region (zero without the weight)."""
        w = self.config.landmark_weight
        if w == 0.0 or not self.landmark_embeddings or not region_ids:
            return np.zeros(len(region_ids))
        bonus = np.zeros(len(region_ids))
        for k, rid in enumerate(region_ids):
            if not world.ray_frontiers.has_evidence(rid):
                continue
            _, means, _ = world.ray_frontiers.bin_means(rid)
            means = means / np.maximum(np.linalg.norm(means, axis=1, keepdims=True), 1e-12)
            sims = (means @ self._all_landmarks.T).max(axis=0)  # best bin per variant
            per_landmark = np.full(len(self.landmark_embeddings), -np.inf)
            np.maximum.at(per_landmark, self._owner, sims)
            bonus[k] = w * float(per_landmark.mean())
        return bonus

    # -- spatial evidence -------------------------------------------------
    @property
    def spatial(self) -> bool:
        """Whether the landmark map decides (``spatial``, with landmarks to look for)."""
        return self.config.verify and self.config.spatial and bool(self.landmark_embeddings)

    def before_step(self, obs: Observation, world: WorldModel) -> None:
        m = self.machine
        if not (self.spatial and m.mode is not Mode.DONE and world.features is not None):
            return
        self.update_landmark_map(obs, world)
        if m.mode in (Mode.SELECT_GOAL, Mode.TRACK_GOAL) and not m.recovery.queue:
            self.approach_supported_instance()
        elif m.mode is Mode.APPROACH and self.current_instance is not None:
            k = self.current_instance
            if self.inspecting and self.support.strong(self.support.supported(k)):
                self._begin_instance_approach(k, "its landmark confirmed on the way")
            else:
                self._switch_to_supported_instance()
        elif m.mode is Mode.APPROACH:
            self._abandon_approach_near_look_around()

    def update_landmark_map(self, obs: Observation, world: WorldModel) -> None:
        """Add this frame's landmark and target sightings to the map."""
        self.support.update(obs, world, self._all_landmarks, self._owner, len(self.landmark_embeddings))

    def _mark_rejected(self, k: int) -> None:
        inst = self.landmark_map.instances[k]
        inst.rejected = True
        inst.evidence_at_rejection = self.landmark_map.version
        inst.visits = max(inst.visits, 1)

    def _abandon_approach_near_look_around(self) -> None:
        """``revisit_spacing``: an approach that started from a detection without a known instance
        (a beyond-range estimate) is given up once its measured target lies on a known instance
        that the map does not support, next to an earlier look-around spot."""
        m = self.machine
        point = m.target_point
        if self.config.revisit_spacing <= 0.0 or point is None or not m.target_measured:
            return
        lm = self.landmark_map
        if not lm.instances or not self.support.look_around_spots:
            return
        d = [float(np.linalg.norm((t.points - point)[:, [0, 2]], axis=1).min()) for t in lm.instances]
        k = int(np.argmin(d))
        if d[k] > lm.config.instance_radius or self.support.supported(k).confirmed:
            return
        if not self.support.near_look_around(lm.instances[k].centroid):
            return
        log.debug("approach to instance %d given up: next to an earlier look-around", k)
        self.current_instance = k
        m.reject_candidate(point)

    def approach_supported_instance(self) -> bool:
        """While exploring: approach a known instance the map now supports (a retry of a rejected
        one when new landmark evidence arrived, or one seen but never approached); whether it did."""
        if self.landmark_map.version == self.checked_version:
            return False
        self.checked_version = self.landmark_map.version
        ranked = self.support.rank()
        if not ranked:
            return False
        self._begin_instance_approach(ranked[0], "supported by the landmark map")
        return True

    def _switch_to_supported_instance(self) -> None:
        """While approaching an instance the map does not support: go to one it does instead."""
        if self.landmark_map.version == self.checked_version:
            return
        self.checked_version = self.landmark_map.version
        k = self.current_instance
        assert k is not None
        if self.support.strong(self.support.supported(k)):
            return
        ranked = self.support.rank()
        if ranked and ranked[0] != k:
            self._begin_instance_approach(ranked[0], "supported while approaching another")

    def when_exploration_ends(self, obs: Observation, world: WorldModel) -> Action | None:
        if not self.spatial or self.support.accept_weak:
            return None
        # Nothing left to explore: settle for the best tentative instance (strong_landmark_to_stop).
        tentative = [k for k, inst in enumerate(self.landmark_map.instances) if inst.tentative]
        if not tentative:
            return None
        self.support.accept_weak = True
        best = max(tentative, key=lambda k: self.support.support_key(self.support.supported(k)))
        self._begin_instance_approach(best, "the best tentative instance, no frontier left")
        return self.machine.approach_step(obs, world)

    def _begin_instance_approach(self, k: int, why: str) -> None:
        m = self.machine
        inst = self.landmark_map.instances[k]
        if inst.rejected:
            # A retry: the detector may fire near it again.
            r = m.config.rejected_radius
            m.approach.rejected = [
                q
                for q in m.approach.rejected
                if np.linalg.norm((inst.points - q)[:, [0, 2]], axis=1).min() > r
            ]
            inst.rejected = False
        inst.visits += 1
        self.current_instance = k
        self.inspecting = False
        self.looked_around = False
        self.verified_here = False
        log.debug("approach instance %d (%s), visit %d", k, why, inst.visits)
        m.begin_approach(inst.anchor(), True)
        self.verifier.begin(self.landmark_embeddings)

    def accepts_refinement(self, det: Detection) -> bool:
        """Spatial verification: refine the approach target only from detections on the
        instance being approached (another instance of the category in view must not pull the
        target away from the one whose landmarks were checked); none while inspecting."""
        if self.inspecting:
            return False  # walking to a landmark, not to the target
        if self.spatial and self.current_instance is not None:
            inst = self.landmark_map.instances[self.current_instance]
            p = det.estimated_point()
            d = float(np.linalg.norm((inst.points - p)[:, [0, 2]], axis=1).min())
            if d > self.landmark_map.config.instance_radius:
                return False
        return True

    def on_reject(self, point: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.inspecting and self.current_instance is not None:
            # The landmark could not be reached: set the instance aside, not the landmark's place.
            self.inspecting = False
            inst = self.landmark_map.instances[self.current_instance]
            inst.tentative = True
            point = inst.anchor()
        if self.spatial:
            k = self.current_instance
            if k is None:
                k = self.landmark_map.instance_at(point)
            self._mark_rejected(k)
            self.current_instance = None
            self.checked_version = self.landmark_map.version
        return point

    # -- verification -----------------------------------------------------
    def on_detection(
        self, obs: Observation, world: WorldModel, point: NDArray[np.float64], measured: bool
    ) -> None:
        m = self.machine
        if not self.config.verify:
            m.begin_approach(point, measured)
            return
        if self.spatial:
            lm = self.landmark_map
            k = lm.instance_at(point) if measured else None
            if k is not None:
                inst = lm.instances[k]
                if inst.rejected and (
                    inst.evidence_at_rejection == lm.version or inst.visits >= self.config.max_visits
                ):
                    return  # nothing new around it: keep exploring
            # Step economy: an instance the map already supports goes first.
            ranked = self.support.rank()
            if ranked and ranked[0] != k:
                self._begin_instance_approach(ranked[0], "better supported than the detection")
                return
            if (
                k is not None
                and self.support.near_look_around(lm.instances[k].centroid)
                and not self.support.supported(k).confirmed
            ):
                # Its surroundings were looked at from close by and hold no landmark.
                inst = lm.instances[k]
                inst.rejected = True
                inst.evidence_at_rejection = lm.version
                log.debug("instance %d not approached: next to an earlier look-around", k)
                return
            if k is not None:
                self._begin_instance_approach(k, "detected")
                return
            self.current_instance = None
            self.looked_around = False
            self.verified_here = False
            m.begin_approach(point, measured)
            self.verifier.begin(self.landmark_embeddings)
            return
        if self.config.verify_at_detection and self.landmark_embeddings:
            self._begin_verification(point)
            self.candidate_measured = measured
            return
        m.begin_approach(point, measured)
        # Landmark evidence accumulates over the whole approach, then the sweep at the target.
        self.verifier.begin(self.landmark_embeddings)

    def during_approach(self, world: WorldModel) -> None:
        if self.landmark_embeddings and not self.config.verify_at_detection and world.features is not None:
            self.verifier.observe(world.features)

    def final_leg_allowed(self) -> bool:
        # An inspection walks to a landmark sighting, not to the target object.
        return not self.inspecting

    def at_target(self, obs: Observation, world: WorldModel, reason: str) -> Action:
        m = self.machine
        if (
            not self.config.verify
            or self.config.verify_at_detection
            or not self.landmark_embeddings
            or self.verified_here
        ):
            return m.stop(reason)
        point = m.target_point
        assert point is not None
        if self.inspecting:
            return self._end_inspection(obs, world)
        self.stop_reason_pending = reason
        if self.spatial:
            # Verify the instance the agent actually stands at (the approach target follows the
            # detections, which may have moved it to another instance of the category).
            k = self.landmark_map.instance_at(point)
            if k != self.current_instance:
                self.current_instance = k
                self.landmark_map.instances[k].visits += 1
            if self.support.strong(self.support.supported(k)):
                # The map already holds the evidence: no sweep needed.
                return self._finish_verification(obs, world, point)
        self._begin_verification(point, keep_evidence=True)
        return self.verify(obs, world)

    def begin_inspection(self, result: VerificationResult) -> bool:
        """``inspect_weak_landmarks``: start walking to the best weak landmark sighting around the
        current instance (once per instance); whether it started."""
        k = self.current_instance
        if not self.config.inspect_weak_landmarks or k is None:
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
        self.machine.begin_approach(best[1], True)
        return True

    def _end_inspection(self, obs: Observation, world: WorldModel) -> Action:
        """Back from a closer look at a weak landmark: to the instance if its support is strong
        now, else it is set aside as tentative."""
        self.inspecting = False
        k = self.current_instance
        assert k is not None
        inst = self.landmark_map.instances[k]
        if self.support.strong(self.support.supported(k)):
            self._begin_instance_approach(k, "its landmark confirmed from close by")
            return self.machine.approach_step(obs, world)
        inst.tentative = True
        self.machine.reject_candidate(inst.anchor())
        return self.machine.select_goal(obs, world)

    def _begin_verification(self, point: NDArray[np.float64], keep_evidence: bool = False) -> None:
        self.machine.recovery.queue.clear()
        self.candidate = point
        if not keep_evidence:
            self.verifier.begin(self.landmark_embeddings)
        self.sweep = deque(self.verifier.sweep_plan())
        self.machine.mode = Mode.VERIFY

    def verify(self, obs: Observation, world: WorldModel) -> Action:
        assert world.features is not None and self.candidate is not None
        self.verifier.observe(world.features)
        if self.sweep:
            return self.sweep.popleft()
        return self._finish_verification(obs, world, self.candidate)

    def _finish_verification(self, obs: Observation, world: WorldModel, point: NDArray[np.float64]) -> Action:
        m = self.machine
        weak = False
        if self.spatial:
            assert self.current_instance is not None
            result = self.support.supported(self.current_instance)
            weak = result.confirmed and not self.support.strong(result)
            if (
                (not result.confirmed or weak)
                and not self.looked_around
                and self.config.look_around_turns > 0
                and not self.support.near_look_around(obs.agent_position)
            ):
                # Look closer before rejecting: small landmarks show up only from nearby.
                self.looked_around = True
                self.support.look_around_spots.append(np.array(obs.agent_position, dtype=np.float64))
                self.candidate = point
                m.mode = Mode.VERIFY
                self.sweep = deque([Action.TURN_LEFT] * self.config.look_around_turns)
                return self.sweep.popleft()
        else:
            result = self.verifier.decide()
        if weak:
            result = dataclasses.replace(
                result, confirmed=False, reason=result.reason + ", only weak support: tentative"
            )
        self.verifications.append(result)
        log.debug("verification at %s: %s", point, result.reason)
        self.candidate = None
        world.detector.reset()
        if weak and self.begin_inspection(result):
            self.verifications.append(result)
            self.candidate = None
            world.detector.reset()
            return m.approach_step(obs, world)
        if not result.confirmed:
            if weak:
                assert self.current_instance is not None
                self.landmark_map.instances[self.current_instance].tentative = True
            m.reject_candidate(point)
            return m.select_goal(obs, world)
        if self.config.verify_at_detection:
            m.begin_approach(point, self.candidate_measured)
            return m.approach_step(obs, world)
        self.verified_here = True
        return m.stop(self.stop_reason_pending + ", landmarks verified")


def r2f_vln_policy(
    planner: PlannerBackend,
    encoder: DenseEncoder,
    config: PolicyConfig | None = None,
    controller_config: ControllerConfig | None = None,
    vln_config: VLNConfig | None = None,
) -> FrontierNavigationPolicy:
    """R2F's state machine and semantic tiers with a :class:`LandmarkCheck`; the R2F options
    R2F-VLN takes only when asked (``VLNConfig.room_prior``, ``final_leg``, ``keep_instance``)
    are turned off in ``config``."""
    vln = vln_config or VLNConfig()
    ctrl = controller_config or ControllerConfig()
    cfg = config or PolicyConfig()
    if not vln.room_prior and cfg.room_prior.enabled:  # see VLNConfig.room_prior
        cfg = dataclasses.replace(cfg, room_prior=dataclasses.replace(cfg.room_prior, enabled=False))
    if not vln.final_leg and cfg.final_leg.enabled:  # see VLNConfig.final_leg
        cfg = dataclasses.replace(cfg, final_leg=dataclasses.replace(cfg.final_leg, enabled=False))
    if not vln.keep_instance and cfg.target.keep_instance:  # see VLNConfig.keep_instance
        cfg = dataclasses.replace(cfg, target=dataclasses.replace(cfg.target, keep_instance=False))
    check = LandmarkCheck(encoder, vln, ctrl.turn_angle_deg)
    goals = SemanticTiers(cfg, bonus=check.region_bonus)
    return FrontierNavigationPolicy(planner, goals, cfg, ctrl, check=check, name="r2f-vln")
