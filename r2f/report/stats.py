"""Statistics of evaluation records: bootstrap intervals, paired run comparisons, outcomes.

Records are the dicts of ``episodes.jsonl`` (see :mod:`r2f.eval.report`). Success and SPL
follow :func:`r2f.eval.report.summarize`: an errored record counts as a failure with SPL 0.

Paired comparisons match the episodes of two runs by ``(scene_id, episode_id)`` and resample
the *pairs* (the same episodes for both runs), which is what makes the interval of a
difference narrower than two independent intervals. Intervals are percentile bootstrap
intervals with a seeded generator, so a report is reproducible.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.checks import Checked, ranged
from r2f.eval.outcomes import record_outcome

__all__ = [
    "BootstrapConfig",
    "Interval",
    "MetricComparison",
    "PairedComparison",
    "bootstrap_mean",
    "bootstrap_means",
    "compare_runs",
    "outcome_of",
    "record_spl",
    "record_success",
]

Record = Mapping[str, Any]

MAX_RESAMPLES = 1_000_000
"""Most bootstrap resamples (a few seconds per metric; 2000 already suffices)."""


@dataclass(frozen=True)
class BootstrapConfig(Checked):
    """Settings of the percentile bootstrap."""

    n_resamples: int = ranged(2000, ge=1, le=MAX_RESAMPLES)
    """Bootstrap resamples; 2000 puts the Monte Carlo error of a 95% endpoint well under 0.01
    for success rates of a few hundred episodes."""
    confidence: float = ranged(0.95, gt=0.0, lt=1.0)
    """Coverage of the two-sided interval."""
    seed: int = ranged(0, ge=0, le=2**32 - 1)
    """Seed of the resampling generator (reports are reproducible)."""
    tie_tolerance: float = ranged(1e-9, ge=0.0, le=1.0)
    """Per-episode differences with ``|d| <=`` this count as ties (SPL is a float)."""



@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap interval (``nan`` everywhere for no data)."""

    estimate: float
    low: float
    high: float
    n: int

    def as_dict(self) -> dict[str, float | int | None]:
        def f(x: float) -> float | None:
            return x if math.isfinite(x) else None

        return {"estimate": f(self.estimate), "low": f(self.low), "high": f(self.high), "n": self.n}


def record_success(r: Record) -> float:
    """1.0 for a successful record without error, else 0.0 (as :func:`summarize` counts)."""
    return 0.0 if r.get("error") else float(bool(r.get("success")))


def record_spl(r: Record) -> float:
    """SPL of a record; 0.0 for an errored record or a missing / non-finite value."""
    if r.get("error"):
        return 0.0
    v = r.get("spl")
    try:
        f = float(v) if v is not None else 0.0
    except (TypeError, ValueError):
        return 0.0
    return f if math.isfinite(f) else 0.0


def outcome_of(r: Record) -> str:
    """The record's outcome class (:func:`r2f.eval.outcomes.record_outcome`: its ``outcome``
    field, or one derived from the fields every record carries)."""
    return record_outcome(r)


def _resampled_means(x: NDArray[np.float64], config: BootstrapConfig) -> NDArray[np.float64]:
    """(n_resamples, k) column means of ``x`` (n, k) over rows drawn with replacement from the
    seeded generator, in chunks of resamples so memory stays bounded for any ``n_resamples``."""
    n = len(x)
    rng = np.random.default_rng(config.seed)
    chunk = max(1, _RESAMPLE_CHUNK // n)
    out = np.empty((config.n_resamples, x.shape[1]))
    for start in range(0, config.n_resamples, chunk):
        stop = min(start + chunk, config.n_resamples)
        idx = rng.integers(0, n, size=(stop - start, n))
        for j in range(x.shape[1]):
            out[start:stop, j] = x[idx, j].mean(axis=1)
    return out


_RESAMPLE_CHUNK = 1 << 22
"""Indices drawn per chunk (32 MiB of int64)."""


def _percentiles(means: NDArray[np.float64], config: BootstrapConfig) -> tuple[float, float]:
    alpha = (1.0 - config.confidence) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha], axis=-1)
    return float(lo), float(hi)


