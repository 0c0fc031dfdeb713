"""The last leg before STOP (:class:`r2f.policy.config.FinalLegConfig`): where it ends.

An approach ends where the planner's path to the detected object ends, the reachable point
nearest what the camera saw of it. Success counts from the object's centre, which for a long bed
seen by its foot lies out of reach from there. Each rule below returns the path (N, 3) of a short
walk to a better stand, or None when none helps; the state machine
(:class:`r2f.policy.approach.Approach`) follows it and STOPs at its end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from r2f.geometry import planar_path_length
from r2f.planning.backends import PlannerBackend
from r2f.policy.config import FinalLegConfig
from r2f.world.target import TargetEstimate

if TYPE_CHECKING:
    from r2f.world import WorldModel

__all__ = [
    "FinalLeg",
    "bend_turns",
    "centre_hypotheses",
    "grown_centre_leg",
    "larger_distance",
    "worst_case_leg",
]


@dataclass
class FinalLeg:
    """A last leg under way: the STOP it postpones."""

    reason: str
    """Why the approach was about to STOP."""
    budget: int
    """Steps allowed for the leg before STOP anyway."""
    steps: int = 0


def bend_turns(path: NDArray[np.float64], turn_angle_deg: float) -> int:
    """Turns of ``turn_angle_deg`` a path (N, 3) takes at its bends (heading changes between
    consecutive segments, each rounded to whole turns)."""
    seg = np.diff(np.asarray(path, dtype=np.float64)[:, [0, 2]], axis=0)
    seg = seg[np.hypot(seg[:, 0], seg[:, 1]) > 1e-9]
    if len(seg) < 2:
        return 0
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    change = np.abs((np.diff(heading) + np.pi) % (2.0 * np.pi) - np.pi)
    return int(np.round(change / math.radians(turn_angle_deg)).sum())


def grown_centre_leg(
    planner: PlannerBackend,
    target: TargetEstimate,
    world: WorldModel,
    agent: NDArray[np.float64],
    cfg: FinalLegConfig,
    accept_distance: float,
) -> NDArray[np.float64] | None:
    """``grown-centre``: the path to the reachable point nearest the own map's grown centre of the
    object, or None when the agent (3,) stands within ``cfg.distance`` of it already, no reachable
    point is ``cfg.min_gain`` nearer it, the leg would end farther than ``accept_distance`` from the
    visible centre (it left the detected object), or its path exceeds ``cfg.max_path``."""
    visible = target.point
    grown = target.hidden_footprint_centre if cfg.behind_only else target.footprint_centre
    centre = grown(world.occupied_at, world.floor_y)
    if centre is None or visible is None:
        return None
    here = float(np.linalg.norm((centre - agent)[[0, 2]]))
    if here <= cfg.distance:
        return None
    path = planner.plan(agent, centre, precise=False)
    if path is None or len(path) == 0:
        return None
    end = path[-1]
    if float(np.linalg.norm((end - centre)[[0, 2]])) > here - cfg.min_gain:
        return None
    if float(np.linalg.norm((end - visible)[[0, 2]])) > accept_distance:
        return None
    if planar_path_length(np.vstack([agent[None], path])) > cfg.max_path:
        return None
    return path


def worst_case_leg(
    planner: PlannerBackend,
    target: TargetEstimate,
    world: WorldModel,
    agent: NDArray[np.float64],
    cfg: FinalLegConfig,
    accept_distance: float,
    max_candidates: int,
) -> NDArray[np.float64] | None:
    """``worst-case``: the path to the reachable point whose largest distance to the centres the
    object may have (the visible centre and :meth:`TargetEstimate.deep_centre` with the own map of
    ``world``) is least, or None when
    the agent (3,) stands within ``cfg.distance`` of them all already, or farther than that from
    the visible centre, or no stand within ``cfg.max_path`` lowers its largest distance by
    ``cfg.min_gain``.

    Stands tried: floor projections of ``cfg.stand_points_per_ring`` points on rings round the
    mean of the centres, every ``cfg.ring_step`` out to ``accept_distance``, best first, at
    most ``max_candidates`` of them planned, with margin-keeping paths before margin-free ones.
    """
    ends = centre_hypotheses(target, world, cfg)
    if ends is None:
        return None
    here = float(larger_distance(agent[None, [0, 2]], ends)[0])
    seen = float(np.linalg.norm(ends[0] - agent[[0, 2]]))
    if here <= cfg.distance or seen > cfg.distance:
        # The leg hedges the depth not seen: a stop far from the visible part is the approach's
        # own (accept_distance), and a leg from there led to neighbouring chairs.
        return None

    def worst(points_xz: NDArray[np.float64]) -> NDArray[np.float64]:
        return larger_distance(points_xz, ends)

    mid = ends.mean(axis=0)
    radii = np.arange(cfg.ring_step, accept_distance + 1e-9, cfg.ring_step)
    angles = np.linspace(0.0, 2.0 * np.pi, cfg.stand_points_per_ring, endpoint=False)
    unit = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    ring = mid + (radii[:, None, None] * unit[None]).reshape(-1, 2)
    floor_y = float(agent[1])
    projected = [planner.project(np.array([x, floor_y, z])) for x, z in ring]
    stands = np.unique(np.round(np.array([p for p in projected if p is not None]), 3), axis=0)
    if len(stands) == 0:
        return None
    risk = worst(stands[:, [0, 2]])
    order = [int(i) for i in np.argsort(risk, kind="stable") if risk[i] <= here - cfg.min_gain]
    # Margin-keeping paths first: a stand the body only just fits (a gap between a bed and a
    # wall) is navigable on the grid, but the discrete moves bump along it.
    for precise in (False, True):
        for i in order[:max_candidates]:
            path = planner.plan(agent, stands[i], precise=precise)
            if path is None or len(path) == 0:
                continue
            length = planar_path_length(np.vstack([agent[None], path]))
            if float(worst(path[-1:, [0, 2]])[0]) <= here - cfg.min_gain and length <= cfg.max_path:
                return path
    return None


def centre_hypotheses(
    target: TargetEstimate, world: WorldModel, cfg: FinalLegConfig
) -> NDArray[np.float64] | None:
    """Where the object's centre may lie, planar (2, 2): the visible centre, then the deep centre
    (:meth:`TargetEstimate.deep_centre`); None without a measured target or a footprint prior of
    its category."""
    visible = target.point
    if visible is None:
        return None
    hidden = target.deep_centre(world.occupied_at)
    if hidden is None:
        return None
    return np.vstack([visible[None], np.reshape(hidden, (-1, 3))])[:, [0, 2]]


def larger_distance(points_xz: NDArray[np.float64], ends: NDArray[np.float64]) -> NDArray[np.float64]:
    """The largest planar distance (M,) from each of ``points_xz`` (M, 2) to the ``ends`` (K, 2)."""
    return np.asarray(np.linalg.norm(points_xz[:, None, :] - ends[None], axis=2).max(axis=1))
