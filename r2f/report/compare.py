"""``r2f compare``: run B against run A on the same episodes, with paired statistics.

The two evaluation folders are paired by ``(scene_id, episode_id)``; they must hold the same
episode set (a comparison over different episodes is refused, :class:`EpisodeSetMismatch`).
More pairs of folders (the parts of a development set: a tuning and a validation part whose
episode ids overlap) are pooled: episodes pair within each pair of folders, and the statistics
run over all the pairs' episodes together.
The statistics are those of :func:`r2f.report.stats.compare_runs` (paired percentile bootstrap
of the per-episode SR and SPL differences B - A, wins / losses / ties, outcome transitions);
this module adds each run's SR and SPL and the episodes that differ most, each with the
``r2f replay`` command that draws it (:func:`r2f.report.html.replay_command`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from r2f.eval.outcomes import count_outcomes
from r2f.report.html import RunData, load_run, replay_command
from r2f.report.stats import (
    BootstrapConfig,
    PairedComparison,
    compare_runs,
    outcome_of,
    record_spl,
    record_success,
)

__all__ = ["CompareConfig", "EpisodeSetMismatch", "compare_folders", "format_comparison"]


class EpisodeSetMismatch(ValueError):
    """The two runs do not hold the same ``(scene_id, episode_id)`` set."""


@dataclass(frozen=True)
class CompareConfig:
    """Settings of ``r2f compare``."""

    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)
    """Resamples, confidence and seed of the paired intervals."""
    top_episodes: int = 10
    """How many of the most different episodes are listed."""
    examples_in_error: int = 5
    """Episode keys named in a mismatch error, per side."""
    common_only: bool = False
    """Compare only the episodes both runs hold (e.g. a ``--limit`` run against a full run)
    instead of refusing different episode sets; SR and SPL of each side are then over those."""


def _keys(run: RunData) -> set[tuple[str, str]]:
    return {(str(r.get("scene_id")), str(r.get("episode_id"))) for r in run.records}


def _check_same_episodes(a: RunData, b: RunData, config: CompareConfig) -> None:
    ka, kb = _keys(a), _keys(b)
    if ka == kb:
        return

    def show(keys: set[tuple[str, str]]) -> str:
        items = sorted(keys)[: config.examples_in_error]
        more = len(keys) - len(items)
        return ", ".join(f"{e} ({s})" for s, e in items) + (f" and {more} more" if more > 0 else "")

    parts = [f"{a.folder} and {b.folder} hold different episode sets ({len(ka)} vs {len(kb)} episodes)"]
    if ka - kb:
        parts.append(f"only in {a.folder}: {show(ka - kb)}")
    if kb - ka:
        parts.append(f"only in {b.folder}: {show(kb - ka)}")
    parts.append(
        "compare runs of the same episodes: finish the shorter run (its r2f eval command, run "
        "again, resumes it) or compare only the shared episodes with --common"
    )
    raise EpisodeSetMismatch("; ".join(parts))


def _differences(a: RunData, b: RunData, config: CompareConfig) -> list[dict[str, Any]]:
    """The episodes with the largest |SPL difference| (then |SR difference|), B - A."""
    rb = {(str(r.get("scene_id")), str(r.get("episode_id"))): r for r in b.records}
    rows: list[dict[str, Any]] = []
    for ra in a.records:
        key = (str(ra.get("scene_id")), str(ra.get("episode_id")))
        y = rb[key]
        rows.append(
            {
                "scene_id": key[0],
                "episode_id": key[1],
                "object_category": ra.get("object_category"),
                "spl_a": record_spl(ra),
                "spl_b": record_spl(y),
                "spl_difference": record_spl(y) - record_spl(ra),
                "success_difference": record_success(y) - record_success(ra),
                "outcome_a": outcome_of(ra),
                "outcome_b": outcome_of(y),
                "replay_a": replay_command(a, key[1], scene_id=key[0]),
                "replay_b": replay_command(b, key[1], scene_id=key[0]),
            }
        )
    rows.sort(
        key=lambda r: (
            -abs(r["spl_difference"]),
            -abs(r["success_difference"]),
            r["scene_id"],
            r["episode_id"],
        )
    )
    tol = config.bootstrap.tie_tolerance
    differing = [r for r in rows if abs(r["spl_difference"]) > tol or abs(r["success_difference"]) > tol]
    return differing[: config.top_episodes]


def _load_pair(dir_a: Path, dir_b: Path, config: CompareConfig) -> tuple[RunData, RunData]:
    """Two folders, restricted to their shared episodes with ``common_only``, checked to hold the
    same episode set."""
    a, b = load_run(Path(dir_a)), load_run(Path(dir_b))
    if config.common_only:
        common = _keys(a) & _keys(b)
        if not common:
            raise EpisodeSetMismatch(f"{a.folder} and {b.folder} have no episode in common")
        for run in (a, b):
            run.records = [
                r for r in run.records if (str(r.get("scene_id")), str(r.get("episode_id"))) in common
            ]
    _check_same_episodes(a, b, config)
    return a, b


PROTOCOL_KEYS = ("run.max_steps", "metrics", "sim")
"""Configuration keys (and groups) that define how episodes are run and scored: two runs that
differ in one of them are not a comparison of agents, and :func:`compare_folders` says so."""


def _flat(tree: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(tree, dict):
        return {prefix: tree}
    out: dict[str, Any] = {}
    for k, v in tree.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def config_differences(a: RunData, b: RunData) -> list[dict[str, Any]]:
    """The :data:`PROTOCOL_KEYS` settings whose values differ between the two folders'
    ``config.yaml`` (none when either folder has no configuration)."""
    if not a.config or not b.config:
        return []
    fa, fb = _flat(a.config), _flat(b.config)
    keys = sorted(
        k for k in fa.keys() | fb.keys() if any(k == p or k.startswith(p + ".") for p in PROTOCOL_KEYS)
    )
    return [{"key": k, "a": fa.get(k), "b": fb.get(k)} for k in keys if fa.get(k) != fb.get(k)]


def _pooled(runs: list[RunData]) -> list[dict[str, Any]]:
    """The records of ``runs`` (one side of every pair), each pair's keys kept apart: with more
    than one pair, the scene id gets the pair's number (``2:houses.jsonl.gz#4``)."""
    if len(runs) == 1:
        return runs[0].records
    return [
        dict(r, scene_id=f"{i}:{r.get('scene_id')}") for i, run in enumerate(runs, 1) for r in run.records
    ]


