"""Configuration dataclasses of the grid planner and the local controller.

Defaults follow the paper's action space (move_forward 0.25 m, turn 15 deg)
and the Habitat agent radius (0.18 m); ``*_authors`` presets reproduce the
released R2F code's stall rule and recovery.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from r2f.checks import Checked, ranged
from r2f.types import Action


@dataclass
class PlannerConfig(Checked):
    """Settings of :class:`r2f.planning.grid_planner.GridPlanner`."""

    agent_radius: float = ranged(0.18, ge=0.0, le=5.0)
    """Agent body radius (m). A cell is blocked when its centre lies closer than
    ``agent_radius + inflation_margin + resolution / 2`` to the centre of an
    obstacle cell (the half cell accounts for the obstacle cell's extent)."""

    inflation_margin: float = ranged(0.0, ge=0.0, le=5.0)
    """Extra clearance (m) added to ``agent_radius`` for the hard inflation."""

    unknown_traversable: bool = True
    """Plan through unknown cells (optimistic planning, the usual choice for
    frontier exploration on the agent's own map). When False, unknown cells are
    blocked, but frontier goals on the free/unknown boundary stay reachable."""

    unknown_cost: float = ranged(3.0, ge=1.0, le=1e6)
    """Cost multiplier per metre travelled through an unknown cell (free = 1).
    Must be >= 1 so that the A* heuristic stays admissible."""

    inflate_unknown: bool = False
    """Also inflate around unknown cells (pessimistic); off by default since it
    would push frontier goals (which touch unknown space) out of reach."""

    clearance_distance: float = ranged(0.3, ge=0.0, le=10.0)
    """Width (m) of a soft-cost band beyond the hard inflation that keeps paths
    off walls; 0 disables it."""

    clearance_cost: float = ranged(2.0, ge=0.0, le=1e6)
    """Extra cost multiplier at the inner edge of the clearance band, falling
    linearly to 0 at its outer edge."""

    goal_snap_radius: float = ranged(1.0, ge=0.0, le=100.0)
    """When the goal cell is blocked or unreachable, go to the reachable cell
    nearest to it (Euclidean) within this radius (m); ``plan`` returns None
    when there is none."""

    start_snap_radius: float = ranged(0.5, ge=0.0, le=100.0)
    """When the start cell is blocked (agent pressed against an inflated wall,
    map noise), start from the nearest traversable cell within this radius (m)."""

    simplify: bool = True
    """Shorten the cell path by line of sight on the inflated grid. A shortcut
    never touches a blocked cell, never enters unknown space the path avoids,
    and costs at most ``simplify_cost_slack`` more than the stretch it replaces."""

    simplify_cost_slack: float = ranged(0.1, ge=0.0, le=1e3)
    """A shortcut is accepted while its cost integral is at most (1 + slack)
    times that of the stretch of path it replaces (and it touches no blocked
    cell and enters no unknown cell the stretch avoids). A little slack removes
    the small jogs an 8-connected path makes around the clearance band."""


def _default_recovery() -> list[Action]:
    # 180 deg turn (12 x 15 deg), two steps forward, turn back.
    return [Action.TURN_LEFT] * 12 + [Action.MOVE_FORWARD] * 2 + [Action.TURN_LEFT] * 12


@dataclass
class ControllerConfig(Checked):
    """Settings of :class:`r2f.planning.controller.WaypointController` and
    :class:`r2f.planning.controller.StallDetector`."""

    forward_step: float = ranged(0.25, gt=0.0, le=5.0)
    """Distance (m) of one MOVE_FORWARD (must match the simulator)."""

    turn_angle_deg: float = ranged(15.0, gt=0.0, le=180.0)
    """Angle (deg) of one TURN_LEFT / TURN_RIGHT (must match the simulator)."""

    heading_tolerance_deg: float | None = ranged(None, gt=0.0, le=180.0)
    """Turn toward the steering point while the heading error exceeds this (deg).
    None means 0.8 of a turn step (12 deg at 15 deg turns). With exactly half a
    step the quantised heading flips sides at every bit of drift: following
    planned paths between 120 random pairs of points in a 4-room house
    (tests/planning/test_follow_plan.py's set-up), 7.5 / 10 / 12.5 deg took
    4065 / 3645 / 3488 actions with the same or smaller path deviation."""

    lateral_tolerance: float = ranged(0.05, ge=0.0, le=10.0)
    """Also move forward (instead of turning) while the waypoint lies ahead and
    within this lateral distance (m) of the heading line; this stops the
    left/right chatter that a pure angle tolerance causes near a waypoint
    that the agent's quantised headings cannot point at exactly. 0 disables."""

    lookahead: float = ranged(0.5, gt=0.0, le=100.0)
    """Pure-pursuit look-ahead (m): steer to the point this far ahead of the
    agent's projection onto the current path segment (never past its end), so
    the agent returns to the planned, collision-free line instead of heading
    straight for the next waypoint from wherever it drifted. 0 steers to the
    waypoint itself."""

    reach_radius: float = ranged(0.2, gt=0.0, le=100.0)
    """An intermediate waypoint counts as passed within this planar distance (m)."""

    pass_radius: float = ranged(0.35, gt=0.0, le=100.0)
    """An intermediate waypoint this close (m) that the agent has already passed
    (it lies behind the agent along the next segment) is dropped too, so the
    agent never turns back for a waypoint it just missed by a little."""

    goal_radius: float = ranged(0.25, gt=0.0, le=100.0)
    """``arrived`` is set within this planar distance (m) of the final waypoint."""

    overshoot_guard: bool = True
    """Declare arrival (instead of moving forward) when, facing the final
    waypoint, one more step would end no closer to it: the closest the action
    space allows (matters only when ``goal_radius`` < ``forward_step`` / 2)."""

    stall_window: int = ranged(15, ge=2, le=10**6)
    """Number of steps over which stall progress is measured (authors' code: 15)."""

    stall_min_motion: float = ranged(0.1, ge=0.0, le=100.0)
    """Stalled when the agent moved less than this (m, planar, max displacement
    from the window's first pose) over ``stall_window`` steps (authors' code: 0.1)."""

    recovery_actions: list[Action] = field(default_factory=_default_recovery)
    """Action sequence executed after a stall: by default turn 180 deg, two steps
    forward, turn back (the released R2F code's recovery). Its first action passes through the
    policy's bump rules like any other (at a spot where a forward step bumped they may turn it
    the other way, so the half turn can end one turn off); emitting the sequence exactly as
    written measured worse on the development set (benchmarks/RESULTS.md, "Tried and not
    adopted")."""

    @property
    def tolerance_rad(self) -> float:
        """Heading tolerance in radians (see ``heading_tolerance_deg``)."""
        if self.heading_tolerance_deg is None:
            deg = self.turn_angle_deg * 0.8
        else:
            deg = self.heading_tolerance_deg
        return math.radians(deg)


def authors_controller_config() -> ControllerConfig:
    """The released R2F code's action space (turn 10 deg) and stall rule."""
    n = 18  # 180 deg at 10 deg per turn
    return ControllerConfig(
        turn_angle_deg=10.0,
        recovery_actions=[Action.TURN_LEFT] * n + [Action.MOVE_FORWARD] * 2 + [Action.TURN_LEFT] * n,
    )
