"""Reading the JSON tables the world model's priors ship with (``r2f/data``) or are given."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["packaged_table", "read_table"]


def read_table(path: str | Path, what: str) -> Any:
    """The parsed JSON of ``path``; a missing or malformed file is a ``ValueError`` naming ``what``
    ("room prior table") and the path."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read {what} {p}: {e}") from e


def packaged_table(name: str) -> tuple[Any, str]:
    """The parsed JSON of the package's ``r2f/data/<name>`` and its display path."""
    text = resources.files("r2f").joinpath("data", name).read_text()
    return json.loads(text), f"r2f/data/{name}"
