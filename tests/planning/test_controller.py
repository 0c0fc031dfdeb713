"""WaypointController, turn_actions_towards and StallDetector on scripted kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.geometry import heading_vector, wrap_angle
from r2f.planning.config import ControllerConfig, authors_controller_config
from r2f.planning.controller import (
    StallDetector,
    WaypointController,
    heading_error,
    turn_actions_towards,
    yaw_facing,
)
from r2f.types import Action


class KinematicAgent:
    """The simulator's discrete kinematics: forward steps along the heading, fixed turns."""

    def __init__(self, pos: tuple[float, float, float], yaw: float, cfg: ControllerConfig) -> None:
        self.pos = np.asarray(pos, dtype=np.float64)
        self.yaw = yaw
        self.cfg = cfg
        self.trail = [self.pos.copy()]

    def apply(self, a: Action) -> None:
        if a == Action.MOVE_FORWARD:
            self.pos = self.pos + self.cfg.forward_step * heading_vector(self.yaw)
        elif a == Action.TURN_LEFT:
            self.yaw = wrap_angle(self.yaw + math.radians(self.cfg.turn_angle_deg))
        elif a == Action.TURN_RIGHT:
            self.yaw = wrap_angle(self.yaw - math.radians(self.cfg.turn_angle_deg))
        self.trail.append(self.pos.copy())


def test_yaw_convention() -> None:
    for yaw in np.linspace(-3.0, 3.0, 13):
        f = heading_vector(float(yaw))
        assert yaw_facing(f) == pytest.approx(yaw)
        assert heading_error(float(yaw), f) == pytest.approx(0.0, abs=1e-12)
    # Facing -Z, a target to the left (-X) needs a left (positive) turn.
    assert heading_error(0.0, (-1.0, 0.0, 0.0)) == pytest.approx(math.pi / 2)
    assert heading_error(0.0, (1.0, 0.0)) == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("start_yaw", [0.0, 1.0, -2.5, math.pi - 0.01])
def test_follows_l_shaped_path(start_yaw: float) -> None:
    cfg = ControllerConfig()
    wps = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -3.0], [2.5, 0.0, -3.0]])
    agent = KinematicAgent((0.0, 0.0, 0.0), start_yaw, cfg)
    ctl = WaypointController(cfg)
    ctl.set_path(wps)
    actions = []
    for _ in range(200):
        a = ctl.act(agent.pos, agent.yaw)
        if ctl.arrived:
            assert a == Action.STOP
            break
        actions.append(a)
        agent.apply(a)
    assert ctl.arrived
    assert np.hypot(*(agent.pos - wps[-1])[[0, 2]]) <= cfg.goal_radius
    trail = np.array(agent.trail)[:, [0, 2]]
    # Stays near the L: distance to the polyline never exceeds a step.
    seg1 = np.abs(trail[:, 0])  # distance to the z leg (x = 0), valid while z > -3
    seg2 = np.abs(trail[:, 1] + 3.0)  # distance to the x leg (z = -3)
    assert np.minimum(seg1, seg2).max() <= 0.3
    # Efficient: about 5.5 m / 0.25 m forward steps, at most 12 initial turns,
    # 6 at the corner and a few heading corrections.
    n_fwd = sum(a == Action.MOVE_FORWARD for a in actions)
    assert n_fwd <= 5.5 / cfg.forward_step + 3
    assert len(actions) <= n_fwd + 12 + 6 + 8


def test_two_d_waypoints_and_stop_without_path() -> None:
    ctl = WaypointController()
    assert ctl.act(np.zeros(3), 0.0) == Action.STOP
    ctl.set_path(np.array([[0.0, -1.0]]))
    assert ctl.act(np.zeros(3), 0.0) == Action.MOVE_FORWARD
    assert not ctl.arrived
    np.testing.assert_allclose(ctl.target, [0.0, -1.0])
    with pytest.raises(ValueError):
        ctl.set_path(np.zeros((0, 2)))


def test_turns_toward_target_within_tolerance() -> None:
    cfg = ControllerConfig()
    ctl = WaypointController(cfg)
    ctl.set_path(np.array([[-2.0, 0.0, 0.0]]))  # to the left of an agent facing -Z
    agent = KinematicAgent((0.0, 0.0, 0.0), 0.0, cfg)
    seq = []
    while True:
        a = ctl.act(agent.pos, agent.yaw)
        if a != Action.TURN_LEFT:
            break
        seq.append(a)
        agent.apply(a)
    assert len(seq) == 6  # 90 deg / 15 deg (the 10 deg tolerance stops at 0 deg)
    assert a == Action.MOVE_FORWARD


def follow(ctl: WaypointController, agent: KinematicAgent, steps: int = 10) -> None:
    """Apply the controller's actions to ``agent`` until it has arrived (or ``steps`` actions)."""
    for _ in range(steps):
        a = ctl.act(agent.pos, agent.yaw)
        if ctl.arrived:
            return
        agent.apply(a)


