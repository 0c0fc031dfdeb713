"""The composition root: builds the simulator, encoder and agent of an experiment and runs episodes.

Everything is built from one resolved :class:`r2f.config.ExperimentConfig`.
:class:`EpisodeRunnerFactory` is picklable: with ``--workers N`` each worker process builds
its own simulator, encoder and agent once (:meth:`EpisodeRunnerFactory.__call__`), then runs
episodes through :func:`run_episode`, the one episode loop.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from r2f.agent import Agent
from r2f.config import ExperimentConfig
from r2f.eval.episodes import resolve_scene_ref
from r2f.eval.metrics import EpisodeMetrics, MetricsConfig, phase_steps
from r2f.eval.outcomes import (
    GoalVisibility,
    classify_outcome,
    goal_semantic_ids,
    recent_travel,
    stop_target,
)
from r2f.eval.report import STEP_PHASES, STEP_TOTALS
from r2f.eval.validation import PlausibilityConfig, check_episode_geodesic, load_plausible_scene
from r2f.perception.base import DenseEncoder
from r2f.perception.label_noise import episode_noise_key
from r2f.perception.registry import ENCODER_NAMES, canonical_name, check_encoder_ready, make_encoder
from r2f.policy.registry import policy_spec
from r2f.scene.model import Scene
from r2f.sim.base import Simulator
from r2f.sim.builtin import BuiltinSimulator
from r2f.types import Action, Episode, Observation

log = logging.getLogger(__name__)

__all__ = ["EpisodeRunner", "EpisodeRunnerFactory", "StepCallback", "build_encoder", "run_episode"]


def build_encoder(config: ExperimentConfig, sim: BuiltinSimulator) -> DenseEncoder:
    """The agent's dense encoder. The ``label`` perception mode reads the simulator's ground-truth
    category of each semantic id (``sim.category_of``) and, with ``agent.encoder.room_context`` or
    R2F's room prior (``agent.state_machine.room_prior``, which reads the encoder's room-type
    channel), the room type of each structure id (``sim.room_type_of``), and for its error model
    (``agent.encoder.noise``) each object's centre, wired here and nowhere else."""
    enc = config.agent.encoder
    name = enc.name
    kwargs: dict[str, Any] = {}
    if canonical_name(name) == "label":
        from r2f.perception.label import LabelEncoderConfig  # numba loads with the label mode only

        # Room context: structure ids also read the simulator's room annotations.
        kwargs = {
            "category_of": sim.category_of,
            "room_of": sim.room_type_of,
            "centre_of": lambda inst: _object_centre(sim, inst),
            "config": LabelEncoderConfig(
                room_context=enc.room_context,
                room_channel=config.agent.room_prior_in_use,
                noise=enc.noise,
            ),
        }
    elif enc.room_context:
        raise ValueError(f"agent.encoder.room_context applies to the 'label' encoder only, not {name!r}")
    elif canonical_name(name) == "naradio":
        from r2f.perception.naradio import NARadioConfig  # torch loads with the ViT encoders only

        # The experiment preset picks the input handling (authors_code: the authors' 336x336 squash).
        kwargs = {"config": NARadioConfig.preset(config.preset)}
    return make_encoder(name, **kwargs)


def _object_centre(sim: BuiltinSimulator, inst: int) -> np.ndarray | None:
    """World centre of scene object ``inst`` (None: structure or unknown): the error model's
    distances."""
    obj = sim.scene.object_by_semantic_id(inst)
    return None if obj is None else obj.center


