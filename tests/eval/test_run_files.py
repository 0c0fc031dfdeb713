"""Files of a run: the lock comes before the first file, writes are whole or absent (a full disk
names the file and leaves no temporary file), and no predictable temporary name can be
redirected by a planted link."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.generate import make_objectnav_episodes
from r2f.eval.lock import LOCK_FILE
from r2f.files import atomic_write
from r2f.housegen.house import write_houses


@pytest.fixture(scope="module")
def episodes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("runfiles")
    houses = write_houses(d / "houses.jsonl.gz", [3], n_rooms=3)
    make_objectnav_episodes(houses, d / "episodes.json.gz", 1, 3)
    return d / "episodes.json.gz"


def test_a_locked_new_folder_gets_no_config(episodes: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / LOCK_FILE).write_text(json.dumps({"pid": 1, "host": "another-host"}))
    args = ["eval", "--episodes", str(episodes), "--out", str(out), "--max-steps", "5"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2 and "locked by PID 1" in res.output, res.output
    assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE]  # config.yaml waits for the lock


def test_atomic_write_leaves_nothing_on_a_full_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "summary.json"
    target.write_text("old")

    def full(*args: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OSError, match=r"cannot write .*summary\.json: No space left on device"):
        atomic_write(target, "new")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_planted_link_at_the_old_temporary_name_is_not_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    for name in ("config.yaml.tmp", "summary.json.tmp", f"{LOCK_FILE}.{os.getpid()}.tmp"):
        (tmp_path / name).symlink_to(victim)
    atomic_write(tmp_path / "config.yaml", "a: 1\n")
    atomic_write(tmp_path / "summary.json", "{}\n")
    assert victim.read_text() == "keep"
    assert (tmp_path / "config.yaml").read_text() == "a: 1\n" and not (tmp_path / "config.yaml").is_symlink()
