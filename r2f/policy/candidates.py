"""The frontier candidates goal selection chooses from, and the spots not to go back to.

State (per episode, :meth:`FrontierCandidates.reset`):

* ``reached_goals``: targets (3,) of exploration goals reached (``revisit_radius``);
* ``stalled_goals``: targets (3,) of goals given up for stalls (``avoid_stalled_goals``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from r2f.planning.backends import PlannerBackend
from r2f.policy.config import PolicyConfig
from r2f.policy.types import Candidate, PolicyTrace
from r2f.types import Observation
from r2f.world import WorldModel
from r2f.world.frontier_validity import connected_to_agent, segments_blocked


class FrontierCandidates:
    """Valid frontier regions with their navigable projections (see the module docstring)."""

    def __init__(self, planner: PlannerBackend, config: PolicyConfig) -> None:
        self.planner = planner
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.reached_goals: list[NDArray[np.float64]] = []
        self.stalled_goals: list[NDArray[np.float64]] = []

    def collect(
        self, obs: Observation, world: WorldModel, trace: PolicyTrace, relaxed: bool = False
    ) -> list[Candidate]:
        """Valid frontier regions with their navigable projections, nearest first by path length;
        frontiers skipped by the validity rules are counted in ``trace``.

        ``relaxed`` drops the ``goal_snap_max`` filter (the last resort before terminating:
        a frontier seen through a window or across furniture may still lead somewhere).
        """
        ids, cents = world.region_ids(), world.region_centroids()
        out: list[Candidate] = []
        for rid, c in zip(ids.tolist(), cents, strict=True):
            target = self.planner.project(c)
            if target is None:
                continue
            if not relaxed and np.linalg.norm((target - c)[[0, 2]]) > self.config.goal_snap_max:
                continue
            if np.linalg.norm((target - obs.agent_position)[[0, 2]]) < self.config.min_goal_distance:
                continue
            if not relaxed and (self.reached_before(target) or self.stalled_before(target)):
                continue
            out.append(Candidate(int(rid), c, target))
        if out and not relaxed and self.config.frontier_validity.enabled:
            out = self._reachable(world, out, trace)
        if out and not relaxed and self.config.frontier_validity.connected:
            out = self._connected(obs, world, out, trace)
        if out:
            lengths = self.planner.path_lengths(obs.agent_position, np.stack([c.target for c in out]))
            for cand, length in zip(out, lengths, strict=True):
                cand.path_length = float(length)
            out = [c for c in out if math.isfinite(c.path_length)]
            out.sort(key=lambda c: c.path_length)
        return out

    def _reachable(self, world: WorldModel, cands: list[Candidate], trace: PolicyTrace) -> list[Candidate]:
        """The candidates whose floor segment from projection to centroid crosses no mapped
        obstacle (:mod:`r2f.world.frontier_validity`: not seen through a window or over furniture)."""
        classes, origin, resolution, _ = world.navigability_grid()
        blocked = segments_blocked(
            classes,
            origin,
            resolution,
            np.stack([c.target for c in cands]),
            np.stack([c.centroid for c in cands]),
            self.config.frontier_validity.sample_step,
        )
        trace.blocked_frontiers += int(blocked.sum())
        return [c for c, b in zip(cands, blocked.tolist(), strict=True) if not b]

    def _connected(
        self, obs: Observation, world: WorldModel, cands: list[Candidate], trace: PolicyTrace
    ) -> list[Candidate]:
        """The candidates whose free side is joined to the agent's free floor in the own map
        (:func:`r2f.world.frontier_validity.connected_to_agent`)."""
        classes, origin, resolution, _ = world.navigability_grid()
        points, owners = world.region_voxels()
        connected = connected_to_agent(
            classes,
            origin,
            resolution,
            obs.agent_position,
            points,
            owners,
            len(world.region_ids()),
            self.config.frontier_validity.agent_radius,
        )
        index = {int(rid): i for i, rid in enumerate(world.region_ids().tolist())}
        keep = [c for c in cands if connected[index[c.region_id]]]
        trace.disconnected_frontiers += len(cands) - len(keep)
        return keep

    def reached_before(self, target: NDArray[np.float64]) -> bool:
        """Whether ``target`` (3,) is within ``revisit_radius`` of an exploration goal already reached."""
        return self._within_revisit_radius(target, self.reached_goals)

    def stalled_before(self, target: NDArray[np.float64]) -> bool:
        """Whether ``target`` (3,) is within ``revisit_radius`` of a goal given up for stalls
        (:attr:`PolicyConfig.avoid_stalled_goals`)."""
        return self._within_revisit_radius(target, self.stalled_goals)

    def _within_revisit_radius(self, target: NDArray[np.float64], points: list[NDArray[np.float64]]) -> bool:
        r = self.config.revisit_radius
        if r <= 0.0 or not points:
            return False
        d = np.linalg.norm((np.asarray(points) - target)[:, [0, 2]], axis=1)
        return bool(np.any(d < r))
