"""Local control: follow planned waypoints with discrete actions, detect stalls.

Heading convention (see :mod:`r2f.types`): yaw 0 faces -Z, positive yaw turns
left, so the forward direction in the floor plane is ``(-sin yaw, -cos yaw)``
in (x, z) and the yaw that faces a planar direction (dx, dz) is
``atan2(-dx, -dz)``. TURN_LEFT adds ``turn_angle_deg`` to the yaw.
"""

from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.geometry import wrap_angle
from r2f.planning.config import ControllerConfig
from r2f.types import Action

log = logging.getLogger(__name__)


def _xz(p: ArrayLike) -> NDArray[np.float64]:
    """Planar (x, z) (2,) of a (2,) XZ or (3,) XYZ point or vector."""
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.size == 3:
        return a[[0, 2]]
    if a.size == 2:
        return a
    raise ValueError(f"expected a (2,) XZ or (3,) XYZ vector, got shape {np.shape(p)}")


def _xz_rows(p: ArrayLike) -> NDArray[np.float64]:
    """Planar (x, z) rows (N, 2) of (N, 2) XZ or (N, 3) XYZ points."""
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise ValueError(f"waypoints must be (N, 2) or (N, 3), got shape {a.shape}")
    return a[:, [0, 2]].copy() if a.shape[1] == 3 else a.copy()


def yaw_facing(direction: ArrayLike) -> float:
    """Yaw (radians) that faces the planar part of ``direction`` (2,) XZ or (3,) XYZ."""
    d = _xz(direction)
    return math.atan2(-d[0], -d[1])


def heading_error(yaw: float, direction: ArrayLike) -> float:
    """Signed angle (radians, [-pi, pi)) to turn from ``yaw`` to face ``direction``;
    positive means turn left."""
    return wrap_angle(yaw_facing(direction) - yaw)


def turn_actions_towards(yaw: float, direction: ArrayLike, config: ControllerConfig) -> list[Action]:
    """The fewest discrete turns that leave the heading closest to ``direction``.

    Args:
        yaw: current heading (radians).
        direction: world direction (3,) XYZ or (2,) XZ; only its floor-plane
            part counts. A zero (or vertical) direction needs no turn.
        config: the turn step.

    Returns:
        ``n = round(|error| / step)`` copies of TURN_LEFT or TURN_RIGHT (the
        residual error is at most half a step); empty when that is zero.
    """
    d = _xz(direction)
    if not np.all(np.isfinite(d)) or float(np.hypot(d[0], d[1])) < 1e-12:
        return []
    err = heading_error(yaw, d)
    n = round(abs(err) / math.radians(config.turn_angle_deg))
    return [Action.TURN_LEFT if err > 0 else Action.TURN_RIGHT] * n


class WaypointController:
    """Turns a waypoint list into MOVE_FORWARD / TURN_LEFT / TURN_RIGHT actions.

    Steering is pure pursuit: the agent aims at a point ``lookahead`` metres
    ahead along the current segment (see :meth:`carrot`). Each :meth:`act`:
    drop the waypoints already reached (within
    ``reach_radius``, or passed within ``pass_radius``), set :attr:`arrived`
    within ``goal_radius`` of the final one (then STOP is returned), turn
    toward the steering point while the heading error exceeds the tolerance
    (and the point lies off the heading line by more than
    ``lateral_tolerance``), else move forward.
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        self._wps = np.zeros((0, 2))
        self._prev: NDArray[np.float64] | None = None
        self._arrived = False
        self._goal_radius = self.config.goal_radius

    def reset(self) -> None:
        """Forget the path (``arrived`` is False, :meth:`act` returns STOP)."""
        self._wps = np.zeros((0, 2))
        self._prev = None
        self._arrived = False

    def set_path(self, waypoints: ArrayLike, goal_radius: float | None = None) -> None:
        """Follow ``waypoints`` (N, 3) world XYZ or (N, 2) XZ, N >= 1; the last is the goal.

        ``goal_radius`` (m) replaces the configured ``goal_radius`` for this path (None keeps it).
        """
        wps = _xz_rows(waypoints)
        if len(wps) == 0:
            raise ValueError("set_path needs at least one waypoint")
        radius = self.config.goal_radius if goal_radius is None else float(goal_radius)
        if not 0.0 <= radius < math.inf:
            raise ValueError(f"set_path: goal_radius must be a finite number >= 0, got {goal_radius}")
        self._goal_radius = radius
        self._wps = wps
        self._prev = wps[0].copy()
        self._arrived = False

    @property
    def arrived(self) -> bool:
        """True once the agent got within the path's goal radius of the final waypoint."""
        return self._arrived

    @property
    def waypoints(self) -> NDArray[np.float64]:
        """Remaining waypoints (K, 2) XZ, the next one first."""
        return self._wps.copy()

    @property
    def target(self) -> NDArray[np.float64] | None:
        """The waypoint (2,) XZ being steered to, or None."""
        return self._wps[0].copy() if len(self._wps) else None

    def _advance(self, pos: NDArray[np.float64]) -> None:
        cfg = self.config
        wps = self._wps
        if len(wps) > 1:
            d = np.hypot(*(wps[:-1] - pos).T)
            reached = np.flatnonzero(d <= cfg.reach_radius)
            first = int(reached[-1]) + 1 if len(reached) else 0
            # Passed: the next waypoint lies behind the agent relative to the
            # segment that follows it, and is close.
            while first < len(wps) - 1:
                a, b = wps[first], wps[first + 1]
                if np.hypot(*(a - pos)) <= cfg.pass_radius and float(np.dot(pos - a, b - a)) > 0.0:
                    first += 1
                else:
                    break
            if first > 0:
                self._prev = wps[first - 1].copy()
            self._wps = wps[first:]

    def carrot(self, pos: NDArray[np.float64]) -> NDArray[np.float64]:
        """The point (2,) steered to: ``lookahead`` metres ahead of the agent's
        projection onto the current segment, not past the segment's end."""
        b = self._wps[0]
        a = self._prev
        la = self.config.lookahead
        if a is None or la <= 0:
            return b
        d = b - a
        n = float(np.hypot(d[0], d[1]))
        if n < 1e-9:
            return b
        u = d / n
        t = float(np.clip(np.dot(pos - a, u), 0.0, n))
        return b if t + la >= n else a + (t + la) * u

    def act(self, position: ArrayLike, yaw: float) -> Action:
        """Next action from the agent's ``position`` (3,) or (2,) and ``yaw`` (radians).

        Returns STOP (and sets :attr:`arrived`) at the goal, or when there is no path.
        """
        cfg = self.config
        if self._arrived or len(self._wps) == 0:
            return Action.STOP
        pos = _xz(position)
        self._advance(pos)
        goal = self._wps[-1]
        dgoal = float(np.hypot(*(goal - pos)))
        if dgoal <= self._goal_radius:
            self._arrived = True
            return Action.STOP
        target = self.carrot(pos)
        final = len(self._wps) == 1
        delta = target - pos
        err = heading_error(yaw, delta)
        lateral = float(np.hypot(*delta)) * abs(math.sin(err))
        ahead = abs(err) < math.pi / 2
        aligned = abs(err) <= cfg.tolerance_rad or (ahead and lateral <= cfg.lateral_tolerance)
        if not aligned:
            return Action.TURN_LEFT if err > 0 else Action.TURN_RIGHT
        if final and cfg.overshoot_guard:
            fwd = np.array([-math.sin(yaw), -math.cos(yaw)])
            after = float(np.hypot(*(goal - (pos + cfg.forward_step * fwd))))
            if after >= dgoal:
                # Another step cannot get closer: as close as the action space allows.
                self._arrived = True
                return Action.STOP
        return Action.MOVE_FORWARD

    def turn_towards(self, yaw: float, direction: ArrayLike) -> list[Action]:
        """Turns to face world ``direction`` (3,) or (2,); see :func:`turn_actions_towards`."""
        return turn_actions_towards(yaw, direction, self.config)


