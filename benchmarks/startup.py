"""Start-up benchmark: seconds from a fresh ``r2f demo`` process to its first step, by phase.

Each measurement runs in a new Python process (what a user's ``r2f demo`` pays) and
times, in order:

* ``import_s``: importing ``r2f.cli`` and ``r2f.demo`` (typer, numpy, scipy, numba,
  open3d, ...);
* ``house_s``: generating the demo house and its episode (as ``r2f demo --seed S``);
* ``build_s``: the simulator, the label encoder and the agent (the text model's
  weights load here only if the embedding cache misses);
* ``reset_s``: the episode reset: scene set-up, target forms (WordNet), category and
  query embeddings (cached on disk after the first run);
* ``first_step_s``: the first agent step and simulator step (numba kernels load from
  the numba cache, or compile when it is cold);
* ``to_first_step_s``: wall time from launching the process to the end of the first
  step (the sum above plus interpreter start-up), measured by the parent;
* ``cpu_to_first_step_s``: the process's CPU time at the end of the first step (less
  sensitive than wall time to other jobs on a shared machine).

Also reported per run: whether torch was imported and how many text-model forward
passes ran. ``--cold`` first runs once with an empty embedding cache
(``R2F_CACHE_DIR`` pointed at a new folder), then ``--repeat`` warm runs on it.

Run: ``python -m benchmarks.startup [--seed 0] [--repeat 3] [--cold] [--json]`` (or
``r2f bench startup``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.output import write_result

_MARK = "R2F_STARTUP_RESULT "


class _FirstStepDone(Exception):
    """Raised by the step callback to end the episode after its first step."""


def _child(seed: int, rooms: int) -> None:
    """Body of the measured process: time each phase up to the first step, print one JSON line."""
    t0 = time.perf_counter()
    for module in ("r2f.cli", "r2f.demo"):  # what ``r2f demo`` imports before it runs
        importlib.import_module(module)
    from r2f.config import experiment_config
    from r2f.eval.episodes import load_episodes
    from r2f.eval.generate import make_objectnav_episodes
    from r2f.experiment import EpisodeRunnerFactory
    from r2f.housegen.house import write_houses

    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        houses = write_houses(folder / "house.jsonl.gz", [seed], n_rooms=rooms)
        make_objectnav_episodes(houses, folder / "episode.json.gz", 1, seed)
        episode = load_episodes(folder / "episode.json.gz")[0]
        t2 = time.perf_counter()
        run = EpisodeRunnerFactory(experiment_config(episodes=folder / "episode.json.gz", seed=seed))()
        t3 = time.perf_counter()
        marks: list[float] = []
        real_reset = run.agent.reset

        def timed_reset(*args: Any, **kwargs: Any) -> None:
            real_reset(*args, **kwargs)
            marks.append(time.perf_counter())

        run.agent.reset = timed_reset  # type: ignore[method-assign]

        cpu_at_first_step = 0.0

        def first_step(step: int, *_: Any) -> None:
            nonlocal cpu_at_first_step
            marks.append(time.perf_counter())
            cpu_at_first_step = time.process_time()
            raise _FirstStepDone

        try:
            run(episode, on_step=first_step)
        except _FirstStepDone:
            pass
    text_model = getattr(run.agent.encoder, "text_model", None)
    out = {
        "import_s": t1 - t0,
        "house_s": t2 - t1,
        "build_s": t3 - t2,
        "reset_s": marks[0] - t3,
        "first_step_s": marks[1] - marks[0],
        "cpu_to_first_step_s": cpu_at_first_step,
        "torch_imported": "torch" in sys.modules,
        "text_model_calls": getattr(text_model, "model_calls", None),
    }
    sys.stdout.write(_MARK + json.dumps(out) + "\n")
    sys.stdout.flush()


def measure_once(seed: int = 0, rooms: int = 6, env: dict[str, str] | None = None) -> dict[str, Any]:
    """One fresh process: its phases (s) and the parent-measured launch-to-first-step time."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.startup", "--child", "--seed", str(seed), "--rooms", str(rooms)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=str(Path(__file__).resolve().parents[1]),
        env={**os.environ, **(env or {})},
    )
    assert proc.stdout is not None
    result: dict[str, Any] | None = None
    for line in proc.stdout:
        if line.startswith(_MARK):
            result = json.loads(line[len(_MARK) :])
            result["to_first_step_s"] = time.perf_counter() - t0
    _, err = proc.communicate()
    if proc.returncode != 0 or result is None:
        raise RuntimeError(f"start-up child failed (exit {proc.returncode}): {err[-2000:]}")
    return result


def run_startup_benchmark(
    seed: int = 0, rooms: int = 6, repeat: int = 3, cold: bool = False, as_json: bool = False
) -> dict[str, Any]:
    """Median phases over ``repeat`` warm runs (and one cold-embedding-cache run with ``cold``)."""
    if repeat < 1:
        raise ValueError("repeat must be >= 1")
    env: dict[str, str] = {}
    res: dict[str, Any] = {"seed": seed, "rooms": rooms, "load_avg_1min": round(os.getloadavg()[0], 2)}
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["R2F_CACHE_DIR"] = cache
            res["cold"] = {k: _round(v) for k, v in measure_once(seed, rooms, env).items()}
        runs = [measure_once(seed, rooms, env) for _ in range(repeat)]
    keys = ["import_s", "house_s", "build_s", "reset_s", "first_step_s"]
    keys += ["to_first_step_s", "cpu_to_first_step_s"]
    res.update({k: round(float(np.median([r[k] for r in runs])), 3) for k in keys})
    res["torch_imported"] = any(r["torch_imported"] for r in runs)
    res["text_model_calls"] = max(r["text_model_calls"] or 0 for r in runs)
    res["repeat"] = repeat
    write_result(res, as_json, width=18)
    return res


def _round(v: Any) -> Any:
    return round(v, 3) if isinstance(v, float) else v


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rooms", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cold", action="store_true", help="first a run on an empty embedding cache")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        _child(a.seed, a.rooms)
        return
    run_startup_benchmark(a.seed, a.rooms, a.repeat, a.cold, a.json)


if __name__ == "__main__":
    main()
