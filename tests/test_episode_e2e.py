"""A whole R2F episode on the built-in simulator: real rendering, mapping, label encoder, policy."""

from __future__ import annotations

from pathlib import Path

import pytest

from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.experiment import EpisodeRunnerFactory
from tests.generated import generated_objectnav_file

SEED = 3


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generated_objectnav_file(tmp_path_factory.mktemp("e2e"), seed=SEED, n_rooms=3, per_house=2)


def _run(episode_file: Path, policy: str) -> list[dict]:
    cfg = experiment_config(
        overrides=["sim.render.width=320", "sim.render.height=240"],
        episodes=episode_file,
        policy=policy,
        max_steps=300,
        seed=0,
    )
    run = EpisodeRunnerFactory(cfg)()
    return [run(ep) for ep in load_episodes(episode_file)]


def _outcome(r: dict) -> tuple:
    return (r["episode_id"], r["success"], r["steps"], round(r["path_length"], 6), r["stop_reason"])


def test_r2f_episode_succeeds_deterministically(episode_file: Path) -> None:
    first = _run(episode_file, "r2f")
    assert all(r["success"] for r in first), [(_outcome(r), r["distance_to_goal"]) for r in first]
    assert all(0.0 < r["spl"] <= 1.0 for r in first)
    second = _run(episode_file, "r2f")
    assert [_outcome(r) for r in first] == [_outcome(r) for r in second]


@pytest.fixture(scope="module")
def four_room_bed_episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generated house seed 8 (4 rooms), episode 0-0: find a bed in another room."""
    return generated_objectnav_file(tmp_path_factory.mktemp("e2e_rooms"), seed=8, n_rooms=4, per_house=3)


@pytest.fixture(scope="module")
def five_room_bed_episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generated house seed 9 (5 rooms), episode 0-2: find a bed in another room."""
    return generated_objectnav_file(tmp_path_factory.mktemp("e2e_rooms5"), seed=9, n_rooms=5, per_house=3)


RELEVANCY = [
    "agent.world.ray_frontiers.pooling=max",
    "agent.world.ray_frontiers.relevancy=auto",
    "agent.world.ray_frontiers.min_score=0.0",
    "agent.world.canonical_phrases=[floor,wall,ceiling,door,window]",
]
"""Ray-frontier bins scored by their most query-like ray as a relevancy against plain structure,
evidence only where it is positive: the scoring under which room context carries a prior."""


def _run_one(episode_file: Path, policy: str, preset: str, overrides: list[str], episode_id: str) -> dict:
    cfg = experiment_config(
        preset,
        overrides=["sim.render.width=320", "sim.render.height=240", *overrides],
        episodes=episode_file,
        policy=policy,
        max_steps=300,
        seed=0,
    )
    run = EpisodeRunnerFactory(cfg)()
    (episode,) = [e for e in load_episodes(episode_file) if e.episode_id == episode_id]
    return run(episode)


def test_room_context_takes_r2f_to_the_bed_on_a_shorter_path_than_nearest_frontier(
    four_room_bed_episode: Path,
) -> None:
    """Rays into the bedroom carry "bedroom floor/wall", which scores above plain structure
    for "bed", so R2F (preset ``ours``) heads for the bedroom while nearest-frontier explores the
    closer rooms first; without room context R2F has no such evidence and wanders. (Relevancy
scoring, :data:`RELEVANCY`; the default ``ours`` takes evidence only from glimpses of the target.)"""
    nf = _run_one(four_room_bed_episode, "nearest-frontier", "paper", [], "0-0")
    rooms_on = [*RELEVANCY, "agent.encoder.room_context=true"]
    rooms_off = [*RELEVANCY, "agent.encoder.room_context=false"]
    with_rooms = _run_one(four_room_bed_episode, "r2f", "paper", rooms_on, "0-0")
    without = _run_one(four_room_bed_episode, "r2f", "paper", rooms_off, "0-0")
    assert nf["object_category"] == "bed"
    assert with_rooms["success"] and nf["success"]
    assert with_rooms["path_length"] < nf["path_length"] - 1.0, (with_rooms["path_length"], nf["path_length"])
    assert with_rooms["path_length"] < without["path_length"], (
        with_rooms["path_length"],
        without["path_length"],
    )


def test_room_prior_takes_r2f_to_the_bed_on_a_shorter_path_than_nearest_frontier(
    five_room_bed_episode: Path,
) -> None:
    """With the room-prior tier (preset ``ours``: ``room_prior.enabled``), R2F heads
    for the frontier whose rays land in a bedroom (P(bed | bedroom) 0.97 in the shipped table)
    while nearest-frontier explores the closer rooms first; without the tier R2F explores like
    nearest-frontier (no glimpse of the bed)."""
    nf = _run_one(five_room_bed_episode, "nearest-frontier", "ours", [], "0-2")
    tier = ["agent.state_machine.room_prior.enabled=true"]
    on = _run_one(five_room_bed_episode, "r2f", "ours", tier, "0-2")
    off = _run_one(
        five_room_bed_episode, "r2f", "ours", ["agent.state_machine.room_prior.enabled=false"], "0-2"
    )
    assert on["object_category"] == "bed" and on["success"] and nf["success"]
    assert on["room_prior_goals"] >= 1 and off["room_prior_goals"] == 0
    assert on["path_length"] < nf["path_length"] - 1.0, (on["path_length"], nf["path_length"])
    assert on["path_length"] < off["path_length"] - 1.0, (on["path_length"], off["path_length"])
