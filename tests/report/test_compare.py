"""``r2f compare`` on two constructed result folders with known differences."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.report.compare import CompareConfig, EpisodeSetMismatch, compare_folders
from r2f.report.stats import BootstrapConfig

N = 40
SEED = 3
RESAMPLES = 4000


def _records(spl: list[float], outcomes: list[str], order: list[int] | None = None) -> list[dict[str, Any]]:
    idx = order or list(range(len(spl)))
    return [
        {
            "episode_id": f"{i // 4}-{i % 4}",
            "scene_id": f"houses.jsonl.gz#{i // 4}",
            "object_category": "bed" if i % 2 else "sofa",
            "success": bool(spl[i] > 0),
            "spl": float(spl[i]),
            "stopped": outcomes[i] in ("success", "stopped_wrong_place"),
            "outcome": outcomes[i],
            "error": None,
        }
        for i in idx
    ]


def _write(folder: Path, records: list[dict[str, Any]], config_yaml: bool = False) -> Path:
    folder.mkdir(parents=True)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    if config_yaml:
        (folder / "config.yaml").write_text("run:\n  max_steps: 500\n")
    return folder


@pytest.fixture()
def runs(tmp_path: Path) -> tuple[Path, Path, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    spl_a = np.where(rng.random(N) < 0.6, rng.uniform(0.3, 1.0, N), 0.0).round(3)
    spl_b = spl_a.copy()
    # Known differences: B succeeds on episodes 0-5 where A failed; B loses episode 10;
    # B is 0.1 better on 20-23 (successes in both); the rest are identical.
    spl_a[:6] = 0.0
    spl_b[:6] = [0.9, 0.8, 0.7, 0.6, 0.5, 0.4]
    spl_a[10], spl_b[10] = 0.75, 0.0
    spl_a[20:24], spl_b[20:24] = 0.5, 0.6
    out_a = ["success" if s > 0 else "never_seen" for s in spl_a]
    out_b = ["success" if s > 0 else ("stuck" if i == 10 else "never_seen") for i, s in enumerate(spl_b)]
    a = _write(tmp_path / "a", _records(list(spl_a), out_a), config_yaml=True)
    # B lists its episodes in another order: pairing is by key, not by line.
    b = _write(tmp_path / "b", _records(list(spl_b), out_b, order=list(range(N))[::-1]))
    return a, b, spl_a, spl_b


def test_compare_known_differences(runs: tuple[Path, Path, np.ndarray, np.ndarray]) -> None:
    a, b, spl_a, spl_b = runs
    res = compare_folders(a, b, CompareConfig(bootstrap=BootstrapConfig(n_resamples=RESAMPLES, seed=SEED)))
    sr_a, sr_b = (spl_a > 0).mean(), (spl_b > 0).mean()
    assert res["a"]["success_rate"] == pytest.approx(sr_a) and res["b"]["success_rate"] == pytest.approx(sr_b)
    assert res["a"]["spl"] == pytest.approx(spl_a.mean()) and res["b"]["spl"] == pytest.approx(spl_b.mean())
    d = res["difference"]
    assert d["n_pairs"] == N
    assert d["spl"]["difference"]["estimate"] == pytest.approx(spl_b.mean() - spl_a.mean())
    assert d["success"]["difference"]["estimate"] == pytest.approx(sr_b - sr_a)
    assert (d["spl"]["wins"], d["spl"]["losses"], d["spl"]["ties"]) == (10, 1, N - 11)
    assert (d["success"]["wins"], d["success"]["losses"], d["success"]["ties"]) == (6, 1, N - 7)
    trans = {(x, y): n for x, y, n in d["transitions"]}
    assert trans[("never_seen", "success")] == 6 and trans[("success", "stuck")] == 1
    assert sum(trans.values()) == N

    # The interval against a direct resampling reference: the same seeded index draws, one
    # resample at a time, percentiles of the resampled means.
    for key, diff in (("spl", spl_b - spl_a), ("success", (spl_b > 0).astype(float) - (spl_a > 0))):
        idx = np.random.default_rng(SEED).integers(0, N, size=(RESAMPLES, N))
        means = [float(np.mean([diff[j] for j in row])) for row in idx]
        lo, hi = np.percentile(means, [2.5, 97.5])
        iv = d[key]["difference"]
        assert iv["low"] == pytest.approx(lo) and iv["high"] == pytest.approx(hi)
        assert iv["low"] < iv["estimate"] < iv["high"]
        # ... and an independent resampling (another seed, many more draws) agrees closely.
        other = np.random.default_rng(99).integers(0, N, size=(40000, N))
        lo2, hi2 = np.percentile(diff[other].mean(axis=1), [2.5, 97.5])
        assert abs(iv["low"] - lo2) < 0.02 and abs(iv["high"] - hi2) < 0.02

    top = res["top_episodes"]
    assert len(top) == 10  # 11 episodes differ; the ten largest |SPL difference| are listed
    assert [t["episode_id"] for t in top[:3]] == ["0-0", "0-1", "2-2"]  # +0.9, +0.8, then -0.75 (episode 10)
    assert sum(t["spl_difference"] == pytest.approx(0.1) for t in top) == 3  # of the four +0.1 episodes
    first = top[0]
    assert first["replay_a"].startswith(f"r2f replay --config {a / 'config.yaml'} --episode-id 0-0 --scene ")
    assert first["replay_b"].startswith("r2f replay --episodes EPISODES --episode-id 0-0")


def test_cli_text_and_json(runs: tuple[Path, Path, np.ndarray, np.ndarray]) -> None:
    a, b, spl_a, spl_b = runs
    cli = CliRunner()
    r = cli.invoke(app, ["compare", str(a), str(b), "--json", "--resamples", "500"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["difference"]["spl"]["difference"]["estimate"] == pytest.approx(spl_b.mean() - spl_a.mean())
    r = cli.invoke(app, ["compare", str(a), str(b), "--resamples", "500"])
    assert r.exit_code == 0, r.output
    assert "wins 10  losses 1" in r.output and "never_seen" in r.output and "r2f replay --config" in r.output


def test_each_side_counts_its_outcomes_false_positive_stops_included(tmp_path: Path) -> None:
    outcomes_a = ["success", "false_positive_stop", "wrong_instance", "never_seen"]
    outcomes_b = ["success", "success", "false_positive_stop", "never_seen"]
    a = _write(tmp_path / "a", _records([0.5, 0.0, 0.0, 0.0], outcomes_a))
    b = _write(tmp_path / "b", _records([0.5, 0.4, 0.0, 0.0], outcomes_b))
    res = compare_folders(a, b, CompareConfig(bootstrap=BootstrapConfig(n_resamples=200, seed=SEED)))
    assert res["a"]["outcomes"]["false_positive_stop"] == 1 and res["a"]["outcomes"]["wrong_instance"] == 1
    assert res["b"]["outcomes"]["success"] == 2 and res["b"]["outcomes"]["wrong_instance"] == 0
    text = CliRunner().invoke(app, ["compare", str(a), str(b), "--resamples", "200"]).output
    assert "false_positive_stop      1 / 1" in text and "wrong_instance           1 / 0" in text
    assert "stuck" not in text.split("outcome transitions")[0]  # classes with no episode are left out


def test_mismatched_episode_sets_are_refused(tmp_path: Path) -> None:
    spl = [0.5] * 8
    outs = ["success"] * 8
    a = _write(tmp_path / "a", _records(spl, outs))
    b = _write(tmp_path / "b", _records(spl, outs)[:-1])
    with pytest.raises(EpisodeSetMismatch, match=r"only in .*a: 1-3 \(houses.jsonl.gz#1\)"):
        compare_folders(a, b)
    r = CliRunner().invoke(app, ["compare", str(a), str(b)])
    assert r.exit_code == 2
    assert "different episode sets (8 vs 7 episodes)" in r.output
    assert "--resume" not in r.output and "--common" in r.output  # r2f eval has no --resume flag
    r = CliRunner().invoke(app, ["compare", str(a), str(tmp_path / "nothing")])
    assert r.exit_code == 2 and "not an existing folder" in r.output


def test_common_only_pairs_the_shared_episodes(tmp_path: Path) -> None:
    """``--common``: a run of the first 6 episodes against a run of all 8 pairs those 6 only."""
    spl_a = [0.5, 0.4, 0.3, 0.2, 0.1, 0.0, 0.9, 0.9]
    spl_b = [0.6, 0.5, 0.4, 0.3, 0.2, 0.1]
    a = _write(tmp_path / "a", _records(spl_a, ["success"] * 8))
    b = _write(tmp_path / "b", _records(spl_b, ["success"] * 6))
    res = compare_folders(a, b, CompareConfig(common_only=True))
    assert res["a"]["episodes"] == 6 and res["b"]["episodes"] == 6
    assert res["a"]["spl"] == pytest.approx(np.mean(spl_a[:6]))
    assert res["difference"]["spl"]["difference"]["estimate"] == pytest.approx(0.1)
    r = CliRunner().invoke(app, ["compare", str(a), str(b), "--common"])
    assert r.exit_code == 0 and "(6 episodes)" in r.output
    disjoint = [dict(r, episode_id="x" + r["episode_id"]) for r in _records(spl_b, ["success"] * 6)]
    c = _write(tmp_path / "c", disjoint)
    with pytest.raises(EpisodeSetMismatch, match="no episode in common"):
        compare_folders(a, c, CompareConfig(common_only=True))


def test_pairs_of_folders_are_pooled_with_their_episode_ids_kept_apart(tmp_path: Path) -> None:
    """A tuning and a validation part whose episode ids overlap ("0-0" in both): pooled, the
    difference is the mean over both parts' episodes, the interval is a direct resampling of
    those 16 differences, and each part's folders pair only with each other."""
    spl = {
        "ta": [0.5, 0.4, 0.0, 0.2, 0.9, 0.9, 0.1, 0.3],
        "tb": [0.6, 0.4, 0.7, 0.2, 0.9, 0.0, 0.1, 0.3],
        "va": [0.2, 0.2, 0.2, 0.2, 0.0, 0.0, 0.8, 0.8],
        "vb": [0.3, 0.2, 0.2, 0.1, 0.5, 0.0, 0.8, 0.9],
    }
    dirs = {
        k: _write(tmp_path / k, _records(v, ["success" if x > 0 else "never_seen" for x in v]))
        for k, v in spl.items()
    }
    cfg = CompareConfig(bootstrap=BootstrapConfig(n_resamples=3000, seed=1))
    res = compare_folders(dirs["ta"], dirs["tb"], cfg, more_pairs=[(dirs["va"], dirs["vb"])])
    diff = np.array(spl["tb"] + spl["vb"]) - np.array(spl["ta"] + spl["va"])
    d = res["difference"]
    assert d["n_pairs"] == 16
    assert d["spl"]["difference"]["estimate"] == pytest.approx(diff.mean())
    idx = np.random.default_rng(1).integers(0, 16, size=(3000, 16))
    lo, hi = np.percentile(diff[idx].mean(axis=1), [2.5, 97.5])
    assert d["spl"]["difference"]["low"] == pytest.approx(lo) and d["spl"]["difference"][
        "high"
    ] == pytest.approx(hi)
    assert (d["success"]["wins"], d["success"]["losses"]) == (2, 1)  # 0-2 and 1-0 made, 1-1 lost
    assert res["a"]["episodes"] == 16 and res["a"]["spl"] == pytest.approx(np.mean(spl["ta"] + spl["va"]))
    assert [p["a"]["spl"] for p in res["pairs"]] == pytest.approx([np.mean(spl["ta"]), np.mean(spl["va"])])
    top = res["top_episodes"]
    assert [(t["episode_id"], round(t["spl_difference"], 3)) for t in top[:3]] == [
        ("1-1", -0.9), ("0-2", 0.7), ("1-0", 0.5)  # tuning, tuning, validation part
    ]  # fmt: skip
    assert top[2]["replay_a"].startswith("r2f replay --episodes") and str(dirs["va"]) in top[2]["replay_a"]

    cli = CliRunner()
    r = cli.invoke(app, ["compare", *(str(dirs[k]) for k in ("ta", "tb", "va", "vb")), "--resamples", "300"])
    assert r.exit_code == 0, r.output
    assert "(16 episodes)" in r.output and "pair 2: A" in r.output
    r = cli.invoke(app, ["compare", str(dirs["ta"]), str(dirs["tb"]), str(dirs["va"])])
    assert r.exit_code == 2 and "give folders in pairs" in r.output
    # A mismatch inside the second pair is refused, naming its folders.
    short = _write(tmp_path / "short", _records(spl["vb"][:7], ["success"] * 7))
    with pytest.raises(EpisodeSetMismatch, match="short"):
        compare_folders(dirs["ta"], dirs["tb"], cfg, more_pairs=[(dirs["va"], short)])


def test_differing_step_budgets_are_warned_about(tmp_path: Path) -> None:
    spl = [0.5] * 8
    outs = ["success"] * 8
    a = _write(tmp_path / "a", _records(spl, outs), config_yaml=True)
    b = _write(tmp_path / "b", _records(spl, outs))
    (b / "config.yaml").write_text("run:\n  max_steps: 300\nagent:\n  policy: random\n")
    result = compare_folders(a, b)
    assert result["config_differences"] == [{"key": "run.max_steps", "a": 500, "b": 300}]  # not agent.*
    r = CliRunner().invoke(app, ["compare", str(a), str(b)])
    assert r.exit_code == 0 and r.output.startswith(
        "warning: the runs differ in run.max_steps (A 500, B 300)"
    )
    same = _write(tmp_path / "c", _records(spl, outs), config_yaml=True)
    assert compare_folders(a, same)["config_differences"] == []
