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
centroid right above furniture (the segment ends on the obstacle) do not. Ending on the obstacle
was first counted as blocked too: on dev_tune that dropped a real frontier above a sideboard and
turned a nearest-frontier success (10-0) into a never-seen run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from r2f.mapping.occupancy import VoxelClass

__all__ = ["FrontierValidityConfig", "segments_blocked"]


@dataclass
class FrontierValidityConfig:
    """Settings of the frontier reachability test (module docstring)."""

    enabled: bool = False
    """Skip frontier regions whose projection-to-centroid floor segment crosses a mapped obstacle
    (they stay available to the relaxed last-resort selection before terminating). Off: on
    prefixes of the tuning split it changed nothing measurable (r2f 59 episodes: SR -1.7 points
    [-8.5, +3.4]; nearest-frontier 63: SR +1.6 [-3.2, +6.3]), and the two r2f successes it lost
    were traced to it (26-1: with the inside candidates blocked the agent fell back to the
    relaxed pass and circled window frontiers). benchmarks/RESULTS.md "Geometry of the failures"."""
    sample_step: float = 0.05
    """Spacing (m) of the samples along each segment: half the 0.1 m voxel, so a one-voxel wall
    is never stepped over."""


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
    cells = np.floor((pts - np.asarray(origin_xz, dtype=np.float64)) / resolution).astype(np.int64)
    nx, nz = classes.shape
    inside = (cells[..., 0] >= 0) & (cells[..., 0] < nx) & (cells[..., 1] >= 0) & (cells[..., 1] < nz)
    occupied = np.zeros(inside.shape, dtype=bool)
    ci = cells[inside]
    occupied[inside] = classes[ci[:, 0], ci[:, 1]] == VoxelClass.OCCUPIED
    # Crossed, not ended on: an obstacle sample followed by a non-obstacle one. A centroid above
    # furniture (its own column occupied) is not behind anything; a window's wall is.
    first_occupied = np.argmax(occupied, axis=1)
    last_open = n - 1 - np.argmax(~occupied[:, ::-1], axis=1)
    return np.asarray(occupied.any(axis=1) & (~occupied).any(axis=1) & (last_open > first_occupied))
