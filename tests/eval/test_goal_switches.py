"""Goal counts in episode records: every goal the state machine starts, and the switches (goals
left before arrival), counted on a real episode against the policy's own trace."""

from __future__ import annotations

from pathlib import Path

import pytest

from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.report import summarize
from r2f.experiment import EpisodeRunnerFactory
from tests.generated import generated_objectnav_file


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generated_objectnav_file(tmp_path_factory.mktemp("switches"), seed=5, n_rooms=3, per_house=1)


def _run(episode_file: Path, policy: str, max_steps: int, overrides: tuple[str, ...] = ()) -> tuple:
    cfg = experiment_config(
        overrides=["sim.render.width=320", "sim.render.height=240", *overrides],
        episodes=episode_file,
        policy=policy,
        max_steps=max_steps,
    )
    run = EpisodeRunnerFactory(cfg)()
    (episode,) = load_episodes(episode_file)
    return run(episode), run


def test_goal_counts_match_the_trace(episode_file: Path) -> None:
    rec, run = _run(episode_file, "r2f", 200)
    trace = run.agent.policy.trace
    assert rec["goals"] == len(trace.goals) >= 1
    assert rec["semantic_goals"] == sum(g.reason == "semantic" for g in trace.goals)
    assert rec["goal_switches"] == trace.goal_switches
    # A switch leaves a goal that was started, so there are never more switches than goals.
    assert 0 <= rec["goal_switches"] <= rec["goals"]
    summary = summarize([rec])
    assert summary["mean_goals"] == rec["goals"]
    assert summary["mean_goal_switches"] == rec["goal_switches"]
    assert rec["stall_recoveries"] == trace.stall_recoveries
    assert summary["mean_stall_recoveries"] == rec["stall_recoveries"]
    assert summary["mean_blocked_forward_steps"] == rec["blocked_forward_steps"] >= 0


def test_a_step_cap_per_goal_shows_up_as_switches(episode_file: Path) -> None:
    """With at most 3 steps per goal every longer leg is given up: switches appear, and each one
    is a goal that did not end in arrival."""
    rec, _ = _run(episode_file, "nearest-frontier", 120, ("agent.state_machine.max_steps_per_goal=3",))
    assert rec["goal_switches"] >= 1
    assert rec["goal_switches"] <= rec["goals"]