def compare_folders(
    dir_a: Path,
    dir_b: Path,
    config: CompareConfig = CompareConfig(),
    more_pairs: Sequence[tuple[Path, Path]] = (),
) -> dict[str, Any]:
    """The comparison of two evaluation folders, pooled with ``more_pairs`` (A, B) of folders
    when given, as a JSON-ready dict.

    Keys: ``a`` and ``b`` (folder, folders, episodes, success_rate, spl, outcomes (episodes per
    outcome class, :mod:`r2f.eval.outcomes`), over all pairs),
    ``difference`` (B - A: the :meth:`PairedComparison.as_dict` fields, intervals included),
    ``pairs`` (per pair of folders: folders, episodes, SR and SPL of each side), ``top_episodes``,
    ``config_differences`` (:func:`config_differences` of every pair).

    Raises:
        EpisodeSetMismatch: when the folders of a pair hold different episode sets.
        ValueError: when a folder is not an evaluation folder.
    """
    pairs = [_load_pair(x, y, config) for x, y in [(dir_a, dir_b), *more_pairs]]
    records_a, records_b = _pooled([a for a, _ in pairs]), _pooled([b for _, b in pairs])
    paired: PairedComparison = compare_runs(records_a, records_b, config.bootstrap)

    def rates(records: list[dict[str, Any]]) -> dict[str, Any]:
        return {
            "episodes": len(records),
            "success_rate": float(np.mean([record_success(r) for r in records])),
            "spl": float(np.mean([record_spl(r) for r in records])),
            "outcomes": count_outcomes(outcome_of(r) for r in records),
        }

    def side(runs: list[RunData], records: list[dict[str, Any]]) -> dict[str, Any]:
        folders = [str(run.folder) for run in runs]
        return {"folder": " + ".join(folders), "folders": folders, **rates(records)}

    rows = [row for a, b in pairs for row in _differences(a, b, config)]
    rows.sort(key=lambda r: (-abs(r["spl_difference"]), -abs(r["success_difference"])))
    return {
        "a": side([a for a, _ in pairs], records_a),
        "b": side([b for _, b in pairs], records_b),
        "difference": paired.as_dict(),
        "pairs": [
            {
                "a": {"folder": str(a.folder), **rates(a.records)},
                "b": {"folder": str(b.folder), **rates(b.records)},
            }
            for a, b in pairs
        ],
        "confidence": config.bootstrap.confidence,
        "bootstrap_resamples": config.bootstrap.n_resamples,
        "bootstrap_seed": config.bootstrap.seed,
        "top_episodes": rows[: config.top_episodes],
        "config_differences": [d for a, b in pairs for d in config_differences(a, b)],
    }


