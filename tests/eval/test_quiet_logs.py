"""Logs that suit a file: progress lines instead of bars off a terminal, no third-party bars,
tables as wide as their content, warm-up apart from episode times, a quiet broken pipe."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from r2f.config import load_config
from r2f.eval.generate import make_objectnav_episodes
from r2f.eval.progress import Progress, ProgressConfig
from r2f.experiment import EpisodeRunnerFactory
from r2f.housegen.house import write_houses

ROOT = Path(__file__).resolve().parents[2]


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_off_a_terminal_progress_is_a_line_every_tenth_or_30_s(caplog: pytest.LogCaptureFixture) -> None:
    clock = _Clock()
    with caplog.at_level(logging.INFO, logger="r2f.progress"):
        p = Progress(500, "objectnav/r2f", "step", terminal=False, clock=clock)
        for _ in range(500):
            clock.t += 0.01
            p.update(1, SR="0.50")
        p.close()
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 10 and lines[-1].startswith("objectnav/r2f: 500/500 step (100%), SR 0.50")
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="r2f.progress"):
        p = Progress(1000, "slow", "ep", terminal=False, clock=clock, config=ProgressConfig(interval_s=30))
        for _ in range(5):
            clock.t += 31.0
            p.update(1)
        p.close()
    assert len(caplog.records) == 5  # one per 30 s, none more at the end
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="r2f.progress"):
        p = Progress(10, "off", "ep", enabled=False, terminal=False, clock=clock)
        p.update(10)
        p.close()
    assert not caplog.records


def _r2f(args: list[str], env: dict[str, str], **kw) -> subprocess.CompletedProcess[str]:  # type: ignore[no-untyped-def]
    return subprocess.run(
        [sys.executable, "-m", "r2f.cli", *args], env=env, cwd=ROOT, text=True, capture_output=True, **kw
    )


def test_an_eval_into_a_file_logs_a_few_lines(tmp_path: Path) -> None:
    houses = write_houses(tmp_path / "houses.jsonl.gz", [4], n_rooms=3)
    episodes = make_objectnav_episodes(houses, tmp_path / "e.json.gz", 3, 4)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "R2F_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("HF_HUB_DISABLE_PROGRESS_BARS", None)
    out = tmp_path / "out"
    args = ["eval", "--episodes", str(tmp_path / "e.json.gz"), "--out", str(out), "--max-steps", "40"]
    res = _r2f([*args, "--set", "sim.render.width=160", "--set", "sim.render.height=120"], env)
    assert res.returncode == 0, res.stderr
    log_text = res.stdout + res.stderr
    assert "\r" not in log_text and "Loading weights" not in log_text
    assert "categ…" not in res.stdout and "category" in res.stdout  # the table is not cut to 80 columns
    assert len(log_text.encode()) / len(episodes) < 3000, log_text
    records = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert records[0]["warmup_s"] > 0 and all("warmup_s" not in r for r in records[1:])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["warmup_s"] == pytest.approx(records[0]["warmup_s"])
    # The warm-up changes no record: the same episodes without it.
    run = EpisodeRunnerFactory(load_config(out / "config.yaml"))()
    for r, e in zip(records, episodes, strict=True):
        again = run(e)
        assert again["steps"] == r["steps"]
        assert again["path_length"] == pytest.approx(r["path_length"], abs=1e-9)


@pytest.mark.parametrize(
    "args", [["eval", "--help"], ["houses", "make", "--out", "{tmp}/h.jsonl.gz", "--n", "1"]]
)
def test_a_closed_pipe_ends_quietly(tmp_path: Path, args: list[str]) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    argv = [a.format(tmp=tmp_path) for a in args]
    p = subprocess.Popen([sys.executable, "-m", "r2f.cli", *argv], env=env, cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()  # the reader is gone before the help is written
    err = p.stderr.read().decode()
    p.wait(timeout=120)
    assert "Broken pipe" not in err and "error" not in err.lower() and "Traceback" not in err, err
    # click ends a broken pipe met while printing the help with 1, r2f's commands with 141
    assert p.returncode in (1, 141)
