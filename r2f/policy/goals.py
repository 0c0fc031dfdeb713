"""Goal selection, the one thing the frontier-navigation policies differ in.

A :class:`GoalStrategy` picks the next exploration goal among the reachable frontier
candidates (nearest first); the state machine (:mod:`r2f.policy.state_machine`) is given one
when it is built. The strategies: nearest (here), R2F's semantic tiers
(:mod:`r2f.policy.r2f_policy`), the value map and a random frontier (:mod:`r2f.policy.baselines`);
the diagnostic oracle lives with its benchmark.
"""

from __future__ import annotations

import abc

from r2f.language.query import TargetQuery
from r2f.policy.types import Candidate, ExplorationGoal
from r2f.types import Observation
from r2f.world import WorldModel

__all__ = ["GoalStrategy", "NearestGoal", "nearest_goal"]


class GoalStrategy(abc.ABC):
    """Picks an exploration goal; may keep per-episode state, forgotten by :meth:`reset`."""

    def reset(self, query: TargetQuery | None) -> None:  # noqa: B027 - most strategies keep no state
        """A new episode searches for ``query`` (None before the first one)."""

    @abc.abstractmethod
    def choose(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        """The next goal among ``candidates`` (sorted nearest first by path length; may be
        empty), or None when none qualifies."""


def nearest_goal(candidates: list[Candidate], reason: str = "nearest") -> ExplorationGoal | None:
    """The candidate with the shortest path (``candidates`` are sorted nearest first)."""
    if not candidates:
        return None
    c = candidates[0]
    return ExplorationGoal(target=c.target, region_id=c.region_id, centroid=c.centroid, reason=reason)


class NearestGoal(GoalStrategy):
    """Closest reachable frontier first (Yamauchi's geometric exploration)."""

    def choose(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        return nearest_goal(candidates)