def format_comparison(result: dict[str, Any]) -> str:
    """Plain-text rendering of :func:`compare_folders`'s result."""
    a, b, d = result["a"], result["b"], result["difference"]
    conf = round(100 * result["confidence"])

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:+.1f}"

    def rates(s: dict[str, Any]) -> str:
        return f"SR {100 * s['success_rate']:.1f}%  SPL {100 * s['spl']:.1f}%  ({s['episodes']} episodes)"

    pairs = result.get("pairs", [])
    lines = [
        f"warning: the runs differ in {d['key']} (A {d['a']!r}, B {d['b']!r}): not only the agents differ"
        for d in result.get("config_differences", [])
    ]
    lines += [f"{name}: {s['folder']}  {rates(s)}" for name, s in (("A", a), ("B", b))]
    if len(pairs) > 1:
        for i, pair in enumerate(pairs, 1):
            lines.append(f"  pair {i}: A {pair['a']['folder']}  {rates(pair['a'])}")
            lines.append(f"          B {pair['b']['folder']}  {rates(pair['b'])}")
    lines += [
        f"B - A over {d['n_pairs']} paired episodes ({conf}% paired bootstrap, "
        f"{result['bootstrap_resamples']} resamples, seed {result['bootstrap_seed']}):",
    ]
    for name, key in (("SR", "success"), ("SPL", "spl")):
        m = d[key]
        iv = m["difference"]
        lines.append(
            f"  {name:<3} {pct(iv['estimate'])} points  [{pct(iv['low'])}, {pct(iv['high'])}]"
            f"  wins {m['wins']}  losses {m['losses']}  ties {m['ties']}"
        )
    lines.append("outcomes (episodes, A / B):")
    oa, ob = a.get("outcomes", {}), b.get("outcomes", {})
    for label in dict.fromkeys([*oa, *ob]):
        if oa.get(label, 0) or ob.get(label, 0):
            lines.append(f"  {label:<20} {oa.get(label, 0):>5} / {ob.get(label, 0)}")
    lines.append("outcome transitions (A -> B: episodes):")
    for oa, ob, n in sorted(d["transitions"], key=lambda t: (-t[2], t[0], t[1])):
        lines.append(f"  {oa:<20} -> {ob:<20} {n}")
    top = result["top_episodes"]
    lines.append(f"episodes that differ most ({len(top)}):")
    for r in top:
        lines.append(
            f"  {r['episode_id']} ({r['scene_id']}, {r['object_category']}): SPL {r['spl_a']:.3f} -> "
            f"{r['spl_b']:.3f}, {r['outcome_a']} -> {r['outcome_b']}"
        )
        lines.append(f"    A: {r['replay_a']}")
        lines.append(f"    B: {r['replay_b']}")
    return "\n".join(lines)
