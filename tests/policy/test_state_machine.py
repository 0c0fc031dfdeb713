"""The frontier-navigation state machine on scripted observations (no simulator, no encoder)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from r2f.geometry import camera_pose, heading_vector, wrap_angle
from r2f.language.query import TargetQuery
from r2f.planning.backends import PlannerBackend
from r2f.policy.baselines import nearest_frontier_policy
from r2f.policy.config import PolicyConfig
from r2f.policy.r2f_policy import r2f_policy
from r2f.policy.types import Mode
from r2f.types import Action, CameraIntrinsics, Observation

INTR = CameraIntrinsics.from_hfov(64, 48, 79.0)


class StraightLinePlanner(PlannerBackend):
    """Open floor: straight paths, identity projection, Euclidean lengths."""

    def _plan(self, start: Any, goal: Any, precise: bool) -> Any:
        return np.stack([np.asarray(start, float), np.asarray(goal, float)])

    def _project(self, point: Any) -> Any:
        return np.asarray(point, float) * np.array([1.0, 0.0, 1.0])

    def _navigable(self, points: Any) -> Any:
        return np.ones(len(points), dtype=bool)

    def _path_lengths(self, start: Any, goals: Any) -> Any:
        return np.linalg.norm((np.asarray(goals) - start)[:, [0, 2]], axis=1)


@dataclass
class FakeDetection:
    score: float = 0.0
    fired: bool = False
    hit: bool = False
    depth_valid: bool = True
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    target_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    camera_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tau_g: float = math.nan  # unknown: TargetConfig.strongest_evidence lets every frame count

    def estimated_point(self) -> np.ndarray:
        return self.point

    @property
    def goal_point(self) -> np.ndarray | None:
        return self.point if self.depth_valid else None


@dataclass
class FakeScores:
    table: dict[int, tuple[float, int, np.ndarray]]

    def as_dict(self) -> dict[int, tuple[float, int, np.ndarray]]:
        return self.table


class FakeRayFrontiers:
    def __init__(self) -> None:
        self.table: dict[int, tuple[float, int, np.ndarray]] = {}

    def scores(self, _t: Any) -> FakeScores:
        return FakeScores(self.table)


class FakeWorld:
    """The parts of :class:`r2f.world.WorldModel` the state machine reads."""

    def __init__(self, regions: dict[int, np.ndarray]) -> None:
        self.regions = dict(regions)
        self.detection: FakeDetection | None = FakeDetection()
        self.regions_changed = False
        self.invalidated: list[np.ndarray] = []
        self.visited: list[np.ndarray] = []
        self.ray_frontiers = FakeRayFrontiers()
        self.query_embedding = np.zeros(4)
        self.features = None

    def region_scores(self) -> FakeScores:
        return self.ray_frontiers.scores(self.query_embedding)

    def region_ids(self) -> np.ndarray:
        return np.array(sorted(self.regions), dtype=np.int64)

    def region_centroids(self) -> np.ndarray:
        return np.array([self.regions[i] for i in sorted(self.regions)]).reshape(-1, 3)

    def floor_frontier_points(self, max_points: int) -> np.ndarray:
        return np.zeros((0, 3))

    grid: tuple[np.ndarray, np.ndarray, float, float] = (np.zeros((0, 0), np.uint8), np.zeros(2), 0.1, 0.0)
    """The own map's navigability grid (classes, origin_xz, resolution, floor_y): unmapped."""

    def navigability_grid(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        return self.grid

    def region_voxels(self) -> tuple[np.ndarray, np.ndarray]:
        """Each region's only member voxel is its centroid."""
        ids = sorted(self.regions)
        return self.region_centroids(), np.arange(len(ids), dtype=np.int64)

    def mark_visited(self, point: np.ndarray) -> None:
        self.visited.append(np.asarray(point))

    invalidation_radius = 1.0

    def invalidate_near(self, point: np.ndarray, radius: float | None = None) -> None:
        self.invalidated.append(np.asarray(point))
        r = self.invalidation_radius if radius is None else radius
        self.regions = {i: c for i, c in self.regions.items() if np.linalg.norm((c - point)[[0, 2]]) > r}


class Kinematics:
    """Applies discrete actions like the built-in simulator on an open floor."""

    def __init__(self, position: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw: float = 0.0) -> None:
        self.position = np.array(position, float)
        self.yaw = yaw

    def obs(self) -> Observation:
        return Observation(
            rgb=np.zeros((48, 64, 3), np.uint8),
            depth=np.full((48, 64), np.inf, np.float32),
            pose=camera_pose(self.position, self.yaw, 1.25),
            intrinsics=INTR,
            agent_position=self.position.copy(),
            agent_yaw=self.yaw,
        )

    def apply(self, a: Action) -> None:
        if a is Action.MOVE_FORWARD:
            self.position = self.position + 0.25 * heading_vector(self.yaw)
        elif a is Action.TURN_LEFT:
            self.yaw = wrap_angle(self.yaw + math.radians(15))
        elif a is Action.TURN_RIGHT:
            self.yaw = wrap_angle(self.yaw - math.radians(15))


def run(
    policy: Any,
    world: FakeWorld,
    kin: Kinematics,
    steps: int,
    until_rejected: bool = False,
    detection: Callable[[int], FakeDetection] | None = None,
) -> list[Action]:
    """Act until STOP (or, ``until_rejected``, the first rejected candidate) or ``steps``
    actions; ``detection(step)`` gives the world's detection before each step."""
    actions = []
    for step in range(steps):
        if detection is not None:
            world.detection = detection(step)
        a = policy.act(kin.obs(), world)
        actions.append(a)
        if a is Action.STOP or (until_rejected and policy.approach.rejected):
            break
        kin.apply(a)
    return actions


def test_initial_spin_then_terminate_without_frontiers() -> None:
    policy = nearest_frontier_policy(StraightLinePlanner(), PolicyConfig(initial_spin=True, no_goal_turns=5))
    policy.reset(TargetQuery("chair", ("chair",)))
    actions = run(policy, FakeWorld({}), Kinematics(), 100)
    assert actions[:24] == [Action.TURN_LEFT] * 24  # a full circle of 15 deg turns
    assert actions[24:29] == [Action.TURN_LEFT] * 5  # look around for a frontier
    assert actions[29] is Action.STOP and len(actions) == 30
    assert policy.trace.stop_reason == "no frontier left"
    assert policy.mode is Mode.DONE
    assert policy.act(Kinematics().obs(), FakeWorld({})) is Action.STOP


def test_tracks_nearest_frontier_and_invalidates_it_on_arrival() -> None:
    far, near = np.array([0.0, 0.0, -6.0]), np.array([3.0, 0.0, 0.0])
    world = FakeWorld({0: far, 1: near})
    policy = nearest_frontier_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False, no_goal_turns=0))
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    run(policy, world, kin, 40)
    # It went to the near region first (x = 3), invalidated it on arrival ...
    assert np.allclose(world.invalidated[0], near)
    assert len(world.visited) >= 1 and np.linalg.norm((world.visited[0] - near)[[0, 2]]) < 0.5
    assert policy.trace.goals[0].region_id == 1 and policy.trace.goals[0].reason == "nearest"
    # ... then selected the remaining one.
    assert policy.trace.goals[1].region_id == 0
    assert "track_goal" in policy.trace.modes


