"""Goal counts in episode records: every goal the state machine starts, and the switches (goals
left before arrival), counted on a real episode against the policy's own trace."""

from __future__ import annotations

from pathlib import Path

import pytest

from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.generate import make_objectnav_episodes
from r2f.eval.report import summarize
from r2f.experiment import EpisodeRunnerFactory
from r2f.housegen.house import write_houses


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("switches")
    houses = write_houses(folder / "houses.jsonl.gz", [5], n_rooms=3)
    out = folder / "episodes.json.gz"
    make_objectnav_episodes(houses, out, 1, 5)
    return out


def test_goal_counts_match_the_trace(episode_file: Path) -> None:
    cfg = experiment_config(
        overrides=["sim.render.width=320", "sim.render.height=240"],
        episodes=episode_file,
        policy="r2f",
        max_steps=200,
    )
    run = EpisodeRunnerFactory(cfg)()
    (episode,) = load_episodes(episode_file)
    rec = run(episode)
    trace = run.agent.policy.trace
    assert rec["goals"] == len(trace.goals) >= 1
    assert rec["semantic_goals"] == sum(g.reason == "semantic" for g in trace.goals)
    assert rec["goal_switches"] == trace.goal_switches
    # A switch leaves a goal that was started, so there are never more switches than goals.
    assert 0 <= rec["goal_switches"] <= rec["goals"]
    summary = summarize([rec])
    assert summary["mean_goals"] == rec["goals"]
    assert summary["mean_goal_switches"] == rec["goal_switches"]


def test_a_step_cap_per_goal_shows_up_as_switches(episode_file: Path) -> None:
    """With at most 3 steps per goal every longer leg is given up: switches appear, and each one
    is a goal that did not end in arrival."""
    cfg = experiment_config(
        overrides=[
            "sim.render.width=320",
            "sim.render.height=240",
            "agent.state_machine.max_steps_per_goal=3",
        ],
        episodes=episode_file,
        policy="nearest-frontier",
        max_steps=120,
    )
    run = EpisodeRunnerFactory(cfg)()
    (episode,) = load_episodes(episode_file)
    rec = run(episode)
    assert rec["goal_switches"] >= 1
    assert rec["goal_switches"] <= rec["goals"]
