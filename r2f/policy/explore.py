"""Explore mode: choose a frontier goal (``SELECT_GOAL``) and follow the path to it (``TRACK_GOAL``).

State (per episode, :meth:`Explore.reset`):

* ``goal``: the exploration goal being followed, or None;
* ``steps_on_goal``, ``stalls_on_goal``: spent on it (``max_steps_per_goal``, ``max_stalls_per_goal``);
* ``no_goal_turns``: turns looked around with no goal left (``no_goal_turns``);
* ``floor_goals_tried``: 2D frontier cells (3,) already driven to by the last-resort fallback.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from r2f.planning.controller import turn_actions_towards
from r2f.policy.types import ExplorationGoal, Mode
from r2f.types import Action, Observation
from r2f.world import WorldModel
from r2f.world.frontier_validity import connected_floor_frontiers

if TYPE_CHECKING:
    from r2f.policy.state_machine import FrontierNavigationPolicy

log = logging.getLogger(__name__)


class Explore:
    """The explore-mode handler of ``machine`` (see the module docstring)."""

    def __init__(self, machine: FrontierNavigationPolicy) -> None:
        self.m = machine
        self.reset()

    def reset(self) -> None:
        self.goal: ExplorationGoal | None = None
        self.steps_on_goal = 0
        self.stalls_on_goal = 0
        self.no_goal_turns = 0
        self.floor_goals_tried: list[NDArray[np.float64]] = []

    def select(self, obs: Observation, world: WorldModel) -> Action:
        """``SELECT_GOAL``: plan to the strategy's goal and take its first step; with none left,
        look around, then the floor-frontier fallback, then STOP."""
        m, cfg = self.m, self.m.config
        cands = m.frontiers.collect(obs, world, m.trace)
        if not cands and cfg.frontier_validity.connected:
            if self._floor_frontier_goal(obs, world, connected=True) is not None:
                return self.track(obs, world)
        if not cands and self.no_goal_turns >= cfg.no_goal_turns // 2:
            cands = m.frontiers.collect(obs, world, m.trace, relaxed=True)
        for _ in range(cfg.max_planning_candidates):
            goal = m.goals.choose(obs, world, cands)
            if goal is None:
                break
            path = m.planner.plan(obs.agent_position, goal.target)
            if path is not None and len(path) > 0:
                self._start(goal, path)
                return self.track(obs, world)
            # Unreachable: drop it and ask again.
            cands = [c for c in cands if c.region_id != goal.region_id]
            if goal.region_id is not None:
                world.invalidate_near(goal.centroid if goal.centroid is not None else goal.target, 0.1)
        if self.no_goal_turns < cfg.no_goal_turns:
            self.no_goal_turns += 1
            return Action.TURN_LEFT
        floor_goal = self._floor_frontier_goal(obs, world)
        if floor_goal is not None:
            return self.track(obs, world)
        m.trace.stop_reason = "no frontier left"
        return Action.STOP

    def _floor_frontier_goal(
        self, obs: Observation, world: WorldModel, connected: bool = False
    ) -> ExplorationGoal | None:
        """Last resort before terminating: the nearest reachable 2D frontier cell of the map
        (never one near a cell already tried: it may be unobservable, e.g. under a table).
        ``connected``: only cells joined to the agent by its own map that border a large unknown
        area (:func:`r2f.world.frontier_validity.connected_floor_frontiers`)."""
        cfg = self.m.config
        if connected:
            points = self._connected_floor_points(obs, world)
        else:
            points = world.floor_frontier_points(cfg.max_floor_frontier_points)
        keep = (
            np.linalg.norm((points - obs.agent_position)[:, [0, 2]], axis=1)
            >= cfg.min_floor_frontier_distance
        )
        for done in self.floor_goals_tried:
            keep &= np.linalg.norm((points - done)[:, [0, 2]], axis=1) > world.invalidation_radius
        points = points[keep]
        if len(points) == 0:
            return None
        planner = self.m.planner
        lengths = planner.path_lengths(obs.agent_position, points)
        for i in np.argsort(lengths)[: cfg.max_planning_candidates]:
            if not np.isfinite(lengths[i]):
                break
            path = planner.plan(obs.agent_position, points[i])
            if path is not None and len(path):
                goal = ExplorationGoal(target=points[i], centroid=points[i], reason="floor-frontier")
                self.floor_goals_tried.append(points[i])
                self._start(goal, path)
                return goal
        return None

    def _connected_floor_points(self, obs: Observation, world: WorldModel) -> NDArray[np.float64]:
        """(K, 3) floor points of the joined 2D frontier cells, evenly subsampled to at most
        ``max_floor_frontier_points``."""
        classes, origin, resolution, floor_y = world.navigability_grid()
        v = self.m.config.frontier_validity
        xz = connected_floor_frontiers(
            classes, origin, resolution, obs.agent_position, v.agent_radius, v.min_unknown_area
        )
        n = self.m.config.max_floor_frontier_points
        if len(xz) > n:
            xz = xz[np.linspace(0, len(xz) - 1, n).astype(np.int64)]
        return np.stack([xz[:, 0], np.full(len(xz), floor_y), xz[:, 1]], axis=1)

    def _start(self, goal: ExplorationGoal, path: NDArray[np.float64]) -> None:
        m = self.m
        self.goal = goal
        m.path = path
        m.controller.set_path(path)
        self.steps_on_goal = 0
        self.stalls_on_goal = 0
        self.no_goal_turns = 0
        m.stall.reset()
        m.trace.goals.append(goal)
        m.mode = Mode.TRACK_GOAL
        log.debug("goal %s (%s) at %s", goal.region_id, goal.reason, goal.target)

    def _abandon(self, world: WorldModel, why: str) -> None:
        if self.goal is not None:
            where = self.goal.centroid if self.goal.centroid is not None else self.goal.target
            world.invalidate_near(where)
            if why == "stalled" and self.m.config.avoid_stalled_goals:
                self.m.frontiers.stalled_goals.append(np.asarray(self.goal.target, dtype=np.float64).copy())
            log.debug("abandon goal %s: %s", self.goal.region_id, why)
            self.m.trace.goal_switches += 1
        self.goal = None
        self.m.mode = Mode.SELECT_GOAL

    def track(self, obs: Observation, world: WorldModel) -> Action:
        """``TRACK_GOAL``: one step along the path to the goal; give it up past its caps."""
        m, cfg = self.m, self.m.config
        assert self.goal is not None
        self.steps_on_goal += 1
        if self.steps_on_goal > cfg.max_steps_per_goal:
            self._abandon(world, "step cap")
            return m.select_goal(obs, world)
        if (
            self.goal.region_id is not None
            and world.regions_changed
            and self.goal.region_id not in set(world.region_ids().tolist())
        ):
            # The frontier was explored on the way: choose again with the new evidence.
            m.trace.goal_switches += 1
            self.goal = None
            m.mode = Mode.SELECT_GOAL
            return m.select_goal(obs, world)
        if m.stall.update(obs.agent_position):
            self.stalls_on_goal += 1
            if self.stalls_on_goal >= cfg.max_stalls_per_goal:
                self._abandon(world, "stalled")
            m.stall.reset()
            m.path = None
            return m.recovery.recover(m.trace)
        if m.path is None or self.steps_on_goal % cfg.replan_every == 0:
            path = m.planner.plan(obs.agent_position, self.goal.target)
            if path is None:
                self._abandon(world, "unreachable")
                return m.select_goal(obs, world)
            m.path = path
            m.controller.set_path(path)
        action = m.controller.act(obs.agent_position, obs.agent_yaw)
        if m.controller.arrived:
            return self._on_arrival(obs, world)
        return action

    def _on_arrival(self, obs: Observation, world: WorldModel) -> Action:
        m = self.m
        goal = self.goal
        assert goal is not None
        world.invalidate_near(goal.centroid if goal.centroid is not None else goal.target)
        world.mark_visited(obs.agent_position)
        m.frontiers.reached_goals.append(np.asarray(goal.target, dtype=np.float64).copy())
        self.goal = None
        m.mode = Mode.SELECT_GOAL
        if m.config.look_at_preferred_bin and goal.preferred_direction is not None:
            turns = turn_actions_towards(obs.agent_yaw, goal.preferred_direction, m.controller_config)
            if turns:
                m.recovery.queue.extend(turns[1:])
                return turns[0]
        return m.select_goal(obs, world)
