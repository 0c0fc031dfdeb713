"""Build the category footprint table (:mod:`r2f.world.footprint_prior`) from ProcTHOR-schema houses.

Every object instance of the chosen houses contributes its floor-plane box sides to its
category, keyed by its label text ("bed", "arm chair", "television"); the ObjectNav episode
categories ("chair", "tv", "plant", ...) pool the object types they stand for
(:data:`r2f.eval.generate.DEFAULT_CATEGORIES`). Categories with fewer than ``--min-count``
instances are left out. The shipped table ``r2f/data/footprint_priors.json`` was made with

    python scripts/build_footprint_priors.py dev/houses.jsonl.gz --houses 0:70,100:120 \\
        --out r2f/data/footprint_priors.json

(the development set's tuning houses only; benchmarks/RESULTS.md, "Development sets", gives
the commands that assemble houses.jsonl.gz).
"""

from __future__ import annotations

import argparse
import collections
from collections.abc import Iterable
from typing import Any

import numpy as np

from r2f.eval.generate import DEFAULT_CATEGORIES
from r2f.eval.house_tables import house_table_main
from r2f.perception.label import category_text
from r2f.scene.model import Scene
from r2f.world.footprint_prior import FootprintPrior, FootprintPriors, summarise_footprints


def main(argv: list[str] | None = None) -> int:
    return house_table_main(
        argv, __doc__.splitlines()[0], _build, _arguments, "scripts/build_footprint_priors.py"
    )


def _arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--min-count", type=int, default=5, help="fewest instances a category needs")


def _build(scenes: Iterable[Scene], args: argparse.Namespace, source: str) -> tuple[dict[str, Any], str]:
    table = _footprints(scenes, args.min_count)
    return FootprintPriors(table, source).to_json(), f"{len(table)} categories"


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
