"""(scene, episode) is the identity of an episode wherever one is named: an id used in two scenes
(as Habitat files number episodes per scene) needs --scene, recordings never overwrite each
other, and --record after a resume records the episodes this call runs."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.generate import make_objectnav_episodes
from r2f.housegen.house import write_houses


@pytest.fixture(scope="module")
def same_ids(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("ids")
    houses = write_houses(d / "houses.jsonl.gz", [3, 3], n_rooms=3)
    path = d / "episodes.json.gz"
    make_objectnav_episodes(houses, path, 1, 3)
    data = json.loads(gzip.decompress(path.read_bytes()))
    assert len({e["scene_id"] for e in data["episodes"]}) == 2
    for e in data["episodes"]:
        e["episode_id"] = "0"  # numbered per scene
    path.write_bytes(gzip.compress(json.dumps(data).encode()))
    return path


@pytest.mark.parametrize(
    "command",
    [
        ["replay", "--out", "{d}/r"],
        ["bench", "step"],
        ["bag", "export", "--out", "{d}/b"],
    ],
)
def test_an_id_in_two_scenes_needs_the_scene(same_ids: Path, command: list[str]) -> None:
    argv = [a.format(d=same_ids.parent) for a in command] + ["--episodes", str(same_ids), "--episode-id", "0"]
    res = CliRunner().invoke(app, argv)
    errors = [line for line in res.output.splitlines() if line.startswith("error:")]
    assert res.exit_code == 2 and len(errors) == 1 and "is in 2 scenes" in errors[0], res.output
    assert "--scene" in errors[0]
    res = CliRunner().invoke(app, [*argv, "--scene", "nope#3"])
    assert res.exit_code == 2 and "no episode '0' of scene 'nope#3'" in res.output, res.output


def test_records_of_two_scenes_and_a_resume_each_get_a_recording(same_ids: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    base = ["eval", "--episodes", str(same_ids), "--out", str(out), "--max-steps", "3"]
    res = CliRunner().invoke(app, [*base, "--limit", "1", "--record", "1"])
    assert res.exit_code == 0, res.output
    assert len(list((out / "rerun").glob("*.rrd"))) == 1
    res = CliRunner().invoke(app, [*base, "--record", "1"])  # resumes: the second scene's "0" runs now
    assert res.exit_code == 0, res.output
    assert len(list((out / "rerun").glob("*.rrd"))) == 2  # recorded, not written over the first
