"""Build the room-type prior table (:mod:`r2f.world.room_prior`) from ProcTHOR-schema houses.

For every room type, the share of its rooms that hold at least one object of each category
(an object belongs to the room whose floor contains its centre), keyed by label text ("toilet",
"arm chair", "television") and by ObjectNav category ("chair", "tv", "plant", ...: a room holds
one when it holds any of the object types the category stands for,
:data:`r2f.eval.generate.DEFAULT_CATEGORIES`). The shipped table ``r2f/data/room_priors.json``
was made with

    python scripts/build_room_priors.py /work/dev/houses.jsonl.gz --houses 0:70,100:120 \\
        --out r2f/data/room_priors.json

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

from tqdm import tqdm

from r2f.eval.generate import DEFAULT_CATEGORIES
from r2f.eval.validation import parse_index_ranges
from r2f.perception.label import category_text
from r2f.scene.model import Scene
from r2f.scene.procthor import count_houses, load_scene
from r2f.world.room_prior import RoomPriors


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("houses", type=Path, help="houses file (.jsonl.gz)")
    ap.add_argument(
        "--houses", dest="ranges", default=None, help="house indices, e.g. 0:70,100:120 (default: all)"
    )
    ap.add_argument("--out", type=Path, required=True, help="output JSON table")
    ap.add_argument("--min-rooms", type=int, default=5, help="fewest rooms a room type needs")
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
        source = f"scripts/build_room_priors.py {args.houses.name} --houses {args.ranges or 'all'}"
        priors = room_priors(
            tqdm(scenes, total=len(indices), desc="houses", unit="house"), args.min_rooms, source
        )
    except (OSError, ValueError) as e:  # unreadable or corrupt houses, bad index ranges
        ap.error(str(e))
    args.out.write_text(json.dumps(priors.to_json(), indent=1) + "\n")
    print(
        f"wrote {len(priors)} categories over {len(priors.rooms)} room types to {args.out}", file=sys.stderr
    )
    return 0


def room_priors(scenes: Iterable[Scene], min_rooms: int, source: str = "") -> RoomPriors:
    """The share of each room type's rooms holding each category, over the rooms of ``scenes``."""
    rooms: collections.Counter[str] = collections.Counter()
    holding: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    objectnav = {t.lower(): name for name, types in DEFAULT_CATEGORIES.items() for t in types}
    for scene in scenes:
        type_of = {r.room_id: r.room_type for r in scene.rooms}
        contents: dict[str, set[str]] = {r.room_id: set() for r in scene.rooms}
        for o in scene.objects:
            if o.room_id in contents:
                contents[o.room_id].add(category_text(o.category).lower())
                if o.category.lower() in objectnav:
                    contents[o.room_id].add(objectnav[o.category.lower()])
        for room_id, names in contents.items():
            rooms[type_of[room_id]] += 1
            for name in names:
                holding[name][type_of[room_id]] += 1
    kept = {t: n for t, n in rooms.items() if n >= min_rooms}
    table = {
        name: {t: c / kept[t] for t, c in counts.items() if t in kept} for name, counts in holding.items()
    }
    return RoomPriors(kept, table, source)


if __name__ == "__main__":
    raise SystemExit(main())