def test_overshoot_guard_with_small_goal_radius() -> None:
    cfg = ControllerConfig(goal_radius=0.01)
    ctl = WaypointController(cfg)
    ctl.set_path(np.array([[0.0, -0.6]]))
    agent = KinematicAgent((0.0, 0.0, 0.0), 0.0, cfg)
    follow(ctl, agent)
    assert ctl.arrived
    assert abs(agent.pos[2] + 0.5) < 1e-9  # two steps: 0.1 m short beats 0.15 m past


def test_per_path_goal_radius_replaces_the_configured_one() -> None:
    cfg = ControllerConfig()  # goal_radius 0.25
    ctl = WaypointController(cfg)
    ctl.set_path(np.array([[0.0, -0.7]]))
    agent = KinematicAgent((0.0, 0.0, 0.0), 0.0, cfg)
    follow(ctl, agent)
    assert ctl.arrived and abs(agent.pos[2] + 0.5) < 1e-9  # 0.2 m short is within 0.25: arrived
    ctl.set_path(np.array([[0.0, -0.7]]), goal_radius=0.0)
    assert not ctl.arrived
    follow(ctl, agent)
    assert ctl.arrived
    assert abs(agent.pos[2] + 0.75) < 1e-9  # the overshoot guard: 0.05 m past beats 0.2 m short
    ctl.set_path(np.array([[0.0, -0.7]]))  # the next path without one: the configured radius again
    assert ctl.act(agent.pos, agent.yaw) == Action.STOP and ctl.arrived
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="goal_radius"):
            ctl.set_path(np.array([[0.0, -0.7]]), goal_radius=bad)


def brute_turns(yaw: float, target_yaw: float, step: float) -> tuple[int, int]:
    """(signed count, residual) minimising |residual| then |count|, by enumeration."""
    best = None
    for n in range(-40, 41):
        res = abs(wrap_angle(yaw + n * step - target_yaw))
        key = (round(res, 9), abs(n))
        if best is None or key < best[0]:
            best = (key, n)
    assert best is not None
    return best[1], best[0][0]


@pytest.mark.parametrize("seed", range(5))
def test_turn_towards_is_minimal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cfg = ControllerConfig()
    step = math.radians(cfg.turn_angle_deg)
    for _ in range(50):
        yaw = float(rng.uniform(-math.pi, math.pi))
        d = rng.normal(size=3)
        turns = turn_actions_towards(yaw, d, cfg)
        signed = sum(1 if t == Action.TURN_LEFT else -1 for t in turns)
        assert len(set(turns)) <= 1  # one direction only
        ref_n, ref_res = brute_turns(yaw, yaw_facing(d), step)
        assert abs(signed) == abs(ref_n)
        res = abs(wrap_angle(yaw + signed * step - yaw_facing(d)))
        assert res == pytest.approx(ref_res, abs=1e-9)
        assert res <= step / 2 + 1e-9
    ctl = WaypointController(cfg)
    assert ctl.turn_towards(0.0, (0.0, 5.0, 0.0)) == []  # vertical: nothing to face
    assert ctl.turn_towards(0.0, (1.0, 0.0, 0.0)) == [Action.TURN_RIGHT] * 6
    assert ctl.turn_towards(0.0, (0.0, 0.0, -1.0)) == []
    assert len(ctl.turn_towards(0.0, (0.0, 0.0, 1.0))) == 12


def test_stall_detector_on_scripted_positions() -> None:
    cfg = ControllerConfig()
    det = StallDetector(cfg)
    # Moving 0.25 m per step: never stalled.
    assert not any(det.update((0.0, 0.0, -0.25 * k)) for k in range(40))
    det.reset()
    # Jittering within 4 cm for 14 updates: not yet (window is 15).
    rng = np.random.default_rng(0)
    jitter = [(float(x), 0.0, float(z)) for x, z in rng.uniform(-0.02, 0.02, (30, 2))]
    flags = [det.update(p) for p in jitter[:15]]
    assert flags == [False] * 14 + [True]
    # After firing the window restarts.
    flags = [det.update(p) for p in jitter[15:30]]
    assert flags == [False] * 14 + [True]
    # Pinned after moving: the window must fill with stuck positions first.
    det.reset()
    path = [(0.0, 0.0, -0.25 * k) for k in range(5)] + [(0.0, 0.0, -1.0)] * 20
    flags = [det.update(p) for p in path]
    first = flags.index(True)
    assert first == 4 + 15 - 1  # 15 updates at the stuck pose (the last moving one included)
    # Authors' preset: same rule.
    a = authors_controller_config()
    assert (a.stall_window, a.stall_min_motion, a.turn_angle_deg) == (15, 0.1, 10.0)
    assert a.recovery_actions.count(Action.TURN_LEFT) == 36


def test_recovery_sequence_returns_heading() -> None:
    cfg = ControllerConfig()
    agent = KinematicAgent((0.0, 0.0, 0.0), 0.3, cfg)
    for a in cfg.recovery_actions:
        agent.apply(a)
    assert wrap_angle(agent.yaw - 0.3) == pytest.approx(0.0, abs=1e-9)
    # Ended two steps behind where it faced (it turned around, moved, turned back).
    np.testing.assert_allclose(agent.pos, -2 * cfg.forward_step * heading_vector(0.3), atol=1e-9)
