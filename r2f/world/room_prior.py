"""Room-type priors: how often a room of each type holds an object of a category.

A toilet is in 99% of ProcTHOR bathrooms and almost nowhere else; a bed in 97% of bedrooms; a tv
in most living rooms. What lies beyond a frontier is often visible before the target is: the
out-of-range rays through a doorway land on the far room's floor and walls. With a room-type
channel in the perception (:attr:`r2f.types.FeatureMap.room_ids`), the Semantic Ray Frontiers
count, per region, the rays that landed in each room type
(:meth:`r2f.mapping.ray_frontiers.SemanticRayFrontiers.region_room_weights`), and this table turns
those counts into a probability that the target lies beyond the region
(:meth:`RoomPriors.region_prior`) — a probability, not a cosine: MiniLM's similarity of "toilet"
to "bathroom floor" (0.63) is below the detector's threshold and barely above "bedroom floor"'s.

The shipped table (``r2f/data/room_priors.json``) was counted on the development set's tuning
houses only (``scripts/build_room_priors.py``); the houses nobody tunes on were not read.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.world.json_tables import packaged_table, read_table

__all__ = ["RoomPriorConfig", "RoomPriors", "default_room_priors"]

DEFAULT_TABLE = "room_priors.json"
"""Name of the shipped table in the package's ``r2f/data`` folder."""


@dataclass
class RoomPriorConfig(Checked):
    """R2F's room-prior tier: between a glimpse of the target and the nearest frontier.

    Goal choice with the tier on (:class:`r2f.policy.r2f_policy.SemanticTiers`): a region with
    semantic evidence first (a glimpse, with the ``ours`` preset); else the nearest frontier
    region that looks into a room where the target usually is (:meth:`RoomPriors.region_prior`
    at least ``min_probability``); else the nearest frontier. Reads the feature maps' room-type
    channel: the ``label`` encoder's own (from the scene's room annotations, like
    ``room_context``), else the world model's zero-shot one (:mod:`r2f.perception.room_classifier`,
    room prompts against the patch features; not measured with real weights here)."""

    enabled: bool = False
    """Use the tier. Off here (the paper's two tiers); on in the ``ours`` preset, where it raised
    SPL on the tuning houses (benchmarks/RESULTS.md, "What the `ours` preset adds")."""
    min_probability: float = ranged(0.5, ge=0.0, le=1.0)
    """A region qualifies when a room type its rays saw holds the target category
    with at least this probability (the target is more likely there than not)."""
    min_lift: float = ranged(1.0, ge=0.0, le=1e6)
    """A region qualifies only when its room makes the target at least this many
    times as likely as a room drawn at random (:meth:`RoomPriors.base_rate`): the tier is for
    categories whose room says where they are (a toilet, a bed), not for those found in most rooms
    alike (a plant, a chair). 1 = no such condition (the default here); 2 in the ``ours`` preset,
    which keeps the tier for beds, sofas, toilets and screens (measured on a fresh split:
    benchmarks/RESULTS.md, "ObjectNav")."""
    min_rays: float = ranged(20.0, ge=0.0, le=1e9)
    """A room type counts for a region once this many of the region's rays (weights) landed in it,
    accumulated over the episode: a sliver of floor through a door gap is not a room seen."""
    with_map_planning: bool = False
    """Use the tier with ``--planning map`` (the own map) too. Off: with map planning it cost SR
    (more runs out of steps with the target seen; benchmarks/RESULTS.md, "Tried and not
    adopted"). The agent turns the tier off under map planning unless this is set."""
    table: str | None = None
    """JSON table (``scripts/build_room_priors.py``); None = the shipped one."""

    def check(self) -> None:
        if self.enabled and self.table is not None:
            RoomPriors.load(self.table)  # a bad table is a configuration error, before any episode

    def load_table(self) -> RoomPriors:
        """The configured table (shipped one when ``table`` is None)."""
        return default_room_priors() if self.table is None else RoomPriors.load(self.table)


