"""Inputs are bounded: gzip is inflated in chunks up to a limit, a FIFO or device is refused
before it is opened, and each refusal is one ``error:`` line with exit 2."""

from __future__ import annotations

import gzip
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

import r2f.files
from r2f.cli import app
from r2f.eval.generate import make_objectnav_episodes
from r2f.files import InputFileError, read_bounded
from r2f.housegen.house import write_houses


def _bomb(path: Path, inflated: int) -> Path:
    with gzip.open(path, "wb", compresslevel=9) as f:
        f.write(b'{"episodes": [], "x": "')
        block = b" " * (1 << 20)
        for _ in range(inflated >> 20):
            f.write(block)
        f.write(b'"}')
    return path


def test_gzip_is_inflated_up_to_the_limit_only(tmp_path: Path) -> None:
    bomb = _bomb(tmp_path / "bomb.json.gz", 64 << 20)
    assert bomb.stat().st_size < 200_000
    with pytest.raises(InputFileError, match="inflates to more than 8 MiB"):
        read_bounded(bomb, limit=8 << 20)
    assert len(read_bounded(bomb, limit=65 << 20)) == (64 << 20) + len(b'{"episodes": [], "x": ""}')
    plain = tmp_path / "plain.json"
    plain.write_bytes(b"x" * 1000)
    with pytest.raises(InputFileError, match="larger than"):
        read_bounded(plain, limit=999)
    # Concatenated members are one stream (as gzip reads them); a cut or corrupt one is an error.
    two = tmp_path / "two.gz"
    two.write_bytes(gzip.compress(b"ab") + gzip.compress(b"cd"))
    assert bytes(read_bounded(two)) == b"abcd"
    cut = tmp_path / "cut.gz"
    cut.write_bytes(gzip.compress(b"hello world" * 100)[:-12])
    with pytest.raises(InputFileError, match="not a valid gzip file"):
        read_bounded(cut)
    bad = tmp_path / "bad.gz"
    bad.write_bytes(b"\x1f\x8b" + b"\x00" * 30)
    with pytest.raises(InputFileError, match="not a valid gzip file"):
        read_bounded(bad)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_is_refused_before_it_is_opened(tmp_path: Path) -> None:
    fifo = tmp_path / "episodes.json.gz"
    os.mkfifo(fifo)
    with pytest.raises(InputFileError, match="not a regular file"):
        read_bounded(fifo)  # without the check, open() would wait for a writer forever
    res = CliRunner().invoke(app, ["eval", "--episodes", str(fifo), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "not a regular file" in res.output, res.output
    res = CliRunner().invoke(app, ["scene", "show", f"{fifo}#0"])
    assert res.exit_code == 2 and "not a regular file" in res.output, res.output


def test_bombs_are_refused_by_every_command_that_reads_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(r2f.files, "MAX_INPUT_BYTES", 4 << 20)
    episodes = _bomb(tmp_path / "bomb.json.gz", 16 << 20)
    houses = tmp_path / "bomb.jsonl.gz"
    houses.write_bytes(episodes.read_bytes())
    # A good episode file whose house file is a bomb.
    good_houses = write_houses(tmp_path / "h.jsonl.gz", [3], n_rooms=3)
    good = tmp_path / "good.json.gz"
    make_objectnav_episodes(good_houses, good, 1, 3)
    good_houses.write_bytes(houses.read_bytes())
    commands = [
        ["eval", "--episodes", str(episodes), "--out", str(tmp_path / "o")],
        ["replay", "--episodes", str(episodes), "--episode-id", "0", "--out", str(tmp_path / "r")],
        ["scene", "show", f"{houses}#0", "--out", str(tmp_path / "s.png")],
        ["episodes", "make", str(houses), "--out", str(tmp_path / "e.json.gz")],
        ["bag", "export", "--episodes", str(episodes), "--episode-id", "0", "--out", str(tmp_path / "b")],
        ["eval", "--episodes", str(good), "--out", str(tmp_path / "o2")],
    ]
    for argv in commands:
        res = CliRunner().invoke(app, argv)
        errors = [line for line in res.output.splitlines() if line.startswith("error:")]
        assert res.exit_code == 2 and len(errors) == 1, (argv, res.output)
        assert "inflates to more than 4 MiB" in errors[0], (argv, res.output)
