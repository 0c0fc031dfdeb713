"""Planning back ends behind one small interface.

Two settings, as in the paper: ``grid`` asks the simulator's shortest-path
planner (the built-in simulator's 5 cm navigable grid searched with Dijkstra, where the paper
used Habitat's navmesh: privileged geometry), ``map`` plans on the agent's own occupancy map
(the robot setting, nothing privileged).
Points are world (3,) arrays on the floor; paths are (N, 3) waypoints.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

GridSource = Callable[[], tuple[NDArray[np.uint8], NDArray[np.float64], float, float]]
"""``() -> (classes (H, W) uint8, origin_xz (2,), resolution, floor_y)`` of the current map."""

if TYPE_CHECKING:
    from r2f.planning.grid_planner import GridPlanner
    from r2f.sim.base import Simulator


class PlannerBackend(abc.ABC):
    """Plans floor paths for the policy; accumulates its own wall time in ``elapsed_s``."""

    name: str = "planner"

    def __init__(self) -> None:
        self.elapsed_s = 0.0

    def plan(
        self, start: NDArray[np.float64], goal: NDArray[np.float64], precise: bool = False
    ) -> NDArray[np.float64] | None:
        """Waypoints (N, 3) from ``start`` (3,) to near ``goal`` (3,), or None if unreachable.

        ``precise`` drops any safety margin the back end keeps, to get as close as the body
        allows (the last metres of an approach to a detected object).
        """
        t0 = time.perf_counter()
        try:
            return self._plan(start, goal, precise)
        finally:
            self.elapsed_s += time.perf_counter() - t0

    def project(self, point: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The reachable floor point (3,) nearest to ``point`` (3,), or None if there is none."""
        t0 = time.perf_counter()
        try:
            return self._project(point)
        finally:
            self.elapsed_s += time.perf_counter() - t0

    def navigable(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether the body fits with its centre at each of ``points`` (M, 3): (M,) bool."""
        t0 = time.perf_counter()
        try:
            pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
            return np.zeros(0, dtype=bool) if len(pts) == 0 else self._navigable(pts)
        finally:
            self.elapsed_s += time.perf_counter() - t0

    def path_lengths(self, start: NDArray[np.float64], goals: NDArray[np.float64]) -> NDArray[np.float64]:
        """Path length (M,) from ``start`` (3,) to each of ``goals`` (M, 3); ``inf`` if unreachable."""
        t0 = time.perf_counter()
        try:
            if len(goals) == 0:
                return np.zeros(0)
            return self._path_lengths(start, goals)
        finally:
            self.elapsed_s += time.perf_counter() - t0

    @abc.abstractmethod
    def _plan(
        self, start: NDArray[np.float64], goal: NDArray[np.float64], precise: bool
    ) -> NDArray[np.float64] | None: ...

    @abc.abstractmethod
    def _project(self, point: NDArray[np.float64]) -> NDArray[np.float64] | None: ...

    @abc.abstractmethod
    def _navigable(self, points: NDArray[np.float64]) -> NDArray[np.bool_]: ...

    @abc.abstractmethod
    def _path_lengths(
        self, start: NDArray[np.float64], goals: NDArray[np.float64]
    ) -> NDArray[np.float64]: ...


class SimulatorPlanner(PlannerBackend):
    """The simulator's own shortest-path planner (planning ``grid``, the paper's setting).

    With ``extra_clearance`` > 0 and a simulator that offers ``planning_navgrid`` (the built-in
    one), paths are planned on a navigable grid for a body that much wider, falling back to the
    plain one where that finds nothing (a doorway narrower than the margin).
    """

    name = "grid"

    def __init__(self, sim: Simulator, extra_clearance: float = 0.0) -> None:
        super().__init__()
        self.sim = sim
        self.extra_clearance = extra_clearance

    def _grids(self, precise: bool) -> list[Any]:
        grids: list[Any] = []
        make = getattr(self.sim, "planning_navgrid", None)
        if self.extra_clearance > 0 and callable(make) and not precise:
            grids.append(make(self.extra_clearance))
        grids.append(self.sim)
        return grids

    def _plan(
        self, start: NDArray[np.float64], goal: NDArray[np.float64], precise: bool
    ) -> NDArray[np.float64] | None:
        for grid in self._grids(precise):
            target = grid.snap_to_navigable(goal)
            path = np.asarray(grid.shortest_path(start, target), dtype=np.float64)
            if len(path):
                return path
        return None

    def _project(self, point: NDArray[np.float64]) -> NDArray[np.float64] | None:
        p = np.asarray(self.sim.snap_to_navigable(point), dtype=np.float64)
        return p if np.all(np.isfinite(p)) else None

    def _navigable(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        many = getattr(self.sim, "navigable_points", None)
        if callable(many):
            return np.asarray(many(points), dtype=bool)
        return np.array([self.sim.is_navigable(p) for p in points], dtype=bool)

    def _path_lengths(self, start: NDArray[np.float64], goals: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([self.sim.geodesic_distance(start, g) for g in goals], dtype=np.float64)


class OccupancyGridPlanner(PlannerBackend):
    """Plans on a 2D navigability grid derived from the agent's own occupancy map.

    ``grid_source`` returns ``(classes (H, W) uint8, origin_xz (2,), resolution, floor_y)``
    for the current map; it is called lazily, at most once per ``refresh()``.
    """

    name = "map"

    def __init__(self, planner: GridPlanner, grid_source: GridSource) -> None:
        super().__init__()
        self.planner = planner
        self.grid_source = grid_source
        self._stale = True
        self._floor_y = 0.0

    def refresh(self) -> None:
        """Mark the grid stale: the map changed since the last plan."""
        self._stale = True

    def _ensure_grid(self) -> None:
        if self._stale:
            classes, origin_xz, resolution, floor_y = self.grid_source()
            self.planner.update(classes, origin_xz, resolution)
            self._floor_y = floor_y
            self._stale = False

    def _lift(self, xz: NDArray[np.float64]) -> NDArray[np.float64]:
        xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        return np.stack([xz[:, 0], np.full(len(xz), self._floor_y), xz[:, 1]], axis=1)

    def _plan(
        self, start: NDArray[np.float64], goal: NDArray[np.float64], precise: bool
    ) -> NDArray[np.float64] | None:
        self._ensure_grid()
        path = self.planner.plan(np.asarray(start)[[0, 2]], np.asarray(goal)[[0, 2]])
        return None if path is None else self._lift(path)

    def _project(self, point: NDArray[np.float64]) -> NDArray[np.float64] | None:
        self._ensure_grid()
        xz = self.planner.nearest_traversable(np.asarray(point)[[0, 2]])
        return None if xz is None else self._lift(xz)[0]

    def _navigable(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        self._ensure_grid()
        return self.planner.traversable(points[:, [0, 2]])

    def _path_lengths(self, start: NDArray[np.float64], goals: NDArray[np.float64]) -> NDArray[np.float64]:
        self._ensure_grid()
        return np.asarray(
            self.planner.path_lengths(np.asarray(start)[[0, 2]], np.asarray(goals)[:, [0, 2]]),
            dtype=np.float64,
        )