def test_r2f_prefers_semantic_evidence_over_distance() -> None:
    far, near = np.array([0.0, 0.0, -6.0]), np.array([3.0, 0.0, 0.0])
    world = FakeWorld({0: far, 1: near})
    world.ray_frontiers.table = {0: (0.8, 5, np.array([0.0, 0.0, -1.0])), 1: (0.2, 3, np.array([1.0, 0, 0]))}
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("chair", ("chair",)))
    policy.act(Kinematics().obs(), world)
    goal = policy.trace.goals[0]
    assert goal.region_id == 0 and goal.reason == "semantic" and goal.score == pytest.approx(0.8)
    # Without any evidence it falls back to the nearest frontier.
    world.ray_frontiers.table = {}
    policy.reset(TargetQuery("chair", ("chair",)))
    policy.act(Kinematics().obs(), world)
    assert policy.trace.goals[0].region_id == 1 and policy.trace.goals[0].reason == "nearest"


@pytest.mark.parametrize(("weight", "chosen"), [(0.05, 0), (0.3, 1)])
def test_distance_weight_trades_score_for_path_length(weight: float, chosen: int) -> None:
    # far: 0.8 at 6 m, near: 0.2 at 3 m; utility 0.8 - 6w vs 0.2 - 3w flips at w = 0.2
    far, near = np.array([0.0, 0.0, -6.0]), np.array([3.0, 0.0, 0.0])
    world = FakeWorld({0: far, 1: near})
    world.ray_frontiers.table = {0: (0.8, 5, np.array([0.0, 0.0, -1.0])), 1: (0.2, 3, np.array([1.0, 0, 0]))}
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False, distance_weight=weight))
    policy.reset(TargetQuery("chair", ("chair",)))
    policy.act(Kinematics().obs(), world)
    goal = policy.trace.goals[0]
    assert goal.region_id == chosen
    assert goal.score == pytest.approx((0.8 - 6 * weight) if chosen == 0 else (0.2 - 3 * weight))


def test_arrival_turns_towards_preferred_bin() -> None:
    region = np.array([0.0, 0.0, -2.0])
    world = FakeWorld({0: region})
    # Best bin looks to the agent's left (-X at yaw 0 towards -Z).
    world.ray_frontiers.table = {0: (0.9, 1, np.array([-1.0, 0.0, 0.0]))}
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False, no_goal_turns=0))
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    actions = run(policy, world, kin, 30)
    i = next(k for k, a in enumerate(actions) if a is Action.TURN_LEFT)
    # Six left turns of 15 deg face -X, then no frontier is left: STOP.
    assert actions[i : i + 6] == [Action.TURN_LEFT] * 6
    assert actions[-1] is Action.STOP
    assert abs(wrap_angle(kin.yaw - math.pi / 2)) < 1e-6


