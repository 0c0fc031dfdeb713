"""Steps per phase in episode records and summaries (where the steps of an episode went)."""

from __future__ import annotations

from r2f.eval.metrics import phase_steps
from r2f.eval.report import summarize


def test_phase_steps_counts_every_mode() -> None:
    modes = ["select_goal"] * 3 + ["track_goal"] * 5 + ["approach"] * 4 + ["verify"] * 8 + ["approach"]
    got = phase_steps(modes)
    assert got == {"steps_exploring": 8, "steps_approaching": 5, "steps_verifying": 8}
    assert sum(got.values()) == len(modes)
    assert phase_steps([]) == {"steps_exploring": 0, "steps_approaching": 0, "steps_verifying": 0}


def test_summary_reports_mean_phase_steps() -> None:
    records = [
        {"success": True, "spl": 0.5, "steps": 10, "episode_s": 1.0, "object_category": "bed",
         "steps_exploring": 4, "steps_approaching": 2, "steps_verifying": 4},
        {"success": False, "spl": 0.0, "steps": 20, "episode_s": 2.0, "object_category": "bed",
         "steps_exploring": 20, "steps_approaching": 0, "steps_verifying": 0},
    ]
    s = summarize(records, task="vln")
    assert s["mean_steps_exploring"] == 12.0
    assert s["mean_steps_approaching"] == 1.0
    assert s["mean_steps_verifying"] == 2.0
    assert "mean_steps_verifying" not in summarize([{"success": True, "spl": 1.0, "steps": 3}])
