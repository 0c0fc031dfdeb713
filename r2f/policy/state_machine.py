"""The frontier-navigation state machine shared by all policies, built from composed parts.

R2F and the baselines differ only in how they *choose* the next exploration goal (the
injected :class:`r2f.policy.goals.GoalStrategy`); goal tracking, the dense goal detector's
approach-and-stop, stall recovery and termination are the same machine, so comparisons isolate
the goal-selection rule. R2F-VLN adds a check before STOP (:mod:`r2f.policy.target_check`).

Modes (:class:`r2f.policy.types.Mode`) and the parts that handle them:

* ``SELECT_GOAL``, ``TRACK_GOAL``: :class:`r2f.policy.explore.Explore` (pick a goal among
  :class:`r2f.policy.candidates.FrontierCandidates`, follow the path; arrival invalidates the
  region and looks along its best bin; none left: look around, then STOP);
* ``APPROACH``: :class:`r2f.policy.approach.Approach` (the detector fired: drive to the
  target, the last leg, STOP when close);
* ``VERIFY``: the target check (R2F-VLN's rotational sweep checking landmarks).

The scripted actions of :class:`r2f.policy.recovery.Recovery` (initial spin, stall recovery,
look-at turns) take precedence over the handlers.

State shared by the parts (per episode, :meth:`FrontierNavigationPolicy.reset`): ``query``,
``mode``, ``path`` (N, 3) being followed, ``trace``, and the controller and stall detector.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from r2f.language.query import TargetQuery
from r2f.planning.backends import PlannerBackend
from r2f.planning.config import ControllerConfig
from r2f.planning.controller import StallDetector, WaypointController
from r2f.policy.approach import Approach
from r2f.policy.candidates import FrontierCandidates
from r2f.policy.config import PolicyConfig
from r2f.policy.explore import Explore
from r2f.policy.goals import GoalStrategy
from r2f.policy.recovery import Recovery
from r2f.policy.target_check import TargetCheck
from r2f.policy.types import ExplorationGoal, Mode, PolicyTrace
from r2f.types import Action, Observation
from r2f.world import WorldModel


class FrontierNavigationPolicy:
    """The ``Policy`` seam: ``reset(query)``, then ``act(obs, world) -> Action`` every step."""

    def __init__(
        self,
        planner: PlannerBackend,
        goals: GoalStrategy,
        config: PolicyConfig | None = None,
        controller_config: ControllerConfig | None = None,
        check: TargetCheck | None = None,
        name: str = "frontier",
    ) -> None:
        self.name = name
        self.config = config or PolicyConfig()
        self.controller_config = controller_config or ControllerConfig()
        self.planner = planner
        self.goals = goals
        self.controller = WaypointController(self.controller_config)
        self.stall = StallDetector(self.controller_config)
        self.frontiers = FrontierCandidates(planner, self.config)
        self.recovery = Recovery(self.config, self.controller_config)
        self.explore = Explore(self)
        self.approach = Approach(self)
        self.verification = check or TargetCheck()
        self.verification.bind(self)
        self.reset()

    def reset(self, query: TargetQuery | None = None) -> None:
        """Forget everything about the last episode; ``query`` is what to find (built by
        :func:`r2f.language.query.understand_query`; None before the first episode)."""
        self.query = query
        self.mode = Mode.SELECT_GOAL
        self.path: NDArray[np.float64] | None = None
        self.trace = PolicyTrace()
        self.explore.reset()
        self.approach.reset(query)
        self.frontiers.reset()
        self.stall.reset()
        self.recovery.reset()
        self.goals.reset(query)
        self.verification.reset(query)

    def act(self, obs: Observation, world: WorldModel) -> Action:
        """Next action given the current frame and the updated world model."""
        self.verification.before_step(obs, world)
        if self.mode is Mode.DONE:
            return Action.STOP
        self.approach.check_detection(obs, world)
        queue = self.recovery.queue
        if queue and self.mode is not Mode.VERIFY:
            return self._emit(queue.popleft())
        if self.mode is Mode.SELECT_GOAL:
            action = self.select_goal(obs, world)
        elif self.mode is Mode.TRACK_GOAL:
            action = self.explore.track(obs, world)
        elif self.mode is Mode.APPROACH:
            action = self.approach_step(obs, world)
        else:
            action = self.verification.verify(obs, world)
        return self._emit(self.recovery.steer(obs, action, self.mode, self.controller))

    def _emit(self, action: Action) -> Action:
        self.trace.modes.append(self.mode.value)
        if action is Action.STOP:
            self.mode = Mode.DONE
        return action

    # -- operations the parts and the check call ---------------------------
    def select_goal(self, obs: Observation, world: WorldModel) -> Action:
        """Choose the next exploration goal and step toward it; the check may go on where no
        frontier is left."""
        action = self.explore.select(obs, world)
        if action is Action.STOP:
            instead = self.verification.when_exploration_ends(obs, world)
            if instead is not None:
                return instead
        return action

    def approach_step(self, obs: Observation, world: WorldModel) -> Action:
        """One step of the approach (the check observes it first)."""
        self.verification.during_approach(world)
        return self.approach.step(obs, world)

    def begin_approach(self, point: NDArray[np.float64], measured: bool = True) -> None:
        """Drive to ``point`` (3,) and STOP there; an unmeasured point must be confirmed by depth first."""
        self.approach.begin(point, measured)

    def reject_candidate(self, point: NDArray[np.float64]) -> None:
        """Remember the candidate at ``point`` (3,) as wrong (where the check says) and explore on."""
        self.approach.reject(self.verification.on_reject(point))

    def stop(self, reason: str) -> Action:
        """STOP, recording ``reason``."""
        self.trace.stop_reason = reason
        return Action.STOP

    # -- what replays and records read -------------------------------------
    @property
    def goal(self) -> ExplorationGoal | None:
        """The exploration goal being followed, or None."""
        return self.explore.goal

    @property
    def target_point(self) -> NDArray[np.float64] | None:
        """(3,) the current approach target, or None (:class:`r2f.world.target.TargetEstimate`)."""
        return self.approach.target.point

    @property
    def target_measured(self) -> bool:
        """Whether the approach target comes from measured depth."""
        return self.approach.target.measured
