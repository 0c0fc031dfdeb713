"""Footprint priors by category: how long and how wide an object of a category usually is.

A large object seen from one end shows only that end: a bed seen from its foot, a sofa seen
from its arm. The detector's points then span the face, and the object's centre, from which
success is counted, lies half the hidden length behind it. How long that hidden part is
depends on the category: a bed's long side is about 2.1 m whatever its width, a sofa's about
2.2 m, a chair's half a metre. :class:`FootprintPrior` holds those statistics for one category
and :func:`r2f.world.target.footprint_prior_centre` places the centre with them; the table shipped with the
package (``r2f/data/footprint_priors.json``) was measured on the development set's tuning
houses only (``scripts/build_footprint_priors.py``; the houses nobody tunes on were not read).

Footprints are planar: ``long`` is the longer of an object's two floor-plane box sides, ``short``
the shorter, in metres.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.world.json_tables import packaged_table, read_table

__all__ = [
    "FootprintPrior",
    "FootprintPriors",
    "default_footprint_priors",
    "summarise_footprints",
]

DEFAULT_TABLE = "footprint_priors.json"
"""Name of the shipped table in the package's ``r2f/data`` folder."""


@dataclass(frozen=True)
class FootprintPrior:
    """Floor-plane size statistics of one category's objects (m).

    Attributes:
        long_median: median of the longer side.
        short_median: median of the shorter side.
        long_low: a low percentile of the longer side (the table's: 10th): a visible face narrower
            than this is taken for a short side, so the long side is hidden behind it.
        count: objects the statistics come from.
        long_high: a high percentile of the longer side (the table's: 90th); None (tables made
            before it): ``long_median``.
        short_high: a high percentile of the shorter side (90th); None: ``short_median``.
    """

    long_median: float
    short_median: float
    long_low: float
    count: int
    long_high: float | None = None
    short_high: float | None = None

    def __post_init__(self) -> None:
        for name in ("long_median", "short_median", "long_low"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"FootprintPrior.{name} must be a finite length > 0 m, got {v}")
        if self.short_median > self.long_median:
            raise ValueError(
                f"FootprintPrior: short_median {self.short_median} > long_median {self.long_median}"
            )
        if self.count < 1:
            raise ValueError(f"FootprintPrior.count must be >= 1, got {self.count}")
        for name, median in (("long_high", self.long_median), ("short_high", self.short_median)):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= median):
                raise ValueError(f"FootprintPrior.{name} must be None or a length >= its median, got {v}")

    def depth_behind(self, visible_width: float, high: bool = False) -> float:
        """The object's extent (m) along the view, given the width (m) of its visible face: the long
        side when the face is narrower than nearly every long side (``long_low``), else the short
        side; its median, or with ``high`` its high percentile (a deep one of the category)."""
        long_side, short_side = self.sides(high)
        return long_side if visible_width < self.long_low else short_side

    def sides(self, high: bool = False) -> tuple[float, float]:
        """The long and the short side (m): their medians, or with ``high`` their high percentiles
        (the medians for a table made without them)."""
        if not high:
            return self.long_median, self.short_median
        return (
            self.long_median if self.long_high is None else self.long_high,
            self.short_median if self.short_high is None else self.short_high,
        )


class FootprintPriors:
    """Footprint priors by lower-case category text ("bed", "tv", "arm chair")."""

    def __init__(self, table: Mapping[str, FootprintPrior], source: str = "") -> None:
        self._table = {k.strip().lower(): v for k, v in table.items()}
        self.source = source

    def __len__(self) -> int:
        return len(self._table)

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and key.strip().lower() in self._table

    def get(self, text: str) -> FootprintPrior | None:
        """The prior of category text ``text`` (case-insensitive), or None."""
        return self._table.get(text.strip().lower())

    def first_of(self, texts: Iterable[str]) -> FootprintPrior | None:
        """The prior of the first of ``texts`` (a query's forms, best first) that has one."""
        for t in texts:
            prior = self.get(t)
            if prior is not None:
                return prior
        return None

    def to_json(self) -> dict[str, Any]:
        """The table as a JSON object (``load`` reads it back)."""
        return {
            "source": self.source,
            "categories": {
                k: {
                    "long_median": round(v.long_median, 3),
                    "short_median": round(v.short_median, 3),
                    "long_low": round(v.long_low, 3),
                    "count": v.count,
                    **({} if v.long_high is None else {"long_high": round(v.long_high, 3)}),
                    **({} if v.short_high is None else {"short_high": round(v.short_high, 3)}),
                }
                for k, v in sorted(self._table.items())
            },
        }

    @classmethod
    def from_json(cls, data: Any, where: str = "footprint prior table") -> FootprintPriors:
        """Parse :meth:`to_json`'s object; errors name ``where`` and the bad entry."""
        if not isinstance(data, dict) or not isinstance(data.get("categories"), dict):
            raise ValueError(f"{where}: expected an object with a 'categories' object")
        table = {}
        for name, entry in data["categories"].items():
            try:
                table[str(name)] = FootprintPrior(
                    float(entry["long_median"]), float(entry["short_median"]),
                    float(entry["long_low"]), int(entry["count"]),
                    _optional_length(entry, "long_high"), _optional_length(entry, "short_high"),
                )  # fmt: skip
            except (KeyError, TypeError, ValueError) as e:
                raise ValueError(f"{where}: bad entry {name!r}: {e}") from e
        return cls(table, str(data.get("source", "")))

    @classmethod
    def load(cls, path: str | Path) -> FootprintPriors:
        """Read a table written by :meth:`to_json` (``scripts/build_footprint_priors.py``)."""
        return cls.from_json(read_table(path, "footprint prior table"), str(Path(path)))


def _optional_length(entry: Mapping[str, Any], key: str) -> float | None:
    """``entry[key]`` as a float, None when absent (tables made before the field)."""
    return None if entry.get(key) is None else float(entry[key])


def default_footprint_priors() -> FootprintPriors:
    """The table shipped with the package (measured on the tuning houses, see module docstring)."""
    return FootprintPriors.from_json(*packaged_table(DEFAULT_TABLE))


def summarise_footprints(
    sides: NDArray[np.float64], low_percentile: float = 10.0, high_percentile: float = 90.0
) -> FootprintPrior:
    """The prior of objects with floor-plane box sides ``sides`` (N >= 1, 2), any order per row."""
    s = np.asarray(sides, dtype=np.float64).reshape(-1, 2)
    if len(s) == 0:
        raise ValueError("summarise_footprints: no objects")
    long_side, short_side = s.max(axis=1), s.min(axis=1)
    return FootprintPrior(
        float(np.median(long_side)),
        float(np.median(short_side)),
        float(np.percentile(long_side, low_percentile)),
        len(s),
        max(float(np.percentile(long_side, high_percentile)), float(np.median(long_side))),
        max(float(np.percentile(short_side, high_percentile)), float(np.median(short_side))),
    )
