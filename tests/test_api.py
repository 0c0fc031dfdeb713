"""The Python API: the README's example runs as written, and each call does what it says."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import r2f

ROOT = Path(__file__).resolve().parents[1]


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    begin, end = "<!-- python-api-example: begin -->\n```python\n", "```\n<!-- python-api-example: end -->"
    m = re.search(re.escape(begin) + "(.*?)" + re.escape(end), text, re.S)
    assert m, "README.md has no Python API example"
    return m.group(1)


def test_the_readme_example_runs(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-c", readme_example()], cwd=tmp_path, capture_output=True, text=True, env=env
    )
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()  # the evaluation's table comes between the two prints
    first, second = next(x for x in lines if x.startswith(("True ", "False "))), lines[-1]
    success, spl, steps, outcome = first.split()
    assert success in ("True", "False") and 0.0 <= float(spl) <= 1.0 and 1 <= int(steps) <= 60 and outcome
    sr, n, max_steps = second.split()
    assert 0.0 <= float(sr) <= 1.0 and int(n) == 2 and int(max_steps) == 60
    assert (tmp_path / "out/api/eval/config.yaml").is_file()


def test_the_public_names_are_documented() -> None:
    for name in r2f.__all__:
        obj = getattr(r2f, name)
        assert obj.__doc__ and obj.__module__.startswith("r2f."), name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        r2f.nope  # noqa: B018


def test_read_results_refuses_a_folder_without_results(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not an evaluation folder"):
        r2f.read_results(tmp_path)
