"""Episode files on generated houses, for tests that run whole episodes."""

from __future__ import annotations

from pathlib import Path

from r2f.eval.generate import make_objectnav_episodes
from r2f.housegen.house import write_houses


def generated_objectnav_file(folder: Path, seed: int, n_rooms: int, per_house: int) -> Path:
    """Write generated house ``seed`` (``n_rooms`` rooms) and ``per_house`` ObjectNav episodes in
    it (episode seed ``seed``) under ``folder``; returns the episode file."""
    houses = write_houses(folder / "houses.jsonl.gz", [seed], n_rooms=n_rooms)
    out = folder / "episodes.json.gz"
    make_objectnav_episodes(houses, out, per_house, seed)
    return out
