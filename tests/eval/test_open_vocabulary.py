"""Open vocabulary: an episode whose goals name the house's objects by id runs, whatever its
query word, even one outside the generator's category names."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.episodes import save_episodes
from r2f.eval.generate import builtin_world
from r2f.geometry import yaw_to_quaternion
from r2f.housegen.house import write_houses
from r2f.scene.procthor import load_scene
from r2f.types import Episode, Goal


@pytest.mark.parametrize("task", ["vln", "objectnav"])
def test_a_table_named_by_object_id_runs(tmp_path: Path, task: str) -> None:
    houses = write_houses(tmp_path / "houses.jsonl.gz", [4], n_rooms=4)
    ref = f"{houses}#0"
    tables = [o for o in load_scene(ref).objects if o.category == "DiningTable"]
    assert tables  # house 4 has dining tables; "table" is none of the generator's categories
    start = builtin_world(ref).sample_start(np.random.default_rng(0))
    goals = [Goal(t.object_id, t.asset_id, "table", t.center.copy()) for t in tables]
    episode = Episode(
        episode_id="0",
        scene_id="houses.jsonl.gz#0",
        start_position=np.asarray(start, dtype=np.float64),
        start_rotation=yaw_to_quaternion(0.3),
        object_category="table",
        goals=goals[:1] if task == "vln" else goals,
        instruction_text="find the table near the chair" if task == "vln" else None,
    )
    episodes = save_episodes([episode], tmp_path / f"{task}.json.gz")
    policy = "r2f-vln" if task == "vln" else "r2f"
    out = tmp_path / "out"
    args = ["eval", "--episodes", str(episodes), "--out", str(out), "--policy", policy, "--max-steps", "6"]
    res = CliRunner().invoke(app, [*args, "--set", "sim.render.width=160", "--set", "sim.render.height=120"])
    assert res.exit_code == 0, res.output
    record = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    assert record["error"] is None and record["steps"] >= 1 and record["object_category"] == "table"
