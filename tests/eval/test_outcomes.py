"""Outcome classes: each class on constructed records, and on scripted episodes run through the
one episode loop (``run_episode``) in a generated house with the built-in simulator."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from rich.console import Console

from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.generate import make_objectnav_episodes
from r2f.eval.metrics import MetricsConfig, navigation_oracle, planar_distance_to_goals, success_points
from r2f.eval.outcomes import GoalVisibility, OutcomeConfig, classify_outcome, recent_travel, stop_target
from r2f.eval.report import print_table, summarize
from r2f.eval.runner import run_evaluation
from r2f.experiment import EpisodeRunnerFactory, run_episode
from r2f.housegen.house import write_houses
from r2f.scene.model import SceneObject
from r2f.types import Action, Episode, Goal

R = 1.5  # success radius of the constructed records


def rec(**kw: Any) -> dict[str, Any]:
    base: dict[str, Any] = {"error": None, "success": False, "stopped": False, "distance_to_goal": 8.0}
    base.update(kw)
    return base


# --------------------------------------------------------------------------- constructed records


def test_each_class_on_constructed_records() -> None:
    assert classify_outcome(rec(error="ValueError: x", success=True), R) == "error"
    assert classify_outcome(rec(success=True, stopped=True, distance_to_goal=1.0), R) == "success"
    assert classify_outcome(rec(stopped=True, distance_to_goal=2.9), R) == "stopped_too_far"
    assert classify_outcome(rec(stopped=True, distance_to_goal=3.0), R) == "stopped_too_far"  # <= 2x
    assert classify_outcome(rec(stopped=True, distance_to_goal=3.01), R) == "stopped_wrong_place"
    assert classify_outcome(rec(stopped=True, distance_to_goal=None), R) == "stopped_wrong_place"
    assert classify_outcome(rec(recent_travel_m=0.2, goal_seen=False), R) == "stuck"  # before never_seen
    assert classify_outcome(rec(recent_travel_m=0.7, goal_seen=False), R) == "never_seen"
    assert classify_outcome(rec(recent_travel_m=0.7, goal_seen=True), R) == "seen_not_reached"
    # Unknown evidence is no evidence: no travel figure is not stuck, unknown visibility not unseen.
    assert classify_outcome(rec(recent_travel_m=None, goal_seen=None), R) == "seen_not_reached"
    # A STOP away from the goal stays a stop, whatever the motion or visibility.
    assert (
        classify_outcome(rec(stopped=True, recent_travel_m=0.0, goal_seen=False), R) == "stopped_wrong_place"
    )


def test_wrong_instance_and_false_positive_stops_on_constructed_records() -> None:
    # A distractor stop (within a success radius of a same-category instance, or the target on one)
    # is a wrong instance, even near the goal.
    assert classify_outcome(rec(stopped=True, false_positive_stop=True), R) == "wrong_instance"
    assert classify_outcome(rec(stopped=True, stop_target="distractor"), R) == "wrong_instance"
    assert classify_outcome(rec(stopped=True, distance_to_goal=2.0, stop_target="distractor"), R) == (
        "wrong_instance"
    )
    # A stop for something of another category, or for nothing, far from the goal: a false positive.
    for target in ("other_object", "nothing"):
        assert classify_outcome(rec(stopped=True, stop_target=target), R) == "false_positive_stop"
        assert classify_outcome(rec(stopped=True, distance_to_goal=2.0, stop_target=target), R) == (
            "stopped_too_far"
        )
    # The target was real (or unknown): the stop missed it.
    assert classify_outcome(rec(stopped=True, stop_target="goal"), R) == "stopped_wrong_place"
    assert classify_outcome(rec(stopped=True, stop_target=None), R) == "stopped_wrong_place"
    # A success stays a success whatever it stopped for.
    assert classify_outcome(rec(success=True, stopped=True, stop_target="nothing"), R) == "success"


def box(object_id: str, category: str, x: float, z: float, size: float = 1.0) -> SceneObject:
    return SceneObject(
        semantic_id=len(object_id),
        object_id=object_id,
        category=category,
        asset_id="a",
        center=np.array([x, 0.5, z]),
        size=np.array([size, 1.0, size]),
        yaw=0.0,
        is_floor_obstacle=True,
    )


def test_stop_target_prefers_a_goal_then_a_distractor_among_near_objects() -> None:
    objects = [box("g", "Bed", 0.0, 0.0), box("d", "Bed", 5.0, 0.0), box("s", "Sofa", 0.0, 1.0)]
    ep = Episode(
        "e", "s#0", np.zeros(3), np.array([0, 0, 0, 1.0]), "bed", [Goal("g", "bed", "bed", np.zeros(3))]
    )
    # Inside the goal's footprint and 0.5 m from the sofa's: the goal wins.
    assert stop_target(objects, ep, [0.2, 0.5, 0.3], 0.5) == ("goal", "Bed")
    assert stop_target(objects, ep, [5.1, 0.9, 0.0], 0.5) == ("distractor", "Bed")
    assert stop_target(objects, ep, [0.0, 0.5, 1.8], 0.5) == ("other_object", "Sofa")
    assert stop_target(objects, ep, [0.0, 0.5, 1.8], 0.2) == ("nothing", None)
    assert stop_target(objects, ep, [0.0, 3.0, 0.0], 0.5) == ("nothing", None)  # above the bed
    assert stop_target(objects, ep, None, 0.5) == (None, None)
    assert stop_target([], ep, [0.0, 0.5, 0.0], 0.5) == (None, None)


def test_thresholds_come_from_the_config() -> None:
    cfg = OutcomeConfig(too_far_factor=3.0, stuck_distance=1.0)
    assert classify_outcome(rec(stopped=True, distance_to_goal=4.0), R, cfg) == "stopped_too_far"
    assert classify_outcome(rec(recent_travel_m=0.7, goal_seen=True), R, cfg) == "stuck"
    with pytest.raises(ValueError, match="stuck_window"):
        OutcomeConfig(stuck_window=0)
    with pytest.raises(ValueError, match="too_far_factor"):
        OutcomeConfig(too_far_factor=0.5)


def test_recent_travel() -> None:
    # Out 1 m along x, back to the start: the farthest point of the last 4 steps from step 0 is 1 m.
    p = np.array([[0, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [0.5, 0, 0], [0, 0, 0]], dtype=float)
    assert recent_travel(p, 4) == pytest.approx(1.0)
    assert recent_travel(p, 2) == pytest.approx(1.0)  # window starts at x=1.0, goes back to 0
    assert recent_travel(p, 5) is None  # fewer steps than the window
    assert recent_travel(np.zeros((7, 3)), 6) == 0.0


def test_goal_visibility_on_constructed_frames() -> None:
    def frame(ids: list[int]) -> Any:
        sem = np.full((4, 4), -1, dtype=np.int32)
        sem.flat[: len(ids)] = ids
        return SimpleNamespace(semantic=sem)

    v = GoalVisibility([7, 9], OutcomeConfig(min_goal_pixels=2))
    v.observe(frame([3, 8, 100]), 0)  # no goal id; 100 is beyond the lookup table
    v.observe(frame([9]), 1)  # one pixel: below min_goal_pixels
    assert v.seen is False and v.first_seen_step is None
    v.observe(frame([7, 9, 3]), 2)
    v.observe(frame([7, 7, 7]), 3)
    assert v.seen is True and v.first_seen_step == 2
    assert GoalVisibility(None).seen is None  # no goal ids: unknown
    blind = GoalVisibility([1])
    blind.observe(SimpleNamespace(semantic=None), 0)
    assert blind.seen is None  # a frame without a semantic image: unknown


def test_summary_counts_outcomes_per_category_and_table_shows_them() -> None:
    records = [
        {"episode_id": "0", "scene_id": "s", "object_category": "bed", "outcome": "success", "success": True},
        {"episode_id": "1", "scene_id": "s", "object_category": "bed", "outcome": "never_seen"},
        {"episode_id": "2", "scene_id": "s", "object_category": "sofa", "outcome": "stuck"},
        {"episode_id": "3", "scene_id": "s", "object_category": "sofa", "error": "RuntimeError: x"},
    ]
    s = summarize(records)
    assert s["outcomes"]["success"] == 1 and s["outcomes"]["never_seen"] == 1
    assert s["outcomes"]["stuck"] == 1 and s["outcomes"]["error"] == 1
    assert s["outcomes"]["stopped_too_far"] == 0  # every class present, zeros included
    assert s["per_category"]["bed"]["outcomes"]["never_seen"] == 1
    assert s["per_category"]["sofa"]["outcomes"] == {
        **dict.fromkeys(s["outcomes"], 0),
        "stuck": 1,
        "error": 1,
    }
    console = Console(record=True, width=200)
    print_table(s, console)
    text = console.export_text()
    assert "outcomes" in text and "never_seen" in text and "seen_not_reached" in text


def test_runner_error_record_has_error_outcome(tmp_path: Path) -> None:
    def boom(ep: Episode) -> dict[str, Any]:
        raise RuntimeError("no")

    ep = Episode("e0", "s", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), "bed", [])
    s = run_evaluation([ep], boom, tmp_path, progress=False, show_table=False)
    assert s["outcomes"]["error"] == 1


# --------------------------------------------------------------------------- scripted episodes


class ScriptedAgent:
    """Plays a fixed action list (the last action repeats); the minimum ``run_episode`` needs."""

    def __init__(self, actions: list[Action], target_point: np.ndarray | None = None) -> None:
        self.actions = actions
        self.i = 0
        self.config = SimpleNamespace(policy="scripted")
        self.encoder = SimpleNamespace(name="none")
        self.planner = SimpleNamespace(elapsed_s=0.0)
        self.world = SimpleNamespace(
            timings=SimpleNamespace(encode=0.0, integrate=0.0, frontiers=0.0, ray_frontiers=0.0, detect=0.0)
        )
        self.last_policy_s = 0.0
        self.policy = SimpleNamespace(trace=SimpleNamespace(stop_reason=""), target_point=target_point)

    def understand(self, query: str, instruction: bool = False) -> str:
        return query

    def reset(self, query: str, obs: Any, episode_key: int = 0) -> None:
        self.i = 0

    def act(self, obs: Any) -> Action:
        a = self.actions[min(self.i, len(self.actions) - 1)]
        self.i += 1
        return a


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, list[Episode]]:
    folder = tmp_path_factory.mktemp("outcomes")
    houses = write_houses(folder / "houses.jsonl.gz", [11], n_rooms=4)
    make_objectnav_episodes(houses, folder / "objnav.json.gz", 6, 5)
    cfg = experiment_config(
        overrides=["sim.render.width=160", "sim.render.height=120"],
        episodes=folder / "objnav.json.gz",
        max_steps=40,
        seed=0,
    )
    runner = EpisodeRunnerFactory(cfg)()
    return runner.sim, load_episodes(folder / "objnav.json.gz")


def _run(
    sim: Any,
    ep: Episode,
    actions: list[Action],
    max_steps: int,
    window: int = 1000,
    target_point: np.ndarray | None = None,
) -> dict[str, Any]:
    metrics = MetricsConfig(max_steps=max_steps, outcomes=OutcomeConfig(stuck_window=window))
    return run_episode(sim, ScriptedAgent(actions, target_point), ep, metrics)  # type: ignore[arg-type]


def _start_at(sim: Any, ep: Episode, low: float, high: float) -> Episode | None:
    """``ep`` started at a navigable point whose planar distance to the nearest goal is in (low, high]."""
    sim.reset(ep)
    pts = success_points(navigation_oracle(sim), ep.goals, high, 0.1)
    for p in pts:
        if low < planar_distance_to_goals(p, ep.goals) <= high - 0.05 and sim.navgrid.is_navigable(p):
            return dataclasses.replace(ep, start_position=np.asarray(p, dtype=np.float64))
    return None


@pytest.mark.parametrize(("low", "high", "outcome"), [(0.0, 1.4, "success"), (1.7, 3.0, "stopped_too_far")])
def test_scripted_stops(world: tuple[Any, list[Episode]], low: float, high: float, outcome: str) -> None:
    sim, episodes = world
    ep = next(e for e in (_start_at(sim, e, low, high) for e in episodes) if e is not None)
    r = _run(sim, ep, [Action.STOP], 10)
    assert r["stopped"] and r["outcome"] == outcome


def test_scripted_stop_far_away_is_wrong_place(world: tuple[Any, list[Episode]]) -> None:
    sim, episodes = world
    ep = next(e for e in episodes if planar_distance_to_goals(e.start_position, e.goals) > 3.5)
    r = _run(sim, ep, [Action.MOVE_FORWARD, Action.STOP], 10)
    assert r["outcome"] == "stopped_wrong_place" and r["distance_to_goal"] > 3.0


def test_scripted_stop_for_a_look_alike_or_nothing_is_a_false_positive(
    world: tuple[Any, list[Episode]],
) -> None:
    """STOP far from the goal: what the policy was approaching decides between a real target
    reached badly (wrong place) and a false positive (another object, or no object at all)."""
    sim, episodes = world
    ep = next(e for e in episodes if planar_distance_to_goals(e.start_position, e.goals) > 3.5)
    sim.reset(ep)
    goal_ids = {g.object_id for g in ep.goals}
    goal = next(o for o in sim.scene.objects if o.object_id in goal_ids)
    other = next(o for o in sim.scene.objects if o.category != goal.category)
    on_goal = _run(sim, ep, [Action.STOP], 5, target_point=goal.center)
    assert on_goal["stop_target"] == "goal" and on_goal["outcome"] == "stopped_wrong_place"
    on_other = _run(sim, ep, [Action.STOP], 5, target_point=other.center)
    assert on_other["stop_target"] == "other_object" and on_other["stop_target_category"] == other.category
    assert on_other["outcome"] == "false_positive_stop"
    in_the_air = np.array([goal.center[0], 50.0, goal.center[2]])
    nothing = _run(sim, ep, [Action.STOP], 5, target_point=in_the_air)
    assert nothing["stop_target"] == "nothing" and nothing["outcome"] == "false_positive_stop"
    no_point = _run(sim, ep, [Action.STOP], 5)
    assert no_point["stop_target"] is None and no_point["outcome"] == "stopped_wrong_place"


def test_scripted_turning_in_place_is_stuck(world: tuple[Any, list[Episode]]) -> None:
    sim, episodes = world
    r = _run(sim, episodes[0], [Action.TURN_LEFT], 30, window=20)
    assert r["steps"] == 30 and r["recent_travel_m"] == 0.0 and r["outcome"] == "stuck"


def test_scripted_seen_and_never_seen_match_the_semantic_images(world: tuple[Any, list[Episode]]) -> None:
    """One full turn in place (12 x 30 deg) from starts near and far from the goal; the recorded
    first-seen step equals a direct scan of every frame's semantic image for the goal instances."""
    sim, episodes = world
    near = [e for e in (_start_at(sim, e, 0.0, 1.4) for e in episodes) if e is not None]
    outcomes = set()
    for ep in near + list(episodes):
        frames: list[np.ndarray] = [sim.reset(ep).semantic]

        def keep(step: int, obs: Any, action: Action, agent: Any, frames: list[np.ndarray] = frames) -> None:
            frames.append(obs.semantic)

        metrics = MetricsConfig(max_steps=12, outcomes=OutcomeConfig(stuck_window=1000))
        r = run_episode(sim, ScriptedAgent([Action.TURN_LEFT]), ep, metrics, on_step=keep)  # type: ignore[arg-type]
        wanted = {g.object_id for g in ep.goals}
        ids = [o.semantic_id for o in sim.scene.objects if o.object_id in wanted]
        seen = [t for t, sem in enumerate(frames) if np.isin(sem, ids).any()]
        assert r["first_goal_seen_step"] == (seen[0] if seen else None)
        assert r["goal_seen"] is bool(seen)
        assert r["outcome"] == ("seen_not_reached" if seen else "never_seen")
        outcomes.add(r["outcome"])
    assert outcomes == {"seen_not_reached", "never_seen"}
