"""Approach mode: the detector fired; drive to the target, take the last leg, STOP close to it.

State (per episode, :meth:`Approach.reset`; the step caps and the last leg per approach,
:meth:`Approach.begin`):

* ``target``: the estimate of where the object is (:class:`r2f.world.target.TargetEstimate`);
* ``rejected``: points (3,) of candidates given up; a detection near one does not retrigger;
* ``steps``, ``cap_from``, ``path_lengths``: the approach's step cap (``max_approach_steps``:
  counted from the first depth measurement, less the path gained, by the two cap options);
* ``precise``: the margin-free last bit of the path is being followed;
* ``goal_point`` (3,): the hidden-centre goal when the approach drives there, else None;
* ``final_leg``, ``final_leg_tried``: the last leg under way (:mod:`r2f.policy.final_leg`).
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from r2f.geometry import planar_path_length
from r2f.language.query import TargetQuery
from r2f.planning.controller import turn_actions_towards
from r2f.policy.final_leg import FinalLeg, bend_turns, grown_centre_leg, worst_case_leg
from r2f.policy.types import Mode
from r2f.types import Action, Observation
from r2f.world import WorldModel
from r2f.world.detector import Detection
from r2f.world.footprint_prior import FootprintPriors, default_footprint_priors
from r2f.world.target import TargetEstimate

if TYPE_CHECKING:
    from r2f.policy.state_machine import FrontierNavigationPolicy

log = logging.getLogger(__name__)


class Approach:
    """The approach-mode handler of ``machine`` (see the module docstring)."""

    def __init__(self, machine: FrontierNavigationPolicy) -> None:
        self.m = machine
        self.footprint_priors = self._load_footprint_priors()
        self.reset(None)

    def _load_footprint_priors(self) -> FootprintPriors | None:
        """The category footprint table when :attr:`TargetConfig.category_footprint_prior` is on."""
        cfg = self.m.config.target
        if not cfg.category_footprint_prior:
            return None
        if cfg.footprint_priors is None:
            return default_footprint_priors()
        return FootprintPriors.load(cfg.footprint_priors)

    def reset(self, query: TargetQuery | None) -> None:
        self.target = TargetEstimate(self.m.config.target)
        if self.footprint_priors is not None and query is not None:
            self.target.footprint_prior = self.footprint_priors.first_of(query.forms)
        self.rejected: list[NDArray[np.float64]] = []
        self._begin_caps()

    def _begin_caps(self) -> None:
        self.steps = 0
        self.cap_from = 0
        self.path_lengths: tuple[float, float] | None = None
        self.precise = False
        self.goal_point: NDArray[np.float64] | None = None
        self.final_leg: FinalLeg | None = None
        self.final_leg_tried = False

    # -- detection ---------------------------------------------------------
    def is_rejected(self, point: NDArray[np.float64]) -> bool:
        """Whether ``point`` (3,) lies within ``rejected_radius`` of a rejected candidate."""
        r = self.m.config.rejected_radius
        return any(np.linalg.norm((point - q)[[0, 2]]) <= r for q in self.rejected)

    def check_detection(self, obs: Observation, world: WorldModel) -> None:
        """Refine the approach target from this frame's detection, or hand a new candidate to
        the verification (which starts the approach)."""
        m = self.m
        det = world.detection
        if det is None or m.mode in (Mode.DONE, Mode.VERIFY):
            return
        point = det.estimated_point()
        if m.mode is Mode.APPROACH:
            if det.hit:
                self.refine(det)
            return
        if not det.fired or self.is_rejected(point):
            return
        m.verification.on_detection(obs, world, point, det.depth_valid)
        if m.mode is Mode.APPROACH:
            self.refine(det)

    def refine(self, det: Detection) -> None:
        """Update the approach target from a frame where the target is seen (not near a rejected
        one, and where the verification takes the detection for the instance approached)."""
        if not self.m.verification.accepts_refinement(det):
            return
        if self.target.point is None or self.is_rejected(det.estimated_point()):
            return
        was_measured = self.target.measured
        self.target.refine(det)
        if self.m.config.approach_cap_from_measurement and self.target.measured and not was_measured:
            # Depth has reached the target: the approach proper begins here.
            self.cap_from = self.steps
            self.path_lengths = None

    def begin(self, point: NDArray[np.float64], measured: bool) -> None:
        """Drive to ``point`` (3,) and STOP there; an unmeasured point must be confirmed by depth first."""
        m = self.m
        m.recovery.queue.clear()
        self.target.begin(point, measured)
        m.trace.target_point = point
        self._begin_caps()
        m.path = None
        m.stall.reset()
        m.mode = Mode.APPROACH

    def reject(self, point: NDArray[np.float64]) -> None:
        """Remember ``point`` (3,) as a wrong target and go back to exploring."""
        self.rejected.append(np.asarray(point, dtype=np.float64))
        self.target.clear()
        self.m.mode = Mode.SELECT_GOAL

    # -- driving -----------------------------------------------------------
    def _hidden_centre_goal(self, obs: Observation) -> NDArray[np.float64] | None:
        """Where the approach drives: the estimated centre of the object's hidden footprint
        (:attr:`TargetEstimate.hidden_centre`) when the body can get near it by a detour no longer
        than walking there and back from the visible centre, else the visible centre. The detour
        bound keeps a wall-mounted screen (whose "hidden centre" lies behind the wall, in the next
        room) approached from the front. None: the visible centre, followed as it is refined."""
        cfg = self.m.config
        visible = self.target.point
        assert visible is not None
        hidden = self.target.hidden_centre
        if hidden is None or not self.target.measured or not cfg.approach_hidden_centre:
            return None
        push = float(np.linalg.norm((hidden - visible)[[0, 2]]))
        if push < cfg.hidden_centre_min_shift:
            return None  # follow the visible centre live: the hidden part changes nothing
        lengths = self.m.planner.path_lengths(obs.agent_position, np.stack([visible, hidden]))
        if np.isfinite(lengths[1]) and lengths[1] <= lengths[0] + 2.0 * push:
            return hidden
        return None

    def steps_spent(self) -> int | float:
        """Approach steps that count against ``max_approach_steps``: since the detection (or the
        first depth measurement, ``approach_cap_from_measurement``), less, with
        ``approach_cap_counts_progress``, the forward steps' worth of path already gained."""
        spent: int | float = self.steps - self.cap_from
        if self.m.config.approach_cap_counts_progress and self.path_lengths is not None:
            first, latest = self.path_lengths
            spent -= max(0.0, first - latest) / self.m.controller_config.forward_step
        return spent

    def _close_enough_to_stop(self, dist: float) -> bool:
        """Whether an approach that cannot get nearer (stalled, unplannable, path ended, capped)
        STOPs here: the target is measured and ``dist`` (m) is within ``accept_distance``."""
        return dist <= self.m.config.accept_distance and self.target.measured

    def _goal_radius(self) -> float | None:
        """The controller's arrival radius for the approach path: ``precise_goal_radius`` on the
        margin-free last bit (None there, and on the margin-keeping path: the controller's own)."""
        return self.m.config.precise_goal_radius if self.precise else None

    def _give_up(self, obs: Observation, world: WorldModel) -> Action:
        assert self.target.point is not None
        self.m.reject_candidate(self.target.point)
        return self.m.select_goal(obs, world)

    def step(self, obs: Observation, world: WorldModel) -> Action:
        """``APPROACH``: one step toward the target, or the STOP (through the verification)."""
        m, cfg = self.m, self.m.config
        target = self.target.point
        assert target is not None
        self.steps += 1
        if self.final_leg is not None:
            return self._follow_final_leg(obs, world)
        replan = m.path is None or self.steps % cfg.replan_every == 0
        if replan:
            self.goal_point = self._hidden_centre_goal(obs)
        goal = self.goal_point if self.goal_point is not None else target
        goal_dist = float(np.linalg.norm((goal - obs.agent_position)[[0, 2]]))
        # Acceptance counts from the nearer of the two estimates of where the object is.
        dist = min(goal_dist, float(np.linalg.norm((target - obs.agent_position)[[0, 2]])))
        if goal_dist <= cfg.stop_distance:
            if self.target.measured:
                return self._stop_at_target(obs, world, "target reached")
            # A beyond-range estimate reached without the target showing up in depth: wrong guess.
            return self._give_up(obs, world)
        if self.steps_spent() > cfg.max_approach_steps:
            if self._close_enough_to_stop(dist):
                # Giving up on a target the agent already stands beside only loses it (a path
                # round a table past the chair it leads to ran the cap out 0.8 m from it).
                return self._stop_at_target(obs, world, "target reached (approach cap, close to it)")
            return self._give_up(obs, world)
        if m.stall.update(obs.agent_position):
            m.stall.reset()
            m.path = None
            if self._close_enough_to_stop(dist):
                return self._stop_at_target(obs, world, "target reached (stalled close to it)")
            return m.recovery.recover(m.trace)
        if replan:
            m.path = m.planner.plan(obs.agent_position, goal, precise=self.precise)
            if m.path is None:
                if self._close_enough_to_stop(dist):
                    return self._stop_at_target(obs, world, "target reached (unreachable surface)")
                return self._give_up(obs, world)
            m.controller.set_path(m.path, self._goal_radius())
            length = planar_path_length(m.path)
            self.path_lengths = (length if self.path_lengths is None else self.path_lengths[0], length)
        action = m.controller.act(obs.agent_position, obs.agent_yaw)
        if m.controller.arrived and not self.precise and self.target.measured:
            # The margin-keeping path ended: the last bit as close as the body allows.
            self.precise = True
            path = m.planner.plan(obs.agent_position, goal, precise=True)
            if path is not None and len(path) > 1:
                m.path = path
                m.controller.set_path(path, self._goal_radius())
                action = m.controller.act(obs.agent_position, obs.agent_yaw)
        if m.controller.arrived:
            if self._close_enough_to_stop(dist):
                # The planner's path ends at the reachable point closest to the target.
                return self._stop_at_target(obs, world, "target reached (path end)")
            # The path ends short of the target: face it and look again.
            turns = turn_actions_towards(obs.agent_yaw, target - obs.agent_position, m.controller_config)
            m.reject_candidate(target)
            if turns:
                m.recovery.queue.extend(turns[1:])
                return turns[0]
            return m.select_goal(obs, world)
        return action

    # -- the last leg ------------------------------------------------------
    def _stop_at_target(self, obs: Observation, world: WorldModel, reason: str) -> Action:
        """The approach is about to STOP at a measured target: first the last leg toward the own
        map's centre of the object when one helps (:class:`r2f.policy.config.FinalLegConfig`,
        at most once per approach), else the verification's STOP decision."""
        m, cfg = self.m, self.m.config.final_leg
        if cfg.enabled and not self.final_leg_tried and m.verification.final_leg_allowed():
            self.final_leg_tried = True
            leg = self._final_leg_path(obs, world)
            if leg is not None:
                path, radius = leg
                cc = m.controller_config
                budget = math.ceil(planar_path_length(path) / cc.forward_step) + cfg.extra_steps
                turns: list[Action] = []
                if cfg.rule == "worst-case" and len(path) > 1:
                    # A leg round a bed's corner starts by turning away from the bed and turns at
                    # each bend: the initial turn is queued (turning in place is not a stall) and
                    # the bends are budgeted.
                    turns = turn_actions_towards(obs.agent_yaw, path[1] - obs.agent_position, cc)
                    budget += bend_turns(path, cc.turn_angle_deg)
                self.final_leg = FinalLeg(reason=reason, budget=budget)
                m.path = path
                m.controller.set_path(path, radius)
                m.stall.reset()
                log.debug("final leg of %d steps: %s", budget, reason)
                if turns:
                    m.recovery.queue.extend(turns[1:])
                    return turns[0]
                return self._follow_final_leg(obs, world)
        return m.verification.at_target(obs, world, reason)

    def _final_leg_path(
        self, obs: Observation, world: WorldModel
    ) -> tuple[NDArray[np.float64], float | None] | None:
        """The last leg by :attr:`FinalLegConfig.rule`: its path (N, 3) and the controller's
        arrival radius on it; None when none helps."""
        pc = self.m.config
        cfg = pc.final_leg
        if self.target.point is None:
            return None
        planner = self.m.planner
        if cfg.rule == "worst-case":
            path = worst_case_leg(
                planner,
                self.target,
                world,
                obs.agent_position,
                cfg,
                pc.accept_distance,
                pc.max_planning_candidates,
            )
        else:
            path = grown_centre_leg(planner, self.target, world, obs.agent_position, cfg, pc.accept_distance)
        return None if path is None else (path, pc.precise_goal_radius)

    def _follow_final_leg(self, obs: Observation, world: WorldModel) -> Action:
        """One step of the last leg; STOP (through the verification) at its end, on a stall or
        past its budget."""
        m, leg = self.m, self.final_leg
        assert leg is not None
        leg.steps += 1
        if leg.steps > leg.budget or m.stall.update(obs.agent_position):
            return m.verification.at_target(obs, world, leg.reason + ", last leg cut short")
        action = m.controller.act(obs.agent_position, obs.agent_yaw)
        if m.controller.arrived:
            return m.verification.at_target(obs, world, leg.reason + ", after the last leg")
        return action
