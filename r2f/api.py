"""The Python API: configure, build a runner (simulator + agent), run an episode or an
evaluation, read its results. ``import r2f`` exposes these names (:mod:`r2f`).

The command line is a thin layer over the same calls: ``r2f eval`` is :func:`evaluate`.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from r2f.config import ExperimentConfig, experiment_config, save_config, to_yaml
from r2f.eval.episodes import load_episodes, select_episodes
from r2f.eval.lock import RunLock
from r2f.experiment import EpisodeRunner, EpisodeRunnerFactory
from r2f.types import Episode

log = logging.getLogger(__name__)

__all__ = ["Results", "configure", "evaluate", "load_episodes", "make_runner", "read_results", "run_episode"]


def configure(
    preset: str | None = None,
    config_file: str | os.PathLike[str] | None = None,
    overrides: Sequence[str] = (),
    **options: Any,
) -> ExperimentConfig:
    """The resolved experiment configuration: a preset (``ours``, ``paper``, ``authors_code``,
    ``habitat``), a YAML file, the short options as keywords (``policy``, ``encoder``,
    ``planning``, ``seed``, ``max_steps``, ``episodes``, ``scenes_dir``, ``limit``,
    ``episode_ids``), then ``"key.path=value"`` overrides; what ``r2f config show`` prints.

    Raises:
        r2f.config.ConfigError: naming an unknown preset, key or a wrong value.
    """
    return experiment_config(preset, None if config_file is None else str(config_file), overrides, **options)


def make_runner(config: ExperimentConfig) -> EpisodeRunner:
    """The simulator and agent of ``config``, as ``runner(episode) -> record`` (built once;
    ``runner.agent`` is the agent, ``runner.sim`` the simulator)."""
    factory = EpisodeRunnerFactory(config)
    factory.check()
    return factory()


def run_episode(runner: EpisodeRunner, episode: Episode) -> dict[str, Any]:
    """One episode to STOP or the step budget: its record (the fields of ``episodes.jsonl``)."""
    return runner(episode)


@dataclass
class Results:
    """An evaluation folder's results.

    Attributes:
        summary: ``summary.json`` (success rate, SPL, per category, outcomes, ...).
        records: ``episodes.jsonl``, one dict per episode.
        config: the run's resolved configuration (``config.yaml``), when the folder has one.
    """

    summary: dict[str, Any]
    records: list[dict[str, Any]]
    config: ExperimentConfig | None


def read_results(folder: str | os.PathLike[str]) -> Results:
    """The summary, records and configuration of an evaluation folder.

    Raises:
        FileNotFoundError: when the folder holds no ``summary.json``.
    """
    from r2f.config import load_config
    from r2f.eval.runner import read_records

    d = Path(folder)
    summary_file = d / "summary.json"
    if not summary_file.is_file():
        raise FileNotFoundError(f"{d} holds no summary.json: not an evaluation folder")
    config_file = d / "config.yaml"
    return Results(
        summary=json.loads(summary_file.read_text()),
        records=[dict(r) for r in read_records(d / "episodes.jsonl", repair=False)],
        config=load_config(config_file) if config_file.is_file() else None,
    )


def evaluate(
    config: ExperimentConfig,
    out: str | os.PathLike[str],
    *,
    task: str | None = None,
    workers: int = 1,
    retry_errors: bool = False,
    backend: str = "local",
    ray_address: str | None = None,
    record: int = 0,
    rerun: str | os.PathLike[str] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Evaluate ``config`` on its episodes (``run.episodes``, selected by ``run.episode_ids`` and
    ``run.limit``) into ``out`` (``episodes.jsonl``, ``summary.json``, ``config.yaml``); resumes
    the same run. Returns the summary. ``record``: Rerun recordings of the first N episodes (in
    ``rerun``, default ``out/rerun``).

    Raises:
        ValueError: bad input (no or malformed episode file, unknown ids, a task other than the
            file's, goals without the view points the metric needs, an implausible house or
            episode, a refused resume).
        r2f.eval.runner.EvaluationInterrupted: stopped by a signal (the records so far are kept).
    """
    from r2f.eval.identity import run_identity
    from r2f.eval.runner import PerProcess, run_evaluation
    from r2f.eval.validation import UsageError, check_episodes_preflight, check_input_file, check_view_points

    if config.run.episodes is None:
        raise UsageError("no episode file: give --episodes FILE (or run.episodes in --config)")
    episodes_file = Path(config.run.episodes)
    if not episodes_file.is_dir():  # a folder is a dataset's content/: every episode file in it
        check_input_file(episodes_file, "run.episodes", (".json.gz", ".json"))
    all_eps = load_episodes(episodes_file)
    if not all_eps:
        raise UsageError(f"{episodes_file} holds no episodes")
    try:
        eps = select_episodes(all_eps, config.run.episode_ids, config.run.limit)
    except ValueError as e:
        raise UsageError(f"{episodes_file}: {e}") from None
    if not eps:
        raise UsageError(f"{episodes_file}: run.episode_ids selects no episode")
    file_task = "vln" if any(e.instruction_text for e in eps) else "objectnav"
    if task is not None and task != file_task:
        raise UsageError(f"--task {task} but {episodes_file} holds {file_task} episodes")
    check_view_points(eps, config.metrics.success_mode, episodes_file)
    factory = EpisodeRunnerFactory(config)
    factory.check()
    check_episodes_preflight(eps, str(episodes_file), config.run.scenes_dir, config.run.plausibility)
    runner: Any = factory
    folder = Path(out)
    if record > 0:
        from r2f.eval.runner import EPISODES_FILE, read_records, record_key
        from r2f.viz.rerun_log import RecordingRunnerFactory

        # The first N episodes this call runs: a resumed run records what it has still to do.
        recorded = read_records(folder / EPISODES_FILE, repair=False)
        done = {record_key(r["scene_id"], r["episode_id"]) for r in recorded}
        todo = [e for e in eps if record_key(e.scene_id, e.episode_id) not in done]
        keys = [(e.scene_id, e.episode_id) for e in todo[:record]]
        runner = RecordingRunnerFactory(factory, keys, Path(rerun) if rerun is not None else folder / "rerun")
    folder.mkdir(parents=True, exist_ok=True)
    with RunLock(folder):  # before config.yaml is written: two runs on one new folder cannot race
        saved = folder / "config.yaml"
        resumed_differently = saved.exists() and saved.read_text() != to_yaml(config)
        if not saved.exists():  # a resumed run keeps its file; a different one is refused below
            save_config(config, saved)
        elif resumed_differently:
            log.info("%s differs from this run's configuration; the resume check decides", saved)
        summary = run_evaluation(
            eps,
            PerProcess(runner),
            folder,
            workers=workers,
            task=file_task,
            policy=config.agent.policy,
            encoder=config.agent.encoder.name,
            progress=progress,
            run_info=run_identity(config, episodes_file, all_eps),
            retry_errors=retry_errors,
            backend=backend,
            ray_address=ray_address,
            locked=True,
        )
        if resumed_differently:  # the resume was accepted: only the selection of episodes differed
            save_config(config, saved)
    return summary
