"""Evaluation summaries (``summary.json``) and the per-category table.

A *record* is the dict of one finished episode as written to
``episodes.jsonl``: at least ``episode_id`` and ``scene_id``, usually
``object_category``, ``success``, ``spl``, ``steps``, ``episode_s``,
``mean_step_ms``, and ``error`` (``None``, or ``"<type>: <message>"`` for an
episode that raised). VLN records may carry ``false_positive_stop``.

Aggregation rules (:func:`summarize`):

* ``success_rate`` and ``spl``: means over *all* records; an errored record
  counts as a failure (success 0, SPL 0).
* ``mean_steps``, ``mean_episode_s``: means over records without error.
* ``mean_step_ms``: total episode time / total steps (records without error).
* ``outcomes``: episodes per outcome class (:mod:`r2f.eval.outcomes`; a record without an
  ``outcome`` field is classified by :func:`r2f.eval.outcomes.record_outcome`).
* ``false_positive_stops`` (VLN): number of records with
  ``false_positive_stop`` true (STOP within a success radius of a distractor, one of the
  ``wrong_instance`` rules; not the ``false_positive_stop`` outcome, a STOP for something of
  no target category); ``false_positive_stop_rate`` the fraction.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rich.console import Console
from rich.measure import Measurement
from rich.table import Table

from r2f.eval.outcomes import OUTCOMES, count_outcomes, record_outcome

STEP_PHASES = (
    "encode",
    "integrate",
    "frontiers",
    "ray_frontiers",
    "detect",
    "policy",
    "planning",
    "simulate",
)
"""The phases of a step in a record's ``step_ms`` (median ms each; :func:`r2f.experiment.run_episode`)."""
STEP_TOTALS = ("non_encoder", "total")
"""Sums over phases that ``step_ms`` also holds: everything but encode and simulate; the whole step."""

__all__ = ["format_outcome_table", "format_table", "print_table", "summarize"]


def _num(r: Mapping[str, Any], key: str) -> float:
    v = r.get(key)
    if v is None:
        return 0.0
    if isinstance(v, bool):
        return float(v)
    try:
        f = float(v)
    except (TypeError, ValueError):
        return 0.0
    return f if math.isfinite(f) else 0.0


def _mean(values: Sequence[float]) -> float:
    return float(sum(values) / len(values)) if values else 0.0


def _aggregate(records: Sequence[Mapping[str, Any]], vln: bool) -> dict[str, Any]:
    ok = [r for r in records if not r.get("error")]
    n = len(records)
    total_steps = sum(_num(r, "steps") for r in ok)
    total_s = sum(_num(r, "episode_s") for r in ok)
    out: dict[str, Any] = {
        "episodes": n,
        "success_rate": _mean([0.0 if r.get("error") else float(bool(r.get("success"))) for r in records]),
        "spl": _mean([0.0 if r.get("error") else _num(r, "spl") for r in records]),
        "mean_steps": _mean([_num(r, "steps") for r in ok]),
        "mean_episode_s": _mean([_num(r, "episode_s") for r in ok]),
        "mean_step_ms": 1000.0 * total_s / total_steps if total_steps else 0.0,
        "errors": n - len(ok),
        "outcomes": count_outcomes(record_outcome(r) for r in records),
    }
    dtg = [float(r["distance_to_goal"]) for r in ok if isinstance(r.get("distance_to_goal"), int | float)]
    if dtg:
        out["mean_distance_to_goal"] = _mean(dtg)
    for key in (
        "steps_exploring", "steps_approaching", "steps_verifying", "goals", "goal_switches",
        "turn_steps", "blocked_forward_steps", "stall_recoveries",
    ):  # fmt: skip
        if any(key in r for r in ok):
            out[f"mean_{key}"] = _mean([_num(r, key) for r in ok])
    if vln:
        fps = sum(1 for r in records if r.get("false_positive_stop"))
        out["false_positive_stops"] = fps
        out["false_positive_stop_rate"] = fps / n if n else 0.0
    return out


