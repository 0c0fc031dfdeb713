"""The HTML report's content and size (the browser test checks that it works)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from PIL import Image
from typer.testing import CliRunner

from r2f.cli import app
from r2f.report.html import REPLAY_DIR, ReportConfig, build_report, replay_folder, write_report
from r2f.report.stats import BootstrapConfig
from tests.report.synthetic import synthetic_records, write_run


def _episode_table(page: str) -> dict:
    m = re.search(r'<script type="application/json" id="episode-data">(.*?)</script>', page, re.S)
    assert m is not None
    return json.loads(m.group(1))


def test_report_of_2000_episodes_is_self_contained_and_small(tmp_path: Path) -> None:
    a = write_run(tmp_path / "r2f", synthetic_records(2000, 0.6, seed=0))
    b = write_run(tmp_path / "nearest", synthetic_records(2000, 0.45, seed=1), policy="nearest-frontier")
    # 200 resamples: this test is about the page, not the intervals (tests/report/test_stats.py).
    out = write_report(
        [a, b], tmp_path / "report.html", ReportConfig(bootstrap=BootstrapConfig(n_resamples=200))
    )
    size = out.stat().st_size
    assert size < 10e6, f"{size / 1e6:.1f} MB"
    page = out.read_text()
    assert re.search(r'<(script|link)[^>]+(src|href)="https?:', page) is None  # nothing from the network
    assert "Plotly.newPlot" in page and len(page) > 3e6  # plotly.js is inlined
    table = _episode_table(page)
    assert len(table["rows"]) == 4000
    assert "Paired comparison against r2f" in page and "Outcome transitions" in page
    assert "records without an <code>outcome</code> field are classified" in page


def test_sr_spl_from_summary_outcome_field_and_replay_links(tmp_path: Path) -> None:
    recs = synthetic_records(30, 0.5, seed=2)
    recs[0]["outcome"] = "stopped_too_far"
    run = write_run(tmp_path / "runs" / "a", recs)
    summary = json.loads((run / "summary.json").read_text())
    folder = replay_folder(recs[3]["episode_id"], recs[3]["scene_id"])
    assert folder != replay_folder(recs[3]["episode_id"], "another#0")  # (scene, episode) identity
    png = run / REPLAY_DIR / folder / "replay.png"
    png.parent.mkdir(parents=True)
    Image.new("RGB", (4, 4)).save(png)
    page = build_report([run], tmp_path / "out" / "report.html", ReportConfig(episodes_file="eps.json.gz"))
    sr = re.search(r"id='sr-0'[^>]*>([^<]+)<", page)
    assert sr is not None and sr.group(1) == f"{100 * summary['success_rate']:.1f}"
    assert "stopped_too_far" in page
    rows = _episode_table(page)["rows"]
    links = [r[10] for r in rows if r[10]]
    assert links == [f"../runs/a/{REPLAY_DIR}/{folder}/replay.png"]
    cmd = rows[3][11]
    scene = recs[3]["scene_id"]
    assert cmd.startswith(f"r2f replay --episodes eps.json.gz --episode-id 0-3 --scene '{scene}' --out ")
    assert cmd.endswith(f"{REPLAY_DIR}/{folder} --policy r2f")
    assert "Paired comparison" not in page  # one run: nothing to compare


def test_report_cli_and_errors(tmp_path: Path) -> None:
    run = write_run(tmp_path / "a", synthetic_records(12, 0.5, seed=3))
    res = CliRunner().invoke(
        app, ["report", str(run), "--out", str(tmp_path / "r.html"), "--resamples", "200"]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "r.html").stat().st_size > 1e6
    res = CliRunner().invoke(app, ["report", str(tmp_path / "nope"), "--out", str(tmp_path / "x.html")])
    assert res.exit_code == 2 and "has no episodes.jsonl" in res.output
    with pytest.raises(ValueError, match="at least one"):
        build_report([], tmp_path / "x.html")


def test_hostile_ids_cannot_end_or_hide_the_embedded_data(tmp_path: Path) -> None:
    records = synthetic_records(6, 0.5, seed=2)
    hostile = ["<!--", "</script><script>alert(1)</script>", "a&b>c", "<!-- x -->"]
    for r, eid in zip(records, hostile, strict=False):
        r["episode_id"] = eid
    run = write_run(tmp_path / "run", records)
    config = ReportConfig(bootstrap=BootstrapConfig(n_resamples=20))
    page = write_report([run], tmp_path / "report.html", config).read_text()
    for script in re.findall(r'<script type="application/json" id="[a-z-]+">(.*?)</script>', page, re.S):
        assert "<" not in script and ">" not in script and "&" not in script
    table = _episode_table(page)
    ids = {row[table["columns"].index("episode")] for row in table["rows"]}
    assert set(hostile) <= ids  # the data decodes to the ids as they are
