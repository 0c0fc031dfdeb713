"""Refactors keep behaviour: episode records equal the stored golden records.

``tests/data/golden_records.json`` holds, for a few short episodes in two generated houses
(ObjectNav: r2f on both planners, nearest-frontier, value-map; VLN: r2f-vln and r2f), the
steps, path length, success, SPL and stop reason. They were produced at commit 7090d95,
before the configuration/world-model refactor, and this test reproduces them with today's
code. A deliberate behaviour change regenerates them (``python -m tests.test_identical_records
--write``) in its own commit, with the measurement that justifies it.

The records are computed in a child process with the numerical libraries pinned to one code path
(:data:`PINNED_ENV`) and a fresh text-embedding cache: numpy, OpenBLAS, MKL and oneDNN pick
their kernels by CPU, and on the same commit an AMD EPYC (AVX2) and the earlier CI machines gave
different value-map episodes (97 vs 93 steps): a tie between frontier values broken by last-bit
rounding. Pinned, every x86-64 machine with AVX2 takes the same kernels.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.generate import make_objectnav_episodes, make_vln_episodes
from r2f.experiment import EpisodeRunnerFactory
from r2f.housegen.house import write_houses

GOLDEN = Path(__file__).parent / "data" / "golden_records.json"
OTHER_MACHINES = Path(__file__).parent / "data" / "golden_records_other_machines.json"
"""Records that the same code gave on other machines (each with where and when it was seen): a
record equal to one of them also passes. Kept to the one known case; a refactor that changes any
other record, or this one to a third value, still fails."""
PINNED_ENV = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy: AVX2 (X86_V3) kernels
    "OPENBLAS_CORETYPE": "Haswell",
    "MKL_CBWR": "AVX2",
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
"""Environment of the child process that computes the records: the same kernels on any x86-64
CPU with AVX2 (variables a library does not know are ignored by it)."""
FIELDS = ("steps", "path_length", "success", "spl", "stop_reason")
RUNS = (
    ("objnav", "r2f", "navmesh"),
    ("objnav", "r2f", "map"),
    ("objnav", "nearest-frontier", "navmesh"),
    ("objnav", "value-map", "navmesh"),
    ("vln", "r2f-vln", "navmesh"),
    ("vln", "r2f", "navmesh"),
)


def make_episode_files(folder: Path) -> dict[str, Path]:
    """The golden episodes: two 4-room generated houses, 2 ObjectNav + 1 VLN episode each."""
    houses = write_houses(folder / "houses.jsonl.gz", [11, 12], n_rooms=4)
    files = {"objnav": folder / "objnav.json.gz", "vln": folder / "vln.json.gz"}
    make_objectnav_episodes(houses, files["objnav"], 2, 5)
    make_vln_episodes(houses, files["vln"], 1, 5)
    return files


def run_records(files: dict[str, Path]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for task, policy, planning in RUNS:
        cfg = experiment_config(
            overrides=["sim.render.width=320", "sim.render.height=240"],
            episodes=files[task],
            policy=policy,
            planning=planning,
            max_steps=150,
            seed=0,
        )
        run = EpisodeRunnerFactory(cfg)()
        for ep in load_episodes(files[task]):
            record = run(ep)
            out[f"{task}/{policy}/{planning}/{ep.episode_id}"] = {k: record[k] for k in FIELDS}
    return out


def run_pinned(folder: Path) -> dict[str, dict]:
    """:func:`run_records` in a child process under :data:`PINNED_ENV`, with its own embedding
    cache in ``folder``."""
    out = folder / "records.json"
    env = {**os.environ, **PINNED_ENV, "R2F_CACHE_DIR": str(folder / "cache")}
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    subprocess.run(
        [sys.executable, "-m", "tests.test_identical_records", "--records", str(out), str(folder)],
        env=env, cwd=root, check=True,
    )  # fmt: skip
    return dict(json.loads(out.read_text()))


def same_record(have: dict, want: dict) -> bool:
    """Equal steps, success and stop reason; path length and SPL to 1e-9."""
    return (
        (have["steps"], have["success"], have["stop_reason"])
        == (want["steps"], want["success"], want["stop_reason"])
        and math.isclose(have["path_length"], want["path_length"], abs_tol=1e-9)
        and math.isclose(have["spl"] or 0.0, want["spl"] or 0.0, abs_tol=1e-9)
    )


@pytest.mark.slow
def test_records_equal_the_golden_records(tmp_path: Path) -> None:
    golden = json.loads(GOLDEN.read_text())
    other_machines = json.loads(OTHER_MACHINES.read_text())["records"]
    got = run_pinned(tmp_path)
    assert sorted(got) == sorted(golden)
    for key, want in golden.items():
        seen_elsewhere = other_machines.get(key, [])
        assert any(same_record(got[key], w) for w in [want, *seen_elsewhere]), (key, got[key], want)


if __name__ == "__main__" and "--records" in sys.argv:  # the child of run_pinned
    target, work = Path(sys.argv[-2]), Path(sys.argv[-1])
    target.write_text(json.dumps(run_records(make_episode_files(work)), indent=1, sort_keys=True))
elif __name__ == "__main__" and "--write" in sys.argv:  # regenerate after a deliberate change
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        GOLDEN.write_text(json.dumps(run_pinned(Path(tmp)), indent=1, sort_keys=True))
    print(f"wrote {GOLDEN}")
