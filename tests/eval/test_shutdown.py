"""Clean shutdown: SIGINT / SIGTERM keep finished records and write a summary; SIGKILL of the
main process leaves no live worker (checked by PID)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from r2f.eval.lock import LOCK_FILE
from r2f.types import Episode

REPO = Path(__file__).resolve().parents[2]


def _start(out: Path, n: int, workers: int) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "tests.eval.slow_runners", str(out), str(n), str(workers)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_records(out: Path, n: int, proc: subprocess.Popen[str], timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    jsonl = out / "episodes.jsonl"
    while time.monotonic() - t0 < timeout:
        if jsonl.exists() and len(jsonl.read_text().splitlines()) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"no {n} records in {timeout} s")


def _alive(pids: list[int]) -> list[int]:
    out = []
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                out.append(pid)
        except psutil.NoSuchProcess:
            pass
    return out


def _wait_gone(pids: list[int], timeout: float) -> list[int]:
    t0 = time.monotonic()
    while _alive(pids) and time.monotonic() - t0 < timeout:
        time.sleep(0.05)
    return _alive(pids)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_fast_keeps_records_and_writes_summary(tmp_path: Path, sig: signal.Signals) -> None:
    proc = _start(tmp_path, 40, 2)
    _wait_for_records(tmp_path, 2, proc)
    children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    assert len(children) >= 2  # two workers (and the resource tracker)
    t0 = time.monotonic()
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=10)
    elapsed = time.monotonic() - t0
    assert elapsed < 2.0, elapsed
    assert proc.returncode == 128 + sig.value
    records = [json.loads(s) for s in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["complete"] is False and summary["interrupted"] == sig.name
    assert summary["episodes"] == len(records) >= 2
    assert f"interrupted {sig.name} {len(records)}/40" in stdout
    assert not (tmp_path / LOCK_FILE).exists()
    assert "Traceback" not in stderr and "leaked" not in stderr, stderr
    assert _wait_gone(children, 3.0) == []


def test_kill_9_of_the_main_process_leaves_no_worker(tmp_path: Path) -> None:
    proc = _start(tmp_path, 40, 2)
    _wait_for_records(tmp_path, 2, proc)
    children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    workers = {r["pid"] for r in map(json.loads, (tmp_path / "episodes.jsonl").read_text().splitlines())}
    assert workers <= set(children) and os.getpid() not in workers
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)
    assert _wait_gone(children, 5.0) == []
    # The dead run's lock is stale: a rerun resumes, keeping what finished.
    ids = {json.loads(s)["episode_id"] for s in (tmp_path / "episodes.jsonl").read_text().splitlines()}
    n = max(int(i) for i in ids) + 2
    rerun = _start(tmp_path, n, 1)
    assert rerun.wait(timeout=60) == 0, rerun.communicate()
    again = [json.loads(s)["episode_id"] for s in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert sorted(again, key=int) == [str(i) for i in range(n)]  # each once, the old ones kept


def test_a_signal_during_a_records_append_is_counted_in_the_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """SIGINT arriving right after a record reached the disk (the race CI once hit: summary 1,
    records 2): the evaluation stops after that record's bookkeeping, so the summary counts it."""
    import numpy as np

    from r2f.eval import runner
    from r2f.types import Episode

    real_append = runner._append

    def append_then_signal(f: object, rec: dict) -> None:
        real_append(f, rec)
        if rec["episode_id"] == "e1":
            os.kill(os.getpid(), signal.SIGINT)  # the Python handler runs at the next bytecode

    monkeypatch.setattr(runner, "_append", append_then_signal)
    eps = [Episode(f"e{i}", "s", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), "bed", []) for i in range(4)]

    def run(ep: Episode) -> dict:
        return {"episode_id": ep.episode_id, "scene_id": ep.scene_id, "object_category": "bed",
                "success": True, "spl": 1.0}  # fmt: skip

    with pytest.raises(runner.EvaluationInterrupted):
        runner.run_evaluation(eps, run, tmp_path, progress=False, show_table=False)
    records = [json.loads(s) for s in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert [r["episode_id"] for r in records] == ["e0", "e1"]
    assert summary["episodes"] == 2 and summary["interrupted"] == "SIGINT"


def _three_episodes() -> list[Episode]:
    import numpy as np

    return [Episode(f"e{i}", "s", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), "bed", []) for i in range(3)]


def _record(ep: Episode) -> dict:
    return {"success": True, "spl": 1.0}


def test_a_stop_wrapped_by_a_compiled_kernel_is_an_interruption_not_an_error(tmp_path: Path) -> None:
    """A signal handled while a numba kernel returns reaches Python as ``SystemError: ...
    returned a result with an exception set`` caused by the handler's stop: the run stops, and
    the interrupted episode gets no error record (a resumed run then runs it again)."""
    from r2f.eval import runner

    def run(ep: Episode) -> dict:
        if ep.episode_id == "e1":
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") from runner._Stop(
                signal.SIGTERM
            )
        return _record(ep)

    with pytest.raises(runner.EvaluationInterrupted) as info:
        runner.run_evaluation(_three_episodes(), run, tmp_path, progress=False, show_table=False)
    assert info.value.signal_name == "SIGTERM"
    records = [json.loads(s) for s in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert [r["episode_id"] for r in records] == ["e0"]
    assert all(r.get("error") is None for r in records)
