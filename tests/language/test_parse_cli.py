"""``r2f parse`` on one instruction, several, and stdin (one process, spaCy loaded once)."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from r2f.cli import app

TEXTS = ["find the bed near the lamp", "go to the sofa by the tv", "the chair next to the table"]


def test_parse_batch_and_stdin_match_single_calls() -> None:
    runner = CliRunner()
    single = []
    for text in TEXTS:
        res = runner.invoke(app, ["parse", text])
        assert res.exit_code == 0, res.output
        single.append(json.loads(res.stdout.strip().splitlines()[-1]))
    batch = runner.invoke(app, ["parse", *TEXTS])
    assert batch.exit_code == 0, batch.output
    lines = [json.loads(x) for x in batch.stdout.strip().splitlines()]
    assert [x.pop("instruction") for x in lines] == TEXTS and lines == single
    piped = runner.invoke(app, ["parse", "--stdin"], input="\n".join([TEXTS[0], "", *TEXTS[1:]]) + "\n")
    assert piped.exit_code == 0, piped.output
    assert [json.loads(x) for x in piped.stdout.strip().splitlines()] == [
        {"instruction": t, **s} for t, s in zip(TEXTS, single, strict=True)
    ]
    dash = runner.invoke(app, ["parse", "-"], input=TEXTS[0] + "\n")
    assert dash.exit_code == 0 and json.loads(dash.stdout)["target"] == "bed"
    assert runner.invoke(app, ["parse"]).exit_code == 2
    both = runner.invoke(app, ["parse", "--stdin", TEXTS[0]], input="x\n")
    assert both.exit_code == 2 and "not both" in both.output
