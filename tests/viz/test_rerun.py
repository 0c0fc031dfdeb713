"""Rerun recordings: a live episode's recording verifies with the rerun CLI and reads back with the
expected entities, one entry per step; ``r2f eval --record`` writes one per recorded episode."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from r2f.cli import app
from r2f.geometry import direction_bins
from r2f.viz.rerun_log import direction_bin_centers, recording_name
from tests.ros.live_episode import live_episode

PER_STEP = {
    "/world/camera",
    "/world/camera/image/rgb",
    "/world/camera/image/depth",
    "/world/camera/image/semantic",
    "/similarity",
    "/world/map/occupied",
    "/world/frontiers/regions",
    "/world/rays",
    "/world/agent",
    "/world/agent/path",
    "/world/goal",
    "/world/detection",
    "/plots/detection_score",
}


def _rerun_cli() -> str:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else (shutil.which("rerun") or "rerun")


def _verify(path: Path) -> None:
    res = subprocess.run(
        [_rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stdout + res.stderr


def _steps_by_entity(path: Path) -> dict[str, set[int]]:
    import rerun as rr

    steps: dict[str, set[int]] = defaultdict(set)
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        steps[chunk.entity_path].update(
            batch.column("step").to_pylist() if "step" in batch.schema.names else []
        )
    return steps


def test_live_recording_verifies_and_reads_back() -> None:
    live = live_episode()
    rrd = live["rrd"]
    _verify(rrd)
    steps = _steps_by_entity(rrd)
    n = int(live["record"]["steps"])
    for entity in PER_STEP:
        assert steps.get(entity) == set(range(n)), (entity, sorted(steps.get(entity, ())))
    assert {
        "/world",
        "/world/camera/image",
        "/world/frontiers/bins",
        "/events",
        "/world/agent/trajectory",
    } <= set(steps)
    assert steps["/world/camera/image"] == {0}  # the pinhole, once: the camera does not change


def test_direction_bin_centres_fall_in_their_bins() -> None:
    for bin_deg in (30.0, 45.0):
        rng = np.random.default_rng(1)
        d = rng.normal(size=(500, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        bins = direction_bins(d, bin_deg)
        centres = direction_bin_centers(bins, bin_deg)
        assert np.array_equal(direction_bins(centres, bin_deg), bins)
        # A centre is within half a bin diagonal of every direction in its bin.
        cos = np.einsum("ij,ij->i", centres, d)
        assert np.all(cos >= math.cos(math.radians(bin_deg) * 0.75))


def test_eval_record_writes_recordings_of_the_first_episodes(tmp_path: Path) -> None:
    live = live_episode()
    out = tmp_path / "eval"
    args = [
        "eval",
        "--episodes",
        str(live["episodes"]),
        "--out",
        str(out),
        "--max-steps",
        "4",
        "--record",
        "1",
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    recordings = sorted((out / "rerun").glob("*.rrd"))
    ep = live["episode"]
    assert [p.name for p in recordings] == [f"{recording_name(ep.scene_id, ep.episode_id)}.rrd"]
    _verify(recordings[0])
    assert _steps_by_entity(recordings[0])["/world/camera"] == set(range(4))
    first = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    assert first["warmup_s"] > 0  # recording keeps the one-time loads off the first episode
