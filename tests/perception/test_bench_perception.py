"""``r2f bench perception``: its statistics against brute force on a tiny frame, and the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from benchmarks.perception import PerceptionStats, components, path_views
from r2f.cli import app
from r2f.eval.generate import make_objectnav_episodes
from r2f.housegen.house import write_houses

# A 4 x 8 px frame in 2 x 4 patches of 2 x 2 px: a chair (id 5), a sofa (id 6) that the chair's
# look-alike list includes, and walls (id 0).
SEM = np.array(
    [
        [5, 5, 0, 0, 6, 6, 6, 0],
        [5, 5, 5, 0, 6, 6, 6, 0],
        [0, 0, 0, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0, 0, 9],
    ],
    np.int32,
)
CATS = {0: "Wall", 5: "Chair", 6: "Sofa", 9: "Chair"}
CENTRES = {5: np.array([0.0, 0.0, 1.0]), 6: np.array([0.0, 0.0, 3.0]), 9: np.array([5.0, 0.0, 0.0])}
TARGETS = {"chair": ("Chair", "ArmChair"), "sofa": ("Sofa",)}
LOOK = {"chair": {"Sofa"}, "sofa": set()}
# Predicted target per patch (-1: none): the chair's patch, the sofa's two patches called chair,
# and one wall patch called sofa.
PRED = np.array([[0, -1, 0, 0], [-1, 1, -1, -1]], np.int64)


def brute_iou(t: int) -> float:
    names = list(TARGETS)
    pix_pred = np.repeat(np.repeat(PRED, 2, axis=0), 2, axis=1)
    inter = union = 0
    for v in range(SEM.shape[0]):
        for u in range(SEM.shape[1]):
            truth = CATS.get(int(SEM[v, u])) in TARGETS[names[t]]
            pred = pix_pred[v, u] == t
            inter += truth and pred
            union += truth or pred
    return inter / union


def test_iou_share_and_blobs_against_brute_force() -> None:
    stats = PerceptionStats(TARGETS, LOOK, tau_g=0.5, min_pixels=1)
    scores = np.zeros((2, 2, 4))
    scores[0, 0, 0] = 0.9  # the chair's patch fires for "chair"
    scores[1, 0, 2] = 0.9  # the sofa's patch fires for "sofa"
    stats.add(SEM, CATS.get, CENTRES.get, np.zeros(3), PRED, scores)
    r = stats.result()
    assert r["per_category"]["chair"]["iou"] == brute_iou(0)
    assert r["per_category"]["sofa"]["iou"] == brute_iou(1)
    assert r["miou"] == (brute_iou(0) + brute_iou(1)) / 2
    # False positives: chair predicted on 6 sofa pixels + 2 wall pixels (look-alike: the sofa's),
    # sofa predicted on 4 wall pixels.
    assert r["lookalike_share"] == 6 / (8 + 4)
    # Blobs: the chair prediction over the sofa's patches, the sofa prediction on the wall.
    assert r["fp_blobs_per_100_frames"] == 200.0
    # The chair at 1 m is recalled; the far chair (id 9, 5 m) has no firing patch over it.
    assert r["recall_by_distance"] == {"0-2m": 1.0, "2-4m": 1.0, "4m+": 0.0}
    assert r["per_category"]["chair"]["recall"] == 1.0 and r["per_category"]["sofa"]["precision"] == 1.0


def test_components_are_four_connected() -> None:
    mask = np.array([[1, 1, 0], [0, 0, 1], [1, 0, 1]], bool)
    assert [c.tolist() for c in components(mask)] == [[0, 1], [5, 8], [6]]


def test_path_views_space_positions_and_turn_headings() -> None:
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -2.0]])
    views = path_views(path, spacing=1.0, views=2)
    assert len(views) == 6
    np.testing.assert_allclose([p[2] for p, _ in views[::2]], [0.0, -1.0, -2.0])
    assert abs(views[0][1]) < 1e-9 and abs(views[1][1] - np.pi) < 1e-9  # along -Z, then behind


def test_bench_perception_json_on_a_generated_house(tmp_path: Path) -> None:
    houses = write_houses(tmp_path / "houses.jsonl.gz", [3], n_rooms=3)
    episodes = tmp_path / "episodes.json.gz"
    make_objectnav_episodes(houses, episodes, 1, 3)
    runner = CliRunner()
    small = ["--set", "sim.render.width=160", "--set", "sim.render.height=120"]
    args = ["bench", "perception", "--episodes", str(episodes), "--spacing", "1.5", "--views", "2", "--json"]
    res = runner.invoke(app, [*args, *small, "--set", "agent.encoder.noise.level=realistic"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output.strip().splitlines()[-1])
    assert {
        "miou",
        "lookalike_share",
        "fp_blobs_per_100_frames",
        "per_category",
        "recall_by_distance",
    } <= set(out)
    assert out["level"] == "realistic" and out["frames"] > 0 and 0.0 <= out["miou"] <= 1.0
    bad = runner.invoke(app, [*args, "--spacing", "0"])
    assert bad.exit_code == 2 and "--spacing" in bad.output
    missing = runner.invoke(app, ["bench", "perception", "--episodes", str(tmp_path / "none.json.gz")])
    assert missing.exit_code == 2 and "none.json.gz" in missing.output