def test_detection_switches_to_approach_and_stops_near_target() -> None:
    world = FakeWorld({0: np.array([0.0, 0.0, -8.0])})
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    run(policy, world, kin, 3)
    assert policy.mode is Mode.TRACK_GOAL
    target = np.array([2.0, 0.0, -2.0])
    world.detection = FakeDetection(score=0.9, fired=True, hit=True, point=target)
    actions = run(policy, world, kin, 60)
    assert actions[-1] is Action.STOP
    assert policy.trace.stop_reason.startswith("target reached")
    assert np.linalg.norm((kin.position - target)[[0, 2]]) <= policy.config.stop_distance + 1e-9


def test_unhit_frames_do_not_trigger_and_rejected_targets_do_not_retrigger() -> None:
    world = FakeWorld({0: np.array([0.0, 0.0, -8.0])})
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    target = np.array([1.0, 0.0, -3.0])
    world.detection = FakeDetection(score=0.9, fired=False, hit=True, point=target)
    run(policy, world, kin, 2)
    assert policy.mode is Mode.TRACK_GOAL  # hits without N_cons frames are not a detection
    policy.reject_candidate(target)
    world.detection = FakeDetection(score=0.9, fired=True, hit=True, point=target + 0.3)
    run(policy, world, kin, 2)
    assert policy.mode is not Mode.APPROACH  # within rejected_radius of a rejected candidate


def test_stall_triggers_recovery_and_abandons_goal_after_two() -> None:
    world = FakeWorld({0: np.array([0.0, 0.0, -5.0])})
    policy = nearest_frontier_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False, no_goal_turns=0))
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    actions: list[Action] = []
    for _ in range(120):  # a wall in front: forward moves do nothing
        a = policy.act(kin.obs(), world)
        actions.append(a)
        if a is Action.STOP:
            break
        if a is not Action.MOVE_FORWARD:
            kin.apply(a)
    recovery = policy.controller_config.recovery_actions
    n = len(recovery)
    starts = [i for i in range(len(actions) - n + 1) if actions[i : i + n] == recovery]
    assert starts
    assert world.invalidated, "the goal was abandoned after repeated stalls"
    # Every recovery sequence the policy queued is counted once in its trace.
    assert policy.trace.stall_recoveries == len(starts) >= 2


@pytest.mark.parametrize("avoid", [False, True])
def test_a_goal_given_up_for_stalls_is_not_chosen_again_when_its_frontier_regrows(avoid: bool) -> None:
    """A wall in front: the nearer frontier (5 m ahead) is given up after two stalls; its region
    regrows at the same place. Remembered, the farther frontier behind the agent is next."""
    ahead, behind = np.array([0.0, 0.0, -5.0]), np.array([0.0, 0.0, 7.0])
    world = FakeWorld({0: ahead, 1: behind})
    cfg = PolicyConfig(initial_spin=False, no_goal_turns=0, avoid_stalled_goals=avoid)
    policy = nearest_frontier_policy(StraightLinePlanner(), cfg)
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    for _ in range(200):
        a = policy.act(kin.obs(), world)
        if policy.trace.goal_switches:
            break
        if a is not Action.MOVE_FORWARD:  # forward moves do nothing
            kin.apply(a)
    assert policy.trace.goal_switches == 1 and policy.goal is None
    world.regions[2] = ahead + np.array([0.1, 0.0, 0.0])  # the frontier regrows after invalidation
    while policy.recovery.queue:  # the recovery under way
        kin.apply(policy.act(kin.obs(), world))
    policy.act(kin.obs(), world)
    assert policy.goal is not None
    assert policy.goal.region_id == (1 if avoid else 2)
    assert len(policy.frontiers.stalled_goals) == int(avoid)


def test_beyond_range_estimate_is_not_a_stop() -> None:
    """A detection without valid depth gives only a direction estimate: reaching it is not success."""
    world = FakeWorld({0: np.array([0.0, 0.0, -8.0])})
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False, no_goal_turns=0))
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    estimate = np.array([0.0, 0.0, -3.0])
    world.detection = FakeDetection(score=0.9, fired=True, hit=True, depth_valid=False, point=estimate)
    run(policy, world, kin, 1)
    assert policy.mode is Mode.APPROACH and not policy.target_measured
    world.detection = FakeDetection()  # the target never shows up in depth
    actions = run(policy, world, kin, 30)
    assert policy.trace.stop_reason != "target reached"
    assert any(np.allclose(q, estimate) for q in policy.approach.rejected)
    assert Action.STOP not in actions[:-1]


def test_approach_goes_to_the_centre_of_the_target_patches() -> None:
    """A large object: the first detection sees its near edge, the target patches span its top."""
    world = FakeWorld({0: np.array([0.0, 0.0, -8.0])})
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("bed", ("bed",)))
    kin = Kinematics()
    edge = np.array([0.0, 0.5, -2.0])
    top = np.array([[x, 0.5, z] for x in np.linspace(-0.5, 0.5, 11) for z in np.linspace(-3.5, -2.0, 16)])
    # a second instance 0.6 m to the side (a neighbouring chair-like object): another blob
    beside = np.array([[x, 0.5, z] for x in np.linspace(1.1, 1.5, 5) for z in np.linspace(-3.5, -2.0, 16)])
    world.detection = FakeDetection(
        score=0.9, fired=True, hit=True, point=edge, target_points=np.vstack([top, beside])
    )
    run(policy, world, kin, 1)
    assert policy.mode is Mode.APPROACH
    assert policy.target_point is not None
    assert np.allclose(policy.target_point[[0, 2]], [0.0, -2.75], atol=0.02)
    far_away = np.array([[5.0, 0.5, 5.0]])  # another instance: outside the cluster radius, ignored
    world.detection = FakeDetection(score=0.9, fired=True, hit=True, point=edge, target_points=far_away)
    run(policy, world, kin, 1)
    assert np.allclose(policy.target_point[[0, 2]], [0.0, -2.75], atol=0.02)


