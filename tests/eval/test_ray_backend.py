"""The Ray backend against the local runner on short real episodes (simulator, encoder, R2F), and the
exit code of ``r2f eval`` when episodes error."""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.runner import PerProcess, run_evaluation
from r2f.experiment import EpisodeRunnerFactory
from tests.generated import generated_objectnav_file

TIMING_FIELDS = ("episode_s", "wall_s", "mean_step_ms", "step_ms", "warmup_s")
"""Wall-clock fields: the only ones allowed to differ between backends (``warmup_s`` is on each
process's first record: one actor's or another's)."""


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generated_objectnav_file(tmp_path_factory.mktemp("ray"), seed=3, n_rooms=3, per_house=3)


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[Any]:
    ray = pytest.importorskip("ray")
    try:
        ray.init(num_cpus=2, object_store_memory=128 * 1024**2, include_dashboard=False, log_to_driver=False)
    except Exception as e:  # pragma: no cover - depends on the machine
        pytest.skip(f"a local Ray cluster cannot start here: {type(e).__name__}: {e}")
    yield ray
    ray.shutdown()


def _strip(records: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["episode_id"]: {k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in records}


def _records(out: Path) -> list[dict[str, Any]]:
    return [json.loads(s) for s in (out / "episodes.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_ray_records_equal_the_local_runner(episode_file: Path, ray_cluster: Any, tmp_path: Path) -> None:
    eps = load_episodes(episode_file)
    assert len(eps) == 3
    factory = EpisodeRunnerFactory(experiment_config(episodes=episode_file, max_steps=30))
    kw: dict[str, Any] = {"task": "objectnav", "policy": "r2f", "encoder": "label", "progress": False,
                          "show_table": False}  # fmt: skip
    local = run_evaluation(eps, PerProcess(factory), tmp_path / "local", **kw)
    distributed = run_evaluation(eps, PerProcess(factory), tmp_path / "ray", backend="ray", **kw)
    a, b = _strip(_records(tmp_path / "local")), _strip(_records(tmp_path / "ray"))
    assert sorted(a) == sorted(e.episode_id for e in eps)
    assert a == b
    assert all(r["error"] is None and 1 <= r["steps"] <= 30 for r in a.values())
    for k in ("episodes", "success_rate", "spl", "mean_steps"):
        assert local[k] == distributed[k]
    # The driver alone wrote the file; a rerun on Ray has nothing to do and writes nothing.
    again = run_evaluation(eps, PerProcess(factory), tmp_path / "ray", backend="ray", **kw)
    assert again["episodes"] == 3 and len(_records(tmp_path / "ray")) == 3


@pytest.mark.slow
def test_eval_exit_code_counts_errored_episodes(episode_file: Path, tmp_path: Path) -> None:
    data = json.loads(gzip.decompress(episode_file.read_bytes()))
    data["episodes"][1]["info"]["geodesic_distance"] += 5.0  # stale: disagrees with the house
    bad = episode_file.with_name("stale.json.gz")
    bad.write_bytes(gzip.compress(json.dumps(data).encode()))
    args = ["eval", "--episodes", str(bad), "--out", str(tmp_path / "o"), "--max-steps", "5", "--limit", "2"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 1, res.output
    last = res.output.strip().splitlines()[-1]
    assert last.startswith("error: 1 of 2 episodes errored") and "--retry-errors" in last
    recs = {r["episode_id"]: r for r in _records(tmp_path / "o")}
    assert "disagrees with the simulator" in recs[data["episodes"][1]["episode_id"]]["error"]
    assert recs[data["episodes"][0]["episode_id"]]["error"] is None
    # --retry-errors reruns only the errored episode (still stale here, so still an error).
    res = CliRunner().invoke(app, [*args, "--retry-errors"])
    assert res.exit_code == 1 and len(_records(tmp_path / "o")) == 2
