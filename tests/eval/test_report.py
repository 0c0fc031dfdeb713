"""Summary aggregation rules and the per-category table."""

from __future__ import annotations

import pytest
from rich.console import Console

from r2f.eval.report import format_table, print_table, summarize

RECORDS = [
    {"episode_id": "0", "scene_id": "s", "object_category": "bed", "success": True, "spl": 0.6, "steps": 100,
     "episode_s": 2.0, "distance_to_goal": 1.0, "error": None},
    {"episode_id": "1", "scene_id": "s", "object_category": "bed", "success": False, "spl": 0.0, "steps": 500,
     "episode_s": 8.0, "distance_to_goal": 5.0, "error": None, "false_positive_stop": True},
    {"episode_id": "2", "scene_id": "s", "object_category": "tv", "success": True, "spl": 0.9, "steps": 50,
     "episode_s": 1.0, "distance_to_goal": 0.5, "error": None},
    {"episode_id": "3", "scene_id": "s", "object_category": "tv", "success": True, "spl": 1.0,
     "error": "OSError: x"},
]  # fmt: skip


def test_summarize_rules() -> None:
    s = summarize(RECORDS, task="vln", policy="r2f-vln", encoder="label", extra={"max_steps": 500})
    assert s["episodes"] == 4 and s["errors"] == 1
    assert s["success_rate"] == pytest.approx(2 / 4)  # the errored "success" does not count
    assert s["spl"] == pytest.approx(1.5 / 4)
    assert s["mean_steps"] == pytest.approx(650 / 3)
    assert s["mean_episode_s"] == pytest.approx(11 / 3)
    assert s["mean_step_ms"] == pytest.approx(1000 * 11 / 650)
    assert s["mean_distance_to_goal"] == pytest.approx(6.5 / 3)
    assert s["false_positive_stops"] == 1 and s["false_positive_stop_rate"] == pytest.approx(0.25)
    assert s["max_steps"] == 500
    assert s["per_category"]["bed"]["success_rate"] == 0.5
    assert s["per_category"]["tv"]["episodes"] == 2 and s["per_category"]["tv"]["spl"] == pytest.approx(0.45)
    assert s["per_category"]["tv"]["mean_steps"] == 50
    assert "false_positive_stops" not in summarize(RECORDS, task="objectnav")


def test_summarize_empty() -> None:
    s = summarize([], task="objectnav")
    assert s["episodes"] == 0 and s["success_rate"] == 0.0 and s["mean_step_ms"] == 0.0
    assert s["per_category"] == {}


def test_table_lists_categories_and_total() -> None:
    s = summarize(RECORDS, task="vln", policy="r2f-vln", encoder="label")
    console = Console(record=True, width=120)
    print_table(s, console)
    text = console.export_text()
    assert "r2f-vln" in text and "FP stops" in text
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert any("bed" in ln and "50.0" in ln for ln in lines)
    assert any("all" in ln and "50.0" in ln and "37.5" in ln for ln in lines)
    assert format_table(summarize(RECORDS)).row_count == 3
