"""Episode metrics: success, SPL, path length, distance to goal, steps, wall time.

Each metric is a small function tested on its own; :class:`EpisodeMetrics`
is the per-episode accumulator that the runner feeds step by step.

Definitions (paper, Sections III-A and IV):

* **success**: STOP issued at step ``t <= T_max`` and the agent's planar (XZ)
  distance to the nearest goal centre ``<= delta`` (1.5 m). The Habitat
  variant (``success_mode="view_points"``) uses the distance to the nearest
  goal view point, geodesic when a simulator is given, with a strict ``<``.
* **SPL**: ``S * L* / max(L, L*)`` with ``L`` the executed planar path length
  and ``L*`` the geodesic distance from the start to the nearest navigable
  point within ``delta`` (planar) of a goal centre (:func:`optimal_path_length`);
  with ``success_mode="view_points"``, Habitat's: to the nearest view point.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.checks import Checked, ranged
from r2f.eval.outcomes import OutcomeConfig, category_key, target_category_keys
from r2f.geometry import planar_path_length as path_length
from r2f.types import Action, Episode, Goal

__all__ = [
    "AUTHORS_CODE_METRICS",
    "HABITAT_METRICS",
    "PAPER_METRICS",
    "EpisodeMetrics",
    "EpisodeMetricsResult",
    "GridOracle",
    "MetricsConfig",
    "NavigationOracle",
    "false_positive_stop",
    "geodesic_distance_to_points",
    "goal_positions",
    "is_success",
    "navigation_oracle",
    "optimal_path_length",
    "path_length",
    "phase_steps",
    "planar_distance",
    "planar_distance_to_goals",
    "spl",
    "success_points",
    "view_point_positions",
]


@dataclass(frozen=True)
class MetricsConfig(Checked):
    """Thresholds of the episode metrics.

    Attributes:
        success_radius: delta, metres; planar distance to a goal centre (or
            distance to a view point) that counts as reached. Paper: 1.5 m.
        max_steps: T_max, the step budget; STOP must come at step <= T_max.
            Paper: 1000; the project's evaluations use 500.
        success_mode: ``"planar"`` (paper: planar distance to goal centres) or
            ``"view_points"`` (Habitat: distance to the nearest view point,
            geodesic when a simulator is available, strict ``<``).
        require_stop: whether success needs an explicit STOP (paper and Habitat:
            yes; the authors' released code: no, the final position decides).
        success_point_spacing: grid spacing (m) at which the disc of radius
            ``success_radius`` around each goal is sampled for navigable points
            when computing ``L*`` (:func:`optimal_path_length`).
        outcomes: thresholds of the per-episode outcome classes
            (:mod:`r2f.eval.outcomes`).
        blocked_motion: metres; a MOVE_FORWARD after which the agent stands less than this
            (planar) from where it stood counts in ``blocked_forward_steps`` (half the
            project's 0.25 m step: a step that slid along an obstacle for half its length or
            more moved the agent and is not counted).
    """

    success_radius: float = ranged(1.5, gt=0.0, le=100.0)
    max_steps: int = ranged(1000, ge=1, le=10**7)
    success_mode: Literal["planar", "view_points"] = "planar"
    require_stop: bool = True
    success_point_spacing: float = ranged(0.1, gt=0.0, le=10.0)
    outcomes: OutcomeConfig = field(default_factory=OutcomeConfig)
    blocked_motion: float = ranged(0.125, ge=0.0, le=100.0)


PAPER_METRICS = MetricsConfig()
"""The paper's protocol: STOP within 1000 steps, planar distance <= 1.5 m."""

HABITAT_METRICS = MetricsConfig(success_radius=0.1, max_steps=500, success_mode="view_points")
"""habitat-lab ObjectNav: STOP, geodesic distance to a view point < 0.1 m, 500 steps."""

AUTHORS_CODE_METRICS = MetricsConfig(success_mode="view_points", require_stop=False)
"""The authors' released code: final planar distance < 1.5 m to any view point, no STOP needed."""


@runtime_checkable
class NavigationOracle(Protocol):
    """The part of :class:`r2f.sim.base.Simulator` that the metrics need."""

    def geodesic_distance(self, a: ArrayLike, b: ArrayLike) -> float:
        """Shortest path length (m) from ``a`` (3,) to the nearest of ``b`` (3,) or (N, 3); inf if none."""
        ...

    def snap_to_navigable(self, p: ArrayLike) -> NDArray[np.float64]:
        """Nearest navigable floor point (3,) to ``p`` (3,)."""
        ...

    def is_navigable(self, p: ArrayLike) -> bool:
        """Whether the agent's body fits at floor point ``p`` (3,)."""
        ...


class GridOracle:
    """:class:`NavigationOracle` over a :class:`r2f.sim.navigation.NavGrid` that answers
    one-to-many geodesic queries (hundreds of success points per goal) with the
    grid's own values, pre-filtering the targets with one distance field."""

    def __init__(self, grid: Any) -> None:
        self.grid = grid
        self._largest: NDArray[np.int64] | None = None

    def geodesic_distance(self, a: ArrayLike, b: ArrayLike) -> float:
        """The grid's own ``geodesic_distance`` (grid or smoothed mode), asked only about
        the targets that can matter: those whose grid distance, read from one
        distance field, is within 10 % (+ 3 cells) of the best."""
        targets = np.asarray(b, dtype=np.float64).reshape(-1, 3)
        if len(targets) == 0:
            return math.inf
        g = self.grid
        nav = np.asarray(g.navigable_points(targets), dtype=bool)
        keep = [targets[~nav]]  # off-grid targets: left to the grid's snapping
        if nav.any():
            on = targets[nav]
            cells = g.world_to_cell(on)
            d = g.distance_field(a)[cells[:, 0], cells[:, 1]]
            best = float(d.min())
            if math.isfinite(best):
                keep.append(on[d <= best * 1.10 + 3.0 * float(g.resolution)])
        cand = np.concatenate(keep)
        if len(cand) == 0:
            return math.inf
        return float(g.geodesic_distance(a, cand))

    def snap_to_navigable(self, p: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(self.grid.snap_to_navigable(p), dtype=np.float64)

    def is_navigable(self, p: ArrayLike) -> bool:
        return bool(self.grid.is_navigable(p))

    def navigable_points(self, points: ArrayLike) -> NDArray[np.bool_]:
        return np.asarray(self.grid.navigable_points(points), dtype=bool)

    def sample_largest_component(self, rng: np.random.Generator) -> NDArray[np.float64]:
        """A navigable cell centre (3,) of the largest connected component, uniformly."""
        g = self.grid
        if self._largest is None:
            self._largest = np.argwhere(g.components == g.largest_component)
            if len(self._largest) == 0:
                raise ValueError("the scene has no navigable floor")
        cell = self._largest[int(rng.integers(len(self._largest)))]
        return np.asarray(g.cell_to_world(cell[None])[0], dtype=np.float64)


def navigation_oracle(sim: NavigationOracle) -> NavigationOracle:
    """The fastest oracle for ``sim``: a :class:`GridOracle` over its current ``navgrid``
    (the built-in simulator) when it has one, else ``sim`` itself."""
    if isinstance(sim, GridOracle):
        return sim
    try:
        grid = getattr(sim, "navgrid", None)
    except Exception:  # no scene loaded yet
        grid = None
    needed = ("distance_field", "world_to_cell", "navigable_points")
    if grid is not None and all(hasattr(grid, a) for a in needed):
        return GridOracle(grid)
    return sim


# --------------------------------------------------------------------------- small units


def goal_positions(goals: Sequence[Goal] | ArrayLike) -> NDArray[np.float64]:
    """(N, 3) goal centres of ``goals`` (a list of :class:`Goal` or an array (N, 3) / (3,))."""
    if isinstance(goals, Sequence) and goals and isinstance(goals[0], Goal):
        pts = np.stack([np.asarray(g.position, dtype=np.float64) for g in goals])  # type: ignore[union-attr]
    else:
        pts = np.asarray(goals, dtype=np.float64)
        if pts.size == 0:
            return np.zeros((0, 3))
        pts = pts.reshape(-1, 3)
    return pts


def view_point_positions(goals: Sequence[Goal]) -> NDArray[np.float64]:
    """(M, 3) positions of every view point of ``goals`` (goals without view points add none)."""
    parts: list[NDArray[np.float64]] = []
    for g in goals:
        vps = getattr(g, "view_points", None) or []
        parts.extend(np.asarray(vp.position, dtype=np.float64) for vp in vps)
    return np.stack(parts) if parts else np.zeros((0, 3))


def planar_distance(a: ArrayLike, b: ArrayLike) -> float:
    """Distance (m) between the floor-plane (XZ) projections of points ``a`` (3,) and ``b`` (3,)."""
    pa = np.asarray(a, dtype=np.float64).reshape(3)
    pb = np.asarray(b, dtype=np.float64).reshape(3)
    return float(math.hypot(pa[0] - pb[0], pa[2] - pb[2]))


def planar_distance_to_goals(position: ArrayLike, goals: Sequence[Goal] | ArrayLike) -> float:
    """Planar (XZ) distance (m) from ``position`` (3,) to the nearest goal centre; inf without goals."""
    pts = goal_positions(goals)
    if len(pts) == 0:
        return math.inf
    p = np.asarray(position, dtype=np.float64).reshape(3)
    return float(np.min(np.hypot(pts[:, 0] - p[0], pts[:, 2] - p[2])))


def geodesic_distance_to_points(sim: NavigationOracle, position: ArrayLike, points: ArrayLike) -> float:
    """Geodesic distance (m) from ``position`` (3,) to the nearest of ``points`` (N, 3); inf if none."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return math.inf
    return float(sim.geodesic_distance(np.asarray(position, dtype=np.float64), pts))


def is_success(
    stopped: bool,
    stop_step: int | None,
    distance: float,
    config: MetricsConfig = PAPER_METRICS,
    *,
    strict: bool = False,
) -> bool:
    """Success test.

    Args:
        stopped: whether STOP was issued.
        stop_step: 1-based index of the STOP action (``None`` if none).
        distance: the distance that decides (planar to goal centre, or to a view point).
        config: radius, step budget and whether STOP is required.
        strict: use ``distance < radius`` (Habitat) instead of ``<=`` (paper).
    """
    if config.require_stop:
        if not stopped or stop_step is None or stop_step > config.max_steps:
            return False
    close = distance < config.success_radius if strict else distance <= config.success_radius
    return bool(close)


def spl(success: bool, optimal: float, length: float) -> float:
    """Success weighted by path length: ``S * L* / max(L, L*)``.

    ``0`` when not successful or ``L*`` is not finite; ``1`` when ``L = L* = 0``.
    """
    if not success or not math.isfinite(optimal):
        return 0.0
    denom = max(length, optimal)
    if denom <= 0.0:
        return 1.0
    return float(optimal / denom)


def false_positive_stop(
    stopped: bool,
    success: bool,
    position: ArrayLike,
    distractors: ArrayLike,
    radius: float = 1.5,
) -> bool:
    """VLN false-positive stop: STOP issued, not a success, and the agent within
    ``radius`` (planar, ``<=``) of a distractor: a non-target instance of the
    target's category, given as centres (N, 3) (none: never a false positive)."""
    if not stopped or success:
        return False
    if len(np.asarray(distractors).reshape(-1, 3)) == 0:
        return False
    return planar_distance_to_goals(position, distractors) <= radius


class InstanceLike(Protocol):
    """What :func:`scene_distractors` reads of a scene object (:class:`r2f.scene.model.SceneObject` fits)."""

    object_id: str
    category: str
    center: NDArray[np.float64]


def scene_distractors(objects: Sequence[InstanceLike], episode: Episode) -> NDArray[np.float64]:
    """Centres (N, 3) of the scene's non-goal instances of the episode's target category.

    Read from the house alone, never from fields only this project's episode generator
    writes: an object is an instance of the target category when its type matches
    (ignoring case and separators) the episode's ``object_category``, a goal's
    ``object_category``, or the type of a goal instance found in the scene by
    ``object_id``; it is a distractor when its ``object_id`` is no goal's.
    """
    goal_ids = {str(g.object_id) for g in episode.goals}
    keys = target_category_keys(objects, episode)
    centres = [
        np.asarray(o.center, dtype=np.float64).reshape(3)
        for o in objects
        if str(o.object_id) not in goal_ids and category_key(o.category) in keys
    ]
    return np.stack(centres) if centres else np.zeros((0, 3))


def _disc_offsets(radius: float, spacing: float) -> NDArray[np.float64]:
    n = math.floor(radius / spacing + 1e-9)
    r = np.arange(-n, n + 1, dtype=np.float64) * spacing
    dx, dz = np.meshgrid(r, r, indexing="ij")
    keep = np.hypot(dx, dz) <= radius + 1e-9
    return np.stack([dx[keep], dz[keep]], axis=-1)


def success_points(
    sim: NavigationOracle,
    goals: Sequence[Goal] | ArrayLike,
    radius: float = 1.5,
    spacing: float = 0.1,
) -> NDArray[np.float64]:
    """Navigable floor points (M, 3) within planar ``radius`` of some goal centre.

    The disc around each goal centre is sampled on a ``spacing`` grid at the
    floor height of the goal's nearest navigable point (a goal with none
    within the simulator's snapping range adds no points); a simulator with a
    vectorised ``navigable_points(points (N, 3)) -> (N,) bool`` (as
    :class:`r2f.sim.navigation.NavGrid`) is used through it, otherwise
    ``is_navigable`` is called per point.
    """
    pts = goal_positions(goals)
    offsets = _disc_offsets(radius, spacing)
    out = []
    for g in pts:
        try:
            floor_y = float(np.asarray(sim.snap_to_navigable(g), dtype=np.float64).reshape(3)[1])
        except ValueError:
            continue
        cand = np.empty((len(offsets), 3))
        cand[:, 0] = g[0] + offsets[:, 0]
        cand[:, 1] = floor_y
        cand[:, 2] = g[2] + offsets[:, 1]
        mask_fn: Callable[[NDArray[np.float64]], Any] | None = getattr(sim, "navigable_points", None)
        if mask_fn is not None:
            mask = np.asarray(mask_fn(cand), dtype=bool).reshape(len(cand))
        else:
            mask = np.fromiter((bool(sim.is_navigable(c)) for c in cand), dtype=bool, count=len(cand))
        out.append(cand[mask])
    return np.concatenate(out) if out else np.zeros((0, 3))


def optimal_path_length(
    sim: NavigationOracle,
    start: ArrayLike,
    goals: Sequence[Goal] | ArrayLike,
    radius: float = 1.5,
    spacing: float = 0.1,
    points: NDArray[np.float64] | None = None,
) -> float:
    """L*: geodesic distance (m) from ``start`` (3,) to the nearest navigable point within
    planar ``radius`` of a goal; 0 when the start already is within it; inf when unreachable.

    ``points`` (M, 3) may pass precomputed :func:`success_points`.
    """
    if planar_distance_to_goals(start, goals) <= radius:
        return 0.0
    if points is None:
        points = success_points(sim, goals, radius, spacing)
    return geodesic_distance_to_points(sim, start, points)


# --------------------------------------------------------------------------- accumulator


@dataclass
class EpisodeMetricsResult:
    """Metrics of one finished episode.

    Attributes:
        success: see :func:`is_success` (mode from the config).
        spl: see :func:`spl`.
        steps: actions taken, STOP included.
        stopped: whether STOP was issued.
        stop_step: 1-based index of the STOP action, or ``None``.
        path_length: executed planar path length (m).
        optimal_path_length: L* (m); ``inf`` if unreachable, ``nan`` if unknown.
        distance_to_goal: final planar distance to the nearest goal centre (m).
        geodesic_distance_to_goal: final geodesic distance to the success region
            (navigable points within the radius of a goal; 0 inside it), when a
            simulator was given.
        view_point_success: the Habitat-style success, when goals have view points.
        false_positive_stop: VLN only (distractors given), see :func:`false_positive_stop`.
        episode_s: wall time from ``on_reset`` to ``finalize`` (s).
        mean_step_ms: ``episode_s`` / ``steps`` in milliseconds (0 without steps).
        turn_steps: TURN_LEFT and TURN_RIGHT actions (steps that add no path length but
            spend the step budget).
        blocked_forward_steps: MOVE_FORWARD actions that moved the agent less than
            ``MetricsConfig.blocked_motion`` (bumps into obstacles; habitat-lab's
            ``collisions`` count, from positions, so any simulator or robot log gives it).
    """

    success: bool
    spl: float
    steps: int
    stopped: bool
    stop_step: int | None
    path_length: float
    optimal_path_length: float
    distance_to_goal: float
    geodesic_distance_to_goal: float | None = None
    view_point_success: bool | None = None
    false_positive_stop: bool | None = None
    episode_s: float = 0.0
    mean_step_ms: float = 0.0
    turn_steps: int = 0
    blocked_forward_steps: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (non-finite floats become ``None``)."""
        d = asdict(self)
        extra = d.pop("extra")
        for k, v in list(d.items()):
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        d.update(extra)
        return d


class EpisodeMetrics:
    """Per-episode accumulator: ``on_reset``, then ``on_step`` per action, then ``finalize``.

    Args:
        goals: the episode's goal instances (or centres (N, 3)).
        config: thresholds (:class:`MetricsConfig`).
        sim: optional navigation oracle for L* and geodesic distances.
        distractors: (N, 3) centres of same-category non-target instances (VLN).
        clock: seconds clock (injectable for tests).
    """

    def __init__(
        self,
        goals: Sequence[Goal] | ArrayLike,
        config: MetricsConfig = PAPER_METRICS,
        sim: NavigationOracle | None = None,
        distractors: ArrayLike | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.config = config
        self.sim = sim
        self.clock = clock
        self._goals = goals
        self._centres = goal_positions(goals)
        if len(self._centres) == 0:
            raise ValueError("EpisodeMetrics needs at least one goal")
        self._view_points = (
            view_point_positions(goals)  # type: ignore[arg-type]
            if isinstance(goals, Sequence) and goals and isinstance(goals[0], Goal)
            else np.zeros((0, 3))
        )
        if config.success_mode == "view_points" and len(self._view_points) == 0:
            raise ValueError(
                "success_mode='view_points' needs goals with view points (add them with "
                "r2f.eval.view_points.add_view_points or 'r2f episodes view-points')"
            )
        self._distractors = None if distractors is None else goal_positions(distractors)
        self._success_pts: NDArray[np.float64] | None = None
        self._oracle: NavigationOracle | None = None
        self._positions: list[NDArray[np.float64]] = []
        self._steps = 0
        self._turns = 0
        self._blocked = 0
        self._stop_step: int | None = None
        self._t0: float | None = None
        self._optimal = math.nan

    @classmethod
    def for_episode(
        cls,
        episode: Episode,
        config: MetricsConfig = PAPER_METRICS,
        sim: NavigationOracle | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> EpisodeMetrics:
        """Accumulator for ``episode``.

        Distractors (for ``false_positive_stop``) come from the house the simulator has
        loaded when it has one (``sim.scene.objects``, see :func:`scene_distractors`): a
        VLN episode then always gets a true/false value, and an ObjectNav episode one
        only when the house has non-goal instances of its category. Without a scene,
        a VLN episode's ``info["distractors"]`` (centres under ``"position"``) are used.
        """
        scene = getattr(sim, "scene", None)
        objects = getattr(scene, "objects", None)
        distractors = None
        if objects is not None:
            found = scene_distractors(objects, episode)
            if episode.instruction_text is not None or len(found):
                distractors = found
        elif episode.instruction_text is not None and isinstance(episode.info.get("distractors"), list):
            dis = episode.info["distractors"]
            distractors = np.asarray([d["position"] for d in dis], dtype=np.float64).reshape(-1, 3)
        return cls(episode.goals, config, sim, distractors, clock)

    def _nav(self) -> NavigationOracle:
        if self._oracle is None:
            assert self.sim is not None
            self._oracle = navigation_oracle(self.sim)
        return self._oracle

    def _points(self) -> NDArray[np.float64]:
        if self._success_pts is None:
            self._success_pts = success_points(
                self._nav(), self._centres, self.config.success_radius, self.config.success_point_spacing
            )
        return self._success_pts

    def on_reset(self, position: ArrayLike, optimal_path_length: float | None = None) -> None:
        """Start the episode at ``position`` (3,); ``optimal_path_length`` overrides L*.

        Without it, L* is computed through the simulator when one was given
        (else it stays unknown, ``nan``, and SPL is 0).
        """
        p = np.asarray(position, dtype=np.float64).reshape(3).copy()
        self._positions = [p]
        self._steps = 0
        self._turns = 0
        self._blocked = 0
        self._stop_step = None
        self._t0 = self.clock()
        self._oracle = None  # the simulator may have loaded another scene
        self._success_pts = None
        if optimal_path_length is not None:
            self._optimal = float(optimal_path_length)
        elif self.sim is not None and self.config.success_mode == "view_points":
            # Habitat's L*: the geodesic distance to the nearest view point.
            self._optimal = geodesic_distance_to_points(self._nav(), p, self._view_points)
        elif self.sim is not None:
            r = self.config.success_radius
            if planar_distance_to_goals(p, self._centres) <= r:
                self._optimal = 0.0
            else:
                self._optimal = geodesic_distance_to_points(self._nav(), p, self._points())
        else:
            self._optimal = math.nan

    @property
    def optimal_path_length(self) -> float:
        """L* of the episode (m), known after :meth:`on_reset`; ``nan`` when unknown."""
        return self._optimal

    def on_step(self, position: ArrayLike, action: Action | int) -> None:
        """Record one action and the agent's ``position`` (3,) after it."""
        if self._t0 is None:
            raise RuntimeError("on_step before on_reset")
        if self._stop_step is not None:
            raise RuntimeError(f"on_step after STOP (at step {self._stop_step})")
        self._steps += 1
        here = np.asarray(position, dtype=np.float64).reshape(3).copy()
        a = Action(action)
        if (
            a == Action.MOVE_FORWARD
            and planar_distance(here, self._positions[-1]) < self.config.blocked_motion
        ):
            self._blocked += 1
        elif a in (Action.TURN_LEFT, Action.TURN_RIGHT):
            self._turns += 1
        self._positions.append(here)
        if a == Action.STOP:
            self._stop_step = self._steps

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def positions(self) -> NDArray[np.float64]:
        """(T + 1, 3) positions so far, the start included."""
        return np.stack(self._positions) if self._positions else np.zeros((0, 3))

    def finalize(self, stopped: bool | None = None, **extra: Any) -> EpisodeMetricsResult:
        """Compute the episode's metrics.

        Args:
            stopped: whether STOP was issued; by default, whether a STOP action
                reached :meth:`on_step`. ``stopped=True`` without a recorded STOP
                counts the last step as the STOP.
            extra: added to the result's dict (e.g. ``episode_id``).
        """
        if self._t0 is None:
            raise RuntimeError("finalize before on_reset")
        elapsed = self.clock() - self._t0
        stop_step = self._stop_step
        if stopped is None:
            stopped = stop_step is not None
        elif stopped and stop_step is None:
            stop_step = self._steps
        elif not stopped:
            stop_step = None
        cfg = self.config
        final = self._positions[-1]
        d_planar = planar_distance_to_goals(final, self._centres)
        geo: float | None = None
        if self.sim is not None:
            geo = (
                0.0
                if d_planar <= cfg.success_radius
                else geodesic_distance_to_points(self._nav(), final, self._points())
            )
        vp_success: bool | None = None
        if len(self._view_points):
            if self.sim is not None:
                d_vp = geodesic_distance_to_points(self._nav(), final, self._view_points)
            else:
                d_vp = planar_distance_to_goals(final, self._view_points)
            vp_success = is_success(stopped, stop_step, d_vp, cfg, strict=True)
        if cfg.success_mode == "view_points":
            assert vp_success is not None
            success = vp_success
        else:
            success = is_success(stopped, stop_step, d_planar, cfg)
        length = path_length(self.positions)
        optimal = self._optimal
        fp = None
        if self._distractors is not None:
            fp = false_positive_stop(stopped, success, final, self._distractors, cfg.success_radius)
        return EpisodeMetricsResult(
            success=success,
            spl=spl(success, optimal, length) if math.isfinite(optimal) else 0.0,
            steps=self._steps,
            stopped=bool(stopped),
            stop_step=stop_step,
            path_length=length,
            optimal_path_length=optimal,
            distance_to_goal=d_planar,
            geodesic_distance_to_goal=geo,
            view_point_success=vp_success,
            false_positive_stop=fp,
            episode_s=float(elapsed),
            mean_step_ms=1000.0 * elapsed / self._steps if self._steps else 0.0,
            turn_steps=self._turns,
            blocked_forward_steps=self._blocked,
            extra=dict(extra),
        )


PHASE_OF_MODE: Mapping[str, str] = {
    "select_goal": "steps_exploring",
    "track_goal": "steps_exploring",
    "approach": "steps_approaching",
    "verify": "steps_verifying",
}
"""Policy mode (:class:`r2f.policy.types.Mode` value) -> the record field its steps count in."""


def phase_steps(modes: Sequence[str]) -> dict[str, int]:
    """Steps per phase of an episode from the policy's per-action modes
    (``PolicyTrace.modes``): ``steps_exploring`` (choosing and driving to frontier goals, the
    initial spin and recoveries included), ``steps_approaching`` (driving to a detected
    candidate) and ``steps_verifying`` (R2F-VLN's landmark sweep and look-around)."""
    out = dict.fromkeys(("steps_exploring", "steps_approaching", "steps_verifying"), 0)
    for m in modes:
        key = PHASE_OF_MODE.get(m)
        if key is not None:
            out[key] += 1
    return out
