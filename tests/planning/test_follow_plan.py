"""GridPlanner + WaypointController together: a kinematic agent with collisions
follows planned paths through doors in a small house."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from r2f.geometry import heading_vector, wrap_angle
from r2f.planning.config import ControllerConfig, PlannerConfig
from r2f.planning.controller import StallDetector, WaypointController
from r2f.planning.grid_planner import CellClass, GridPlanner
from r2f.types import Action

RES = 0.1
RADIUS = 0.18


def house() -> np.ndarray:
    """10 m x 8 m, four rooms, 1 m doors, two furniture blocks (0.1 m cells)."""
    g = np.full((100, 80), CellClass.FREE, np.uint8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = CellClass.OBSTACLE
    g[50, :] = CellClass.OBSTACLE
    g[:, 40] = CellClass.OBSTACLE
    g[50, 15:25] = g[50, 55:65] = CellClass.FREE
    g[20:30, 40] = g[70:80, 40] = CellClass.FREE
    g[10:18, 8:20] = CellClass.OBSTACLE
    g[70:85, 55:62] = CellClass.OBSTACLE
    return g


def collides(grid: np.ndarray, xz: np.ndarray) -> bool:
    """True geometry: the agent disk overlaps an obstacle cell (square) or leaves the grid."""
    c = np.floor(xz / RES).astype(int)
    k = 3
    i0, j0 = c[0] - k, c[1] - k
    if i0 < 0 or j0 < 0 or c[0] + k >= grid.shape[0] or c[1] + k >= grid.shape[1]:
        return True
    win = grid[i0 : c[0] + k + 1, j0 : c[1] + k + 1] == CellClass.OBSTACLE
    ii, jj = np.nonzero(win)
    lo_x, lo_z = (ii + i0) * RES, (jj + j0) * RES
    dx = np.maximum(np.maximum(lo_x - xz[0], 0.0), xz[0] - (lo_x + RES))
    dz = np.maximum(np.maximum(lo_z - xz[1], 0.0), xz[1] - (lo_z + RES))
    return bool((np.hypot(dx, dz) < RADIUS).any())


@pytest.mark.parametrize("seed", range(6))
def test_agent_reaches_planned_goals_without_collisions(seed: int) -> None:
    g = house()
    planner = GridPlanner(PlannerConfig(agent_radius=RADIUS))
    planner.update(g, (0.0, 0.0), RES)
    ccfg = ControllerConfig()
    rng = np.random.default_rng(seed)
    free = np.argwhere(ndimage.distance_transform_edt(g != CellClass.OBSTACLE) * RES > 0.5)
    s, t = free[rng.choice(len(free), 2, replace=False)]
    start = (s + 0.5) * RES
    goal = (t + 0.5) * RES
    wp = planner.plan(start, goal)
    assert wp is not None
    ctl = WaypointController(ccfg)
    ctl.set_path(wp)
    stall = StallDetector(ccfg)
    pos, yaw = start.copy(), float(rng.uniform(-math.pi, math.pi))
    bumps = 0
    for _ in range(600):
        a = ctl.act(pos, yaw)
        if ctl.arrived:
            break
        if a == Action.MOVE_FORWARD:
            nxt = pos + ccfg.forward_step * heading_vector(yaw)[[0, 2]]
            if collides(g, nxt):
                bumps += 1
            else:
                pos = nxt
        elif a == Action.TURN_LEFT:
            yaw = wrap_angle(yaw + math.radians(ccfg.turn_angle_deg))
        elif a == Action.TURN_RIGHT:
            yaw = wrap_angle(yaw - math.radians(ccfg.turn_angle_deg))
        assert not stall.update(pos)
    assert ctl.arrived
    assert np.hypot(*(pos - goal)) <= ccfg.goal_radius
    assert bumps == 0
