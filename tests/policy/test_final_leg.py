"""The last leg before STOP (PolicyConfig.final_leg) on scripted observations: a long sofa whose
near end alone is detected, with the own map's occupied voxels over the whole of it."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from r2f.language.query import TargetQuery
from r2f.policy.config import FinalLegConfig, PolicyConfig
from r2f.policy.final_leg import bend_turns
from r2f.policy.r2f_policy import r2f_policy
from r2f.policy.state_machine import FrontierNavigationPolicy
from r2f.types import Action
from r2f.world.target import TargetConfig
from tests.policy.test_state_machine import FakeDetection, FakeWorld, Kinematics, StraightLinePlanner, run

SOFA_LO, SOFA_HI, BODY = np.array([-0.5, -4.8]), np.array([0.5, -2.0]), 0.2
"""Footprint (x, z) of a 2.8 m sofa lying away from the agent, and the body radius."""
SOFA_CENTRE = np.array([0.0, 0.45, -3.4])
"""Success counts from here: 1.6 m from the sofa's near end, outside the 1.5 m radius."""


class SofaPlanner(StraightLinePlanner):
    """Open floor around the sofa inflated by the body: a goal inside it is reached at the
    nearest point of the inflated box's boundary."""

    def _project(self, point: Any) -> Any:
        p = np.asarray(point, float) * np.array([1.0, 0.0, 1.0])
        lo, hi = SOFA_LO - BODY, SOFA_HI + BODY
        xz = p[[0, 2]].copy()
        if np.all(xz > lo) and np.all(xz < hi):
            gaps = np.concatenate([xz - lo, hi - xz])
            k = int(np.argmin(gaps))
            xz[k % 2] = lo[k % 2] if k < 2 else hi[k % 2]
        return np.array([xz[0], 0.0, xz[1]])

    def _plan(self, start: Any, goal: Any, precise: bool) -> Any:
        return np.stack([np.asarray(start, float), self._project(goal)])

    def _navigable(self, points: Any) -> Any:
        xz = np.asarray(points, float)[:, [0, 2]]
        lo, hi = SOFA_LO - BODY, SOFA_HI + BODY
        return ~np.all((xz > lo) & (xz < hi), axis=1)


def sofa_occupied(points: np.ndarray) -> np.ndarray:
    """The own map: occupied voxels fill the sofa's box up to 0.9 m, nothing else."""
    p = np.asarray(points, float).reshape(-1, 3)
    inside = (
        (p[:, 0] >= SOFA_LO[0]) & (p[:, 0] <= SOFA_HI[0]) & (p[:, 2] >= SOFA_LO[1]) & (p[:, 2] <= SOFA_HI[1])
    )
    return np.asarray(inside & (p[:, 1] > 0.0) & (p[:, 1] < 0.9))


def near_end_points() -> np.ndarray:
    """What the detector saw: the sofa's near end (z = -2.0), 1 m wide, 0.1-0.85 m high."""
    return np.array([[x, y, -2.0] for x in np.linspace(-0.5, 0.5, 11) for y in np.linspace(0.1, 0.85, 8)])


def sofa_world() -> FakeWorld:
    world = FakeWorld({0: np.array([0.0, 0.0, 8.0])})
    world.occupied_at = sofa_occupied  # type: ignore[attr-defined]
    world.floor_y = 0.0  # type: ignore[attr-defined]
    world.detection = FakeDetection(
        score=0.9, fired=True, hit=True, point=np.array([0.0, 0.5, -2.0]), target_points=near_end_points()
    )
    return world


def stop_position(final_leg: FinalLegConfig) -> tuple[np.ndarray, FrontierNavigationPolicy]:
    policy = r2f_policy(SofaPlanner(), PolicyConfig(initial_spin=False, final_leg=final_leg))
    policy.reset(TargetQuery("sofa", ("sofa",)))
    kin = Kinematics()
    actions = run(policy, sofa_world(), kin, 80)
    assert actions[-1] is Action.STOP and policy.trace.stop_reason.startswith("target reached")
    return kin.position, policy


