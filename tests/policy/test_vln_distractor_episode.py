"""A deterministic VLN episode with a distractor: R2F-VLN solves it, R2F without verification
does not.

A generated 4-room house (seed 16) with two armchairs; the instruction names the one "in front
of pans". R2F stops at the first armchair it detects (a false-positive stop at the other one);
R2F-VLN's landmark map rejects it and reaches the right one (in 363 of the 500 steps with the
default preset).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.generate import make_vln_episodes
from r2f.experiment import EpisodeRunnerFactory
from r2f.housegen.house import write_houses


@pytest.mark.slow
def test_r2f_vln_solves_a_distractor_episode_that_r2f_does_not(tmp_path: Path) -> None:
    houses = write_houses(tmp_path / "houses.jsonl.gz", [11, 12, 13, 14, 15, 16], n_rooms=4)
    episodes = tmp_path / "vln.json.gz"
    make_vln_episodes(houses, episodes, 2, 5, houses=[5])
    ep = next(e for e in load_episodes(episodes) if e.episode_id == "5-0")
    assert ep.instruction_text == "the armchair in front of pans"
    assert ep.info["distractors"], "the house has another armchair"
    records = {}
    for policy in ("r2f-vln", "r2f"):
        cfg = experiment_config(
            overrides=["sim.render.width=320", "sim.render.height=240"],
            episodes=episodes,
            policy=policy,
            planning="navmesh",
            max_steps=500,  # the evaluations' budget
            seed=0,
        )
        records[policy] = EpisodeRunnerFactory(cfg)()(ep)
    vln, plain = records["r2f-vln"], records["r2f"]
    assert vln["success"] and vln["stop_reason"].endswith("landmarks verified")
    assert vln["false_positive_stop"] is False
    assert not plain["success"] and plain["false_positive_stop"] is True
    # Step accounting: every step is in exactly one phase.
    for r in (vln, plain):
        assert r["steps_exploring"] + r["steps_approaching"] + r["steps_verifying"] == r["steps"]
    assert plain["steps_verifying"] == 0
