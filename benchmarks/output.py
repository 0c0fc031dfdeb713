"""How a benchmark prints its result: one JSON line, or aligned ``key  value`` lines."""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from typing import Any


def write_result(result: Mapping[str, Any], as_json: bool, width: int | None = None) -> None:
    """Write ``result`` to stdout as one JSON line, or one ``key  value`` line per entry with the
    keys left-aligned to ``width`` characters (default: the longest key)."""
    if as_json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        w = width if width is not None else max((len(k) for k in result), default=0)
        sys.stdout.write("".join(f"{k:<{w}}  {v}\n" for k, v in result.items()))
    sys.stdout.flush()
