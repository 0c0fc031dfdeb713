"""``r2f demo``: one R2F ObjectNav episode in a generated house, with a top-down replay."""

from __future__ import annotations

import dataclasses
import json
import logging
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from r2f.agent import Agent
from r2f.config import ExperimentConfig, experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.generate import make_objectnav_episodes
from r2f.eval.progress import Progress
from r2f.experiment import EpisodeRunnerFactory
from r2f.housegen.house import write_houses
from r2f.sim.builtin import BuiltinSimulator
from r2f.types import Action, Episode, Observation
from r2f.viz.replay import EpisodeRecorder, ReplayConfig, TopdownMap, save_replay

log = logging.getLogger(__name__)


class ReplayHook:
    """Per-step callback that records what a replay shows (cheap except every ``map_every`` steps)."""

    def __init__(self, recorder: EpisodeRecorder, progress: Progress | None = None) -> None:
        self.recorder = recorder
        self.progress = progress

    def __call__(self, step: int, obs: Observation, action: Action, agent: Agent) -> None:
        rec, world, policy = self.recorder, agent.world, agent.policy
        goal = (
            policy.target_point
            if policy.target_point is not None
            else (policy.goal.target if policy.goal is not None else None)
        )
        det = world.detection
        dets = det.estimated_point()[None] if det is not None and det.hit else None
        kwargs: dict[str, Any] = {}
        if rec.wants_map(step):
            classes, origin, res, _ = world.navigability_grid()
            ids = world.region_ids()
            scores = world.region_scores()
            by_id = dict(zip(scores.ids.tolist(), scores.score.tolist(), strict=True))
            selected = -1
            if policy.goal is not None and policy.goal.region_id is not None:
                hits = np.flatnonzero(ids == policy.goal.region_id)
                selected = int(hits[0]) if len(hits) else -1
            kwargs = dict(
                classes=classes,
                origin_xz=origin,
                resolution=res,
                frontier_centroids=world.region_centroids(),
                frontier_scores=np.array([by_id.get(i, np.nan) for i in ids.tolist()]),
                frontier_members=[r.voxels for r in world.regions.regions],
                selected_region=selected,
            )
        rec.record(step, obs.agent_position, obs.agent_yaw, goal=goal, detections=dets, **kwargs)
        if self.progress is not None:
            self.progress.update(1, mode=policy.mode.value, regions=len(world.region_ids()))


def run_demo(
    seed: int = 0,
    n_rooms: int | None = 6,
    config: ExperimentConfig | None = None,
    out_dir: Path | None = Path("out/demo"),
    gif: bool = True,
    progress: bool = True,
    rerun: Path | None = None,
) -> dict[str, Any]:
    """Generate a house (``seed``), sample one ObjectNav episode, run the agent of ``config``
    (default: the ``paper`` preset with agent seed ``seed``); returns the record.

    With ``out_dir`` set, the house, the episode file, ``record.json``, ``replay.png`` and
    (``gif``) ``replay.gif`` are written there.
    """
    cfg = config if config is not None else experiment_config(seed=seed)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        houses = write_houses(folder / "house.jsonl.gz", [seed], n_rooms=n_rooms)
        episodes_file = folder / "episode.json.gz"
        make_objectnav_episodes(houses, episodes_file, 1, seed)
        episode = load_episodes(episodes_file)[0]
        run_cfg = dataclasses.replace(cfg.run, episodes=str(episodes_file), scenes_dir=None)
        factory = EpisodeRunnerFactory(dataclasses.replace(cfg, run=run_cfg))
        return run_with_replay(factory, episode, out_dir, gif=gif, progress=progress, rerun=rerun)


def run_with_replay(
    factory: EpisodeRunnerFactory,
    episode: Episode,
    out_dir: Path | None,
    gif: bool = True,
    progress: bool = True,
    rerun: Path | None = None,
) -> dict[str, Any]:
    """Run one episode with a progress bar; with ``out_dir``, write record.json, replay.png (and .gif);
    with ``rerun``, a Rerun recording of every step there (:mod:`r2f.viz.rerun_log`)."""
    run = factory()
    recorder = EpisodeRecorder(ReplayConfig(), query=episode.query)
    recorder.set_goal_objects(
        np.stack([g.position for g in episode.goals]), [g.object_category for g in episode.goals]
    )
    bar = Progress(
        factory.config.run.max_steps,
        f"{factory.config.agent.policy}: find {episode.query!r}",
        "step",
        enabled=progress,
        leave=False,
    )
    hook: Any = ReplayHook(recorder, bar)
    rerun_logger = None
    if rerun is not None:
        from r2f.viz.rerun_log import RerunHook, RerunLogger

        rerun_logger = RerunLogger(rerun, name=f"{factory.config.agent.policy}-{episode.episode_id}")
        rerun_logger.log_goal_objects(
            np.stack([g.position for g in episode.goals]), [g.object_category for g in episode.goals]
        )
        hook = RerunHook(rerun_logger, then=hook)
    try:
        record = run(episode, on_step=hook)
    finally:
        bar.close()
        if rerun_logger is not None:
            rerun_logger.close()
    if out_dir is not None:
        folder = Path(out_dir)
        folder.mkdir(parents=True, exist_ok=True)
        recorder.finish(
            success=bool(record["success"]),
            spl=float(record["spl"] or 0.0),
            policy=factory.config.agent.policy,
        )
        (folder / "record.json").write_text(json.dumps(record, indent=2, default=str))
        save_replay(
            recorder,
            folder / "replay.png",
            folder / "replay.gif" if gif else None,
            scene_topdown=_ground_truth_topdown(run.sim),
        )
    return record


def _ground_truth_topdown(sim: BuiltinSimulator) -> TopdownMap:
    """The simulator's navigable grid as a reference panel (codes: 1 navigable, 2 not)."""
    g = sim.navgrid
    codes = np.where(g.navigable, 1, 2).astype(np.uint8).T  # (nz, nx) -> (nx, nz)
    return TopdownMap(codes, np.asarray(g.origin, dtype=np.float64), float(g.resolution))
