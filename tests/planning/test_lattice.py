"""The stall escape's search over discrete moves: shortest against a brute-force enumeration of
action sequences, and a way through a doorway the body only just fits in the real simulator."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from r2f.planning.config import StallEscapeConfig
from r2f.planning.lattice import escape_actions, project_onto_path
from r2f.scene.procthor import load_scene
from r2f.sim.builtin import BuiltinSimulator
from r2f.sim.config import SimConfig
from r2f.types import Action
from tests.sim.houses import two_rooms


def _band(xz: np.ndarray) -> np.ndarray:
    """Free floor: the room z <= 0 and, beyond its wall at x = 1, a corridor 0.06 m wide along
    z in [0.02, 0.08] from x = 1 on: reachable from the room only by a step that enters it at an
    angle."""
    x, z = xz[:, 0], xz[:, 1]
    room = (x <= 1.0) & (z <= 0.0) & (z >= -1.0) & (x >= -1.0)
    corridor = (x >= 0.7) & (z >= 0.02) & (z <= 0.08) & (x <= 3.0)
    joint = (x >= 0.7) & (x <= 1.0) & (z >= -1.0) & (z <= 0.08)
    return np.asarray(room | corridor | joint)


def _replay(start: np.ndarray, yaw: float, actions: list[Action], step: float, turn_deg: float):
    """Positions after each action under the search's move model (free whole steps only)."""
    p, y = start.astype(float).copy(), yaw
    free = True
    for a in actions:
        if a is Action.MOVE_FORWARD:
            q = p + step * np.array([-math.sin(y), -math.cos(y)])
            samples = p + np.linspace(0.0, 1.0, 11)[1:, None] * (q - p)
            free &= bool(_band(samples).all())
            p = q
        else:
            y += math.radians(turn_deg) * (1 if a is Action.TURN_LEFT else -1)
    return p, free


PATH = np.array([[0.85, -0.3], [1.0, 0.05], [3.0, 0.05]])


def _reaches(p: np.ndarray, cfg: StallEscapeConfig, start: np.ndarray) -> bool:
    s0 = project_onto_path(start[None], PATH)[0][0]
    total = float(np.sum(np.linalg.norm(np.diff(PATH, axis=0), axis=1)))
    s, d = project_onto_path(p[None], PATH)
    return bool(d[0] <= cfg.reach and s[0] >= min(s0 + cfg.ahead, total) - 1e-9)


def test_project_onto_path() -> None:
    s, d = project_onto_path(
        np.array([[0.5, 1.0], [3.0, 0.5], [-1.0, 0.0]]), np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    )
    np.testing.assert_allclose(s, [0.5, 2.5, 0.0])
    np.testing.assert_allclose(d, [1.0, 1.0, 1.0])


def test_shortest_sequence_matches_brute_force() -> None:
    """From the room's corner, facing the wrong way, with 30 deg turns: the search's sequence is
    as short as the shortest of all 3^L sequences that reach the corridor by free steps."""
    cfg = StallEscapeConfig(ahead=0.4, reach=0.05, max_actions=10)
    start, yaw, step, turn = np.array([0.85, -0.2]), 0.4, 0.25, 30.0
    found = escape_actions(start, yaw, PATH, _band, step, turn, cfg)
    assert found is not None and Action.MOVE_FORWARD in found
    end, free = _replay(start, yaw, found, step, turn)
    assert free and _reaches(end, cfg, start)
    shortest = None
    for n in range(1, len(found) + 1):
        for seq in itertools.product((Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT), repeat=n):
            # Every prefix must end off the goal (else a shorter sequence exists), so only the end counts.
            end, free = _replay(start, yaw, list(seq), step, turn)
            if free and _reaches(end, cfg, start):
                shortest = n
                break
        if shortest is not None:
            break
    assert shortest == len(found)


def test_no_way_and_already_there() -> None:
    def walls(xz: np.ndarray) -> np.ndarray:
        return np.asarray(np.hypot(xz[:, 0], xz[:, 1]) < 0.1)  # a pocket smaller than one step

    path = np.array([[0.0, 0.0], [2.0, 0.0]])
    assert escape_actions(np.zeros(2), 0.0, path, walls, 0.25, 15.0) is None
    cfg = StallEscapeConfig(ahead=0.0)
    assert (
        escape_actions(np.array([0.5, 0.0]), 0.0, path, lambda p: np.ones(len(p), bool), 0.25, 15.0, cfg)
        == []
    )
    with pytest.raises(ValueError, match="reach"):
        StallEscapeConfig(reach=0.0)
    with pytest.raises(ValueError, match="max_actions"):
        StallEscapeConfig(max_actions=0)


def test_a_doorway_the_body_only_just_fits_in_the_simulator() -> None:
    """A door 0.53 m wide for a body of radius 0.18 m (the navigable band through it is two
    0.05 m cells wide), the agent beside it facing along the wall: the sequence found walks
    through without a bump."""
    house = two_rooms(door_u=(1.735, 2.265))
    sim = BuiltinSimulator(SimConfig())
    start = np.array([3.55, 0.0, 1.8])
    goal = np.array([5.5, 0.0, 2.0])
    sim.set_scene(load_scene(house), start, 0.0)  # facing -Z: along the wall, away from the door
    assert sim.start_snap_distance == 0.0
    start = sim.agent_state().position
    path = np.asarray(sim.shortest_path(start, goal))
    assert len(path) >= 2
    cc = sim.config.embodiment
    floor_y = float(start[1])

    def navigable(xz: np.ndarray) -> np.ndarray:
        return sim.navigable_points(np.stack([xz[:, 0], np.full(len(xz), floor_y), xz[:, 1]], axis=1))

    cfg = StallEscapeConfig()
    actions = escape_actions(
        start[[0, 2]], sim.agent_state().yaw, path[:, [0, 2]], navigable, cc.forward_step, cc.turn_deg, cfg
    )
    assert actions
    for a in actions:
        sim.step(a)
        assert not sim.last_collided
    end = sim.agent_state().position[[0, 2]]
    s, d = project_onto_path(end[None], path[:, [0, 2]])
    s0 = project_onto_path(start[None, [0, 2]], path[:, [0, 2]])[0][0]
    assert d[0] <= cfg.reach and s[0] >= s0 + cfg.ahead - 1e-9