def test_unmeasured_detection_is_not_moved_by_partial_depth_patches() -> None:
    """Target patches measured on a nearer occluder do not replace a beyond-range estimate;
    the first measured argmax patch anchors the target."""
    world = FakeWorld({0: np.array([0.0, 0.0, -8.0])})
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("tv", ("tv",)))
    kin = Kinematics()
    estimate = np.array([0.0, 1.5, -4.0])
    occluder = np.array([[0.5, 1.5, -2.5]])
    world.detection = FakeDetection(
        score=0.9, fired=True, hit=True, depth_valid=False, point=estimate, target_points=occluder
    )
    run(policy, world, kin, 1)
    assert policy.target_point is not None and np.allclose(policy.target_point, estimate)
    measured = np.array([0.2, 1.5, -4.5])
    world.detection = FakeDetection(
        score=0.9,
        fired=True,
        hit=True,
        point=measured,
        target_points=np.array([[0.2, 1.5, -4.5], [0.4, 1.5, -4.7]]),
    )
    run(policy, world, kin, 1)
    assert policy.target_measured
    assert np.allclose(policy.target_point[[0, 2]], [0.3, -4.6])  # the occluder point is > 2 m away


def test_floor_frontier_fallback_before_terminating() -> None:
    """No 3D frontier region qualifies: the nearest 2D frontier cell (not too close) is explored."""

    class FloorWorld(FakeWorld):
        def floor_frontier_points(self, max_points: int) -> np.ndarray:
            return np.array([[0.0, 0.0, -0.5], [0.0, 0.0, -3.0], [4.0, 0.0, 0.0]])

    world = FloorWorld({})
    policy = nearest_frontier_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False, no_goal_turns=2))
    policy.reset(TargetQuery("toilet", ("toilet",)))
    kin = Kinematics()
    actions = run(policy, world, kin, 80)
    goals = [g for g in policy.trace.goals if g.reason == "floor-frontier"]
    # The cell 0.5 m away is inside the blind zone at first and skipped; from (0, -3) it is
    # the nearest one left; every cell is tried once.
    assert [tuple(g.target) for g in goals] == [(0.0, 0.0, -3.0), (0.0, 0.0, -0.5), (4.0, 0.0, 0.0)]
    assert actions[-1] is Action.STOP and policy.trace.stop_reason == "no frontier left"


def test_r2f_ignores_score_differences_below_the_evidence_margin() -> None:
    """Regions whose rays all saw walls score alike: R2F then takes the nearest frontier."""
    far, near, other = np.array([0.0, 0.0, -6.0]), np.array([3.0, 0.0, 0.0]), np.array([-5.0, 0.0, 0.0])
    world = FakeWorld({0: far, 1: near, 2: other})
    d = np.array([0.0, 0.0, -1.0])
    world.ray_frontiers.table = {0: (0.33, 1, d), 1: (0.31, 1, d), 2: (0.30, 1, d)}
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False, evidence_margin=0.05))
    policy.reset(TargetQuery("toilet", ("toilet",)))
    policy.act(Kinematics().obs(), world)
    assert policy.trace.goals[0].region_id == 1 and policy.trace.goals[0].reason == "nearest"
    world.ray_frontiers.table[0] = (0.60, 1, d)  # something related to the query seen there
    policy.reset(TargetQuery("toilet", ("toilet",)))
    policy.act(Kinematics().obs(), world)
    assert policy.trace.goals[0].region_id == 0 and policy.trace.goals[0].reason == "semantic"


@pytest.mark.parametrize("revisit_radius", [0.75, 0.0])
def test_regrown_frontier_at_a_reached_spot_is_not_revisited(revisit_radius: float) -> None:
    """A frontier seen through a window regrows after invalidation with a new centroid; its
    projection is where the agent already stood, so the far region is chosen instead."""
    reached, far = np.array([3.0, 0.0, 0.0]), np.array([0.0, 0.0, -6.0])
    world = FakeWorld({0: reached})
    cfg = PolicyConfig(initial_spin=False, no_goal_turns=4, revisit_radius=revisit_radius)
    policy = nearest_frontier_policy(StraightLinePlanner(), cfg)
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics()
    for _ in range(80):
        a = policy.act(kin.obs(), world)
        kin.apply(a)
        if world.visited and 1 not in world.regions and len(policy.trace.goals) == 1:
            # after the arrival: the frontier regrows 0.4 m away, and a far region appears
            world.regions.update({1: reached + np.array([0.3, 0.0, 0.25]), 2: far})
        if len(policy.trace.goals) >= 2:
            break
    assert len(policy.trace.goals) == 2
    expected = 2 if revisit_radius > 0 else 1
    assert policy.trace.goals[1].region_id == expected