@dataclass
class EpisodeRunnerFactory:
    """Builds (lazily, once per process) a simulator + encoder + agent and runs episodes."""

    config: ExperimentConfig
    """The resolved experiment configuration (:func:`r2f.config.compose`)."""

    def check(self) -> None:
        """Validate names before any work starts (clear errors instead of crashed workers)."""
        agent = self.config.agent
        policy_spec(agent.policy)
        if agent.encoder.name not in ENCODER_NAMES:
            raise ValueError(
                f"unknown encoder {agent.encoder.name!r}; choose one of {', '.join(ENCODER_NAMES)}"
            )
        check_encoder_ready(agent.encoder.name)  # missing weights fail here, naming the fix
        if self.config.run.max_steps < 1:
            raise ValueError("max_steps must be >= 1")

    def __call__(self) -> EpisodeRunner:
        """Build the per-process episode runner (called once in each worker)."""
        self.check()
        cfg = self.config
        episodes_file, scenes_dir = cfg.run.episodes, cfg.run.scenes_dir

        def load(ref: str) -> Scene:
            # Scene ids resolve as the episode file format says: against scenes_dir, else the file's folder.
            # A house beyond the plausibility bounds is refused before any grid is built.
            ref = resolve_scene_ref(ref, episodes_file, scenes_dir)
            return load_plausible_scene(ref, cfg.sim.scene, cfg.run.plausibility)

        sim = BuiltinSimulator(cfg.sim, scene_loader=load)
        agent = Agent(cfg.agent, build_encoder(cfg, sim), sim)
        return EpisodeRunner(sim, agent, cfg.metrics, cfg.run.plausibility)


@dataclass
class EpisodeRunner:
    """``Episode -> record`` on one simulator and agent (built by :class:`EpisodeRunnerFactory`)."""

    sim: BuiltinSimulator
    agent: Agent
    metrics: MetricsConfig
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)

    def warm_up(self, episode: Episode) -> float:
        """Load what the first episode would otherwise load on its clock (the instruction parser,
        the text model, the image encoder's first frame) by understanding ``episode``'s query and
        encoding its start frame; returns the seconds it took. The results are those the episode
        computes again (texts are embedded as the world model embeds them, and cached), so
        records do not change."""
        t0 = time.perf_counter()
        agent = self.agent
        query = agent.understand(episode.query, instruction=episode.instruction_text is not None)
        agent.encoder.encode_text(list(query.forms))
        agent.encoder.encode_image(self.sim.reset(episode))
        return time.perf_counter() - t0

    def __call__(self, episode: Episode, on_step: StepCallback | None = None) -> dict[str, Any]:
        def check(ep: Episode, optimal_path_length: float) -> None:
            # A stale or foreign episode (stored L* far from the simulator's) would otherwise run
            # as an ordinary failure.
            check_episode_geodesic(ep, optimal_path_length, self.plausibility, self.metrics.success_mode)

        return run_episode(self.sim, self.agent, episode, self.metrics, on_step=on_step, check_start=check)


StepCallback = Callable[[int, Observation, Action, Agent], None]


