"""Scripted actions and bump handling: the queue that takes precedence over the mode handlers.

State (per episode, :meth:`Recovery.reset`):

* ``queue``: scripted actions still to emit (initial spin, stall recovery, look-at turns);
* ``last_action``, ``last_position`` (3,): what the agent did and where it stood, to tell a bump;
* ``blocked_headings``: headings that bumped at the current spot (``PolicyConfig.bump_sweep``).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from r2f.planning.config import ControllerConfig
from r2f.planning.controller import BlockedHeadings, WaypointController, heading_error, yaw_facing
from r2f.policy.config import PolicyConfig
from r2f.policy.types import Mode, PolicyTrace
from r2f.types import Action, Observation


class Recovery:
    """The scripted-action queue, the bump rules and the stall recovery (module docstring)."""

    def __init__(self, config: PolicyConfig, controller_config: ControllerConfig) -> None:
        self.config = config
        self.controller_config = controller_config
        self.blocked_headings = BlockedHeadings(controller_config.turn_angle_deg, config.bump_motion)
        self.reset()

    def reset(self) -> None:
        self.queue: deque[Action] = deque()
        self.last_action: Action | None = None
        self.last_position: NDArray[np.float64] | None = None
        self.blocked_headings.reset()
        if self.config.initial_spin:
            n = round(360.0 / self.controller_config.turn_angle_deg)
            self.queue.extend([Action.TURN_LEFT] * n)

    def steer(self, obs: Observation, action: Action, mode: Mode, controller: WaypointController) -> Action:
        """``action`` as the bump rules let it go: a MOVE_FORWARD that did not move the agent hit
        something (the discrete heading can be a few degrees off a narrow path): turn once toward
        the steering point before pushing again. With :attr:`PolicyConfig.bump_sweep`, while
        following a path at a spot where a forward step bumped, head for the free heading nearest
        the steering point instead (:class:`BlockedHeadings`)."""
        moved = (
            math.inf
            if self.last_position is None
            else float(np.linalg.norm((obs.agent_position - self.last_position)[[0, 2]]))
        )
        bumped = self.last_action is Action.MOVE_FORWARD and moved < self.config.bump_motion
        self.last_position = np.asarray(obs.agent_position, dtype=np.float64).copy()
        if self.config.bump_sweep:
            self.blocked_headings.update(obs.agent_position, obs.agent_yaw, bumped)
        sweep = (
            self.config.bump_sweep
            and self.blocked_headings.any
            and mode in (Mode.TRACK_GOAL, Mode.APPROACH)
            and action in (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT)
        )
        if controller.target is not None and (sweep or (action is Action.MOVE_FORWARD and bumped)):
            carrot = controller.carrot(obs.agent_position[[0, 2]])
            direction = np.array([carrot[0], 0.0, carrot[1]]) - obs.agent_position
            if sweep:
                action = self.blocked_headings.next_action(obs.agent_yaw, yaw_facing(direction)) or action
            else:
                action = (
                    Action.TURN_LEFT if heading_error(obs.agent_yaw, direction) >= 0.0 else Action.TURN_RIGHT
                )
        self.last_action = action
        return action

    def recover(self, trace: PolicyTrace) -> Action:
        """After a stall: queue the controller's recovery sequence; its first action, which is
        left to the bump rules (emitting it as written measured worse,
        ``ControllerConfig.recovery_actions``)."""
        trace.stall_recoveries += 1
        self.queue.extend(self.controller_config.recovery_actions)
        return self.queue.popleft()