def planar(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm((a - b)[[0, 2]]))


def test_last_leg_walks_to_the_side_of_a_long_sofa_seen_end_on() -> None:
    without, _ = stop_position(FinalLegConfig(enabled=False))
    assert planar(without, SOFA_CENTRE) > 1.5  # stopped at the near end: too far from the centre
    with_leg, policy = stop_position(FinalLegConfig(enabled=True))
    assert policy.trace.stop_reason.endswith("after the last leg")
    assert planar(with_leg, SOFA_CENTRE) <= 1.0
    # The grown centre: the map's footprint within cluster_radius (2 m) of the anchor.
    centre = policy.approach.target.footprint_centre(sofa_occupied, 0.0)
    assert centre is not None and np.allclose(centre[[0, 2]], [0.0, -3.0], atol=0.06)


@pytest.mark.parametrize(
    ("final_leg", "why"),
    [
        (FinalLegConfig(enabled=True, distance=1.5), "already within distance of the grown centre"),
        (FinalLegConfig(enabled=True, min_gain=1.0), "the side is not enough nearer the centre"),
        (FinalLegConfig(enabled=True, max_path=1.0), "the leg's path is too long"),
    ],
)
def test_no_last_leg_when_it_does_not_help(final_leg: FinalLegConfig, why: str) -> None:
    position, policy = stop_position(final_leg)
    assert "last leg" not in policy.trace.stop_reason, why
    assert planar(position, SOFA_CENTRE) > 1.5, why


def test_no_last_leg_without_a_map_footprint_beyond_the_detected_part() -> None:
    """A small object the detector saw whole (nothing more occupied around it): STOP at once."""
    policy = r2f_policy(
        SofaPlanner(), PolicyConfig(initial_spin=False, final_leg=FinalLegConfig(enabled=True))
    )
    policy.reset(TargetQuery("sofa", ("sofa",)))
    world = sofa_world()
    world.occupied_at = lambda p: np.zeros(len(np.asarray(p).reshape(-1, 3)), bool)  # type: ignore[attr-defined]
    actions = run(policy, world, Kinematics(), 80)
    assert actions[-1] is Action.STOP and "last leg" not in policy.trace.stop_reason


def worst_case_stop(**leg: Any) -> tuple[np.ndarray, FrontierNavigationPolicy]:
    """Stop at the sofa with the ``worst-case`` leg (the map plays no part) and the category prior."""
    config = PolicyConfig(
        initial_spin=False,
        final_leg=FinalLegConfig(enabled=True, rule="worst-case", **leg),
        target=TargetConfig(category_footprint_prior=True),
    )
    policy = r2f_policy(SofaPlanner(), config)
    policy.reset(TargetQuery("sofa", ("sofa",)))
    world = sofa_world()
    world.occupied_at = lambda p: np.zeros(len(np.asarray(p).reshape(-1, 3)), bool)  # type: ignore[attr-defined]
    kin = Kinematics()
    actions = run(policy, world, kin, 120)
    assert actions[-1] is Action.STOP and policy.trace.stop_reason.startswith("target reached")
    return kin.position, policy


def test_worst_case_leg_stands_beside_a_long_sofa_seen_end_on() -> None:
    """Only the near end is seen and the map holds nothing more: the sofa's centre lies between
    the visible centre (its end) and a deep sofa's centre (the 90th percentile length behind
    it). Where the approach stops, 0.5 m off its end, the larger of the two distances is 1.85 m;
    beside the sofa, under 1.1 m."""
    position, policy = worst_case_stop()
    assert policy.trace.stop_reason.endswith("after the last leg")
    deep = policy.approach.target.deep_centre()
    prior = policy.approach.target.footprint_prior
    assert deep is not None and prior is not None and prior.long_high is not None
    assert deep[2] == pytest.approx(-2.0 - prior.long_high / 2.0, abs=0.05)
    worst = max(planar(position, policy.target_point), planar(position, deep))  # type: ignore[arg-type]
    assert worst <= 1.1
    assert abs(position[0]) > 0.5  # beside the sofa, not off its end
    assert planar(position, SOFA_CENTRE) <= 1.2


