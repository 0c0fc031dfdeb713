"""Refactors keep behaviour: episode records equal the stored golden records.

``tests/data/golden_records.json`` holds, for a few short episodes in two generated houses
(ObjectNav: r2f on both planners, nearest-frontier, value-map; VLN: r2f-vln and r2f; each of the
presets ``paper``, ``authors_code`` and ``habitat`` with r2f and r2f-vln beside the default
``ours``), the steps, path length, success, SPL and stop reason, and this test reproduces them
with today's code. The child process also counts how often the state machine's less travelled
branches ran (:func:`instrumented`): the approach's step caps and R2F-VLN's verification rules
must each be exercised by at least one golden episode, so that a refactor of them is guarded
too. A deliberate behaviour change regenerates the records (``python -m
tests.test_identical_records --write``) in its own commit, with the measurement that justifies
it.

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
from collections import Counter
from pathlib import Path
from typing import Any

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
    ("objnav", "r2f", "navmesh", "ours"),
    ("objnav", "r2f", "map", "ours"),
    ("objnav", "nearest-frontier", "navmesh", "ours"),
    ("objnav", "value-map", "navmesh", "ours"),
    ("vln", "r2f-vln", "navmesh", "ours"),
    ("vln", "r2f", "navmesh", "ours"),
    *(
        (task, policy, "navmesh", preset)
        for preset in ("paper", "authors_code", "habitat")
        for task, policy in (("objnav", "r2f"), ("vln", "r2f-vln"))
    ),
)
"""(task, policy, planning, preset) of every golden run."""
SHORT_CAP = "agent.state_machine.max_approach_steps=8"
"""An override for one more run (r2f, ObjectNav, ``ours``; records keyed ``cap8:``): the default cap
of 60 approach steps is not reached in episodes this short, this one is."""
EXERCISED = (
    "approach cap counted from the first measurement",
    "approach cap less the path gained",
    "approach cap reached",
    "landmark verification",
    "landmark look-around",
    "instance approached on the map's support",
)
"""Branches that at least one golden episode must run (counted by :func:`instrumented`)."""


PRESET_EPISODES = {"objnav": 2, "vln": 1}
"""Episodes each preset other than ``ours`` runs (the first of each file)."""


def make_episode_files(folder: Path) -> dict[str, Path]:
    """The golden episodes: two 4-room generated houses, 2 ObjectNav + 1 VLN episode each."""
    houses = write_houses(folder / "houses.jsonl.gz", [11, 12], n_rooms=4)
    files = {"objnav": folder / "objnav.json.gz", "vln": folder / "vln.json.gz"}
    make_objectnav_episodes(houses, files["objnav"], 2, 5)
    make_vln_episodes(houses, files["vln"], 1, 5)
    return files


def record_key(task: str, policy: str, planning: str, preset: str, episode_id: str) -> str:
    """``task/policy/planning/episode``, prefixed ``preset:`` for presets other than ``ours``."""
    key = f"{task}/{policy}/{planning}/{episode_id}"
    return key if preset == "ours" else f"{preset}:{key}"


def instrumented() -> Counter[str]:
    """Wrap the approach's step cap and R2F-VLN's verification so that every call counts the
    branches of :data:`EXERCISED` it takes; the counts (this process only)."""
    from r2f.policy.approach import Approach
    from r2f.policy.landmark_check import LandmarkCheck

    seen: Counter[str] = Counter()
    steps_spent, finish = Approach.steps_spent, LandmarkCheck._finish_verification
    approach_supported = LandmarkCheck.approach_supported_instance

    def counted_steps_spent(self: Approach) -> int | float:
        spent = steps_spent(self)
        seen["approach cap counted from the first measurement"] += self.cap_from > 0
        seen["approach cap less the path gained"] += spent < self.steps - self.cap_from
        seen["approach cap reached"] += spent > self.m.config.max_approach_steps
        return spent

    def counted_finish(self: LandmarkCheck, *args: Any) -> Any:
        spots, decided = len(self.support.look_around_spots), len(self.verifications)
        action = finish(self, *args)
        seen["landmark verification"] += 1
        seen["landmark look-around"] += len(self.support.look_around_spots) > spots
        new = self.verifications[decided:]
        seen["weak landmark support set aside"] += any("tentative" in r.reason for r in new)
        return action

    def counted_approach_supported(self: LandmarkCheck) -> bool:
        started = approach_supported(self)
        seen["instance approached on the map's support"] += started
        return started

    Approach.steps_spent = counted_steps_spent  # type: ignore[method-assign]
    LandmarkCheck._finish_verification = counted_finish  # type: ignore[method-assign]
    LandmarkCheck.approach_supported_instance = counted_approach_supported  # type: ignore[method-assign]
    return seen


def run_records(files: dict[str, Path]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    runs = [(*run, ()) for run in RUNS] + [("objnav", "r2f", "navmesh", "ours", (SHORT_CAP,))]
    for task, policy, planning, preset, extra in runs:
        cfg = experiment_config(
            preset,
            overrides=["sim.render.width=320", "sim.render.height=240", *extra],
            episodes=files[task],
            policy=policy,
            planning=planning,
            max_steps=150,
            seed=0,
        )
        run = EpisodeRunnerFactory(cfg)()
        episodes = load_episodes(files[task])
        if preset != "ours":
            episodes = episodes[: PRESET_EPISODES[task]]  # each preset on the first few: short
        for ep in episodes:
            record = run(ep)
            key = record_key(task, policy, planning, preset, ep.episode_id)
            out[f"cap8:{key}" if extra else key] = {k: record[k] for k in FIELDS}
    return out


def run_pinned(folder: Path) -> tuple[dict[str, dict], dict[str, int]]:
    """:func:`run_records` in a child process under :data:`PINNED_ENV`, with its own embedding
    cache in ``folder``; the records and the branch counts of :func:`instrumented`."""
    out = folder / "records.json"
    env = {**os.environ, **PINNED_ENV, "R2F_CACHE_DIR": str(folder / "cache")}
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    subprocess.run(
        [sys.executable, "-m", "tests.test_identical_records", "--records", str(out), str(folder)],
        env=env, cwd=root, check=True,
    )  # fmt: skip
    got = json.loads(out.read_text())
    return dict(got["records"]), dict(got["exercised"])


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
    got, exercised = run_pinned(tmp_path)
    assert sorted(got) == sorted(golden)
    for key, want in golden.items():
        seen_elsewhere = other_machines.get(key, [])
        assert any(same_record(got[key], w) for w in [want, *seen_elsewhere]), (key, got[key], want)
    assert not [name for name in EXERCISED if exercised.get(name, 0) == 0], exercised


if __name__ == "__main__" and "--records" in sys.argv:  # the child of run_pinned
    target, work = Path(sys.argv[-2]), Path(sys.argv[-1])
    counts = instrumented()
    records = run_records(make_episode_files(work))
    target.write_text(json.dumps({"records": records, "exercised": counts}, indent=1, sort_keys=True))
elif __name__ == "__main__" and "--write" in sys.argv:  # regenerate after a deliberate change
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        records, exercised = run_pinned(Path(tmp))
        GOLDEN.write_text(json.dumps(records, indent=1, sort_keys=True))
    print(f"branches run: {exercised}")
    print(f"wrote {GOLDEN}")
