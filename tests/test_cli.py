"""The ``r2f bench step`` command on an episode file (real simulator, encoder and policy)."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.generate import make_objectnav_episodes
from r2f.housegen.house import write_houses


def test_bench_step_times_an_episode_of_a_file(tmp_path: Path) -> None:
    houses = write_houses(tmp_path / "houses.jsonl.gz", [3], n_rooms=3)
    episodes = tmp_path / "episodes.json.gz"
    make_objectnav_episodes(houses, episodes, 1, 3)
    runner = CliRunner()
    args = [
        "bench",
        "step",
        "--episodes",
        str(episodes),
        "--episode-id",
        "0-0",
        "--max-steps",
        "15",
        "--json",
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    record = json.loads(res.output.strip().splitlines()[-1])
    assert 1 <= record["steps"] <= 15
    assert record["episode_s"] > 0 and record["total_s"] >= record["episode_s"]
    assert {"encode_ms", "non_encoder_ms", "simulate_ms", "total_ms"} <= set(record)
    missing = runner.invoke(app, ["bench", "step", "--episodes", str(episodes), "--episode-id", "nope"])
    assert missing.exit_code != 0 and "no episode 'nope'" in missing.output


def test_eval_saves_its_config_and_reruns_from_it(tmp_path: Path) -> None:
    houses = write_houses(tmp_path / "houses.jsonl.gz", [4], n_rooms=3)
    episodes = tmp_path / "episodes.json.gz"
    make_objectnav_episodes(houses, episodes, 1, 4)
    runner = CliRunner()
    first = tmp_path / "first"
    args = ["eval", "--episodes", str(episodes), "--out", str(first), "--policy", "nearest-frontier"]
    sets = ["--set", "run.max_steps=12", "--set", "sim.render.width=160", "--set", "sim.render.height=120"]
    res = runner.invoke(app, args + sets)
    assert res.exit_code == 0, res.output
    saved = (first / "config.yaml").read_text()
    assert "max_steps: 12" in saved and "policy: nearest-frontier" in saved
    again = tmp_path / "again"
    res = runner.invoke(app, ["eval", "--config", str(first / "config.yaml"), "--out", str(again)])
    assert res.exit_code == 0, res.output
    assert (again / "config.yaml").read_text() == saved

    def steps(folder: Path) -> list[tuple[str, int, float]]:
        lines = (folder / "episodes.jsonl").read_text().splitlines()
        return [(r["episode_id"], r["steps"], r["path_length"]) for r in map(json.loads, lines)]

    assert steps(again) == steps(first) and steps(first)[0][1] <= 12
    bad = runner.invoke(app, [*args, "--out", str(tmp_path / "bad"), "--set", "agent.world.detector.r_max=9"])
    assert bad.exit_code == 2 and "derived from sim.render.r_max" in bad.output


def test_a_run_reproduces_from_its_config_in_another_folder(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    data = tmp_path / "data"
    houses = write_houses(data / "houses.jsonl.gz", [4], n_rooms=3)
    make_objectnav_episodes(houses, data / "episodes.json.gz", 3, 4)
    runner = CliRunner()
    monkeypatch.chdir(tmp_path)  # relative paths, as a user types them
    sets = ["--set", "run.max_steps=8", "--set", "sim.render.width=160", "--set", "sim.render.height=120"]
    for name, select in (("limited", ["--limit", "1"]), ("chosen", ["--episode-ids", "0-2,0-1"])):
        args = ["eval", "--episodes", "data/episodes.json.gz", "--out", f"runs/{name}", "--policy", "random"]
        res = runner.invoke(app, args + select + sets)
        assert res.exit_code == 0, res.output
        elsewhere = tmp_path / "elsewhere" / name
        elsewhere.mkdir(parents=True)
        monkeypatch.chdir(elsewhere)
        res = runner.invoke(
            app, ["eval", "--config", str(tmp_path / "runs" / name / "config.yaml"), "--out", "again"]
        )
        monkeypatch.chdir(tmp_path)
        assert res.exit_code == 0, res.output

        def records(folder: Path) -> list[tuple[str, int, float]]:
            lines = (folder / "episodes.jsonl").read_text().splitlines()
            return [(r["episode_id"], r["steps"], r["path_length"]) for r in map(json.loads, lines)]

        first = records(tmp_path / "runs" / name)
        assert records(elsewhere / "again") == first
        assert [r[0] for r in first] == (["0-0"] if name == "limited" else ["0-1", "0-2"])
    bad = runner.invoke(
        app, ["eval", "--episodes", "data/episodes.json.gz", "--out", "runs/bad", "--episode-ids", "nope"]
    )
    assert bad.exit_code == 2 and "no episode 'nope'" in bad.output


def test_config_show_prints_the_resolved_tree(tmp_path: Path) -> None:
    from r2f.config import experiment_config, load_config, to_yaml

    runner = CliRunner()
    res = runner.invoke(app, ["config", "show", "--preset", "habitat", "--set", "run.max_steps=300"])
    assert res.exit_code == 0, res.output
    want = experiment_config("habitat", overrides=["run.max_steps=300"])
    assert res.output == to_yaml(want)
    saved = tmp_path / "shown.yaml"
    saved.write_text(res.output)
    assert to_yaml(load_config(saved)) == res.output  # what it prints loads back as --config
    as_json = runner.invoke(app, ["config", "show", "--json"])
    assert as_json.exit_code == 0 and json.loads(as_json.output)["preset"] == "ours"
    bad = runner.invoke(app, ["config", "show", "--set", "run.nope=1"])
    assert bad.exit_code == 2 and "run.nope" in bad.output


def test_eval_reads_a_dataset_content_folder(tmp_path: Path) -> None:
    from r2f.eval.episodes import load_episodes, rebase_scene_ids, save_episodes

    houses = write_houses(tmp_path / "houses.jsonl.gz", [4, 5], n_rooms=3)
    single = tmp_path / "episodes.json.gz"
    make_objectnav_episodes(houses, single, 1, 4)
    eps = load_episodes(single)
    content = tmp_path / "objectnav" / "content"
    for i, e in enumerate(eps):  # Habitat's layout: one file per scene in content/
        save_episodes(rebase_scene_ids([e], single, content / f"s{i}.json.gz"), content / f"s{i}.json.gz")
    out = tmp_path / "out"
    args = ["eval", "--episodes", str(content), "--out", str(out), "--policy", "random", "--max-steps", "5"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    records = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(r["episode_id"] for r in records) == sorted(e.episode_id for e in eps)
    assert all(r["error"] is None for r in records)