@pytest.mark.parametrize(
    ("leg", "why"),
    [
        ({"distance": 1.9}, "the larger distance where it stops (1.85 m) is within distance"),
        ({"min_gain": 1.0}, "no stand lowers it by a metre"),
        ({"distance": 0.4}, "0.5 m from the visible centre: a stop the depth not seen does not explain"),
        ({"max_path": 0.5}, "every stand beside the sofa is farther than 0.5 m"),
    ],
)
def test_no_worst_case_leg_when_it_does_not_help(leg: dict[str, float], why: str) -> None:
    position, policy = worst_case_stop(**leg)
    assert "last leg" not in policy.trace.stop_reason, why
    assert planar(position, SOFA_CENTRE) > 1.5, why


def test_bend_turns_counts_the_turns_at_a_paths_corners() -> None:
    square = np.array(
        [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    )
    assert bend_turns(square, 15.0) == 12  # two right angles (the repeated point is no bend)
    assert bend_turns(square, 30.0) == 6
    assert bend_turns(square[:2], 15.0) == 0 and bend_turns(square[:1], 15.0) == 0
    back = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    assert bend_turns(back, 15.0) == 12  # turning round


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("distance", -1), ("min_gain", -1), ("max_path", -1), ("extra_steps", -1),
        ("rule", "nearest"), ("stand_points_per_ring", 0), ("ring_step", 0.0),
    ],
)  # fmt: skip
def test_bad_final_leg_settings_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"FinalLegConfig.{field}"):
        FinalLegConfig(**{field: value})  # type: ignore[arg-type]


def test_behind_only_growth_ignores_furniture_beside_the_object() -> None:
    """A side table touching the sofa's near end joins the map footprint; grown only behind the
    detected end (along the view), the centre stays on the sofa's axis."""

    def with_side_table(points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, float).reshape(-1, 3)
        table = (p[:, 0] >= 0.55) & (p[:, 0] <= 1.3) & (p[:, 2] >= -2.6) & (p[:, 2] <= -1.2)
        return sofa_occupied(p) | (table & (p[:, 1] > 0.0) & (p[:, 1] < 0.6))

    policy = r2f_policy(SofaPlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("sofa", ("sofa",)))
    run(policy, sofa_world(), Kinematics(), 1)
    every = policy.approach.target.footprint_centre(with_side_table, 0.0)
    behind = policy.approach.target.hidden_footprint_centre(with_side_table, 0.0)
    assert every is not None and behind is not None
    assert every[0] > 0.25 and every[2] > -3.0  # pulled sideways and forward by the table
    assert np.allclose(behind[[0, 2]], [0.0, -3.0], atol=0.06)  # the sofa alone, to 2 m from the anchor


@pytest.mark.parametrize("vln_final_leg", [False, True])
def test_r2f_vln_takes_the_last_leg_only_when_asked(vln_final_leg: bool) -> None:
    from r2f.perception.label import LabelEncoder
    from r2f.perception.text import MiniLMTextModel
    from r2f.policy.landmark_check import r2f_vln_policy
    from r2f.policy.vln import VLNConfig

    encoder = LabelEncoder(category_of={0: "Sofa"}, text_model=MiniLMTextModel.shared())
    leg = FinalLegConfig(enabled=True, rule="worst-case")
    policy = r2f_vln_policy(
        SofaPlanner(), encoder, PolicyConfig(final_leg=leg), vln_config=VLNConfig(final_leg=vln_final_leg)
    )
    assert policy.config.final_leg.enabled is vln_final_leg
    assert policy.config.final_leg.rule == "worst-case"
