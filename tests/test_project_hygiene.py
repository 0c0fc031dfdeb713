"""No project file narrates how the work was done or holds paths of one machine.

The files describe the project as it is: evidence lives in ``benchmarks/RESULTS.md`` (figures
with their commands), history in the git log. So no tracked file may cite a work period or an
issue by number, hold an absolute path of a development machine, or cite founding notes that do
not ship with the repository.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

RULES: dict[str, re.Pattern[str]] = {
    "an absolute path of a development machine": re.compile(r"(?<![\w.~-])/(?:work|tmp)/"),
    "a work period cited by number": re.compile(r"\bsessions? \d", re.IGNORECASE),
    "an issue cited by number": re.compile(r"\bissues? \d", re.IGNORECASE),
    "a helper named": re.compile(r"\bhelpers? (?:[A-Z]\d+|h\d+\w*)\b"),
    "a citation of notes outside the repository": re.compile(r"REFERENCE\.md|\.\./shared/(?:DESIGN|paper)"),
}
"""Why a line is refused -> the pattern that finds it. Upstream projects' issues keep their
``#`` ("RADIO issue #80"), which these patterns do not match."""


def violations(text: str) -> list[tuple[int, str, str]]:
    """(line number, rule, line) for every line of ``text`` that a rule refuses."""
    found = []
    for n, line in enumerate(text.splitlines(), start=1):
        for why, pattern in RULES.items():
            if pattern.search(line):
                found.append((n, why, line.strip()))
    return found


def project_files() -> list[Path]:
    """The tracked files (``git ls-files``), else every file under the project's folders."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, timeout=60
        ).stdout
        return [ROOT / p for p in out.decode().split("\0") if p]
    except (OSError, subprocess.SubprocessError):
        folders = ("r2f", "tests", "benchmarks", "scripts", "docs")
        files = [p for d in folders for p in (ROOT / d).rglob("*") if p.is_file()]
        return files + [p for p in ROOT.glob("*") if p.is_file()]


def _text(path: Path) -> str | None:
    """The file's text, or None for binary files and links."""
    if path.is_symlink() or not path.is_file():
        return None
    data = path.read_bytes()
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


@pytest.mark.parametrize(
    ("line", "refused"),
    [
        ("figures kept under /work/dev2/s14/t_r2f", True),
        ("python /tmp/h13-bench/crash.py", True),
        ("measured in session 12 (db85ee5)", True),
        ("since sessions 10 to 13", True),
        ("Issue 11's 1.2x target", True),
        ("issues 11 and 12", True),
        ("merged from helper S7's branch", True),
        ("as helper h30d found", True),
        ("see ../shared/REFERENCE.md", True),
        ("paper: ../shared/paper/r2f-paper.tex", True),
        ("RADIO issue #80 (4 class tokens)", False),
        ("the episode runs once per test session", False),
        ("a SCENE_REF is FILE.jsonl.gz#3", False),
        ("tests may read ../shared/data/procthor", False),
        ("out/tmp/x is relative", False),
        ("the brute-force reference of the kernel", False),
        ("geometry helpers: poses and rays", False),
    ],
)
def test_the_rules_refuse_diary_lines_and_machine_paths_only(line: str, refused: bool) -> None:
    assert bool(violations(line)) is refused


def test_no_tracked_file_narrates_the_work_or_holds_machine_paths() -> None:
    files = project_files()
    assert any(p.name == "README.md" for p in files)  # the listing found the project
    bad = []
    for path in files:
        if path.resolve() == Path(__file__).resolve():
            continue  # its examples are the refused lines
        text = _text(path)
        if text is None:
            continue
        for n, why, line in violations(text):
            bad.append(f"{path.relative_to(ROOT)}:{n}: {why}: {line[:120]}")
    assert not bad, "lines that narrate the work or hold machine paths:\n" + "\n".join(bad)
