"""Replay PNG / GIF: files written, sane sizes, path pixels where expected, speed."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from r2f.viz.replay import (
    FREE,
    OBSTACLE,
    UNKNOWN,
    EpisodeRecorder,
    ReplayConfig,
    TopdownMap,
    _Canvas,
    _extent,
    save_replay,
)

PATH_RGB = np.array([230, 80, 20])
BANNER_TOP = 22  # title line above the GIF's map area


def make_episode(n_steps: int, grid_n: int = 80, res: float = 0.1) -> tuple[EpisodeRecorder, TopdownMap]:
    """A scripted episode: an L-shaped walk in a room, the map revealed around the agent."""
    origin = np.array([-1.0, -2.0])
    gt = np.full((grid_n, grid_n), FREE, np.uint8)
    gt[0, :] = gt[-1, :] = gt[:, 0] = gt[:, -1] = OBSTACLE
    gt[grid_n // 2, : grid_n // 2] = OBSTACLE
    ii, jj = np.indices(gt.shape)
    cx = origin[0] + (ii + 0.5) * res
    cz = origin[1] + (jj + 0.5) * res
    rec = EpisodeRecorder(ReplayConfig(), query="find a sink")
    side = (grid_n - 20) * res
    corner = np.array([origin[0] + 1.0, origin[1] + 1.0 + side])
    start = np.array([origin[0] + 1.0, origin[1] + 1.0])
    end = corner + np.array([side, 0.0])
    half = n_steps // 2
    pts = np.vstack([np.linspace(start, corner, half), np.linspace(corner, end, n_steps - half)])
    known = np.zeros(gt.shape, bool)
    goal_obj = end + np.array([0.2, -0.5])
    rec.set_goal_objects(np.array([[goal_obj[0], 0.4, goal_obj[1]]]), ["sink"])
    rng = np.random.default_rng(0)
    for k, p in enumerate(pts):
        known |= np.hypot(cx - p[0], cz - p[1]) < 2.0
        yaw = math.pi if k < half else -math.pi / 2  # +Z, then +X
        classes = np.where(known, gt, UNKNOWN).astype(np.uint8)
        cents = p + rng.normal(scale=1.0, size=(6, 2))
        members = [c + rng.normal(scale=0.2, size=(10, 2)) for c in cents]
        scores = rng.uniform(0.0, 0.3, 6)
        scores[0] = np.nan
        rec.record(
            k, (p[0], 0.0, p[1]), yaw, classes=classes, origin_xz=origin, resolution=res,
            frontier_centroids=cents, frontier_scores=scores, frontier_members=members,
            selected_region=int(np.nanargmax(scores)), goal=cents[int(np.nanargmax(scores))],
            detections=goal_obj[None] if k > n_steps - 5 else None,
        )
    rec.finish(success=True, spl=0.5)
    return rec, TopdownMap(gt, origin, res)


def test_recorder_keeps_maps_every_n_steps() -> None:
    rec, _ = make_episode(40)
    assert len(rec.steps) == 40
    assert [s for s, _ in rec.maps] == list(range(0, 40, 5))
    assert [f.step for f in rec.frontiers] == list(range(0, 40, 5))
    assert rec.map_at(7) is rec.maps[1][1]
    assert rec.trajectory.shape == (40, 2)
    assert "SUCCESS" in rec.title() and "SPL 0.50" in rec.title() and "find a sink" in rec.title()


def test_png_and_gif_written_with_path_pixels(tmp_path: Path) -> None:
    rec, scene = make_episode(60)
    png, gif = tmp_path / "r.png", tmp_path / "sub" / "r.gif"
    save_replay(rec, png, gif, scene_topdown=scene)
    assert png.stat().st_size > 10_000 and gif.stat().st_size > 10_000
    im = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert 400 <= im.shape[0] <= 2000 and 600 <= im.shape[1] <= 3000
    # The path colour is present in the PNG (two panels draw it).
    path_px = np.abs(im - PATH_RGB).sum(-1) < 40
    assert path_px.sum() > 200
    g = Image.open(gif)
    assert 2 <= g.n_frames <= rec.config.max_frames
    assert g.size[0] <= rec.config.gif_max_px and g.size[1] <= rec.config.gif_max_px + 70  # + banners
    g.seek(g.n_frames - 1)
    last = np.asarray(g.convert("RGB")).astype(int)
    canvas = _Canvas(_extent(rec, scene, rec.config.margin_m), rec.config.gif_max_px)
    traj = rec.trajectory
    # Sample points along the trajectory (away from the markers at its ends).
    for t in (0.25, 0.4, 0.6, 0.75):
        p = traj[int(t * (len(traj) - 1))]
        c, r = np.rint(canvas.to_px(p[None])[0]).astype(int)
        win = last[BANNER_TOP + r - 1 : BANNER_TOP + r + 2, c - 1 : c + 2]
        assert (np.abs(win - PATH_RGB).sum(-1) < 30).any(), (t, p)
    # And not where the agent never went (the far corner of the room).
    far = np.array([traj[:, 0].max(), traj[:, 1].min()])
    c, r = np.rint(canvas.to_px(far[None])[0]).astype(int)
    win = last[BANNER_TOP + r - 2 : BANNER_TOP + r + 3, c - 2 : c + 3]
    assert not (np.abs(win - PATH_RGB).sum(-1) < 30).any()


def test_either_output_optional_and_empty_recorder(tmp_path: Path) -> None:
    rec, _ = make_episode(12)
    save_replay(rec, tmp_path / "only.png", None)
    assert (tmp_path / "only.png").exists()
    save_replay(rec, None, tmp_path / "only.gif")
    assert Image.open(tmp_path / "only.gif").n_frames == 12
    with pytest.raises(ValueError):
        save_replay(EpisodeRecorder(), None, tmp_path / "empty.gif")


def test_500_steps_is_fast(tmp_path: Path) -> None:
    rec, scene = make_episode(500, grid_n=200, res=0.05)
    t0 = time.perf_counter()
    save_replay(rec, tmp_path / "big.png", tmp_path / "big.gif", scene_topdown=scene)
    elapsed = time.perf_counter() - t0
    g = Image.open(tmp_path / "big.gif")
    assert g.n_frames <= 80
    assert (tmp_path / "big.gif").stat().st_size < 8_000_000
    assert elapsed < 15.0, elapsed