def test_approach_target_spans_the_sparsely_seen_far_side() -> None:
    """The far half of a bed is seen by few patches: the 2-98 percentile extent still reaches it
    (its middle is the bed's centre), where the 10-90 extent would stop at the dense near half."""
    world = FakeWorld({0: np.array([0.0, 0.0, -8.0])})
    policy = r2f_policy(StraightLinePlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("bed", ("bed",)))
    near = np.array([[x, 0.5, z] for x in np.linspace(-0.5, 0.5, 11) for z in np.linspace(-2.5, -2.0, 26)])
    far = np.array([[x, 0.5, z] for x in np.linspace(-0.5, 0.5, 11) for z in np.linspace(-3.5, -2.55, 6)])
    world.detection = FakeDetection(
        score=0.9,
        fired=True,
        hit=True,
        point=np.array([0.0, 0.5, -2.0]),
        target_points=np.vstack([near, far]),
    )
    run(policy, world, Kinematics(), 1)
    assert policy.target_point is not None
    assert np.allclose(policy.target_point[[0, 2]], [0.0, -2.75], atol=0.02)


class HousePlanner(StraightLinePlanner):
    """Open floor inside the house (x >= 0.3); points outside project onto its inner edge."""

    def _project(self, point: Any) -> Any:
        p = np.asarray(point, float) * np.array([1.0, 0.0, 1.0])
        p[0] = max(p[0], 0.3)
        return p


def window_wall_grid() -> tuple[np.ndarray, np.ndarray, float, float]:
    """The own map: a wall at x in [0, 0.1) (its sill seen below a window), free on both sides."""
    from r2f.mapping.occupancy import VoxelClass

    g = np.full((100, 100), VoxelClass.FREE, dtype=np.uint8)
    g[50, :] = VoxelClass.OCCUPIED
    return g, np.array([-5.0, -5.0]), 0.1, 0.0


@pytest.mark.parametrize("policy_cls", [nearest_frontier_policy, r2f_policy])
def test_frontier_seen_through_a_window_is_not_chosen(policy_cls: Any) -> None:
    """The nearest frontier lies outside, beyond the window's wall: the body cannot get there, so
    the farther frontier inside the house is the goal; with validity off, the outside one wins."""
    outside, inside = np.array([-1.0, 1.0, -0.5]), np.array([3.0, 1.0, -3.0])
    for enabled, chosen in ((True, 1), (False, 0)):
        world = FakeWorld({0: outside, 1: inside})
        world.grid = window_wall_grid()
        cfg = PolicyConfig(initial_spin=False)
        cfg.frontier_validity.enabled = enabled
        policy = policy_cls(HousePlanner(), cfg)
        policy.reset(TargetQuery("chair", ("chair",)))
        policy.act(Kinematics((1.0, 0.0, 0.0)).obs(), world)
        assert policy.trace.goals[0].region_id == chosen
        assert policy.trace.blocked_frontiers == (1 if enabled else 0)


def test_outside_frontier_stays_a_last_resort() -> None:
    """With only the outside frontier left, the relaxed selection still drives to it before
    terminating (it may be a real opening the map has not resolved)."""
    world = FakeWorld({0: np.array([-1.0, 1.0, -0.5])})
    world.grid = window_wall_grid()
    policy = nearest_frontier_policy(HousePlanner(), PolicyConfig(initial_spin=False))
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = Kinematics((1.0, 0.0, 0.0))
    run(policy, world, kin, policy.config.no_goal_turns)
    assert [g.region_id for g in policy.trace.goals] == [0]


@pytest.mark.parametrize("policy_cls", [nearest_frontier_policy, r2f_policy])
def test_connected_rule_skips_the_window_frontier(policy_cls: Any) -> None:
    """The outside frontier's free air is cut off from the agent by the wall's occupied cells in
    the own map: the inside one is the goal."""
    outside, inside = np.array([-1.0, 1.0, -0.5]), np.array([3.0, 1.0, -3.0])
    world = FakeWorld({0: outside, 1: inside})
    world.grid = window_wall_grid()
    cfg = PolicyConfig(initial_spin=False)
    cfg.frontier_validity.connected = True
    policy = policy_cls(HousePlanner(), cfg)
    policy.reset(TargetQuery("chair", ("chair",)))
    policy.act(Kinematics((1.0, 0.0, 0.0)).obs(), world)
    assert policy.trace.goals[0].region_id == 1
    assert policy.trace.disconnected_frontiers == 1


def room_beyond_range_grid() -> tuple[np.ndarray, np.ndarray, float, float]:
    """The window wall of :func:`window_wall_grid`, and the part of the house beyond x = 4 m not
    seen yet: a flat free/unknown boundary, which has no 3D frontier voxels."""
    from r2f.mapping.occupancy import VoxelClass

    g, origin, res, floor_y = window_wall_grid()
    g = g.copy()
    g[90:, :] = VoxelClass.UNKNOWN
    g[50:90, [0, -1]] = VoxelClass.OCCUPIED  # the house's other walls
    return g, origin, res, floor_y