def summarize(
    records: Iterable[Mapping[str, Any]],
    *,
    task: str = "objectnav",
    policy: str = "",
    encoder: str = "",
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``summary.json`` dict of ``records`` (see the module docstring for the rules).

    Keys: ``task``, ``policy``, ``encoder``, ``episodes``, ``success_rate``,
    ``spl``, ``mean_steps``, ``mean_episode_s``, ``mean_step_ms``, ``errors``,
    ``mean_distance_to_goal`` (when known), ``outcomes``, VLN: ``false_positive_stops`` and
    ``false_positive_stop_rate``; ``warmup_s`` (the processes' one-time loads before their first
    episode, when recorded); ``per_category``: the same aggregates per ``object_category``; plus
    ``extra``.
    """
    recs = list(records)
    vln = task == "vln"
    summary: dict[str, Any] = {"task": task, "policy": policy, "encoder": encoder}
    summary.update(_aggregate(recs, vln))
    warm = [float(r["warmup_s"]) for r in recs if r.get("warmup_s") is not None]
    if warm:  # one-time loads, kept out of the episode and step times
        summary["warmup_s"] = sum(warm)
    by_cat: dict[str, list[Mapping[str, Any]]] = {}
    for r in recs:
        by_cat.setdefault(str(r.get("object_category", "?")), []).append(r)
    summary["per_category"] = {c: _aggregate(rs, vln) for c, rs in sorted(by_cat.items())}
    if extra:
        summary.update(extra)
    return summary


def format_table(summary: Mapping[str, Any]) -> Table:
    """A rich table: one row per category and a total row."""
    vln = summary.get("task") == "vln"
    title = (
        f"{summary.get('task', '?')} | policy {summary.get('policy', '?')}"
        f" | encoder {summary.get('encoder', '?')}"
    )
    table = Table(title=title)
    table.add_column("category")
    for col in ("episodes", "SR %", "SPL %", "steps", "s/episode", "ms/step", "errors"):
        table.add_column(col, justify="right")
    if vln:
        table.add_column("FP stops", justify="right")

    def row(name: str, a: Mapping[str, Any], style: str | None = None) -> None:
        cells = [
            name,
            str(a["episodes"]),
            f"{100 * a['success_rate']:.1f}",
            f"{100 * a['spl']:.1f}",
            f"{a['mean_steps']:.1f}",
            f"{a['mean_episode_s']:.2f}",
            f"{a['mean_step_ms']:.1f}",
            str(a["errors"]),
        ]
        if vln:
            cells.append(str(a.get("false_positive_stops", 0)))
        table.add_row(*cells, style=style)

    for cat, agg in summary.get("per_category", {}).items():
        row(cat, agg)
    row("all", summary, style="bold")
    return table


def format_outcome_table(summary: Mapping[str, Any]) -> Table:
    """A rich table of episodes per outcome class: one row per class, one column per category and
    a total column (classes as rows keep their names readable in an 80-column terminal)."""
    total: Mapping[str, int] = summary.get("outcomes", {})
    per_cat: Mapping[str, Mapping[str, Any]] = summary.get("per_category", {})
    labels = list(OUTCOMES) + [k for k in total if k not in OUTCOMES]
    table = Table(title="outcomes (episodes)")
    table.add_column("outcome")
    for cat in per_cat:
        table.add_column(cat, justify="right")
    table.add_column("all", justify="right", style="bold")
    for label in labels:
        cells = [str(agg.get("outcomes", {}).get(label, 0)) for agg in per_cat.values()]
        table.add_row(label, *cells, str(total.get(label, 0)))
    return table


def print_table(summary: Mapping[str, Any], console: Console | None = None) -> None:
    """Print :func:`format_table` of ``summary``, then its outcome table when it has outcomes, to
    ``console`` (stdout by default)."""
    tables = [format_table(summary)]
    if summary.get("outcomes"):
        tables.append(format_outcome_table(summary))
    out = console or Console()
    if console is None and not out.is_terminal:  # a file or pipe: as wide as the tables need
        wide = Console(width=10_000)
        need = max(Measurement.get(wide, wide.options, t).maximum for t in tables)
        out = Console(width=need)
    for t in tables:
        out.print(t)
