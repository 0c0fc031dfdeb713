"""benchmarks/compare_records.py: outcome fields of two runs' episode records compared exactly."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.compare_records import compare, load_records, main


def _write(path: Path, records: list[dict]) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    (path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


REC = {"scene_id": "s#0", "episode_id": "0-0", "steps": 98, "path_length": 10.25, "success": False,
       "spl": 0.0, "stop_reason": "target reached", "episode_s": 16.3}


def test_identical_outcomes_with_different_timings_agree(tmp_path: Path) -> None:
    a = _write(tmp_path / "a", [REC])
    b = _write(tmp_path / "b", [{**REC, "episode_s": 3.1}])
    assert compare(load_records(a), load_records(b)) == []
    assert main([str(a), str(b)]) == 0


def test_any_outcome_change_or_missing_episode_is_reported(tmp_path: Path) -> None:
    a = _write(tmp_path / "a", [REC, {**REC, "episode_id": "1-0"}])
    b = _write(tmp_path / "b", [{**REC, "path_length": 10.250000000000002}])
    diffs = compare(load_records(a), load_records(b))
    assert any("path_length" in d for d in diffs)
    assert any("only in baseline" in d for d in diffs)
    assert main([str(a), str(b)]) == 1
    # With a tolerance the rounding difference passes; the missing episode still counts.
    assert compare(load_records(a / "episodes.jsonl"), load_records(b), rtol=1e-9) == [
        "only in baseline: ('s#0', '1-0')"
    ]


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no episode records"):
        load_records(tmp_path / "nowhere")
