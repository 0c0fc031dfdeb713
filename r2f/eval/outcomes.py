"""Outcome of an episode: one class per record, for failure analysis.

Every record of ``episodes.jsonl`` gets an ``outcome`` (:func:`classify_outcome`), decided by
the first rule that applies, in this order:

1. ``error``: the episode raised (the runner's error record).
2. ``success``: the metrics' success.
3. ``wrong_instance``: STOP at a same-category instance other than the described one (VLN's
   distractors): within a success radius of one (the record's ``false_positive_stop``), or the
   policy's target at STOP lies on one (``stop_target`` ``"distractor"``).
4. ``stopped_too_far``: STOP issued within ``too_far_factor`` x the success radius of a goal
   (planar distance to the nearest goal centre, ``distance_to_goal``), but not a success.
5. ``false_positive_stop``: STOP for something that is no instance of the target's category: the
   policy's target at STOP lies on an object of another category (a look-alike) or on none (a
   hallucination on structure): ``stop_target`` ``"other_object"`` or ``"nothing"``.
6. ``stopped_wrong_place``: STOP issued anywhere else (the target was real, the stop was not at it).
7. ``stuck``: no STOP; over the last ``stuck_window`` steps the agent never got more than
   ``stuck_distance`` from where it was at the start of that window (``recent_travel_m``).
   Checked before the two below because a stuck agent neither explores nor approaches: the
   cause to look at first is the motion, not the perception.
8. ``never_seen``: no STOP and no goal-instance pixel ever appeared in a frame
   (``goal_seen`` false).
9. ``seen_not_reached``: no STOP, the goal was seen (or the simulator could not tell,
   ``goal_seen`` null), and the step budget ran out.

What the policy stopped for (:func:`stop_target`) is the scene object at its approach target when
it issued STOP: within ``stop_match_m`` of the object's footprint and height. A goal instance,
then a distractor, is preferred when several objects are that close, so a stop counts as a false
positive only when no instance of the category is near its target.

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

from r2f.checks import Checked, ranged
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
    "stop_target",
    "target_category_keys",
]

OUTCOMES = (
    "success",
    "wrong_instance",
    "stopped_too_far",
    "false_positive_stop",
    "stopped_wrong_place",
    "stuck",
    "never_seen",
    "seen_not_reached",
    "error",
)
"""The outcome classes, in the order tables show them."""


@dataclass(frozen=True)
class OutcomeConfig(Checked):
    """Thresholds of the outcome classes (:func:`classify_outcome`)."""

    too_far_factor: float = ranged(2.0, ge=1.0, le=1e3)
    """A failed STOP within this many success radii of a goal centre is ``stopped_too_far``."""
    stuck_window: int = ranged(50, ge=1, le=10**7)
    """K: steps at the end of an episode over which progress is measured for ``stuck``."""
    stuck_distance: float = ranged(0.5, gt=0.0, le=1000.0)
    """Metres: an agent that stayed within this distance of its position K steps before the end
    made no progress (forward steps are 0.25 m, so this is two steps' worth)."""
    min_goal_pixels: int = ranged(1, ge=1, le=10**8)
    """Goal-instance pixels a frame needs for the goal to count as seen."""
    stop_match_m: float = ranged(0.5, ge=0.0, le=100.0)
    """Metres: the policy's target at STOP is on an object when it lies this close to the object's
    footprint (planar) and height range (:func:`stop_target`)."""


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


def category_key(name: str) -> str:
    """Case- and separator-free category name: "TV stand", "TVStand", "tv_stand" -> "tvstand"."""
    return "".join(c for c in name.lower() if c.isalnum())


def target_category_keys(objects: Sequence[Any], episode: Episode) -> set[str]:
    """Category keys (:func:`category_key`) of the episode's target: its ``object_category``, its
    goals' ``object_category`` and the types of the goal instances found in the scene by
    ``object_id`` (read from the house alone, never from fields only this project's generator
    writes)."""
    goal_ids = {str(g.object_id) for g in episode.goals}
    keys = {category_key(episode.object_category)}
    keys |= {category_key(g.object_category) for g in episode.goals}
    keys |= {category_key(o.category) for o in objects if str(o.object_id) in goal_ids}
    keys.discard("")
    return keys


def stop_target(
    objects: Sequence[Any] | None, episode: Episode, point: ArrayLike | None, match_m: float
) -> tuple[str | None, str | None]:
    """(kind, object type) of what the policy stopped for, its approach target ``point`` (3,):
    ``"goal"``, ``"distractor"`` (a non-goal instance of the target's category), ``"other_object"``
    or ``"nothing"`` (no object within ``match_m``); (None, None) without a point or a scene.
    ``objects`` are the scene's (:class:`r2f.scene.model.SceneObject`: ``object_id``,
    ``category``, ``distance_xz``, ``y_range``)."""
    if point is None or not objects:
        return None, None
    p = np.asarray(point, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(p)):
        return None, None
    near: list[tuple[float, Any]] = []
    for o in objects:
        d = float(o.distance_xz(p[[0, 2]])[0])
        y0, y1 = o.y_range
        if d <= match_m and y0 - match_m <= p[1] <= y1 + match_m:
            near.append((d, o))
    if not near:
        return "nothing", None
    goal_ids = {str(g.object_id) for g in episode.goals}
    keys = target_category_keys(objects, episode)
    near.sort(key=lambda t: t[0])
    for kind, hit in (
        ("goal", lambda o: str(o.object_id) in goal_ids),
        ("distractor", lambda o: category_key(o.category) in keys),
    ):
        found = [o for _, o in near if hit(o)]
        if found:
            return kind, str(found[0].category)
    return "other_object", str(near[0][1].category)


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

    Reads ``error``, ``success``, ``stopped``, ``false_positive_stop``, ``stop_target``,
    ``distance_to_goal``, ``recent_travel_m`` and ``goal_seen``; a missing field counts as unknown
    (never as evidence for a class).
    """
    if record.get("error"):
        return "error"
    if record.get("success"):
        return "success"
    if record.get("stopped"):
        target = record.get("stop_target")
        if record.get("false_positive_stop") or target == "distractor":
            return "wrong_instance"
        d = finite_number(record.get("distance_to_goal"))
        if d is not None and d <= config.too_far_factor * success_radius:
            return "stopped_too_far"
        if target in ("other_object", "nothing"):
            return "false_positive_stop"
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