class RoomPriors:
    """P(a room of type T holds an object of category c), by lower-case category text.

    Args:
        rooms: rooms counted per type (ProcTHOR ``roomType``: "Bathroom", "LivingRoom").
        table: category text -> {room type: probability}; types missing for a category count 0.
        source: how the table was made.
    """

    def __init__(
        self, rooms: Mapping[str, int], table: Mapping[str, Mapping[str, float]], source: str = ""
    ) -> None:
        self.rooms = {str(k): int(v) for k, v in rooms.items()}
        self._table = {k.strip().lower(): {str(t): float(p) for t, p in v.items()} for k, v in table.items()}
        for name, probs in self._table.items():
            for room, p in probs.items():
                if room not in self.rooms:
                    raise ValueError(f"RoomPriors: {name!r} names room type {room!r} with no room count")
                if not 0.0 <= p <= 1.0:
                    raise ValueError(f"RoomPriors: P({name!r} in {room!r}) = {p} is not a probability")
        self.source = source

    def __len__(self) -> int:
        return len(self._table)

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and key.strip().lower() in self._table

    def get(self, text: str) -> dict[str, float] | None:
        """{room type: probability} of category text ``text`` (case-insensitive), or None."""
        probs = self._table.get(text.strip().lower())
        return None if probs is None else dict(probs)

    def vector(self, texts: Iterable[str], room_types: Sequence[str]) -> NDArray[np.float64] | None:
        """(R,) probabilities over ``room_types`` of the first of ``texts`` (a query's forms, best
        first) the table knows; None when it knows none of them."""
        for t in texts:
            probs = self.get(t)
            if probs is not None:
                return np.array([probs.get(r, 0.0) for r in room_types], dtype=np.float64)
        return None

    def base_rate(self, texts: Iterable[str]) -> float | None:
        """P(a room drawn at random from the counted rooms holds the first of ``texts`` the table
        knows); None when it knows none of them."""
        total = sum(self.rooms.values())
        for t in texts:
            probs = self.get(t)
            if probs is not None:
                held = sum(self.rooms[r] * p for r, p in probs.items())
                return held / total if total else 0.0
        return None

    @staticmethod
    def region_prior(
        weights: NDArray[np.float64], probabilities: NDArray[np.float64], min_rays: float
    ) -> NDArray[np.float64]:
        """(M,) prior of each region: the best probability among the room types whose ray weight
        reached ``min_rays`` in it (0 where none did).

        Args:
            weights: (M, R) ray weight per region and room type.
            probabilities: (R,) P(target | room type).
            min_rays: weight a room type needs in a region to count.
        """
        w = np.asarray(weights, dtype=np.float64)
        seen = w >= max(min_rays, np.finfo(np.float64).tiny)
        return np.where(seen, np.asarray(probabilities, dtype=np.float64)[None, :], 0.0).max(
            axis=1, initial=0.0
        )

    def to_json(self) -> dict[str, Any]:
        """The table as a JSON object (``from_json`` reads it back)."""
        return {
            "source": self.source,
            "rooms": dict(sorted(self.rooms.items())),
            "categories": {
                k: {t: round(p, 4) for t, p in sorted(v.items()) if p > 0}
                for k, v in sorted(self._table.items())
            },
        }

    @classmethod
    def from_json(cls, data: Any, where: str = "room prior table") -> RoomPriors:
        """Parse :meth:`to_json`'s object; errors name ``where`` and the bad entry."""
        if not isinstance(data, dict) or not isinstance(data.get("rooms"), dict):
            raise ValueError(f"{where}: expected an object with 'rooms' and 'categories' objects")
        if not isinstance(data.get("categories"), dict):
            raise ValueError(f"{where}: expected an object with 'rooms' and 'categories' objects")
        try:
            return cls(data["rooms"], data["categories"], str(data.get("source", "")))
        except (AttributeError, TypeError, ValueError) as e:
            raise ValueError(f"{where}: {e}") from e

    @classmethod
    def load(cls, path: str | Path) -> RoomPriors:
        """Read a table written by :meth:`to_json` (``scripts/build_room_priors.py``)."""
        return cls.from_json(read_table(path, "room prior table"), str(Path(path)))


def default_room_priors() -> RoomPriors:
    """The table shipped with the package (counted on the tuning houses, see module docstring)."""
    return RoomPriors.from_json(*packaged_table(DEFAULT_TABLE))
