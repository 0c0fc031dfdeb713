"""The ``Simulator`` seam: what a navigation agent may ask of its world.

A real robot offers the same methods except the path-planning ones, which the
agent only uses with planning ``grid`` (the paper's setting, on Habitat's navmesh there).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.types import Action, CameraIntrinsics, Episode, Observation


@dataclass
class AgentState:
    """Agent base pose: ``position`` (3,) on the floor and heading ``yaw`` (radians)."""

    position: NDArray[np.float64]
    yaw: float


@runtime_checkable
class Simulator(Protocol):
    """A posed RGB-D world the agent acts in (see :mod:`r2f.types` for conventions)."""

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Camera intrinsics of every observation."""
        ...

    def reset(self, episode: Episode) -> Observation:
        """Load the episode's scene, place the agent at its start; first frame."""
        ...

    def step(self, action: Action) -> Observation:
        """Apply one discrete action (STOP leaves the agent in place); next frame."""
        ...

    def agent_state(self) -> AgentState:
        """Current agent base pose."""
        ...

    def geodesic_distance(self, a: ArrayLike, b: ArrayLike) -> float:
        """Shortest navigable path length (m) from ``a`` (3,) to the nearest of ``b`` (3,) or (N, 3).

        ``inf`` when no target is reachable.
        """
        ...

    def shortest_path(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """Waypoints (N, 3) on the floor from ``a`` to ``b``, both ends included; empty if unreachable."""
        ...

    def snap_to_navigable(self, p: ArrayLike) -> NDArray[np.float64]:
        """Nearest navigable floor point (3,) to ``p`` (3,)."""
        ...

    def is_navigable(self, p: ArrayLike) -> bool:
        """Whether the agent's body fits at floor point ``p`` (3,)."""
        ...
