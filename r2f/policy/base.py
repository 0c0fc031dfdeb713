"""The ``Policy`` seam and the frontier-navigation state machine shared by all policies.

R2F and the baselines differ only in how they *choose* the next exploration
goal (:meth:`FrontierNavigationPolicy.choose_goal`); goal tracking, the dense
goal detector's approach-and-stop, stall recovery and termination are the same
state machine, so comparisons isolate the goal-selection rule.

Modes (:class:`Mode`) and their handlers:

* ``SELECT_GOAL``   pick a goal, plan a path -> ``TRACK_GOAL`` (none left -> look around, then STOP)
* ``TRACK_GOAL``    follow waypoints; arrival -> invalidate region, look along its best bin -> ``SELECT_GOAL``
* ``APPROACH``      the detector fired: drive to the reprojected target, STOP when close
* ``VERIFY``        (R2F-VLN) rotational sweep checking landmarks before the approach

A queue of scripted actions (initial spin, recovery, look-at turns, sweeps)
takes precedence over the handlers.
"""

from __future__ import annotations

import abc
import enum
import logging
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from r2f.geometry import planar_path_length
from r2f.language.query import TargetQuery
from r2f.planning.backends import PlannerBackend
from r2f.planning.config import ControllerConfig
from r2f.planning.controller import (
    BlockedHeadings,
    StallDetector,
    WaypointController,
    heading_error,
    turn_actions_towards,
    yaw_facing,
)
from r2f.planning.lattice import escape_actions
from r2f.policy.config import PolicyConfig
from r2f.policy.final_leg import FinalLeg, bend_turns, grown_centre_leg, nudge_leg, worst_case_leg
from r2f.types import Action, Observation
from r2f.world import WorldModel
from r2f.world.detector import Detection
from r2f.world.footprint_prior import FootprintPriors, default_footprint_priors
from r2f.world.frontier_validity import connected_floor_frontiers, connected_to_agent, segments_blocked
from r2f.world.target import TargetEstimate

log = logging.getLogger(__name__)


class Mode(enum.Enum):
    """State-machine modes (see module docstring)."""

    SELECT_GOAL = "select_goal"
    TRACK_GOAL = "track_goal"
    APPROACH = "approach"
    VERIFY = "verify"
    DONE = "done"


@dataclass
class ExplorationGoal:
    """A navigation goal chosen by a policy.

    Attributes:
        target: (3,) navigable floor point the agent drives to.
        region_id: frontier region the goal came from, or None.
        centroid: (3,) the region centroid (before projection).
        preferred_direction: (3,) unit direction of the region's best bin, if any.
        score: semantic score of the region, if any.
        reason: which rule chose it ("semantic", "nearest", "value", "random").
    """

    target: NDArray[np.float64]
    region_id: int | None = None
    centroid: NDArray[np.float64] | None = None
    preferred_direction: NDArray[np.float64] | None = None
    score: float | None = None
    reason: str = ""


@dataclass
class Candidate:
    """A frontier region as seen by goal selection: id, centroid (3,), projected target (3,)."""

    region_id: int
    centroid: NDArray[np.float64]
    target: NDArray[np.float64]
    path_length: float = math.inf
    steps: float = math.inf
    """Estimated actions to reach ``target`` (``PolicyConfig.turn_cost``), else inf."""


