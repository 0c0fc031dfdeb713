"""Outcome of an episode: one class per record, for failure analysis.

Every record of ``episodes.jsonl`` gets an ``outcome`` (:func:`classify_outcome`), decided by
the first rule that applies, in this order:

1. ``error``: the episode raised (the runner's error record).
2. ``success``: the metrics' success.
3. ``stopped_too_far``: STOP issued within ``too_far_factor`` x the success radius of a goal
   (planar distance to the nearest goal centre, ``distance_to_goal``), but not a success.
4. ``stopped_wrong_place``: STOP issued anywhere else.
5. ``stuck``: no STOP; over the last ``stuck_window`` steps the agent never got more than
   ``stuck_distance`` from where it was at the start of that window (``recent_travel_m``).
   Checked before the two below because a stuck agent neither explores nor approaches: the
   cause to look at first is the motion, not the perception.
6. ``never_seen``: no STOP and no goal-instance pixel ever appeared in a frame
   (``goal_seen`` false).
7. ``seen_not_reached``: no STOP, the goal was seen (or the simulator could not tell,
   ``goal_seen`` null), and the step budget ran out.

Whether a goal was seen comes from the simulator's ground-truth semantic image and the goal
instances' semantic ids (:class:`GoalVisibility`), recorded for evaluation only: the agent never
reads it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.types import Episode, Observation

__all__ = [
    "OUTCOMES",
    "GoalVisibility",
    "OutcomeConfig",
    "classify_outcome",
    "count_outcomes",
    "finite_number",
    "goal_semantic_ids",
    "recent_travel",
    "record_outcome",
]

OUTCOMES = (
    "success",
    "stopped_too_far",
    "stopped_wrong_place",
    "stuck",
    "never_seen",
    "seen_not_reached",
    "error",
)
"""The outcome classes, in the order tables show them."""


@dataclass(frozen=True)
class OutcomeConfig:
    """Thresholds of the outcome classes (:func:`classify_outcome`)."""

    too_far_factor: float = 2.0
    """A failed STOP within this many success radii of a goal centre is ``stopped_too_far``."""
    stuck_window: int = 50
    """K: steps at the end of an episode over which progress is measured for ``stuck``."""
    stuck_distance: float = 0.5
    """Metres: an agent that stayed within this distance of its position K steps before the end
    made no progress (forward steps are 0.25 m, so this is two steps' worth)."""
    min_goal_pixels: int = 1
    """Goal-instance pixels a frame needs for the goal to count as seen."""

    def __post_init__(self) -> None:
        if not self.too_far_factor >= 1.0:
            raise ValueError(f"too_far_factor must be >= 1, got {self.too_far_factor}")
        if self.stuck_window < 1:
            raise ValueError(f"stuck_window must be >= 1, got {self.stuck_window}")
        if not self.stuck_distance > 0:
            raise ValueError(f"stuck_distance must be positive, got {self.stuck_distance}")
        if self.min_goal_pixels < 1:
            raise ValueError(f"min_goal_pixels must be >= 1, got {self.min_goal_pixels}")


def goal_semantic_ids(sim: Any, episode: Episode) -> NDArray[np.int64] | None:
    """Semantic ids of the episode's goal instances in the simulator's current scene: the scene
    objects whose ``object_id`` is a goal's ``object_id``. ``None`` when the simulator has no scene
    model or no goal matches an object (then visibility is unknown)."""
    try:
        scene = getattr(sim, "scene", None)
    except RuntimeError:  # no scene loaded
        return None
    objects = getattr(scene, "objects", None)
    if not objects:
        return None
    wanted = {str(g.object_id) for g in episode.goals}
    ids = [int(o.semantic_id) for o in objects if str(o.object_id) in wanted]
    return np.asarray(sorted(ids), dtype=np.int64) if ids else None


class GoalVisibility:
    """Tracks the first frame in which a goal instance appears in the ground-truth semantic image.

    ``first_seen_step`` is the index of that frame (0: the frame at reset, t: after the t-th
    action), ``None`` while unseen; ``seen`` is ``None`` when it cannot be known (no goal ids, or a
    frame without a semantic image).
    """

    def __init__(self, goal_ids: ArrayLike | None, config: OutcomeConfig = OutcomeConfig()) -> None:
        self.config = config
        ids = None if goal_ids is None else np.asarray(goal_ids, dtype=np.int64).reshape(-1)
        self._lut: NDArray[np.bool_] | None = None
        if ids is not None and len(ids) and ids.min() >= 0:
            # A lookup table indexed by id + 1 (-1 = nothing): one gather per frame.
            self._lut = np.zeros(int(ids.max()) + 2, dtype=bool)
            self._lut[ids + 1] = True
        self._known = self._lut is not None
        self.first_seen_step: int | None = None

    def observe(self, obs: Observation, step: int) -> None:
        """Look at frame ``step``; stops looking once the goal was seen."""
        if self.first_seen_step is not None or not self._known:
            return
        sem = obs.semantic
        if sem is None:
            self._known = False
            return
        assert self._lut is not None
        idx = np.asarray(sem, dtype=np.int64) + 1
        idx[(idx < 0) | (idx >= len(self._lut))] = 0  # other ids read entry 0 (id -1, no goal)
        hits = self._lut[idx]
        if int(np.count_nonzero(hits)) >= self.config.min_goal_pixels:
            self.first_seen_step = step

    @property
    def seen(self) -> bool | None:
        if self.first_seen_step is not None:
            return True
        return False if self._known else None


def recent_travel(positions: ArrayLike, window: int) -> float | None:
    """Farthest planar (XZ) distance the agent got, over its last ``window`` steps, from where it
    was ``window`` steps before the end; ``None`` when the episode had fewer steps.

    ``positions`` is (T + 1, 3), the start included.
    """
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(p) < window + 1:
        return None
    tail = p[-(window + 1) :]
    d = np.hypot(tail[:, 0] - tail[0, 0], tail[:, 2] - tail[0, 2])
    return float(d.max())


def finite_number(v: Any) -> float | None:
    """A record field as a finite float, or None (missing, boolean, non-numeric, nan, inf)."""
    if v is None or isinstance(v, bool):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def classify_outcome(
    record: Mapping[str, Any], success_radius: float, config: OutcomeConfig = OutcomeConfig()
) -> str:
    """The outcome class of a record (rules and precedence in the module docstring).

    Reads ``error``, ``success``, ``stopped``, ``distance_to_goal``, ``recent_travel_m`` and
    ``goal_seen``; a missing field counts as unknown (never as evidence for a class).
    """
    if record.get("error"):
        return "error"
    if record.get("success"):
        return "success"
    if record.get("stopped"):
        d = finite_number(record.get("distance_to_goal"))
        if d is not None and d <= config.too_far_factor * success_radius:
            return "stopped_too_far"
        return "stopped_wrong_place"
    travel = finite_number(record.get("recent_travel_m"))
    if travel is not None and travel < config.stuck_distance:
        return "stuck"
    if record.get("goal_seen") is False:
        return "never_seen"
    return "seen_not_reached"


def record_outcome(r: Mapping[str, Any]) -> str:
    """The record's ``outcome`` field when it has one; otherwise derived from what every record
    carries (records written before outcomes existed): ``error``, ``success``, ``stopped
    (failure)`` (STOP issued away from the goal) or ``step budget`` (no STOP before the budget ran
    out)."""
    out = r.get("outcome")
    if out:
        return str(out)
    if r.get("error"):
        return "error"
    if r.get("success"):
        return "success"
    stopped = r.get("stopped")
    if stopped is None:
        stopped = r.get("stop_reason") not in (None, "", "step budget")
    return "stopped (failure)" if stopped else "step budget"


def count_outcomes(outcomes: Iterable[str], known: Sequence[str] = OUTCOMES) -> dict[str, int]:
    """Counts of each class in ``known`` order (zeros kept), then any other label seen."""
    counts = dict.fromkeys(known, 0)
    for o in outcomes:
        counts[o] = counts.get(o, 0) + 1
    return counts
