"""Over-long text inputs are refused at once: an instruction to parse, a bag's query, and the
number of episodes per house."""

from __future__ import annotations

import time

import pytest
from typer.testing import CliRunner

from r2f.cli import MAX_PER_HOUSE, app
from r2f.language.parser import MAX_INSTRUCTION_CHARS, InstructionParseError, parse_instruction_or_fallback


def test_a_100_kb_instruction_is_refused_fast() -> None:
    text = "go to the chair next to the table and " * 3000
    assert len(text) > 100_000
    start = time.monotonic()
    res = CliRunner().invoke(app, ["parse", text])
    assert res.exit_code == 2, res.output
    assert f"at most {MAX_INSTRUCTION_CHARS} are parsed" in res.output
    parsed = parse_instruction_or_fallback(text)  # an episode's instruction falls back, quickly
    assert parsed.target
    assert time.monotonic() - start < 10.0


def test_an_instruction_at_the_bound_still_parses() -> None:
    from r2f.language.parser import parse_instruction

    text = ("walk past the sofa, " * 200)[: MAX_INSTRUCTION_CHARS - 20] + " find the bed"
    try:
        parse_instruction(text)
    except InstructionParseError as e:
        assert "at most" not in str(e)


def test_per_house_is_bounded(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from r2f.housegen.house import write_houses

    houses = write_houses(tmp_path / "h.jsonl.gz", [3], n_rooms=3)
    args = ["episodes", "make", str(houses), "--out", str(tmp_path / "e.json.gz"), "--per-house", "100000"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2 and f"between 1 and {MAX_PER_HOUSE}" in res.output, res.output


@pytest.mark.parametrize("n", [MAX_INSTRUCTION_CHARS + 1])
def test_the_bound_is_exact(n: int) -> None:
    from r2f.language.parser import parse_instruction

    with pytest.raises(InstructionParseError, match="at most"):
        parse_instruction("a" * n)