def point_along(
    start: NDArray[np.float64], path: NDArray[np.float64], distance: float
) -> NDArray[np.float64]:
    """The point (3,) ``distance`` (m, planar) along the polyline ``start`` -> ``path`` (N, 3)
    (its last point when the polyline is shorter)."""
    pts = np.vstack([np.asarray(start, dtype=np.float64).reshape(1, 3), np.asarray(path, dtype=np.float64)])
    seg = np.linalg.norm(np.diff(pts[:, [0, 2]], axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if distance >= cum[-1]:
        return pts[-1].copy()
    k = int(np.searchsorted(cum, distance, side="right")) - 1
    t = (distance - cum[k]) / seg[k] if seg[k] > 0 else 0.0
    return np.asarray(pts[k] + t * (pts[k + 1] - pts[k]))


@dataclass
class PolicyTrace:
    """What the policy did, for replays and tests."""

    modes: list[str] = field(default_factory=list)
    goals: list[ExplorationGoal] = field(default_factory=list)
    target_point: NDArray[np.float64] | None = None
    stop_reason: str = ""
    blocked_frontiers: int = 0
    """Candidate frontiers skipped because an obstacle lies between them and the floor."""
    disconnected_frontiers: int = 0
    """Candidate frontiers passed over because their free side is not joined to the agent's free
    floor in the own map (``frontier_validity.connected``), summed over selections."""
    goal_switches: int = 0
    """Exploration goals left before arrival: given up (step cap, stalls, unreachable) or dropped
    because their frontier vanished on the way (then the next goal is chosen afresh)."""
    stall_recoveries: int = 0
    """Stalls answered with the controller's recovery sequence
    (:attr:`r2f.planning.config.ControllerConfig.recovery_actions`), each costing its length in
    steps."""
    stall_escapes: int = 0
    """Stalls answered with a searched way back onto the path
    (:class:`r2f.planning.config.StallEscapeConfig`)."""


class FrontierNavigationPolicy(abc.ABC):
    """Shared state machine; subclasses implement :meth:`choose_goal`."""

    name = "frontier"

    def __init__(
        self,
        planner: PlannerBackend,
        config: PolicyConfig | None = None,
        controller_config: ControllerConfig | None = None,
    ) -> None:
        self.config = config or PolicyConfig()
        self.controller_config = controller_config or ControllerConfig()
        self.planner = planner
        self.controller = WaypointController(self.controller_config)
        self.stall = StallDetector(self.controller_config)
        self.blocked_headings = BlockedHeadings(
            self.controller_config.turn_angle_deg, self.config.bump_motion
        )
        self.footprint_priors = self._load_footprint_priors()
        self.reset()

    def _load_footprint_priors(self) -> FootprintPriors | None:
        """The category footprint table when :attr:`TargetConfig.category_footprint_prior` is on."""
        cfg = self.config.target
        if not cfg.category_footprint_prior:
            return None
        if cfg.footprint_priors is None:
            return default_footprint_priors()
        return FootprintPriors.load(cfg.footprint_priors)

    # -- episode ----------------------------------------------------------
    def reset(self, query: TargetQuery | None = None) -> None:
        """Forget everything about the last episode; ``query`` is what to find (built by
        :func:`r2f.language.query.understand_query`; None before the first episode)."""
        self.query = query
        self.mode = Mode.SELECT_GOAL
        self.queue: deque[Action] = deque()
        self.goal: ExplorationGoal | None = None
        self.path: NDArray[np.float64] | None = None
        self.steps_on_goal = 0
        self.stalls_on_goal = 0
        self.no_goal_turns = 0
        self.target = TargetEstimate(self.config.target)
        if self.footprint_priors is not None and query is not None:
            self.target.footprint_prior = self.footprint_priors.first_of(query.forms)
        self.approach_steps = 0
        self._cap_from = 0
        self._path_lengths: tuple[float, float] | None = None
        self.precise_approach = False
        self._approach_point: NDArray[np.float64] | None = None
        self._final_leg: FinalLeg | None = None
        self._final_leg_tried = False
        self.rejected: list[NDArray[np.float64]] = []
        self.floor_goals_tried: list[NDArray[np.float64]] = []
        self.reached_goals: list[NDArray[np.float64]] = []
        self.stalled_goals: list[NDArray[np.float64]] = []
        self._last_action: Action | None = None
        self._last_position: NDArray[np.float64] | None = None
        self._planned_sequence = False
        self.trace = PolicyTrace()
        self.stall.reset()
        self.blocked_headings.reset()
        if self.config.initial_spin:
            n = round(360.0 / self.controller_config.turn_angle_deg)
            self.queue.extend([Action.TURN_LEFT] * n)

    def act(self, obs: Observation, world: WorldModel) -> Action:
        """Next action given the current frame and the updated world model."""
        if self.mode is Mode.DONE:
            return Action.STOP
        self._check_detection(obs, world)
        if self.queue and self.mode is not Mode.VERIFY:
            if self.config.caps_count_scripted_actions:
                if self.mode is Mode.APPROACH:
                    self.approach_steps += 1
                elif self.mode is Mode.TRACK_GOAL:
                    self.steps_on_goal += 1
            return self._emit(self.queue.popleft())
        handler = {
            Mode.SELECT_GOAL: self._select_goal,
            Mode.TRACK_GOAL: self._track_goal,
            Mode.APPROACH: self._approach,
            Mode.VERIFY: self._verify,
        }[self.mode]
        return self._emit(self._avoid_repeated_bump(obs, handler(obs, world)))

    def _avoid_repeated_bump(self, obs: Observation, action: Action) -> Action:
        """A MOVE_FORWARD that did not move the agent hit something (the discrete heading can be
        a few degrees off a narrow path): turn once toward the steering point before pushing again.
        With :attr:`PolicyConfig.bump_sweep`, while following a path at a spot where a forward step
        bumped, head for the free heading nearest the steering point instead (:class:`BlockedHeadings`)."""
        moved = (
            math.inf
            if self._last_position is None
            else float(np.linalg.norm((obs.agent_position - self._last_position)[[0, 2]]))
        )
        bumped = self._last_action is Action.MOVE_FORWARD and moved < self.config.bump_motion
        self._last_position = np.asarray(obs.agent_position, dtype=np.float64).copy()
        if self.config.bump_sweep:
            self.blocked_headings.update(obs.agent_position, obs.agent_yaw, bumped)
        # A searched action sequence (the stall escape) is followed as planned: re-steering its
        # first action would shift every later one.
        planned, self._planned_sequence = self._planned_sequence, False
        sweep = (
            not planned
            and self.config.bump_sweep
            and self.blocked_headings.any
            and self.mode in (Mode.TRACK_GOAL, Mode.APPROACH)
            and action in (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT)
        )
        if (
            not planned
            and self.controller.target is not None
            and (sweep or (action is Action.MOVE_FORWARD and bumped))
        ):
            carrot = self.controller.carrot(obs.agent_position[[0, 2]])
            direction = np.array([carrot[0], 0.0, carrot[1]]) - obs.agent_position
            if sweep:
                action = self.blocked_headings.next_action(obs.agent_yaw, yaw_facing(direction)) or action
            else:
                action = (
                    Action.TURN_LEFT if heading_error(obs.agent_yaw, direction) >= 0.0 else Action.TURN_RIGHT
                )
        self._last_action = action
        return action

    def _emit(self, action: Action) -> Action:
        self.trace.modes.append(self.mode.value)
        if action is Action.STOP:
            self.mode = Mode.DONE
        return action

    # -- goal selection ---------------------------------------------------
    @abc.abstractmethod
    def choose_goal(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        """Pick the next exploration goal among reachable frontier ``candidates`` (may be empty)."""

    def candidates(self, obs: Observation, world: WorldModel, relaxed: bool = False) -> list[Candidate]:
        """Valid frontier regions with their navigable projections, nearest first by path length.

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
            if not relaxed and (self._reached_before(target) or self._stalled_before(target)):
                continue
            out.append(Candidate(int(rid), c, target))
        if out and not relaxed and self.config.frontier_validity.enabled:
            out = self._reachable_frontiers(world, out)
        if out and not relaxed and self.config.frontier_validity.connected:
            out = self._connected_frontiers(obs, world, out)
        if out:
            lengths = self.planner.path_lengths(obs.agent_position, np.stack([c.target for c in out]))
            for cand, length in zip(out, lengths, strict=True):
                cand.path_length = float(length)
            out = [c for c in out if math.isfinite(c.path_length)]
            out.sort(key=lambda c: c.path_length)
        if len(out) > 1 and self.config.turn_cost:
            out = self._quickest_first(obs, out)
        return out

    def _quickest_first(self, obs: Observation, cands: list[Candidate]) -> list[Candidate]:
        """``cands`` (nearest first) re-ordered by estimated steps (``PolicyConfig.turn_cost``)."""
        step = self.controller_config.forward_step
        turn = math.radians(self.controller_config.turn_angle_deg)
        max_turns = math.pi / turn
        window = cands[0].path_length + max_turns * step
        for i, cand in enumerate(cands):
            turns = max_turns  # unplanned: as if behind the agent (they cannot win anyway)
            if i < self.config.max_planning_candidates and cand.path_length <= window:
                path = self.planner.plan(obs.agent_position, cand.target)
                if path is not None and len(path) > 0:
                    ahead = point_along(obs.agent_position, path, self.config.turn_cost_lookahead)
                    direction = ahead - obs.agent_position
                    if np.linalg.norm(direction[[0, 2]]) > 1e-6:
                        turns = abs(heading_error(obs.agent_yaw, direction)) / turn
                    else:
                        turns = 0.0
            cand.steps = cand.path_length / step + turns
        return sorted(cands, key=lambda c: c.steps)

    def _reachable_frontiers(self, world: WorldModel, cands: list[Candidate]) -> list[Candidate]:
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
        self.trace.blocked_frontiers += int(blocked.sum())
        return [c for c, b in zip(cands, blocked.tolist(), strict=True) if not b]

    def _connected_frontiers(
        self, obs: Observation, world: WorldModel, cands: list[Candidate]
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
        self.trace.disconnected_frontiers += len(cands) - len(keep)
        return keep

    def _reached_before(self, target: NDArray[np.float64]) -> bool:
        """Whether ``target`` (3,) is within ``revisit_radius`` of an exploration goal already reached."""
        return self._within_revisit_radius(target, self.reached_goals)

    def _stalled_before(self, target: NDArray[np.float64]) -> bool:
        """Whether ``target`` (3,) is within ``revisit_radius`` of a goal given up for stalls
        (:attr:`PolicyConfig.avoid_stalled_goals`)."""
        return self._within_revisit_radius(target, self.stalled_goals)

    def _within_revisit_radius(self, target: NDArray[np.float64], points: list[NDArray[np.float64]]) -> bool:
        r = self.config.revisit_radius
        if r <= 0.0 or not points:
            return False
        d = np.linalg.norm((np.asarray(points) - target)[:, [0, 2]], axis=1)
        return bool(np.any(d < r))

    def _select_goal(self, obs: Observation, world: WorldModel) -> Action:
        cands = self.candidates(obs, world)
        if not cands and self.config.frontier_validity.connected:
            if self._floor_frontier_goal(obs, world, connected=True) is not None:
                return self._track_goal(obs, world)
        if not cands and self.no_goal_turns >= self.config.no_goal_turns // 2:
            cands = self.candidates(obs, world, relaxed=True)
        for _ in range(self.config.max_planning_candidates):
            goal = self.choose_goal(obs, world, cands)
            if goal is None:
                break
            path = self.planner.plan(obs.agent_position, goal.target)
            if path is not None and len(path) > 0:
                self._start_goal(goal, path)
                return self._track_goal(obs, world)
            # Unreachable: drop it and ask again.
            cands = [c for c in cands if c.region_id != goal.region_id]
            if goal.region_id is not None:
                world.invalidate_near(goal.centroid if goal.centroid is not None else goal.target, 0.1)
        if self.no_goal_turns < self.config.no_goal_turns:
            self.no_goal_turns += 1
            return Action.TURN_LEFT
        floor_goal = self._floor_frontier_goal(obs, world)
        if floor_goal is not None:
            return self._track_goal(obs, world)
        self.trace.stop_reason = "no frontier left"
        return Action.STOP

    def _floor_frontier_goal(
        self, obs: Observation, world: WorldModel, connected: bool = False
    ) -> ExplorationGoal | None:
        """Last resort before terminating: the nearest reachable 2D frontier cell of the map
        (never one near a cell already tried: it may be unobservable, e.g. under a table).
        ``connected``: only cells joined to the agent by its own map that border a large unknown
        area (:func:`r2f.world.frontier_validity.connected_floor_frontiers`)."""
        if connected:
            points = self._connected_floor_points(obs, world)
        else:
            points = world.floor_frontier_points(self.config.max_floor_frontier_points)
        keep = (
            np.linalg.norm((points - obs.agent_position)[:, [0, 2]], axis=1)
            >= self.config.min_floor_frontier_distance
        )
        for done in self.floor_goals_tried:
            keep &= np.linalg.norm((points - done)[:, [0, 2]], axis=1) > world.invalidation_radius
        points = points[keep]
        if len(points) == 0:
            return None
        lengths = self.planner.path_lengths(obs.agent_position, points)
        for i in np.argsort(lengths)[: self.config.max_planning_candidates]:
            if not np.isfinite(lengths[i]):
                break
            path = self.planner.plan(obs.agent_position, points[i])
            if path is not None and len(path):
                goal = ExplorationGoal(target=points[i], centroid=points[i], reason="floor-frontier")
                self.floor_goals_tried.append(points[i])
                self._start_goal(goal, path)
                return goal
        return None

    def _connected_floor_points(self, obs: Observation, world: WorldModel) -> NDArray[np.float64]:
        """(K, 3) floor points of the joined 2D frontier cells, evenly subsampled to at most
        ``max_floor_frontier_points``."""
        classes, origin, resolution, floor_y = world.navigability_grid()
        v = self.config.frontier_validity
        xz = connected_floor_frontiers(
            classes, origin, resolution, obs.agent_position, v.agent_radius, v.min_unknown_area
        )
        n = self.config.max_floor_frontier_points
        if len(xz) > n:
            xz = xz[np.linspace(0, len(xz) - 1, n).astype(np.int64)]
        return np.stack([xz[:, 0], np.full(len(xz), floor_y), xz[:, 1]], axis=1)

    def _start_goal(self, goal: ExplorationGoal, path: NDArray[np.float64]) -> None:
        self.goal = goal
        self.path = path
        self.controller.set_path(path)
        self.steps_on_goal = 0
        self.stalls_on_goal = 0
        self.no_goal_turns = 0
        self.stall.reset()
        self.trace.goals.append(goal)
        self.mode = Mode.TRACK_GOAL
        log.debug("goal %s (%s) at %s", goal.region_id, goal.reason, goal.target)

    def _abandon_goal(self, world: WorldModel, why: str) -> None:
        if self.goal is not None:
            where = self.goal.centroid if self.goal.centroid is not None else self.goal.target
            world.invalidate_near(where)
            if why == "stalled" and self.config.avoid_stalled_goals:
                self.stalled_goals.append(np.asarray(self.goal.target, dtype=np.float64).copy())
            log.debug("abandon goal %s: %s", self.goal.region_id, why)
            self.trace.goal_switches += 1
        self.goal = None
        self.mode = Mode.SELECT_GOAL

    # -- goal tracking ----------------------------------------------------
    def _track_goal(self, obs: Observation, world: WorldModel) -> Action:
        assert self.goal is not None
        self.steps_on_goal += 1
        if self.steps_on_goal > self.config.max_steps_per_goal:
            self._abandon_goal(world, "step cap")
            return self._select_goal(obs, world)
        if (
            self.goal.region_id is not None
            and world.regions_changed
            and self.goal.region_id not in set(world.region_ids().tolist())
        ):
            # The frontier was explored on the way: choose again with the new evidence.
            self.trace.goal_switches += 1
            self.goal = None
            self.mode = Mode.SELECT_GOAL
            return self._select_goal(obs, world)
        if self.stall.update(obs.agent_position):
            self.stalls_on_goal += 1
            path = self.path
            if self.stalls_on_goal >= self.config.max_stalls_per_goal:
                self._abandon_goal(world, "stalled")
                path = None
            self.stall.reset()
            self.path = None
            return self._recover(obs, path)
        if self.path is None or self.steps_on_goal % self.config.replan_every == 0:
            path = self.planner.plan(obs.agent_position, self.goal.target)
            if path is None:
                self._abandon_goal(world, "unreachable")
                return self._select_goal(obs, world)
            self.path = path
            self.controller.set_path(path)
        action = self.controller.act(obs.agent_position, obs.agent_yaw)
        if self.controller.arrived:
            return self._on_arrival(obs, world)
        return action

    def _recover(self, obs: Observation, path: NDArray[np.float64] | None) -> Action:
        """After a stall on the way along ``path`` (N, 3) (None: the goal was given up): queue the
        searched way back onto it (:class:`r2f.planning.config.StallEscapeConfig`) when enabled
        and found, else the controller's recovery sequence; its first action."""
        cc = self.controller_config
        if cc.stall_escape.enabled and path is not None and len(path):
            floor_y = float(obs.agent_position[1])

            def navigable(xz: NDArray[np.float64]) -> NDArray[np.bool_]:
                return self.planner.navigable(
                    np.stack([xz[:, 0], np.full(len(xz), floor_y), xz[:, 1]], axis=1)
                )

            actions = escape_actions(
                obs.agent_position[[0, 2]], obs.agent_yaw, np.asarray(path)[:, [0, 2]], navigable,
                cc.forward_step, cc.turn_angle_deg, cc.stall_escape,
            )  # fmt: skip
            if actions:
                self.trace.stall_escapes += 1
                self.queue.extend(actions)
                self._planned_sequence = True
                return self.queue.popleft()
        # Unlike the escape, the recovery's first action is left to the bump rules: emitting it
        # as written measured worse (ControllerConfig.recovery_actions).
        self.trace.stall_recoveries += 1
        self.queue.extend(cc.recovery_actions)
        return self.queue.popleft()

    def _on_arrival(self, obs: Observation, world: WorldModel) -> Action:
        goal = self.goal
        assert goal is not None
        world.invalidate_near(goal.centroid if goal.centroid is not None else goal.target)
        world.mark_visited(obs.agent_position)
        self.reached_goals.append(np.asarray(goal.target, dtype=np.float64).copy())
        self.goal = None
        self.mode = Mode.SELECT_GOAL
        if self.config.look_at_preferred_bin and goal.preferred_direction is not None:
            turns = turn_actions_towards(obs.agent_yaw, goal.preferred_direction, self.controller_config)
            if turns:
                self.queue.extend(turns[1:])
                return turns[0]
        return self._select_goal(obs, world)

    # -- detection and approach ------------------------------------------
    def _is_rejected(self, point: NDArray[np.float64]) -> bool:
        r = self.config.rejected_radius
        return any(np.linalg.norm((point - q)[[0, 2]]) <= r for q in self.rejected)

    def _check_detection(self, obs: Observation, world: WorldModel) -> None:
        det = world.detection
        if det is None or self.mode in (Mode.DONE, Mode.VERIFY):
            return
        point = det.estimated_point()
        if self.config.target.map_footprint:
            # The target estimate grows the object's footprint from the own map.
            self.target.occupied_at = world.occupied_at
            self.target.floor_y = world.floor_y
        if self.mode is Mode.APPROACH:
            if det.hit:
                self._refine_target(det)
            return
        if not det.fired or self._is_rejected(point):
            return
        self.on_candidate(obs, world, point, det.depth_valid)
        if self.mode is Mode.APPROACH:
            self._refine_target(det)

    def _refine_target(self, det: Detection) -> None:
        """Update the approach target from a frame where the target is seen (not near a rejected one)."""
        if self.target.point is None or self._is_rejected(det.estimated_point()):
            return
        was_measured = self.target.measured
        self.target.refine(det)
        if self.config.approach_cap_from_measurement and self.target.measured and not was_measured:
            # Depth has reached the target: the approach proper begins here.
            self._cap_from = self.approach_steps
            self._path_lengths = None

    @property
    def target_point(self) -> NDArray[np.float64] | None:
        """(3,) the current approach target, or None (:class:`r2f.world.target.TargetEstimate`)."""
        return self.target.point

    @property
    def target_measured(self) -> bool:
        """Whether the approach target comes from measured depth."""
        return self.target.measured

    def on_candidate(
        self, obs: Observation, world: WorldModel, point: NDArray[np.float64], measured: bool
    ) -> None:
        """The detector fired at ``point`` (3,): approach it (R2F-VLN verifies first).

        ``measured`` says whether the point comes from depth or is a beyond-range estimate.
        """
        self.begin_approach(point, measured)

    def begin_approach(self, point: NDArray[np.float64], measured: bool = True) -> None:
        """Drive to ``point`` (3,) and STOP there; an unmeasured point must be confirmed by depth first."""
        self.queue.clear()
        self.target.begin(point, measured)
        self.trace.target_point = point
        self.approach_steps = 0
        self._cap_from = 0
        self._path_lengths = None
        self.precise_approach = False
        self._approach_point = None
        self._final_leg = None
        self._final_leg_tried = False
        self.path = None
        self.stall.reset()
        self.mode = Mode.APPROACH

    def at_target(self, obs: Observation, world: WorldModel, reason: str) -> Action:
        """The approach ended at the target: STOP (R2F-VLN verifies its landmarks first)."""
        self.trace.stop_reason = reason
        return Action.STOP

    def reject_candidate(self, point: NDArray[np.float64]) -> None:
        """Remember ``point`` (3,) as a wrong target and go back to exploring."""
        self.rejected.append(np.asarray(point, dtype=np.float64))
        self.target.clear()
        self.mode = Mode.SELECT_GOAL

    def _approach_goal(self, obs: Observation) -> NDArray[np.float64] | None:
        """Where the approach drives: the estimated centre of the object's hidden footprint
        (:attr:`TargetEstimate.hidden_centre`) when the body can get near it by a detour no longer
        than walking there and back from the visible centre, else the visible centre. The detour
        bound keeps a wall-mounted screen (whose "hidden centre" lies behind the wall, in the next
        room) approached from the front. None: the visible centre, followed as it is refined."""
        visible = self.target_point
        assert visible is not None
        hidden = self.target.hidden_centre
        if hidden is None or not self.target_measured or not self.config.approach_hidden_centre:
            return None
        push = float(np.linalg.norm((hidden - visible)[[0, 2]]))
        if push < self.config.hidden_centre_min_shift:
            return None  # follow the visible centre live: the hidden part changes nothing
        lengths = self.planner.path_lengths(obs.agent_position, np.stack([visible, hidden]))
        if np.isfinite(lengths[1]) and lengths[1] <= lengths[0] + 2.0 * push:
            return hidden
        return None

    def _approach_steps_spent(self) -> int | float:
        """Approach steps that count against ``max_approach_steps``: since the detection (or the
        first depth measurement, ``approach_cap_from_measurement``), less, with
        ``approach_cap_counts_progress``, the forward steps' worth of path already gained."""
        spent: int | float = self.approach_steps - self._cap_from
        if self.config.approach_cap_counts_progress and self._path_lengths is not None:
            first, latest = self._path_lengths
            spent -= max(0.0, first - latest) / self.controller_config.forward_step
        return spent

    def _stop_at_target(self, obs: Observation, world: WorldModel, reason: str) -> Action:
        """The approach is about to STOP at a measured target: first the last leg toward the own
        map's centre of the object when one helps (:class:`r2f.policy.config.FinalLegConfig`,
        at most once per approach), else :meth:`at_target`."""
        if self.config.final_leg.enabled and not self._final_leg_tried and self._final_leg_allowed():
            self._final_leg_tried = True
            leg = self._final_leg_path(obs, world)
            if leg is not None:
                path, radius = leg
                step = self.controller_config.forward_step
                budget = math.ceil(planar_path_length(path) / step) + self.config.final_leg.extra_steps
                turns: list[Action] = []
                if self.config.final_leg.rule == "worst-case" and len(path) > 1:
                    # A leg round a bed's corner starts by turning away from the bed and turns at
                    # each bend: the initial turn is queued (turning in place is not a stall) and
                    # the bends are budgeted.
                    cc = self.controller_config
                    turns = turn_actions_towards(obs.agent_yaw, path[1] - obs.agent_position, cc)
                    budget += bend_turns(path, cc.turn_angle_deg)
                self._final_leg = FinalLeg(reason=reason, budget=budget)
                self.path = path
                self.controller.set_path(path, radius)
                self.stall.reset()
                log.debug("final leg of %d steps: %s", budget, reason)
                if turns:
                    self.queue.extend(turns[1:])
                    return turns[0]
                return self._follow_final_leg(obs, world)
        return self.at_target(obs, world, reason)

    def _final_leg_allowed(self) -> bool:
        """Whether the current approach ends at the target object (R2F-VLN: not an inspection)."""
        return True

    def _final_leg_path(
        self, obs: Observation, world: WorldModel
    ) -> tuple[NDArray[np.float64], float | None] | None:
        """The last leg by :attr:`FinalLegConfig.rule`: its path (N, 3) and the controller's
        arrival radius on it; None when none helps."""
        cfg = self.config.final_leg
        if self.target_point is None:
            return None
        if cfg.rule == "worst-case":
            path = worst_case_leg(
                self.planner, self.target, world, obs.agent_position, cfg, self.config.accept_distance,
                self.config.max_planning_candidates,
            )  # fmt: skip
            if path is None and cfg.nudge > 0:
                nudge = nudge_leg(self.planner, self.target, world, obs.agent_position, cfg)
                # One step: walk on while a forward step still gets nearer the stand.
                return None if nudge is None else (nudge, 0.0)
        else:
            path = grown_centre_leg(
                self.planner, self.target, world, obs.agent_position, cfg, self.config.accept_distance
            )
        return None if path is None else (path, self.config.precise_goal_radius)

    def _follow_final_leg(self, obs: Observation, world: WorldModel) -> Action:
        """One step of the last leg; STOP (:meth:`at_target`) at its end, on a stall or past its budget."""
        leg = self._final_leg
        assert leg is not None
        leg.steps += 1
        if leg.steps > leg.budget or self.stall.update(obs.agent_position):
            return self.at_target(obs, world, leg.reason + ", last leg cut short")
        action = self.controller.act(obs.agent_position, obs.agent_yaw)
        if self.controller.arrived:
            return self.at_target(obs, world, leg.reason + ", after the last leg")
        return action

    def _approach_goal_radius(self) -> float | None:
        """The controller's arrival radius for the approach path: ``precise_goal_radius`` on the
        margin-free last bit (None there, and on the margin-keeping path: the controller's own)."""
        return self.config.precise_goal_radius if self.precise_approach else None

    def _close_enough_to_stop(self, dist: float) -> bool:
        """Whether an approach that cannot get nearer (stalled, unplannable, path ended, capped)
        STOPs here: the target is measured and ``dist`` (m) is within ``accept_distance``."""
        return dist <= self.config.accept_distance and self.target_measured

    def _approach(self, obs: Observation, world: WorldModel) -> Action:
        assert self.target_point is not None
        self.approach_steps += 1
        if self._final_leg is not None:
            return self._follow_final_leg(obs, world)
        replan = self.path is None or self.approach_steps % self.config.replan_every == 0
        if replan:
            self._approach_point = self._approach_goal(obs)
        goal = self._approach_point if self._approach_point is not None else self.target_point
        goal_dist = float(np.linalg.norm((goal - obs.agent_position)[[0, 2]]))
        # Acceptance counts from the nearer of the two estimates of where the object is.
        dist = min(goal_dist, float(np.linalg.norm((self.target_point - obs.agent_position)[[0, 2]])))
        if goal_dist <= self.config.stop_distance:
            if self.target_measured:
                return self._stop_at_target(obs, world, "target reached")
            # A beyond-range estimate reached without the target showing up in depth: wrong guess.
            self.reject_candidate(self.target_point)
            return self._select_goal(obs, world)
        if self._approach_steps_spent() > self.config.max_approach_steps:
            if self._close_enough_to_stop(dist):
                # Giving up on a target the agent already stands beside only loses it (a path
                # round a table past the chair it leads to ran the cap out 0.8 m from it).
                return self._stop_at_target(obs, world, "target reached (approach cap, close to it)")
            self.reject_candidate(self.target_point)
            return self._select_goal(obs, world)
        if self.stall.update(obs.agent_position):
            self.stall.reset()
            path, self.path = self.path, None
            if self._close_enough_to_stop(dist):
                return self._stop_at_target(obs, world, "target reached (stalled close to it)")
            return self._recover(obs, path)
        if replan:
            self.path = self.planner.plan(obs.agent_position, goal, precise=self.precise_approach)
            if self.path is None:
                if self._close_enough_to_stop(dist):
                    return self._stop_at_target(obs, world, "target reached (unreachable surface)")
                self.reject_candidate(self.target_point)
                return self._select_goal(obs, world)
            self.controller.set_path(self.path, self._approach_goal_radius())
            length = planar_path_length(self.path)
            self._path_lengths = (length if self._path_lengths is None else self._path_lengths[0], length)
        action = self.controller.act(obs.agent_position, obs.agent_yaw)
        if self.controller.arrived and not self.precise_approach and self.target_measured:
            # The margin-keeping path ended: the last bit as close as the body allows.
            self.precise_approach = True
            path = self.planner.plan(obs.agent_position, goal, precise=True)
            if path is not None and len(path) > 1:
                self.path = path
                self.controller.set_path(path, self._approach_goal_radius())
                action = self.controller.act(obs.agent_position, obs.agent_yaw)
        if self.controller.arrived:
            if self._close_enough_to_stop(dist):
                # The planner's path ends at the reachable point closest to the target.
                return self._stop_at_target(obs, world, "target reached (path end)")
            # The path ends short of the target: face it and look again.
            turns = turn_actions_towards(
                obs.agent_yaw, self.target_point - obs.agent_position, self.controller_config
            )
            self.reject_candidate(self.target_point)
            if turns:
                self.queue.extend(turns[1:])
                return turns[0]
            return self._select_goal(obs, world)
        return action

    def _verify(self, obs: Observation, world: WorldModel) -> Action:  # pragma: no cover - VLN only
        raise NotImplementedError(f"{self.name} has no verification stage")