def bootstrap_means(columns: ArrayLike, config: BootstrapConfig = BootstrapConfig()) -> list[Interval]:
    """Percentile intervals of the means of the columns of ``columns`` (n, k), resampling the
    n rows together (one index matrix for every column: paired when the columns are paired)."""
    x = np.asarray(columns, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"columns must be (n, k), got shape {x.shape}")
    n, k = x.shape
    if n == 0:
        return [Interval(math.nan, math.nan, math.nan, 0) for _ in range(k)]
    resampled = _resampled_means(x, config)
    out = []
    for j in range(k):
        lo, hi = _percentiles(resampled[:, j], config)
        out.append(Interval(float(x[:, j].mean()), lo, hi, n))
    return out


def bootstrap_mean(
    values: Sequence[float] | NDArray[np.floating[Any]], config: BootstrapConfig = BootstrapConfig()
) -> Interval:
    """Mean of ``values`` with its percentile bootstrap interval."""
    return bootstrap_means(np.asarray(values, dtype=np.float64).reshape(-1, 1), config)[0]


@dataclass(frozen=True)
class MetricComparison:
    """Run B minus run A on one per-episode metric over the paired episodes."""

    difference: Interval
    """Mean of the per-episode differences B - A, with its paired bootstrap interval."""
    wins: int
    """Episodes where B is better by more than the tie tolerance."""
    losses: int
    """Episodes where B is worse by more than the tie tolerance."""
    ties: int


@dataclass(frozen=True)
class PairedComparison:
    """Run B against run A on the episodes both ran (keyed by ``(scene_id, episode_id)``)."""

    n_pairs: int
    only_a: int
    """Episodes of A that B lacks (left out of every statistic)."""
    only_b: int
    success: MetricComparison
    spl: MetricComparison
    transitions: dict[tuple[str, str], int] = field(default_factory=dict)
    """``{(outcome in A, outcome in B): episodes}`` over the pairs."""

    def as_dict(self) -> dict[str, Any]:
        def metric(m: MetricComparison) -> dict[str, Any]:
            return {"difference": m.difference.as_dict(), "wins": m.wins, "losses": m.losses, "ties": m.ties}

        return {
            "n_pairs": self.n_pairs,
            "only_a": self.only_a,
            "only_b": self.only_b,
            "success": metric(self.success),
            "spl": metric(self.spl),
            "transitions": [[a, b, n] for (a, b), n in sorted(self.transitions.items())],
        }


def _key(r: Record) -> tuple[str, str]:
    return str(r.get("scene_id")), str(r.get("episode_id"))


def compare_runs(
    a: Sequence[Record], b: Sequence[Record], config: BootstrapConfig = BootstrapConfig()
) -> PairedComparison:
    """Paired SR and SPL differences (B - A), wins / losses / ties and outcome transitions.

    Raises:
        ValueError: when a run holds the same ``(scene_id, episode_id)`` twice.
    """
    by_key: list[dict[tuple[str, str], Record]] = []
    for name, recs in (("A", a), ("B", b)):
        d: dict[tuple[str, str], Record] = {}
        for r in recs:
            k = _key(r)
            if k in d:
                raise ValueError(f"run {name} holds episode {k[1]!r} of scene {k[0]!r} twice")
            d[k] = r
        by_key.append(d)
    da, db = by_key
    keys = [k for k in da if k in db]  # A's order
    pa = [da[k] for k in keys]
    pb = [db[k] for k in keys]
    diffs = np.array(
        [
            [record_success(y) - record_success(x), record_spl(y) - record_spl(x)]
            for x, y in zip(pa, pb, strict=True)
        ],
        dtype=np.float64,
    ).reshape(-1, 2)
    intervals = bootstrap_means(diffs, config)
    tol = config.tie_tolerance

    def metric(j: int) -> MetricComparison:
        d = diffs[:, j]
        wins, losses = int(np.count_nonzero(d > tol)), int(np.count_nonzero(d < -tol))
        return MetricComparison(intervals[j], wins, losses, len(d) - wins - losses)

    transitions = Counter((outcome_of(x), outcome_of(y)) for x, y in zip(pa, pb, strict=True))
    return PairedComparison(
        n_pairs=len(keys),
        only_a=len(da) - len(keys),
        only_b=len(db) - len(keys),
        success=metric(0),
        spl=metric(1),
        transitions=dict(transitions),
    )
