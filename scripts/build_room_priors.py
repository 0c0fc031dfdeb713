"""Build the room-type prior table (:mod:`r2f.world.room_prior`) from ProcTHOR-schema houses.

For every room type, the share of its rooms that hold at least one object of each category
(an object belongs to the room whose floor contains its centre), keyed by label text ("toilet",
"arm chair", "television") and by ObjectNav category ("chair", "tv", "plant", ...: a room holds
one when it holds any of the object types the category stands for,
:data:`r2f.eval.generate.DEFAULT_CATEGORIES`). The shipped table ``r2f/data/room_priors.json``
was made with

    python scripts/build_room_priors.py dev/houses.jsonl.gz --houses 0:70,100:120 \\
        --out r2f/data/room_priors.json

(the development set's tuning houses only; benchmarks/RESULTS.md, "Development sets", gives
the commands that assemble houses.jsonl.gz).
"""

from __future__ import annotations

import argparse
import collections
from collections.abc import Iterable
from typing import Any

from r2f.eval.generate import DEFAULT_CATEGORIES
from r2f.eval.house_tables import house_table_main
from r2f.perception.label import category_text
from r2f.scene.model import Scene
from r2f.world.room_prior import RoomPriors


def main(argv: list[str] | None = None) -> int:
    return house_table_main(argv, __doc__.splitlines()[0], _build, _arguments, "scripts/build_room_priors.py")


def _arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--min-rooms", type=int, default=5, help="fewest rooms a room type needs")


def _build(scenes: Iterable[Scene], args: argparse.Namespace, source: str) -> tuple[dict[str, Any], str]:
    priors = room_priors(scenes, args.min_rooms, source)
    return priors.to_json(), f"{len(priors)} categories over {len(priors.rooms)} room types"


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
