"""Build the category footprint table (:mod:`r2f.world.footprint_prior`) from ProcTHOR-schema houses.

Every object instance of the chosen houses contributes its floor-plane box sides to its
category, keyed by its label text ("bed", "arm chair", "television"); the ObjectNav episode
categories ("chair", "tv", "plant", ...) pool the object types they stand for
(:data:`r2f.eval.generate.DEFAULT_CATEGORIES`). Categories with fewer than ``--min-count``
instances are left out. The shipped table ``r2f/data/footprint_priors.json`` was made with

    python scripts/build_footprint_priors.py /work/dev/houses.jsonl.gz --houses 0:70,100:120 \\
        --out r2f/data/footprint_priors.json

(the development set's tuning houses only; see benchmarks/RESULTS.md for how houses.jsonl.gz
was assembled).
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from r2f.eval.generate import DEFAULT_CATEGORIES
from r2f.eval.validation import parse_index_ranges
from r2f.perception.label import category_text
from r2f.scene.model import Scene
from r2f.scene.procthor import count_houses, load_scene
from r2f.world.footprint_prior import FootprintPrior, FootprintPriors, summarise_footprints


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("houses", type=Path, help="houses file (.jsonl.gz)")
    ap.add_argument(
        "--houses", dest="ranges", default=None, help="house indices, e.g. 0:70,100:120 (default: all)"
    )
    ap.add_argument("--out", type=Path, required=True, help="output JSON table")
    ap.add_argument("--min-count", type=int, default=5, help="fewest instances a category needs")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)  # the loader warns about every unknown asset
    if not args.houses.is_file():
        ap.error(f"houses file {args.houses} does not exist")
    try:
        indices = (
            parse_index_ranges(args.ranges, "--houses")
            if args.ranges
            else list(range(count_houses(args.houses)))
        )
        scenes = (load_scene(f"{args.houses}#{i}") for i in indices)
        table = _footprints(tqdm(scenes, total=len(indices), desc="houses", unit="house"), args.min_count)
    except (OSError, ValueError) as e:  # unreadable or corrupt houses, bad index ranges
        ap.error(str(e))
    source = f"scripts/build_footprint_priors.py {args.houses.name} --houses {args.ranges or 'all'}"
    args.out.write_text(json.dumps(FootprintPriors(table, source).to_json(), indent=1) + "\n")
    print(f"wrote {len(table)} categories to {args.out}", file=sys.stderr)
    return 0


def _footprints(scenes: Iterable[Scene], min_count: int) -> dict[str, FootprintPrior]:
    """Footprint priors by label text and by ObjectNav category of the objects of ``scenes``."""
    sides: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
    by_type: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
    for scene in scenes:
        for o in scene.objects:
            side = (float(o.size[0]), float(o.size[2]))
            sides[category_text(o.category).lower()].append(side)
            by_type[o.category.lower()].append(side)
    for name, types in DEFAULT_CATEGORIES.items():
        pooled = [s for t in types for s in by_type.get(t.lower(), [])]
        if pooled:
            sides[name] = pooled
    return {name: summarise_footprints(np.array(s)) for name, s in sides.items() if len(s) >= min_count}


if __name__ == "__main__":
    raise SystemExit(main())