def test_connected_rule_walks_to_the_joined_floor_frontier_before_the_window() -> None:
    """Only the window frontier is left as a region: with the connected rule the agent walks at
    once to the 2D floor frontier at the edge of the unseen part of the house; without it, it
    drives to the window frontier's projection onto the inside of the wall."""
    outside = np.array([-1.0, 1.0, -0.5])
    for connected in (True, False):
        world = FakeWorld({0: outside})
        world.grid = room_beyond_range_grid()
        cfg = PolicyConfig(initial_spin=False)
        cfg.frontier_validity.connected = connected
        policy = nearest_frontier_policy(HousePlanner(), cfg)
        policy.reset(TargetQuery("chair", ("chair",)))
        policy.act(Kinematics((1.0, 0.0, 0.0)).obs(), world)
        goal = policy.trace.goals[0]
        if connected:
            assert goal.reason == "floor-frontier"
            assert np.allclose(np.abs(goal.target[[0, 2]]), [3.95, 0.05])  # a nearest boundary cell
        else:
            assert goal.region_id == 0  # 1.3 m from its projection: an ordinary candidate


@pytest.mark.parametrize("from_measurement", [False, True])
def test_approach_cap_from_the_first_depth_measurement(from_measurement: bool) -> None:
    """A target 8 m ahead (32 forward steps), beyond the depth range for the first 15 steps of
    the approach, with a 20-step cap: counted from the detection the cap rejects the target 3 m
    short of it; counted again from the first measurement the agent reaches it and stops."""
    target = np.array([0.0, 0.5, -8.0])
    world = FakeWorld({0: np.array([0.0, 0.0, 8.0])})
    cfg = PolicyConfig(
        initial_spin=False,
        max_approach_steps=20,
        approach_cap_from_measurement=from_measurement,
        approach_cap_counts_progress=False,
    )
    policy = r2f_policy(StraightLinePlanner(), cfg)
    policy.reset(TargetQuery("toilet", ("toilet",)))
    kin = Kinematics()

    def beyond_range_first(step: int) -> FakeDetection:
        return FakeDetection(
            score=0.9, fired=True, hit=True, depth_valid=step >= 15, point=target, target_points=target[None]
        )

    actions = run(policy, world, kin, 60, until_rejected=True, detection=beyond_range_first)
    gap = float(np.linalg.norm((kin.position - target)[[0, 2]]))
    if from_measurement:
        assert actions[-1] is Action.STOP and policy.trace.stop_reason.startswith("target reached")
        assert gap <= cfg.stop_distance and not policy.approach.rejected
    else:
        assert (
            len(actions) == 21
            and len(policy.approach.rejected) == 1
            and np.allclose(policy.approach.rejected[0], target)
        )
        assert gap == pytest.approx(3.0)


class DetourPlanner(StraightLinePlanner):
    """The only way to the target 3 m ahead is an 11 m detour round a wall: (0, 0) -> (4, 0)
    -> (4, -3) -> (0, -3); a plan follows the rest of that route from the nearest segment."""

    route = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [4.0, 0.0, -3.0], [0.0, 0.0, -3.0]])

    def _plan(self, start: Any, goal: Any, precise: bool) -> Any:
        p = np.asarray(start, float)
        gaps = []
        for a, b in zip(self.route[:-1], self.route[1:], strict=True):
            t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            gaps.append(np.linalg.norm(p - (a + t * (b - a))))
        k = int(np.argmin(gaps))
        return np.vstack([p[None], self.route[k + 1 :]])


def approach_seen_target(
    planner: PlannerBackend, cfg: PolicyConfig, category: str, target: np.ndarray, steps: int
) -> tuple[r2f_policy, Kinematics, list[Action]]:
    """R2F from the origin with ``target`` (3,) detected (measured) in every frame, until STOP, the
    first rejected candidate or ``steps`` actions: the policy, the final kinematics, the actions."""
    world = FakeWorld({0: np.array([0.0, 0.0, 8.0])})
    policy = r2f_policy(planner, cfg)
    policy.reset(TargetQuery(category, (category,)))
    world.detection = FakeDetection(score=0.9, fired=True, hit=True, point=target, target_points=target[None])
    kin = Kinematics()
    return policy, kin, run(policy, world, kin, steps, until_rejected=True)


@pytest.mark.parametrize("counts_progress", [False, True])
def test_approach_cap_counts_only_steps_that_gained_no_path(counts_progress: bool) -> None:
    """A 30-step cap cannot cover an 11 m walk (44 forward steps and the turns); counting only
    the steps that did not shorten the planned path, the agent walks the detour and stops."""
    target = np.array([0.0, 0.5, -3.0])
    cfg = PolicyConfig(
        initial_spin=False,
        max_approach_steps=30,
        approach_cap_counts_progress=counts_progress,
        approach_cap_from_measurement=False,
    )
    policy, kin, actions = approach_seen_target(DetourPlanner(), cfg, "sofa", target, 120)
    if counts_progress:
        assert actions[-1] is Action.STOP and policy.trace.stop_reason.startswith("target reached")
        assert len(actions) > 50 and not policy.approach.rejected
        assert np.linalg.norm((kin.position - target)[[0, 2]]) <= cfg.stop_distance
    else:
        assert len(actions) == 31 and len(policy.approach.rejected) == 1


