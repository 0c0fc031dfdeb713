#!/usr/bin/env python
"""Write r2f/data/lookalikes.json: each ProcTHOR objectType's most similar types by name.

Usage::

    python scripts/build_lookalike_table.py [--asset-db PATH] [--k 10] [--out r2f/data/lookalikes.json]

The vocabulary is the asset database's objectTypes (default: the installed procthor package's
``databases/asset-database.json``) plus the structure types the built-in simulator labels. Each
name is embedded as the label encoder embeds it (``category_text``, all-MiniLM-L6-v2); a type's
neighbours are the ``k`` other types of highest cosine similarity. The label encoder's error model
(:mod:`r2f.perception.label_noise`) draws look-alike confusions from this table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root, for benchmarks/

from benchmarks.calibration import default_asset_db, load_object_types
from r2f.perception.label import category_text
from r2f.perception.label_noise import STRUCTURE_CATEGORIES
from r2f.perception.text import MiniLMTextModel


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--asset-db", type=Path, default=None, help="ProcTHOR asset-database.json")
    ap.add_argument("--k", type=int, default=10, help="neighbours kept per type")
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parents[1] / "r2f/data/lookalikes.json"
    )
    args = ap.parse_args(argv)
    names = sorted(set(load_object_types(args.asset_db or default_asset_db())) | STRUCTURE_CATEGORIES)
    model = MiniLMTextModel.shared()
    emb = np.asarray(model.embed_cached([category_text(n) for n in names]), dtype=np.float64)
    emb /= np.linalg.norm(emb, axis=1, keepdims=True)
    sims = emb @ emb.T
    neighbours = {}
    for i, name in enumerate(names):
        order = [int(j) for j in np.argsort(-sims[i], kind="stable") if int(j) != i][: args.k]
        neighbours[name] = [[names[j], round(float(sims[i, j]), 4)] for j in order]
    table = {
        "about": "ProcTHOR objectType -> its k most similar types by the cosine similarity of the "
        "all-MiniLM-L6-v2 embeddings of their names as the label encoder embeds them; written by "
        "scripts/build_lookalike_table.py",
        "k": args.k,
        "neighbours": neighbours,
    }
    args.out.write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {args.out}: {len(names)} types, {args.k} neighbours each")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
