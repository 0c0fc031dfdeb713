"""The R2F policy: Semantic Ray Frontiers as explicit navigation goals (paper, Sec. III-E).

Goal selection (:class:`SemanticTiers`) ranks frontier regions by S_m = max_b f_mb . t_q and
drives to the best one that has semantic evidence; without evidence anywhere it falls back to
the nearest frontier (Yamauchi); with no frontier left the state machine terminates. Beyond the
paper, an optional middle tier (``PolicyConfig.room_prior``) takes the nearest frontier that
looks into a room where the target usually is.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from r2f.language.query import TargetQuery
from r2f.planning.backends import PlannerBackend
from r2f.planning.config import ControllerConfig
from r2f.policy.config import PolicyConfig
from r2f.policy.goals import GoalStrategy, nearest_goal
from r2f.policy.state_machine import FrontierNavigationPolicy
from r2f.policy.types import Candidate, ExplorationGoal
from r2f.types import Observation
from r2f.world import WorldModel
from r2f.world.room_prior import RoomPriors

RegionBonus = Callable[[WorldModel, list[int]], NDArray[np.float64]]
"""``(world, region ids (R,)) -> (R,)`` extra score added to S_m (R2F-VLN: landmark evidence)."""


class SemanticTiers(GoalStrategy):
    """Highest-scoring semantic ray frontier first, then the room-prior tier, then the nearest.

    With ``PolicyConfig.evidence_margin`` set, a region counts as having semantic evidence
    only when its score stands that far above the median score of the current regions
    (most out-of-range rays see walls and floors, which score alike for any query).
    """

    def __init__(self, config: PolicyConfig, bonus: RegionBonus | None = None) -> None:
        self.config = config
        self.bonus = bonus
        self.room_priors: RoomPriors | None = (
            config.room_prior.load_table() if config.room_prior.enabled else None
        )
        self.query: TargetQuery | None = None
        self._room_probabilities: tuple[tuple[str, ...], NDArray[np.float64] | None] | None = None

    def reset(self, query: TargetQuery | None) -> None:
        self.query = query
        self._room_probabilities = None

    def room_probabilities(self, room_types: tuple[str, ...]) -> NDArray[np.float64] | None:
        """(R,) P(target | room type) over ``room_types`` for this episode's query; None when the
        tier is off, the perception has no room channel yet, or the table does not know the target."""
        if self.room_priors is None or not room_types or self.query is None:
            return None
        if self._room_probabilities is None or self._room_probabilities[0] != room_types:
            self._room_probabilities = (room_types, self.room_priors.vector(self.query.forms, room_types))
        return self._room_probabilities[1]

    def room_prior_threshold(self) -> float:
        """The probability a region's room must reach: ``min_probability``, and ``min_lift`` times
        the target's base rate over all rooms."""
        cfg = self.config.room_prior
        base = self.room_priors.base_rate(self.query.forms) if self.room_priors and self.query else None
        return max(cfg.min_probability, cfg.min_lift * base) if base is not None else cfg.min_probability

    def room_prior_goal(self, world: WorldModel, candidates: list[Candidate]) -> ExplorationGoal | None:
        """The nearest candidate whose rays saw a room that holds the target with at least
        :meth:`room_prior_threshold` (:meth:`RoomPriors.region_prior`), or None."""
        if self.room_priors is None or not candidates:
            return None
        cfg = self.config.room_prior
        probs = self.room_probabilities(world.ray_frontiers.room_types)
        if probs is None:
            return None
        index = {int(rid): i for i, rid in enumerate(world.region_ids().tolist())}
        weights = world.ray_frontiers.region_room_weights()
        prior = RoomPriors.region_prior(weights, probs, cfg.min_rays)
        rows = [index.get(c.region_id, -1) for c in candidates]
        p = np.array([prior[i] if i >= 0 else 0.0 for i in rows])
        ok = np.flatnonzero((p >= self.room_prior_threshold()) & (p > 0.0))
        if ok.size == 0:
            return None
        k = int(ok[0])  # nearest first
        cand = candidates[k]
        return ExplorationGoal(
            target=cand.target, region_id=cand.region_id, centroid=cand.centroid,
            score=float(p[k]), reason="room-prior",
        )  # fmt: skip

    def choose(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        if not candidates:
            return None
        scores = world.region_scores().as_dict()
        margin = self.config.evidence_margin
        if margin is not None and len(scores) >= 2:  # a lone region is the only choice anyway
            floor = float(np.median([v[0] for v in scores.values()])) + margin
            scores = {k: v for k, v in scores.items() if v[0] >= floor}
        ids = [c.region_id for c in candidates]
        bonus = self.bonus(world, ids) if self.bonus is not None else np.zeros(len(ids))
        best: tuple[float, Candidate] | None = None
        for cand, b in zip(candidates, bonus, strict=True):
            s = scores.get(cand.region_id)
            if s is None:
                continue
            total = s[0] + float(b) - self.config.distance_weight * cand.path_length
            # Strictly greater: ties go to the nearer region (candidates are nearest first).
            if best is None or total > best[0]:
                best = (total, cand)
        if best is None:
            return self.room_prior_goal(world, candidates) or nearest_goal(candidates)
        total, cand = best
        return ExplorationGoal(
            target=cand.target,
            region_id=cand.region_id,
            centroid=cand.centroid,
            preferred_direction=scores[cand.region_id][2],
            score=total,
            reason="semantic",
        )


def r2f_policy(
    planner: PlannerBackend,
    config: PolicyConfig | None = None,
    controller_config: ControllerConfig | None = None,
) -> FrontierNavigationPolicy:
    """The state machine with R2F's :class:`SemanticTiers`."""
    cfg = config or PolicyConfig()
    return FrontierNavigationPolicy(planner, SemanticTiers(cfg), cfg, controller_config, name="r2f")
