"""Small fake worlds for the eval tests: a navigable grid with exact 8-connected geodesics."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from r2f.geometry import heading_vector, quaternion_to_yaw
from r2f.sim.base import AgentState
from r2f.types import Action, CameraIntrinsics, Episode, Observation


class GridWorld:
    """Navigable cells ``free[i, j]`` with centres at ``(i * res, 0, j * res)`` (x = i, z = j).

    Geodesics: 8-connected grid graph (edges ``res`` and ``res * sqrt(2)``, no corner
    cutting), exact Dijkstra. ``vectorised`` adds ``navigable_points``.
    """

    def __init__(self, free: NDArray[np.bool_], res: float = 0.1, vectorised: bool = False) -> None:
        self.free = np.asarray(free, dtype=bool)
        self.res = res
        self.calls = 0
        if vectorised:
            self.navigable_points = self._navigable_points
        nx, nz = self.free.shape
        ids = -np.ones(self.free.shape, dtype=np.int64)
        cells = np.argwhere(self.free)
        ids[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
        self._ids, self._cells = ids, cells
        rows, cols, w = [], [], []
        free = self.free
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            i, j = cells[:, 0], cells[:, 1]
            i2, j2 = i + di, j + dj
            ok = (i2 >= 0) & (i2 < nx) & (j2 >= 0) & (j2 < nz)
            i, j, i2, j2 = i[ok], j[ok], i2[ok], j2[ok]
            ok = free[i2, j2]
            if di and dj:
                ok &= free[i2, j] & free[i, j2]  # no corner cutting
            i, j, i2, j2 = i[ok], j[ok], i2[ok], j2[ok]
            d = res * (math.sqrt(2.0) if di and dj else 1.0)
            rows += [ids[i, j], ids[i2, j2]]
            cols += [ids[i2, j2], ids[i, j]]
            w += [np.full(len(i), d)] * 2
        n = len(cells)
        self._graph = csr_matrix(
            (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )

    def _cell(self, p: ArrayLike) -> tuple[int, int]:
        q = np.asarray(p, dtype=np.float64).reshape(3)
        return math.floor(q[0] / self.res + 0.5), math.floor(q[2] / self.res + 0.5)

    def _in(self, i: int, j: int) -> bool:
        return 0 <= i < self.free.shape[0] and 0 <= j < self.free.shape[1]

    def is_navigable(self, p: ArrayLike) -> bool:
        i, j = self._cell(p)
        return self._in(i, j) and bool(self.free[i, j])

    def _navigable_points(self, points: ArrayLike) -> NDArray[np.bool_]:
        return np.array([self.is_navigable(p) for p in np.asarray(points).reshape(-1, 3)])

    def snap_to_navigable(self, p: ArrayLike) -> NDArray[np.float64]:
        q = np.asarray(p, dtype=np.float64).reshape(3)
        c = self._cells * self.res
        k = int(np.argmin((c[:, 0] - q[0]) ** 2 + (c[:, 1] - q[2]) ** 2))
        return np.array([c[k, 0], 0.0, c[k, 1]])

    def geodesic_distance(self, a: ArrayLike, b: ArrayLike) -> float:
        self.calls += 1
        ia, ja = self._cell(self.snap_to_navigable(a))
        dist = dijkstra(self._graph, indices=int(self._ids[ia, ja]))
        best = math.inf
        for t in np.asarray(b, dtype=np.float64).reshape(-1, 3):
            i, j = self._cell(t)
            if self._in(i, j) and self.free[i, j]:
                best = min(best, float(dist[self._ids[i, j]]))
        return best


def open_room(x_m: float, z_m: float, res: float = 0.1, vectorised: bool = False) -> GridWorld:
    """An obstacle-free rectangle [0, x_m] x [0, z_m]."""
    nx, nz = math.floor(x_m / res + 0.5) + 1, math.floor(z_m / res + 0.5) + 1
    return GridWorld(np.ones((nx, nz), dtype=bool), res, vectorised)


class FakeSim(GridWorld):
    """GridWorld plus a point agent that moves 0.25 m (never off the free cells) and turns 15 deg."""

    def __init__(self, free: NDArray[np.bool_], res: float = 0.1) -> None:
        super().__init__(free, res)
        self.state = AgentState(np.zeros(3), 0.0)
        self.intrinsics = CameraIntrinsics.from_hfov(4, 3, 90.0)

    def _obs(self) -> Observation:
        return Observation(
            rgb=np.zeros((3, 4, 3), dtype=np.uint8),
            depth=np.ones((3, 4), dtype=np.float32),
            pose=np.eye(4),
            intrinsics=self.intrinsics,
            agent_position=self.state.position.copy(),
            agent_yaw=self.state.yaw,
        )

    def reset(self, episode: Episode) -> Observation:
        self.state = AgentState(
            np.asarray(episode.start_position, dtype=np.float64).copy(),
            quaternion_to_yaw(episode.start_rotation),
        )
        return self._obs()

    def step(self, action: Action) -> Observation:
        if action == Action.MOVE_FORWARD:
            p = self.state.position + 0.25 * heading_vector(self.state.yaw)
            if self.is_navigable(p):
                self.state.position = p
        elif action == Action.TURN_LEFT:
            self.state.yaw += math.radians(15)
        elif action == Action.TURN_RIGHT:
            self.state.yaw -= math.radians(15)
        return self._obs()

    def agent_state(self) -> AgentState:
        return AgentState(self.state.position.copy(), self.state.yaw)
