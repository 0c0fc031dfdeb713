"""Command-line skeleton of the scripts that count a table over ProcTHOR-schema houses.

``scripts/build_footprint_priors.py`` and ``scripts/build_room_priors.py`` read the houses of a
``.jsonl.gz`` file (optionally a subset by index ranges, the development set's tuning houses),
count something over them and write a JSON table; this module holds the part they share: the
arguments, the progress bar, and one-line errors (exit 2) for a missing or corrupt houses file.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from r2f.eval.validation import parse_index_ranges
from r2f.scene.model import Scene
from r2f.scene.procthor import count_houses, load_scene

__all__ = ["TableBuilder", "house_table_main"]

TableBuilder = Callable[[Iterable[Scene], argparse.Namespace, str], tuple[dict[str, Any], str]]
"""(scenes, parsed arguments, source line) -> (the JSON table, a one-line summary of it)."""


def house_table_main(
    argv: list[str] | None,
    description: str,
    build: TableBuilder,
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
    script: str = "",
) -> int:
    """Parse ``argv`` (houses file, ``--houses`` ranges, ``--out`` and the script's own arguments),
    run ``build`` over the chosen houses with a progress bar, and write its table to ``--out``.

    Raises:
        SystemExit: code 2 with a one-line message for bad arguments or unreadable houses.
    """
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("houses", type=Path, help="houses file (.jsonl.gz)")
    ap.add_argument(
        "--houses", dest="ranges", default=None, help="house indices, e.g. 0:70,100:120 (default: all)"
    )
    ap.add_argument("--out", type=Path, required=True, help="output JSON table")
    if add_arguments is not None:
        add_arguments(ap)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)  # the loader warns about every unknown asset
    if not args.houses.is_file():
        ap.error(f"houses file {args.houses} does not exist")
    source = f"{script} {args.houses.name} --houses {args.ranges or 'all'}"
    try:
        indices = (
            parse_index_ranges(args.ranges, "--houses")
            if args.ranges
            else list(range(count_houses(args.houses)))
        )
        scenes = (load_scene(f"{args.houses}#{i}") for i in indices)
        table, summary = build(tqdm(scenes, total=len(indices), desc="houses", unit="house"), args, source)
    except (OSError, ValueError) as e:  # unreadable or corrupt houses, bad index ranges
        ap.error(str(e))
    args.out.write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {summary} to {args.out}", file=sys.stderr)
    return 0
