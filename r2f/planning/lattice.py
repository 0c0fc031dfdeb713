"""Getting through a gap the body only just fits: a search over the agent's own discrete moves.

The controller follows a planned path with forward steps of one length and turns of one angle.
Where the navigable band is a few centimetres wide (a doorway barely wider than the body), no
heading the agent can take from where it stands gives a free forward step along the path: it
bumps, turns, bumps, and the stall recovery (turn round, two steps, turn back) brings it back to
the same spot. :func:`escape_actions` searches breadth-first over the lattice of poses those
actions reach (turns, and forward steps whose whole segment is navigable) for the fewest actions
that bring the agent back onto the path, past where it stands.

Coordinates follow :mod:`r2f.planning.controller`: planar (x, z), yaw 0 faces -Z, TURN_LEFT adds
the turn angle. Only whole free steps are used: where a blocked step ends (stopped at contact,
or slid along the obstacle) differs between simulators and robots.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from r2f.planning.config import StallEscapeConfig
from r2f.types import Action

__all__ = ["escape_actions", "project_onto_path"]

Navigable = Callable[[NDArray[np.float64]], NDArray[np.bool_]]
"""``points (M, 2) planar xz -> (M,) bool``: whether the body fits with its centre there."""


def project_onto_path(
    points: NDArray[np.float64], path: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arc length along ``path`` (N, 2) of the nearest path point to each of ``points`` (M, 2),
    and the distance to it: two (M,) arrays."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 1:
        return np.zeros(len(pts)), np.linalg.norm(pts - path[0], axis=1)
    a, b = path[:-1], path[1:]
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    start = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    denom = np.maximum(length**2, 1e-18)
    t = np.clip(((pts[:, None, :] - a[None]) * seg[None]).sum(axis=2) / denom[None], 0.0, 1.0)  # (M, S)
    nearest = a[None] + t[..., None] * seg[None]
    dist = np.linalg.norm(pts[:, None, :] - nearest, axis=2)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(pts))
    return start[best] + t[rows, best] * length[best], dist[rows, best]


def _pose_keys(xz: NDArray[np.float64], heading: NDArray[np.int64]) -> NDArray[np.int64]:
    """One int64 per pose (L,): position rounded to a millimetre (within +-2 km), heading index."""
    mm = np.round(np.asarray(xz) * 1000.0).astype(np.int64) + (1 << 21)
    return np.asarray((mm[:, 0] << 30) | (mm[:, 1] << 8) | np.asarray(heading, dtype=np.int64))


def escape_actions(
    start: NDArray[np.float64],
    yaw: float,
    path: NDArray[np.float64],
    navigable: Navigable,
    forward_step: float,
    turn_angle_deg: float,
    search: StallEscapeConfig | None = None,
) -> list[Action] | None:
    """The fewest actions that take the agent from ``start`` (2,) xz at heading ``yaw`` (radians)
    to within ``search.reach`` of ``path`` (N, 2) xz, ``search.ahead`` beyond the agent's own
    projection onto it (or at its end), moving only by turns of ``turn_angle_deg`` and forward
    steps of ``forward_step`` (m) whose points every ``search.sample_spacing`` are all
    ``navigable``; None when no sequence of at most ``search.max_actions`` does (or the search
    expands more than ``search.max_poses`` poses). An empty list: the agent stands there
    already."""
    search = search or StallEscapeConfig()
    start = np.asarray(start, dtype=np.float64).reshape(2)
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0:
        return None
    total = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    s0 = float(project_onto_path(start[None], path)[0][0])
    goal_s = min(s0 + search.ahead, total)
    turn = math.radians(turn_angle_deg)
    n_headings = max(1, round(2.0 * math.pi / turn))
    # Forward unit vectors of the reachable headings (yaw + k turns): (-sin, -cos) in (x, z).
    yaws = yaw + turn * np.arange(n_headings)
    forward = forward_step * np.stack([-np.sin(yaws), -np.cos(yaws)], axis=1)
    n_samples = max(1, math.ceil(forward_step / search.sample_spacing))
    fractions = np.linspace(0.0, 1.0, n_samples + 1)[1:]

    def done(xz: NDArray[np.float64]) -> NDArray[np.bool_]:
        s, d = project_onto_path(xz, path)
        return np.asarray((d <= search.reach) & (s >= goal_s - 1e-9))

    if done(start[None])[0]:
        return []
    # Poses of each layer: position (L, 2), heading index (L,), parent row in the previous layer
    # and the action from it. Keys round positions to a millimetre.
    xz = start[None].copy()
    heading = np.zeros(1, dtype=np.int64)
    layers: list[tuple[NDArray[np.int64], NDArray[np.int64]]] = []
    seen = _pose_keys(xz, heading)
    expanded = 0
    for _ in range(search.max_actions):
        expanded += len(xz)
        if expanded > search.max_poses or len(xz) == 0:
            return None
        rows = np.arange(len(xz))
        step = forward[heading]
        samples = xz[:, None, :] + fractions[None, :, None] * step[:, None, :]  # (L, S, 2)
        free = navigable(samples.reshape(-1, 2)).reshape(len(xz), n_samples).all(axis=1)
        cand_xz = np.concatenate([xz[free] + step[free], xz, xz])
        cand_heading = np.concatenate([heading[free], (heading + 1) % n_headings, (heading - 1) % n_headings])
        cand_parent = np.concatenate([rows[free], rows, rows])
        cand_action = np.concatenate([
            np.full(int(free.sum()), int(Action.MOVE_FORWARD)),
            np.full(len(xz), int(Action.TURN_LEFT)),
            np.full(len(xz), int(Action.TURN_RIGHT)),
        ])  # fmt: skip
        cand_keys = _pose_keys(cand_xz, cand_heading)
        _, first = np.unique(cand_keys, return_index=True)
        first = np.sort(first)  # BFS order kept: forward steps before turns
        idx = first[~np.isin(cand_keys[first], seen)]
        seen = np.concatenate([seen, cand_keys[idx]])
        xz, heading = cand_xz[idx], cand_heading[idx]
        layers.append((cand_parent[idx], cand_action[idx]))
        hit = np.flatnonzero(done(xz)) if len(xz) else np.zeros(0, dtype=np.int64)
        if len(hit):
            row = int(hit[0])
            actions: list[Action] = []
            for parents, acts in reversed(layers):
                actions.append(Action(int(acts[row])))
                row = int(parents[row])
            return actions[::-1]
    return None
