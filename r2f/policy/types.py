"""What the parts of a frontier-navigation policy hand each other: modes, goals, candidates, trace."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


class Mode(enum.Enum):
    """State-machine modes (:mod:`r2f.policy.state_machine`)."""

    SELECT_GOAL = "select_goal"
    TRACK_GOAL = "track_goal"
    APPROACH = "approach"
    VERIFY = "verify"
    DONE = "done"


@dataclass
class ExplorationGoal:
    """A navigation goal chosen by a goal strategy.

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
