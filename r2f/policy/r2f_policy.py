"""The R2F policy: Semantic Ray Frontiers as explicit navigation goals (paper, Sec. III-E).

Goal selection ranks frontier regions by S_m = max_b f_mb . t_q and drives to
the best one that has semantic evidence; without evidence anywhere it falls
back to the nearest frontier (Yamauchi); with no frontier left it terminates.
"""

from __future__ import annotations

import numpy as np

from r2f.policy.base import Candidate, ExplorationGoal, FrontierNavigationPolicy
from r2f.types import Observation
from r2f.world import WorldModel


def nearest_goal(candidates: list[Candidate], reason: str = "nearest") -> ExplorationGoal | None:
    """The candidate with the shortest path (``candidates`` are sorted nearest first)."""
    if not candidates:
        return None
    c = candidates[0]
    return ExplorationGoal(target=c.target, region_id=c.region_id, centroid=c.centroid, reason=reason)


class R2FPolicy(FrontierNavigationPolicy):
    """Highest-scoring semantic ray frontier first, nearest frontier as the fallback.

    With ``PolicyConfig.evidence_margin`` set, a region counts as having semantic evidence
    only when its score stands that far above the median score of the current regions
    (most out-of-range rays see walls and floors, which score alike for any query).
    """

    name = "r2f"

    def region_bonus(self, world: WorldModel, region_ids: list[int]) -> np.ndarray:
        """Extra score per region added to S_m (zero here; R2F-VLN adds landmark evidence)."""
        return np.zeros(len(region_ids))

    def choose_goal(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        if not candidates:
            return None
        scores = world.region_scores().as_dict()
        margin = self.config.evidence_margin
        if margin is not None and len(scores) >= 2:  # a lone region is the only choice anyway
            floor = float(np.median([v[0] for v in scores.values()])) + margin
            scores = {k: v for k, v in scores.items() if v[0] >= floor}
        bonus = self.region_bonus(world, [c.region_id for c in candidates])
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
            return nearest_goal(candidates)
        total, cand = best
        return ExplorationGoal(
            target=cand.target,
            region_id=cand.region_id,
            centroid=cand.centroid,
            preferred_direction=scores[cand.region_id][2],
            score=total,
            reason="semantic",
        )
