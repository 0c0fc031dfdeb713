"""Records with fields of the wrong type (edited or damaged files) are refused with the file,
line and field, by a resume and by ``r2f report``, instead of being counted."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.runner import read_records
from tests.report.synthetic import synthetic_records, write_run

TAMPERED = [
    ("success", "yes", "expected a JSON true or false"),
    ("success", 1, "expected a JSON true or false"),
    ("steps", "12", "expected a JSON integer"),
    ("steps", 1.5, "expected a JSON integer"),
    ("steps", True, "expected a JSON integer"),
    ("steps", -3, "expected >= 0"),
    ("spl", "0.5", "expected a number"),
    ("path_length", [1], "expected a number"),
    ("episode_id", 7, "expected a JSON string"),
    ("step_ms", 5, "expected a JSON object"),
]


@pytest.mark.parametrize(("field", "value", "message"), TAMPERED)
def test_wrong_types_are_refused_naming_line_and_field(
    tmp_path: Path, field: str, value: object, message: str
) -> None:
    records = synthetic_records(3, 0.5, seed=0)
    records[1][field] = value
    run = write_run(tmp_path / "run", records)
    with pytest.raises(ValueError, match=rf"episodes.jsonl:2: field '{field}' .*{message}"):
        read_records(run / "episodes.jsonl")
    res = CliRunner().invoke(app, ["report", str(run), "--out", str(tmp_path / "r.html")])
    errors = [line for line in res.output.splitlines() if line.startswith("error:")]
    assert res.exit_code == 2 and len(errors) == 1 and f"field '{field}'" in errors[0], res.output
    assert "Traceback" not in res.output and not (tmp_path / "r.html").exists()


def test_good_records_and_nulls_pass(tmp_path: Path) -> None:
    records = synthetic_records(3, 0.5, seed=0)
    records[0]["spl"] = None
    records[0]["error"] = "RuntimeError: x"
    run = write_run(tmp_path / "run", records)
    got = read_records(run / "episodes.jsonl")
    assert [r["episode_id"] for r in got] == [r["episode_id"] for r in records]
    assert json.loads((run / "episodes.jsonl").read_text().splitlines()[0])["spl"] is None