def run_episode(
    sim: Simulator,
    agent: Agent,
    episode: Episode,
    metrics_config: MetricsConfig,
    on_step: StepCallback | None = None,
    check_start: Callable[[Episode, float], None] | None = None,
) -> dict[str, Any]:
    """Run one episode to STOP or the step budget ``metrics_config.max_steps``; returns a
    JSON-ready record. This is the only episode loop.

    The record has the metrics of :class:`r2f.eval.metrics.EpisodeMetricsResult`
    plus ``episode_id``, ``scene_id``, ``query``, ``object_category``, the
    median per-phase step times (``step_ms``), the policy's stop reason, and the evaluation-only
    fields of the outcome (:mod:`r2f.eval.outcomes`): ``first_goal_seen_step`` and ``goal_seen``
    (from the ground-truth semantic image, which the agent never reads), ``recent_travel_m`` and
    ``outcome`` with ``stop_target`` and ``stop_target_category`` (what the policy stopped for,
    :func:`r2f.eval.outcomes.stop_target`); from the policy's trace the phase step counts, the
    goal counts, ``goal_switches`` and ``stall_recoveries``.
    """
    t_start = time.perf_counter()
    obs = sim.reset(episode)
    outcome_cfg = metrics_config.outcomes
    visibility = GoalVisibility(goal_semantic_ids(sim, episode), outcome_cfg)
    visibility.observe(obs, 0)
    metrics = EpisodeMetrics.for_episode(episode, metrics_config, sim=sim)
    metrics.on_reset(obs.agent_position)  # L* through the simulator, with the metric's own definition
    if check_start is not None:
        check_start(episode, metrics.optimal_path_length)  # raises before the agent moves
    query = agent.understand(episode.query, instruction=episode.instruction_text is not None)
    agent.reset(query, obs, episode_key=episode_noise_key(episode.scene_id, episode.episode_id))
    phases: dict[str, list[float]] = {k: [] for k in (*STEP_PHASES, *STEP_TOTALS)}
    stopped = False
    for step in range(metrics_config.max_steps):
        t0 = time.perf_counter()
        plan_before = agent.planner.elapsed_s
        action = agent.act(obs)
        t1 = time.perf_counter()
        obs = sim.step(action)
        t2 = time.perf_counter()
        metrics.on_step(obs.agent_position, action)
        visibility.observe(obs, step + 1)
        w = agent.world.timings
        planning = agent.planner.elapsed_s - plan_before
        for k, v in (
            ("encode", w.encode),
            ("integrate", w.integrate),
            ("frontiers", w.frontiers),
            ("ray_frontiers", w.ray_frontiers),
            ("detect", w.detect),
            ("policy", agent.last_policy_s - planning),
            ("planning", planning),
            ("non_encoder", w.integrate + w.ray_frontiers + w.detect + agent.last_policy_s),
            ("simulate", t2 - t1),
            ("total", t2 - t0),
        ):
            phases[k].append(v)
        if on_step is not None:
            on_step(step, obs, action, agent)
        if action is Action.STOP:
            stopped = True
            break
    result = metrics.finalize(stopped)
    record = result.to_dict()
    record.update(
        episode_id=episode.episode_id,
        scene_id=episode.scene_id,
        query=episode.query,
        object_category=episode.object_category,
        policy=agent.config.policy,
        encoder=agent.encoder.name,
        stop_reason=agent.policy.trace.stop_reason or ("step budget" if not stopped else ""),
        step_ms=_step_ms(phases),
        wall_s=time.perf_counter() - t_start,
        first_goal_seen_step=visibility.first_seen_step,
        goal_seen=visibility.seen,
        recent_travel_m=recent_travel(metrics.positions, outcome_cfg.stuck_window),
    )
    trace = agent.policy.trace
    record.update(phase_steps(getattr(trace, "modes", ())))  # a scripted policy may keep none
    goals = getattr(trace, "goals", ())
    record.update(
        goals=len(goals),
        semantic_goals=sum(1 for g in goals if g.reason == "semantic"),
        room_prior_goals=sum(1 for g in goals if g.reason == "room-prior"),
        goal_switches=getattr(trace, "goal_switches", 0),
        stall_recoveries=getattr(trace, "stall_recoveries", 0),
    )
    kind, category = stop_target(_scene_objects(sim), episode, _stop_point(agent) if stopped else None,
                                 outcome_cfg.stop_match_m)  # fmt: skip
    record.update(stop_target=kind, stop_target_category=category)
    record["outcome"] = classify_outcome(record, metrics_config.success_radius, outcome_cfg)
    if not math.isfinite(record.get("episode_s") or 0.0):
        record["episode_s"] = None
    return record


def _stop_point(agent: Agent) -> Any:
    """The policy's approach target (3,) when it issued STOP, or None."""
    point = getattr(agent.policy, "target_point", None)
    return point if point is not None else getattr(agent.policy.trace, "target_point", None)


def _scene_objects(sim: Simulator) -> Any:
    """The loaded scene's objects (ground truth for the outcome only), or None."""
    try:
        return getattr(getattr(sim, "scene", None), "objects", None)
    except RuntimeError:  # no scene loaded
        return None


def _step_ms(phases: dict[str, list[float]]) -> dict[str, float]:
    """Median ms per step of each phase; frontier extraction (every N_map steps) amortised as a mean.

    ``non_encoder`` is the median of the per-step sum integrate + ray frontiers + detect + policy +
    planning, plus the amortised frontier time.
    """
    out = {k: 1000.0 * float(np.median(v)) if v else 0.0 for k, v in phases.items()}
    frontiers = 1000.0 * float(np.mean(phases["frontiers"])) if phases["frontiers"] else 0.0
    out["frontiers"] = frontiers
    out["non_encoder"] += frontiers
    return out