class StallDetector:
    """Flags a stall when the agent moved less than ``stall_min_motion`` metres
    (largest planar displacement from the oldest pose in the window) over the
    last ``stall_window`` updates. After it fires, the window restarts.
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        self._hist: deque[NDArray[np.float64]] = deque(maxlen=self.config.stall_window)

    def reset(self) -> None:
        """Forget the recorded positions."""
        self._hist.clear()

    def update(self, position: ArrayLike) -> bool:
        """Record the agent's ``position`` (3,) or (2,); True when stalled."""
        self._hist.append(_xz(position).copy())
        if len(self._hist) < self.config.stall_window:
            return False
        pts = np.stack(list(self._hist))
        moved = float(np.hypot(*(pts - pts[0]).T).max())
        if moved < self.config.stall_min_motion:
            log.debug("stall: moved %.3f m over %d steps", moved, len(pts))
            self._hist.clear()
            return True
        return False


class BlockedHeadings:
    """The headings in which a forward step did not move the agent, at the spot it stands on.

    A planned path through a gap the body only just fits can need a heading between two of the
    discrete ones: a forward step at either bumps, and steering toward the path alternates
    between them for good. Kept per spot (forgotten once the agent moves more than
    ``same_spot`` m), the bumped headings let :meth:`next_action` sweep outward to the free
    heading nearest the wanted one instead.
    """

    def __init__(self, turn_angle_deg: float, same_spot: float) -> None:
        self.turn = math.radians(turn_angle_deg)
        self.same_spot = same_spot
        self._spot: NDArray[np.float64] | None = None
        self._yaws: list[float] = []

    def reset(self) -> None:
        """Forget the spot and its bumps."""
        self._spot = None
        self._yaws = []

    @property
    def any(self) -> bool:
        """Whether a forward step bumped at the current spot."""
        return bool(self._yaws)

    def update(self, position: ArrayLike, yaw: float, bumped: bool) -> None:
        """Record the agent's ``position`` (3,) or (2,) and ``yaw``; ``bumped``: the last forward
        step (taken at ``yaw``) did not move it."""
        pos = _xz(position)
        if self._spot is None or float(np.hypot(*(pos - self._spot))) > self.same_spot:
            self._spot = pos.copy()
            self._yaws = []
        if bumped:
            self._yaws.append(float(yaw))

    def blocked(self, yaw: float) -> bool:
        """Whether a forward step at ``yaw`` (radians) bumped here (to within half a turn)."""
        return any(abs(wrap_angle(yaw - y)) < 0.5 * self.turn for y in self._yaws)

    def next_action(self, yaw: float, wanted: float) -> Action | None:
        """MOVE_FORWARD when ``yaw`` is the reachable heading (``yaw`` plus whole turns) nearest to
        ``wanted`` (radians) that has not bumped here, else one turn toward that heading; None
        when every heading bumped."""
        n = round(2.0 * math.pi / self.turn)
        steps = np.arange(-(n // 2), n - n // 2)
        headings = yaw + steps * self.turn
        free = [k for k, h in zip(steps.tolist(), headings.tolist(), strict=True) if not self.blocked(h)]
        if not free:
            return None
        k = min(free, key=lambda k: (abs(wrap_angle(yaw + k * self.turn - wanted)), abs(k)))
        if k == 0:
            return Action.MOVE_FORWARD
        return Action.TURN_LEFT if k > 0 else Action.TURN_RIGHT
