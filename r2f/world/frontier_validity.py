"""Which frontier regions are navigation goals: the body must be able to get there.

A frontier region's centroid is a point in the air at the free/unknown boundary; the policy
drives to its navigable projection. A frontier seen through a window (outside the house) or over
a piece of furniture (the unknown floor behind a sofa) still projects onto the floor -- onto the
inside of the wall or the near side of the sofa -- and would pull the agent to a spot from which
nothing new can be reached. The test here is geometric and uses only the agent's own map: the
straight floor segment from the navigable projection to the centroid must not cross a mapped
obstacle (an occupied column of the navigability grid, :meth:`OccupancyMap.navigability_2d`)
and come out on its other side. A window's sill wall, a wall seen past an opening's edge, a
sofa's back all block it; an open doorway, a corridor's end, the unknown part of a room and a
centroid right above furniture (the segment ends on the obstacle) do not: counting a segment that
ends on an obstacle as blocked would drop real frontiers above sideboards.

A straight segment is a poor proxy where the projection is the simulator's nearest navigable
point (possibly in a room the own map has not seen). :func:`connected_to_agent` asks the
topological question instead: is the region's free side joined to the agent's known free floor
by FREE columns of the own map? Free air seen through a window is cut off by the wall's occupied
columns; a doorway, a corridor's end or the unseen part of a room is joined to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from r2f.checks import Checked, ranged
from r2f.mapping.occupancy import VoxelClass

__all__ = ["FrontierValidityConfig", "connected_floor_frontiers", "connected_to_agent", "segments_blocked"]


@dataclass
class FrontierValidityConfig(Checked):
    """Settings of the frontier reachability test (module docstring)."""

    enabled: bool = False
    """Skip frontier regions whose projection-to-centroid floor segment crosses a mapped obstacle
    (they stay available to the relaxed last-resort selection before terminating). Off: no
    measurable gain, and with the inside candidates blocked the agent can fall back to circling
    window frontiers (benchmarks/RESULTS.md, "Tried and not adopted")."""
    sample_step: float = ranged(0.05, gt=0.0, le=10.0)
    """Spacing (m) of the samples along each segment: half the 0.1 m voxel, so a one-voxel wall
    is never stepped over."""
    connected: bool = False
    """Goals must be joined to the agent by its own map (:func:`connected_to_agent`): a frontier
    region qualifies when one of its voxels stands in a FREE column of the navigability grid that
    a 4-connected path of FREE columns links to the agent. A frontier seen through a window lies in
    free air outside, cut off by the wall's occupied sill columns; one in a doorway, at a
    corridor's end or in the unseen part of a room is joined to the agent's floor. When no region
    qualifies, the nearest joined 2D floor frontier (:func:`connected_floor_frontiers`) is the
    goal at once -- a flat free/unknown boundary at the depth range has no 3D frontier voxels
    (k_u = 3) -- and only then the old last resorts (look around, every region, any floor
    frontier): a room seen through a window may still be reachable by a door not yet mapped.
    On in the preset ``ours`` (the default, :mod:`r2f.config`), for every frontier policy
    (benchmarks/RESULTS.md)."""
    agent_radius: float = ranged(0.5, ge=0.0, le=10.0)
    """FREE columns within this distance (m) of the agent seed its component: the floor right
    below the camera can be unobserved, so the agent's own column may be UNKNOWN (the body's
    radius plus a margin; set a priori, not tuned)."""
    min_unknown_area: float = ranged(1.0, ge=0.0, le=1e6)
    """A 2D floor frontier cell counts for the ``connected`` fallback only when its unknown
    neighbour belongs to an unknown area of at least this size (m²): the pockets behind furniture
    and in corners are not worth a walk (a square metre: a small room's worth; set a priori,
    not tuned)."""


def connected_to_agent(
    classes: NDArray[np.integer],
    origin_xz: NDArray[np.float64],
    resolution: float,
    agent_position: NDArray[np.float64],
    points: NDArray[np.float64],
    owners: NDArray[np.integer],
    n_owners: int,
    agent_radius: float,
) -> NDArray[np.bool_]:
    """Whether each owner (a frontier region) has a point in a FREE grid column that 4-connected
    FREE columns join to a FREE column within ``agent_radius`` of the agent.

    Args:
        classes: (nx, nz) :class:`VoxelClass` grid; cell (i, j) spans x in
            ``origin_xz[0] + [i, i+1) * resolution`` and likewise z.
        origin_xz: (2,) world (x, z) of the corner of cell (0, 0).
        resolution: cell size (m).
        agent_position: (3,) world position of the agent (x and z used).
        points: (N, 3) world points (the regions' frontier voxels; x and z used).
        owners: (N,) index in ``[0, n_owners)`` of the owner of each point.
        n_owners: number of owners.
        agent_radius: FREE cells whose centre lies within this distance (m) of the agent seed
            its component.

    Returns:
        (n_owners,) bool; all False when no FREE cell lies near the agent (nothing is known).
    """
    if not agent_radius >= 0:
        raise ValueError(f"agent_radius must be >= 0, got {agent_radius}")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, [0, 2]]
    own = np.asarray(owners, dtype=np.int64).reshape(-1)
    if len(pts) != len(own):
        raise ValueError(f"points and owners differ in length: {len(pts)} and {len(own)}")
    if len(own) and (own.min() < 0 or own.max() >= n_owners):
        raise ValueError(f"owners must lie in [0, {n_owners})")
    out = np.zeros(n_owners, dtype=bool)
    if classes.size == 0 or len(pts) == 0:
        return out
    free = np.asarray(classes) == VoxelClass.FREE
    labels, agent_component = _agent_component(free, origin_xz, resolution, agent_position, agent_radius)
    if not agent_component.any():
        return out
    cells, inside = _grid_cells(pts, origin_xz, resolution, free.shape)
    hit = np.zeros(len(pts), dtype=bool)
    ci = cells[inside]
    hit[inside] = agent_component[labels[ci[:, 0], ci[:, 1]]]  # label 0 (not FREE) is never set
    out[np.unique(own[hit])] = True
    return out


def _grid_cells(
    points_xz: NDArray[np.float64], origin_xz: NDArray[np.float64], resolution: float, shape: tuple[int, ...]
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Grid cells (..., 2) of world (x, z) points (..., 2) and whether each lies inside a grid of
    ``shape`` (nx, nz) whose cell (0, 0) has its corner at ``origin_xz``."""
    cells = np.floor((points_xz - np.asarray(origin_xz, dtype=np.float64)) / resolution).astype(np.int64)
    nx, nz = shape[0], shape[1]
    inside = (cells[..., 0] >= 0) & (cells[..., 0] < nx) & (cells[..., 1] >= 0) & (cells[..., 1] < nz)
    return cells, inside


def _agent_component(
    free: NDArray[np.bool_],
    origin_xz: NDArray[np.float64],
    resolution: float,
    agent_position: NDArray[np.float64],
    agent_radius: float,
) -> tuple[NDArray[np.int32], NDArray[np.bool_]]:
    """4-connected labels of the FREE cells and, per label, whether it holds a FREE cell within
    ``agent_radius`` of the agent (label 0, not FREE, never does)."""
    if not agent_radius >= 0:
        raise ValueError(f"agent_radius must be >= 0, got {agent_radius}")
    labels, n = ndimage.label(free)  # 4-connectivity: no diagonal leak between wall cells
    component = np.zeros(n + 1, dtype=bool)
    origin = np.asarray(origin_xz, dtype=np.float64)
    nx, nz = free.shape
    a = np.asarray(agent_position, dtype=np.float64).reshape(3)[[0, 2]]
    r_cells = int(np.ceil(agent_radius / resolution)) + 1
    ca = _grid_cells(a, origin, resolution, free.shape)[0]
    i0, i1 = max(ca[0] - r_cells, 0), min(ca[0] + r_cells + 1, nx)
    j0, j1 = max(ca[1] - r_cells, 0), min(ca[1] + r_cells + 1, nz)
    if i0 < i1 and j0 < j1:
        ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
        centres = origin + (np.stack([ii, jj], axis=-1) + 0.5) * resolution
        near = np.linalg.norm(centres - a, axis=-1) <= agent_radius
        component[labels[i0:i1, j0:j1][near & free[i0:i1, j0:j1]]] = True
    component[0] = False
    return labels, component


def connected_floor_frontiers(
    classes: NDArray[np.integer],
    origin_xz: NDArray[np.float64],
    resolution: float,
    agent_position: NDArray[np.float64],
    agent_radius: float,
    min_unknown_area: float,
) -> NDArray[np.float64]:
    """Classic 2D frontier cells that the agent can walk to by its own map: FREE cells joined to
    the agent (as in :func:`connected_to_agent`) with a 4-neighbour in an UNKNOWN area of at least
    ``min_unknown_area`` (m², 4-connected; the grid's border counts as unknown beyond it, so
    the open outside is always large). Returns (K, 2) world (x, z) of the cell centres."""
    if classes.size == 0:
        return np.zeros((0, 2))
    g = np.asarray(classes)
    free = g == VoxelClass.FREE
    labels, agent_component = _agent_component(free, origin_xz, resolution, agent_position, agent_radius)
    if not agent_component.any():
        return np.zeros((0, 2))
    unknown = np.pad(g == VoxelClass.UNKNOWN, 1, constant_values=True)
    u_labels, n_u = ndimage.label(unknown)
    areas = np.bincount(u_labels.reshape(-1), minlength=n_u + 1).astype(np.float64) * resolution**2
    large = areas >= min_unknown_area
    large[0] = False
    big = large[u_labels]
    border = big[:-2, 1:-1] | big[2:, 1:-1] | big[1:-1, :-2] | big[1:-1, 2:]
    cells = np.argwhere(agent_component[labels] & border)
    return np.asarray(origin_xz, dtype=np.float64) + (cells + 0.5) * resolution


def segments_blocked(
    classes: NDArray[np.integer],
    origin_xz: NDArray[np.float64],
    resolution: float,
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    sample_step: float,
) -> NDArray[np.bool_]:
    """Whether each floor segment ``starts[i] -> ends[i]`` crosses an OCCUPIED grid cell: an
    occupied sample with a non-occupied sample after it (ending on an obstacle is not crossing it).

    Args:
        classes: (nx, nz) :class:`VoxelClass` grid; cell (i, j) spans x in
            ``origin_xz[0] + [i, i+1) * resolution`` and likewise z.
        origin_xz: (2,) world (x, z) of the corner of cell (0, 0).
        resolution: cell size (m).
        starts, ends: (M, 3) world points (x and z used).
        sample_step: spacing (m) of the samples along a segment (both ends included).

    Returns:
        (M,) bool. Samples outside the grid are unmapped, hence not obstacles.
    """
    if not sample_step > 0:
        raise ValueError(f"sample_step must be positive, got {sample_step}")
    a = np.asarray(starts, dtype=np.float64).reshape(-1, 3)[:, [0, 2]]
    b = np.asarray(ends, dtype=np.float64).reshape(-1, 3)[:, [0, 2]]
    if len(a) != len(b):
        raise ValueError(f"starts and ends differ in length: {len(a)} and {len(b)}")
    if len(a) == 0 or classes.size == 0:
        return np.zeros(len(a), dtype=bool)
    longest = float(np.max(np.linalg.norm(b - a, axis=1)))
    n = max(2, int(np.ceil(longest / sample_step)) + 1)
    t = np.linspace(0.0, 1.0, n)
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]  # (M, n, 2)
    cells, inside = _grid_cells(pts, origin_xz, resolution, classes.shape)
    occupied = np.zeros(inside.shape, dtype=bool)
    ci = cells[inside]
    occupied[inside] = classes[ci[:, 0], ci[:, 1]] == VoxelClass.OCCUPIED
    # Crossed, not ended on: an obstacle sample followed by a non-obstacle one. A centroid above
    # furniture (its own column occupied) is not behind anything; a window's wall is.
    first_occupied = np.argmax(occupied, axis=1)
    last_open = n - 1 - np.argmax(~occupied[:, ::-1], axis=1)
    return np.asarray(occupied.any(axis=1) & (~occupied).any(axis=1) & (last_open > first_occupied))
