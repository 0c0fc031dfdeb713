"""Baselines with R2F's perception, detector and state machine; only goal selection differs.

* ``nearest-frontier``: Yamauchi's geometric exploration, the closest frontier by path length
  (:class:`r2f.policy.goals.NearestGoal`).
* ``value-map``: VLFM-style; the image-level query similarity is painted over the field of
  view into a 2D value map (confidence weighted) and the frontier of highest value wins.
* ``random``: a uniformly random reachable frontier (seeded).
"""

from __future__ import annotations

import numpy as np

from r2f.planning.backends import PlannerBackend
from r2f.planning.config import ControllerConfig
from r2f.policy.config import PolicyConfig
from r2f.policy.goals import GoalStrategy, NearestGoal, nearest_goal
from r2f.policy.state_machine import FrontierNavigationPolicy
from r2f.policy.types import Candidate, ExplorationGoal
from r2f.types import Observation
from r2f.world import WorldModel


class ValueMapGoal(GoalStrategy):
    """The frontier with the highest value in a VLFM-style 2D value map."""

    def choose(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        if not candidates:
            return None
        if world.value_map is None:
            raise RuntimeError("value-map policy needs a world model built with use_value_map=True")
        values = world.value_map.value_at(np.stack([c.centroid for c in candidates]))
        if not np.any(values > 0):
            return nearest_goal(candidates)
        # Stable argmax: ties go to the nearer frontier (candidates are sorted nearest first).
        i = int(np.argmax(values))
        c = candidates[i]
        return ExplorationGoal(c.target, c.region_id, c.centroid, score=float(values[i]), reason="value")


class RandomGoal(GoalStrategy):
    """A uniformly random reachable frontier; the generator runs on across episodes."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def choose(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        if not candidates:
            return None
        c = candidates[int(self.rng.integers(len(candidates)))]
        return ExplorationGoal(c.target, c.region_id, c.centroid, reason="random")


def nearest_frontier_policy(
    planner: PlannerBackend,
    config: PolicyConfig | None = None,
    controller_config: ControllerConfig | None = None,
) -> FrontierNavigationPolicy:
    """The state machine with :class:`NearestGoal`."""
    return FrontierNavigationPolicy(
        planner, NearestGoal(), config, controller_config, name="nearest-frontier"
    )


def value_map_policy(
    planner: PlannerBackend,
    config: PolicyConfig | None = None,
    controller_config: ControllerConfig | None = None,
) -> FrontierNavigationPolicy:
    """The state machine with :class:`ValueMapGoal` (the world model must keep a value map)."""
    return FrontierNavigationPolicy(planner, ValueMapGoal(), config, controller_config, name="value-map")


def random_policy(
    planner: PlannerBackend,
    config: PolicyConfig | None = None,
    controller_config: ControllerConfig | None = None,
    seed: int = 0,
) -> FrontierNavigationPolicy:
    """The state machine with :class:`RandomGoal`."""
    return FrontierNavigationPolicy(planner, RandomGoal(seed), config, controller_config, name="random")
