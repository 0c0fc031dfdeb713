"""Bad command-line inputs: one ``error:`` line naming the problem, exit code 2, no traceback."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.generate import make_objectnav_episodes
from r2f.eval.lock import LOCK_FILE
from r2f.housegen.house import generate_house, write_houses


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("cli")
    houses = write_houses(d / "houses.jsonl.gz", [3], n_rooms=3)
    episodes = d / "episodes.json.gz"
    make_objectnav_episodes(houses, episodes, 2, 3)
    empty = d / "empty.json.gz"
    empty.write_bytes(gzip.compress(b'{"episodes": [], "goals_by_category": {}}'))
    data = json.loads(gzip.decompress(episodes.read_bytes()))
    first = data["episodes"][0]
    goals = data["goals_by_category"][f"houses.jsonl.gz#0_{first['object_category']}"]
    first["object_category"] = "toilet_that_is_not_there"
    # Goals not named by object id: the category decides; named by an id the house lacks: refused.
    unnamed = [{**g, "object_id": ""} for g in goals]
    data["goals_by_category"]["houses.jsonl.gz#0_toilet_that_is_not_there"] = unnamed
    absent = d / "absent.json.gz"
    absent.write_bytes(gzip.compress(json.dumps(data).encode()))
    data["goals_by_category"]["houses.jsonl.gz#0_toilet_that_is_not_there"] = [
        {**g, "object_id": "no-such-object"} for g in goals
    ]
    unknown_id = d / "unknown_id.json.gz"
    unknown_id.write_bytes(gzip.compress(json.dumps(data).encode()))
    data["episodes"][0]["scene_id"] = "scene.glb"  # a Habitat-sim mesh
    data["goals_by_category"]["scene.glb_toilet_that_is_not_there"] = goals
    glb = d / "glb.json.gz"
    glb.write_bytes(gzip.compress(json.dumps(data).encode()))
    far = generate_house(0, n_rooms=3)
    far["objects"][0]["position"]["x"] = 1e9
    huge = d / "huge.jsonl.gz"
    huge.write_bytes(gzip.compress((json.dumps(far) + "\n").encode()))
    a_file = d / "a_file.txt"
    a_file.write_text("x")
    locked = d / "locked"
    locked.mkdir()
    (locked / LOCK_FILE).write_text(json.dumps({"pid": 1, "host": "another-host"}))
    mismatch = d / "mismatch"
    mismatch.mkdir()
    (mismatch / "run.json").write_text(json.dumps({"format": 2, "task": "objectnav", "policy": "random"}))
    (mismatch / "episodes.jsonl").write_text(json.dumps({"episode_id": "0-0", "scene_id": "x#0"}) + "\n")
    return {
        "d": d, "houses": houses, "episodes": episodes, "empty": empty, "absent": absent,
        "unknown_id": unknown_id, "glb": glb, "huge": huge,
        "file": a_file, "locked": locked, "mismatch": mismatch,
    }  # fmt: skip


# (arguments with {name} placeholders, expected message fragment). Every case exits 2.
BAD_INPUTS: list[tuple[str, str]] = [
    ("houses make --out {d}/h.jsonl.gz --n 0", "--n must be >= 1, got 0"),
    ("houses make --out {d}/h.jsonl.gz --seed -1", "--seed must be >= 0, got -1"),
    ("houses make --out {d}/h.txt", "must end in .jsonl.gz or .jsonl"),
    ("houses make --out {d}", "is a folder, expected a file name"),
    ("houses make --out {file}/h.jsonl.gz", "is a file, not a folder"),
    ("houses make --out /proc/r2f-test/h.jsonl.gz", "cannot write in /proc"),
    ("episodes make {houses} --out {d}/e.json.gz --per-house 0", "--per-house must be between 1 and 1000"),
    ("episodes make {houses} --out {d}/e.json.gz --task foo", "--task must be one of objectnav, vln"),
    ("episodes make {d}/nope.jsonl.gz --out {d}/e.json.gz", "nope.jsonl.gz does not exist"),
    ("episodes make {houses} --out {d}/e.txt", "must end in .json.gz or .json"),
    ("eval --episodes {episodes} --out {d}/o --workers 0", "--workers must be >= 1, got 0"),
    ("eval --episodes {episodes} --out {d}/o --limit -1", "--limit must be >= 1, got -1"),
    ("eval --episodes {episodes} --out {d}/o --limit 0", "--limit must be >= 1, got 0"),
    ("eval --episodes {episodes} --out {d}/o --max-steps 0", "--max-steps must be >= 1"),
    ("eval --episodes {episodes} --out {d}/o --seed -3", "--seed must be >= 0"),
    ("eval --episodes {episodes} --out {d}/o --task foo", "--task must be one of objectnav, vln; got 'foo'"),
    ("eval --episodes {episodes} --out {d}/o --task vln", "holds objectnav episodes"),
    ("eval --episodes {episodes} --out {d}/o --policy foo", "--policy must be one of r2f"),
    ("eval --episodes {episodes} --out {d}/o --encoder foo", "--encoder must be one of label"),
    ("eval --episodes {episodes} --out {d}/o --planning foo", "--planning must be one of grid, map, navmesh"),
    ("eval --episodes {episodes} --out {d}/o --backend foo", "--backend must be one of local, ray"),
    ("eval --episodes {episodes} --out {d}/o --address auto", "--address needs --backend ray"),
    ("eval --episodes {episodes} --out {d}/o --scenes-dir {d}/nope", "is not an existing folder"),
    ("eval --episodes {d}/nope.json.gz --out {d}/o", "nope.json.gz does not exist"),
    ("eval --episodes {locked} --out {d}/o", "folder holds no .json or .json.gz episode files"),
    ("eval --episodes {glb} --out {d}/o", "not a house file; r2f's simulator reads ProcTHOR houses"),
    ("eval --episodes {houses} --out {d}/o", "must end in .json.gz or .json"),
    ("eval --episodes {episodes} --out {file}", "is a file, expected a folder"),
    ("eval --episodes {episodes} --out /proc/r2f-test", "cannot write in /proc"),
    ("eval --episodes {empty} --out {d}/o", "holds no episodes"),
    ("eval --episodes {absent} --out {d}/o", "'toilet_that_is_not_there' is not in the house"),
    (
        "eval --episodes {unknown_id} --out {d}/o",
        "goal object 'no-such-object' is not an object of the house",
    ),
    ("eval --episodes {episodes} --out {locked}", "locked by PID 1 on host 'another-host'"),
    ("eval --episodes {episodes} --out {mismatch}", "holds results of another run"),
    ("demo --rooms 2", "--rooms must be between 3 and 10, got 2"),
    ("demo --rooms 11", "--rooms must be between 3 and 10, got 11"),
    ("demo --out {file}", "is a file, expected a folder"),
    ("demo --policy foo", "--policy must be one of"),
    ("replay --episodes {episodes} --episode-id 0-0 --out {file}", "is a file, expected a folder"),
    ("replay --episodes {episodes} --episode-id nope --out {d}/r", "no episode 'nope'"),
    ("scene show {houses}", "name the house with #INDEX (0 to 0)"),
    ("scene show {d}", "is a directory"),
    ("scene show {houses}#7", "index 7 out of range (the file has 1 houses)"),
    ("scene show {houses}#x", "is not an integer"),
    ("scene show {houses}#0 --out {d}", "is a folder, expected a file name"),
    ("scene show {houses}#0 --out {d}/s.jpg", "must end in .png"),
    ("scene show {huge}#0 --out {d}/s.png", "max_abs_coordinate_m"),
    ("scene show {file}", "expected FILE.jsonl.gz#INDEX"),
    ("render {d}/nope.jsonl.gz#0", "does not exist"),
    ("render {houses}#0 --out {file}", "is a file, expected a folder"),
    ("bench mapping --frames 0", "--frames must be >= 1, got 0"),
    ("bench step --max-steps 0", "--max-steps must be >= 1"),
    ("bench step --episodes {d}/nope.json.gz --episode-id 0", "does not exist"),
    ("parse ' '", "INSTRUCTION is empty"),
]


@pytest.mark.parametrize(("args", "fragment"), BAD_INPUTS, ids=[a for a, _ in BAD_INPUTS])
def test_bad_input_is_one_line_and_exit_2(files: dict[str, Path], args: str, fragment: str) -> None:
    import shlex

    argv = shlex.split(args.format(**{k: str(v) for k, v in files.items()}))
    res = CliRunner().invoke(app, argv)
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    assert fragment in res.output, res.output
    assert "Traceback" not in res.output
    lines = [s for s in res.output.splitlines() if s.startswith("error:")]
    assert len(lines) == 1 and fragment in lines[0], res.output
    # Nothing was written where the input was refused.
    assert not (files["d"] / "o").exists()
    assert not list(files["d"].glob("*.tmp"))


def test_debug_shows_the_traceback(files: dict[str, Path]) -> None:
    args = ["eval", "--episodes", str(files["absent"]), "--out", str(files["d"] / "o")]
    res = CliRunner().invoke(app, ["--debug", *args])
    assert isinstance(res.exception, ValueError) and "is not in the house" in str(res.exception)
    plain = CliRunner().invoke(app, args)
    assert plain.exit_code == 2 and "Traceback" not in plain.output
