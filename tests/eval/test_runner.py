"""The resumable runner and the summary."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from r2f.eval.metrics import EpisodeMetrics, MetricsConfig
from r2f.eval.runner import PerProcess, read_records, run_evaluation
from r2f.geometry import yaw_to_quaternion
from r2f.types import Action, Episode, Goal
from tests.eval import runners
from tests.eval.fakes import FakeSim
from tests.eval.runners import FakeRunner


def _episodes(n: int, scene: str = "h.jsonl.gz#0") -> list[Episode]:
    cats = ["chair", "bed", "toilet"]
    return [
        Episode(
            str(i),
            scene,
            np.zeros(3),
            yaw_to_quaternion(0.0),
            cats[i % 3],
            [Goal("g", "G", cats[i % 3], np.ones(3))],
        )
        for i in range(n)
    ]


def _lines(out: Path) -> list[dict[str, Any]]:
    return [json.loads(s) for s in (out / "episodes.jsonl").read_text().splitlines()]


def _run(eps: list[Episode], fn: Any, out: Path, **kw: Any) -> dict[str, Any]:
    return run_evaluation(
        eps, fn, out, task="objectnav", policy="r2f", encoder="label", progress=False, show_table=False, **kw
    )


def test_summary_on_hand_made_records(tmp_path: Path) -> None:
    eps = _episodes(6)
    s = _run(eps, FakeRunner(fail_ids=("3",)), tmp_path)
    # ids 0..5: successes 0, 2, 4; id 3 errored (counts as failure, excluded from means).
    assert s["episodes"] == 6 and s["errors"] == 1
    assert s["success_rate"] == pytest.approx(3 / 6)
    assert s["spl"] == pytest.approx(1.5 / 6)
    assert s["mean_steps"] == pytest.approx((10 + 11 + 12 + 14 + 15) / 5)
    assert s["mean_episode_s"] == pytest.approx(0.01 * 62 / 5)
    assert s["mean_step_ms"] == pytest.approx(10.0)
    assert s["mean_distance_to_goal"] == pytest.approx((0 + 1 + 2 + 4 + 5) / 5)
    assert s["complete"] is True
    assert (s["task"], s["policy"], s["encoder"]) == ("objectnav", "r2f", "label")
    # chair: ids 0, 3 -> one success, one error.
    chair = s["per_category"]["chair"]
    assert chair["episodes"] == 2 and chair["success_rate"] == 0.5 and chair["errors"] == 1
    assert json.loads((tmp_path / "summary.json").read_text()) == s
    recs = _lines(tmp_path)
    assert [r["episode_id"] for r in recs] == [str(i) for i in range(6)]
    bad = next(r for r in recs if r["episode_id"] == "3")
    assert bad["error"] == "ValueError: boom" and bad["success"] is False and "traceback" in bad
    assert all(r["error"] is None for r in recs if r["episode_id"] != "3")


def test_resume_after_interruption_with_truncated_last_line(tmp_path: Path) -> None:
    eps = _episodes(7)
    full = _run(eps, FakeRunner(fail_ids=("5",)), tmp_path / "full")
    out = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        _run(eps, FakeRunner(fail_ids=("5",), interrupt_after=4), out)
    assert len(_lines(out)) == 4
    # A crash in the middle of writing the fifth record leaves half a line.
    with open(out / "episodes.jsonl", "a") as f:
        f.write('{"episode_id": "4", "scene_id": "h.jsonl.gz#0", "succ')
    again = FakeRunner(fail_ids=("5",))
    resumed = _run(eps, again, out)
    assert again.calls == ["4", "5", "6"]
    recs = _lines(out)
    ids = [r["episode_id"] for r in recs]
    assert sorted(ids) == sorted(str(i) for i in range(7)) and len(ids) == len(set(ids))
    assert resumed == full
    # A third run has nothing left to do.
    idle = FakeRunner()
    assert _run(eps, idle, out) == full and idle.calls == []
    assert len(_lines(out)) == 7


def test_read_records_repairs_and_rejects(tmp_path: Path) -> None:
    p = tmp_path / "episodes.jsonl"
    a = json.dumps({"episode_id": "0", "scene_id": "s"})
    b = json.dumps({"episode_id": "1", "scene_id": "s"})
    p.write_text(a + "\n" + b)  # complete last record, newline missing
    assert [r["episode_id"] for r in read_records(p)] == ["0", "1"]
    assert p.read_text() == a + "\n" + b + "\n"
    p.write_text(a + "\n" + a + "\n" + b + "\n" + '{"episode_id": "2"')
    assert [r["episode_id"] for r in read_records(p)] == ["0", "1"]  # duplicate and fragment dropped
    assert p.read_text() == a + "\n" + a + "\n" + b + "\n"
    p.write_text(a + "\n" + "{broken\n" + b + "\n")
    with pytest.raises(ValueError, match=r"episodes.jsonl:2"):
        read_records(p)
    assert read_records(tmp_path / "missing.jsonl") == []


def test_refuses_other_run_in_same_folder(tmp_path: Path) -> None:
    eps = _episodes(2)
    _run(eps, FakeRunner(), tmp_path)
    with pytest.raises(ValueError, match="another run"):
        run_evaluation(eps, FakeRunner(), tmp_path, policy="random", encoder="label", progress=False)


def test_duplicate_episodes_and_bad_workers(tmp_path: Path) -> None:
    eps = _episodes(2) + _episodes(1)
    with pytest.raises(ValueError, match="duplicate"):
        _run(eps, FakeRunner(), tmp_path)
    with pytest.raises(ValueError, match="workers"):
        _run(_episodes(2), FakeRunner(), tmp_path, workers=0)
    # Same id in two scenes is fine.
    s = _run(_episodes(2, "a#0") + _episodes(2, "b#0"), FakeRunner(), tmp_path / "two")
    assert s["episodes"] == 4


def test_non_dict_result_is_an_error(tmp_path: Path) -> None:
    s = _run(_episodes(1), lambda e: 42, tmp_path)
    assert s["errors"] == 1
    assert _lines(tmp_path)[0]["error"].startswith("TypeError: run_episode returned int")


def test_vln_false_positive_stops(tmp_path: Path) -> None:
    eps = _episodes(4)
    fp = {"0": False, "1": True, "2": False, "3": True}
    s = run_evaluation(
        eps,
        lambda e: {
            "success": e.episode_id == "0",
            "spl": 0.0,
            "steps": 5,
            "false_positive_stop": fp[e.episode_id],
        },
        tmp_path,
        task="vln",
        progress=False,
        show_table=False,
    )
    assert s["false_positive_stops"] == 2 and s["false_positive_stop_rate"] == 0.5


def test_per_process_factory_builds_once() -> None:
    runners.BUILT.clear()
    pp = PerProcess(runners.build_fake_runner)
    for e in _episodes(3):
        pp(e)
    assert len(runners.BUILT) == 1
    clone = pickle.loads(pickle.dumps(pp))
    assert clone._fn is None and clone.factory is runners.build_fake_runner


@pytest.mark.slow
def test_workers_match_serial_and_survive_a_dead_worker(tmp_path: Path) -> None:
    eps = _episodes(8)
    serial = _run(eps, FakeRunner(fail_ids=("2",)), tmp_path / "serial")
    par = _run(eps, PerProcess(_fail_two_factory), tmp_path / "par", workers=2)
    assert par == serial
    pids = {r["pid"] for r in _lines(tmp_path / "par") if r["error"] is None}
    assert os.getpid() not in pids  # the episodes ran in worker processes
    # A worker that dies on episode 5: the suspects are rerun alone, 5 is recorded, the rest finishes.
    s = _run(eps, FakeRunner(die_ids=("5",)), tmp_path / "crash", workers=2)
    recs = {r["episode_id"]: r for r in _lines(tmp_path / "crash")}
    assert sorted(recs) == sorted(e.episode_id for e in eps)
    assert recs["5"]["error"].startswith("WorkerCrash")
    assert s["errors"] == 1 and s["success_rate"] == pytest.approx(4 / 8)


def _fail_two_factory() -> FakeRunner:
    return FakeRunner(fail_ids=("2",))


def test_metrics_of_a_scripted_episode_on_a_fake_sim() -> None:
    sim = FakeSim(np.ones((101, 41), dtype=bool))
    ep = Episode(
        "0",
        "fake#0",
        np.array([0.0, 0.0, 2.0]),
        yaw_to_quaternion(-np.pi / 2),  # facing +X
        "chair",
        [Goal("g", "G", "chair", np.array([5.0, 0.5, 2.0]))],
    )
    rec = _scripted(sim, ep, [Action.MOVE_FORWARD] * 14 + [Action.STOP], MetricsConfig())
    assert rec["success"] and rec["steps"] == 15
    assert rec["path_length"] == pytest.approx(3.5) and rec["spl"] == pytest.approx(1.0)
    rec = _scripted(sim, ep, [Action.TURN_LEFT] * 20, MetricsConfig(max_steps=20))
    assert not rec["success"] and rec["steps"] == 20 and rec["stopped"] is False


def _scripted(sim: FakeSim, ep: Episode, actions: list[Action], cfg: MetricsConfig) -> dict:
    """Metrics of a scripted action sequence on ``sim`` (the runner's metric plumbing, no agent)."""
    metrics = EpisodeMetrics.for_episode(ep, cfg, sim)
    sim.reset(ep)
    metrics.on_reset(sim.agent_state().position)
    for action in actions[: cfg.max_steps]:
        sim.step(action)
        metrics.on_step(sim.agent_state().position, action)
        if action is Action.STOP:
            break
    return metrics.finalize().to_dict()


@pytest.mark.slow
def test_workers_that_always_die_abort_the_run(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="in a row"):
        _run(_episodes(6), PerProcess(runners.dying_factory), tmp_path, workers=2)
    recs = _lines(tmp_path)
    assert len(recs) == 3 and all(r["error"].startswith("WorkerCrash") for r in recs)


def test_run_info_is_checked_and_errors_can_be_retried(tmp_path: Path) -> None:
    eps = _episodes(4)
    first = _run(eps, FakeRunner(fail_ids=("1", "2")), tmp_path, run_info={"max_steps": 500})
    assert first["errors"] == 2
    assert json.loads((tmp_path / "run.json").read_text())["max_steps"] == 500
    with pytest.raises(ValueError, match="max_steps"):
        _run(eps, FakeRunner(), tmp_path, run_info={"max_steps": 100})
    fixed = FakeRunner()
    s = _run(eps, fixed, tmp_path, run_info={"max_steps": 500}, retry_errors=True)
    assert fixed.calls == ["1", "2"] and s["errors"] == 0
    ids = [r["episode_id"] for r in _lines(tmp_path)]
    assert sorted(ids) == ["0", "1", "2", "3"]
    assert s == _run(eps, FakeRunner(), tmp_path / "clean", run_info={"max_steps": 500})


def test_crash_counter_resets_on_a_finished_episode_and_aborts_at_the_limit() -> None:
    from r2f.eval.runner import MAX_CRASHES_IN_A_ROW, CrashesInARow

    crashes = CrashesInARow("their Ray actor", "run with --backend local to see its error")
    for _ in range(MAX_CRASHES_IN_A_ROW - 1):
        crashes.crashed()
    crashes.finished()
    for _ in range(MAX_CRASHES_IN_A_ROW - 1):
        crashes.crashed()
    with pytest.raises(RuntimeError, match=r"in a row killed their Ray actor.*--backend local"):
        crashes.crashed()