class CircuitPlanner(DetourPlanner):
    """The way to a chair 3.5 m ahead passes 1 m in front of it, then circles round a table:
    (0, 0) -> (0, -2.5) -> (4, -2.5) -> (4, -4.5) -> (0, -4.5)."""

    route = np.array(
        [[0.0, 0.0, 0.0], [0.0, 0.0, -2.5], [4.0, 0.0, -2.5], [4.0, 0.0, -4.5], [0.0, 0.0, -4.5]]
    )


@pytest.mark.parametrize("accept_distance", [1.5, 0.9])
def test_approach_cap_beside_a_measured_target_stops_instead_of_rejecting(accept_distance: float) -> None:
    """The cap runs out while the agent turns onto the circuit, 1 m from the measured target: within
    ``accept_distance`` that is a STOP there (a rejection would lose the target); beyond it, the
    candidate is rejected as before."""
    target = np.array([0.0, 0.5, -3.5])
    cfg = PolicyConfig(
        initial_spin=False,
        max_approach_steps=12,
        approach_cap_counts_progress=False,
        approach_cap_from_measurement=False,
        accept_distance=accept_distance,
    )
    policy, kin, actions = approach_seen_target(CircuitPlanner(), cfg, "chair", target, 60)
    gap = float(np.linalg.norm((kin.position - target)[[0, 2]]))
    assert len(actions) == cfg.max_approach_steps + 1 and 0.9 < gap <= 1.5
    if accept_distance >= gap:
        assert actions[-1] is Action.STOP and not policy.approach.rejected
        assert policy.trace.stop_reason == "target reached (approach cap, close to it)"
    else:
        assert actions[-1] is not Action.STOP and len(policy.approach.rejected) == 1


class BedPlanner(StraightLinePlanner):
    """Open floor around a bed footprint x in [-1, 1], z in [-4.4, -2.0] (inflated by the body
    radius 0.2): a point inside projects to the nearest point of the inflated box's boundary."""

    lo, hi, radius = np.array([-1.0, -4.4]), np.array([1.0, -2.0]), 0.2

    def _project(self, point: Any) -> Any:
        p = np.asarray(point, float) * np.array([1.0, 0.0, 1.0])
        lo, hi = self.lo - self.radius, self.hi + self.radius
        xz = p[[0, 2]]
        if np.all(xz > lo) and np.all(xz < hi):
            gaps = np.concatenate([xz - lo, hi - xz])  # to x-, z-, x+, z+ sides
            k = int(np.argmin(gaps))
            xz = xz.copy()
            xz[k % 2] = lo[k % 2] if k < 2 else hi[k % 2]
        return np.array([xz[0], 0.0, xz[1]])

    def _plan(self, start: Any, goal: Any, precise: bool) -> Any:
        return np.stack([np.asarray(start, float), self._project(goal)])


def bed_face_points() -> np.ndarray:
    """A bed box taller than the camera shows only its near face (z = -2.0, 2 m wide)."""
    return np.array([[x, y, -2.0] for x in np.linspace(-1.0, 1.0, 21) for y in np.linspace(0.1, 1.2, 12)])


def test_bed_seen_only_by_its_face_stops_within_the_success_radius() -> None:
    centre = np.array([0.0, 0.5, -3.2])  # the 2.4 m deep box's centre: success counts from here
    world = FakeWorld({0: np.array([0.0, 0.0, 8.0])})
    policy = r2f_policy(
        BedPlanner(), PolicyConfig(initial_spin=False, stop_distance=0.25, approach_hidden_centre=True)
    )
    policy.reset(TargetQuery("bed", ("bed",)))
    kin = Kinematics()
    world.detection = FakeDetection(
        score=0.9, fired=True, hit=True, point=np.array([0.0, 0.6, -2.0]), target_points=bed_face_points()
    )
    actions = run(policy, world, kin, 40)
    assert actions[-1] is Action.STOP and policy.trace.stop_reason.startswith("target reached")
    assert policy.approach.target.hidden_centre is not None
    assert np.allclose(policy.approach.target.hidden_centre[[0, 2]], [0.0, -3.0], atol=0.05)
    assert np.linalg.norm((kin.position - centre)[[0, 2]]) <= 1.5
    # The paper-era rule (0.5 m from the middle of the visible face) stopped outside it.
    old = r2f_policy(
        BedPlanner(), PolicyConfig(initial_spin=False, stop_distance=0.5, approach_hidden_centre=False)
    )
    old.reset(TargetQuery("bed", ("bed",)))
    kin = Kinematics()
    run(old, world, kin, 40)
    assert np.linalg.norm((kin.position - centre)[[0, 2]]) > 1.5


@pytest.mark.parametrize(("min_shift", "hidden_used"), [(0.0, True), (0.25, True), (1.5, False)])
def test_hidden_centre_is_approached_only_beyond_the_minimum_shift(
    min_shift: float, hidden_used: bool
) -> None:
    """The bed's face hides 1.0 m behind it (square prior: 2 m wide, seen 0 m deep), so the hidden
    centre lies 1.0 m behind the visible one: used unless the minimum shift is larger."""
    world = FakeWorld({0: np.array([0.0, 0.0, 8.0])})
    world.detection = FakeDetection(
        score=0.9, fired=True, hit=True, point=np.array([0.0, 0.6, -2.0]), target_points=bed_face_points()
    )
    cfg = PolicyConfig(initial_spin=False, approach_hidden_centre=True, hidden_centre_min_shift=min_shift)
    policy = r2f_policy(BedPlanner(), cfg)
    policy.reset(TargetQuery("bed", ("bed",)))
    run(policy, world, Kinematics(), 1)
    assert policy.mode is Mode.APPROACH
    assert policy.approach.target.hidden_centre is not None
    shift = np.linalg.norm((policy.approach.target.hidden_centre - policy.target_point)[[0, 2]])
    assert shift == pytest.approx(1.0, abs=0.05)
    assert (policy.approach.goal_point is not None) == hidden_used


class WallPlanner(StraightLinePlanner):
    """A wall at z = -2.05 with a door 6 m away: the far side costs a 12 m detour."""

    def _path_lengths(self, start: Any, goals: Any) -> Any:
        g = np.asarray(goals, float)
        return super()._path_lengths(start, goals) + np.where(g[:, 2] < -2.05, 12.0, 0.0)


def test_screen_on_a_wall_is_approached_from_the_front() -> None:
    """A flat, wide object (a television) has its 'hidden centre' behind the wall: the detour
    bound keeps the approach on the agent's side."""
    screen = np.array([[x, y, -2.0] for x in np.linspace(-0.6, 0.6, 13) for y in np.linspace(1.0, 1.6, 7)])
    world = FakeWorld({0: np.array([0.0, 0.0, 8.0])})
    world.detection = FakeDetection(score=0.9, fired=True, hit=True, point=screen[0], target_points=screen)
    for planner, behind in ((WallPlanner(), False), (StraightLinePlanner(), True)):
        policy = r2f_policy(planner, PolicyConfig(initial_spin=False, approach_hidden_centre=True))
        policy.reset(TargetQuery("tv", ("tv",)))
        run(policy, world, Kinematics(), 1)
        assert policy.mode is Mode.APPROACH
        assert (policy.approach.goal_point is not None and policy.approach.goal_point[2] < -2.05) == behind


class GapKinematics(Kinematics):
    """At the start the path runs through a gap between two discrete headings: forward steps
    within 10 deg of -82 deg (the -75 and -90 deg headings) bump there; elsewhere they move."""

    def apply(self, a: Action) -> None:
        at_start = float(np.linalg.norm(self.position[[0, 2]])) < 0.01
        if a is Action.MOVE_FORWARD and at_start and abs(math.degrees(self.yaw) + 82.0) < 10.0:
            return
        super().apply(a)


@pytest.mark.parametrize("sweep", [False, True])
def test_bump_sweep_leaves_a_gap_between_two_headings(sweep: bool) -> None:
    goal = 6.0 * heading_vector(math.radians(-82.0))
    world = FakeWorld({0: goal + np.array([0.0, 1.0, 0.0])})
    cfg = PolicyConfig(initial_spin=False, no_goal_turns=0, bump_sweep=sweep)
    policy = nearest_frontier_policy(StraightLinePlanner(), cfg)
    policy.reset(TargetQuery("chair", ("chair",)))
    kin = GapKinematics(yaw=math.radians(-90.0))
    actions = run(policy, world, kin, 14)  # within the stall window: no recovery yet
    left = float(np.linalg.norm(kin.position[[0, 2]])) > 0.2
    assert left == sweep, actions
    if sweep:
        # Forward at -90 and -75 bumped, so the agent left by -60 deg, the free heading nearest.
        turned = [a for a in actions[: actions.index(Action.MOVE_FORWARD, 3)] if a is not Action.MOVE_FORWARD]
        assert turned == [Action.TURN_LEFT, Action.TURN_LEFT]
        assert np.linalg.norm((kin.position - goal)[[0, 2]]) < 5.0  # over a metre on its way


def test_blocked_headings_sweep_outward_and_forget_on_moving() -> None:
    from r2f.planning.controller import BlockedHeadings

    b = BlockedHeadings(15.0, 0.01)
    here, r = np.zeros(3), math.radians
    b.update(here, r(-90), bumped=True)
    assert b.next_action(r(-90), r(-82)) is Action.TURN_LEFT  # to -75
    b.update(here, r(-75), bumped=True)
    assert b.next_action(r(-75), r(-82)) is Action.TURN_LEFT  # to -60 (22 deg off; -105 is 23)
    assert b.next_action(r(-60), r(-82)) is Action.MOVE_FORWARD
    assert b.blocked(r(-89)) and not b.blocked(r(-60))
    b.update(np.array([0.2, 0.0, 0.0]), r(-60), bumped=False)
    assert not b.any and b.next_action(r(-75), r(-82)) is Action.MOVE_FORWARD
    for k in range(24):
        b.update(here, r(15 * k), bumped=True)
    assert b.next_action(r(0), r(10)) is None
