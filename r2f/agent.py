"""Builds an agent (world model + policy + planner) and runs episodes on a simulator."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from r2f.eval.metrics import PAPER_METRICS, EpisodeMetrics, MetricsConfig
from r2f.perception.base import DenseEncoder
from r2f.planning.backends import NavmeshPlanner, OccupancyGridPlanner, PlannerBackend
from r2f.planning.config import ControllerConfig, PlannerConfig
from r2f.planning.grid_planner import GridPlanner
from r2f.policy.base import FrontierNavigationPolicy
from r2f.policy.baselines import NearestFrontierPolicy, RandomFrontierPolicy, ValueMapPolicy
from r2f.policy.config import PolicyConfig
from r2f.policy.r2f_policy import R2FPolicy
from r2f.sim.base import Simulator
from r2f.types import Action, Episode, Observation
from r2f.world import WorldConfig, WorldModel

log = logging.getLogger(__name__)

POLICIES = ("r2f", "r2f-vln", "nearest-frontier", "value-map", "random")
PLANNING_MODES = ("navmesh", "map")


@dataclass
class AgentConfig:
    """Everything that defines an agent; defaults are the paper's."""

    policy: str = "r2f"
    """One of ``POLICIES``."""
    planning: str = "navmesh"
    """``navmesh`` (the simulator's planner, the paper's setting) or ``map`` (own occupancy map)."""
    world: WorldConfig = field(default_factory=WorldConfig)
    policy_config: PolicyConfig = field(default_factory=PolicyConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    seed: int = 0
    """Seed of everything random in the agent (ray subsampling, random baseline)."""
    planning_clearance: float = 0.1
    """``navmesh`` planning keeps this extra clearance (m) beyond the body radius where the scene
    allows: 15 deg turns and 0.25 m steps cannot follow a passage only as wide as the body."""

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ValueError(f"unknown policy {self.policy!r}; choose one of {', '.join(POLICIES)}")
        if self.planning not in PLANNING_MODES:
            raise ValueError(f"unknown planning mode {self.planning!r}; choose navmesh or map")


class Agent:
    """World model + policy + planner for one simulator."""

    def __init__(self, config: AgentConfig, encoder: DenseEncoder, sim: Simulator) -> None:
        self.config = config
        self.encoder = encoder
        self.sim = sim
        policy_cls = _policy_class(config.policy)
        self.world = WorldModel(config.world, encoder, use_value_map=policy_cls.needs_value_map)
        if config.planning == "navmesh":
            self.planner: PlannerBackend = NavmeshPlanner(sim, config.planning_clearance)
        else:
            self.planner = OccupancyGridPlanner(GridPlanner(config.planner), self.world.navigability_grid)
        self._default_policy = self._make_policy(policy_cls)
        self.policy = self._default_policy
        self._r2f_on_instructions: FrontierNavigationPolicy | None = None

    def _make_policy(self, cls: type[FrontierNavigationPolicy]) -> FrontierNavigationPolicy:
        c = self.config
        if cls is RandomFrontierPolicy:
            return RandomFrontierPolicy(self.planner, c.policy_config, c.controller, seed=c.seed)
        if c.policy == "r2f-vln":
            from r2f.policy.vln import R2FVLNPolicy

            return R2FVLNPolicy(self.planner, self.encoder, c.policy_config, c.controller)
        return cls(self.planner, c.policy_config, c.controller)

    def _instruction_policy(self) -> FrontierNavigationPolicy:
        """``r2f`` on a free-form instruction: R2F-VLN's parse without its verification."""
        if self._r2f_on_instructions is None:
            from r2f.policy.vln import R2FVLNPolicy, VLNConfig

            c = self.config
            policy = R2FVLNPolicy(
                self.planner, self.encoder, c.policy_config, c.controller, VLNConfig(verify=False)
            )
            policy.name = "r2f"
            self._r2f_on_instructions = policy
        return self._r2f_on_instructions

    def reset(self, query: str, obs: Observation, instruction: bool = False) -> None:
        """Start an episode (after the simulator's reset): ``query`` is the category or, with
        ``instruction``, a free-form instruction (``r2f`` then parses it for its target phrase)."""
        self.policy = (
            self._instruction_policy()
            if instruction and self.config.policy == "r2f"
            else self._default_policy
        )
        if self.encoder.name == "label":
            # The label perception mode reads semantic ids; their names are per scene.
            scene = getattr(self.sim, "scene", None)
            if scene is None:
                raise ValueError("the label encoder needs a simulator that exposes its scene")
            self.encoder.reset(category_of=scene.category_of)
        self.policy.reset(query)
        self.world.reset(self.policy.target_forms(query), obs)

    def act(self, obs: Observation) -> Action:
        """Update the world model with ``obs`` and return the policy's action."""
        self.world.update(obs)
        if isinstance(self.planner, OccupancyGridPlanner):
            self.planner.refresh()
        t0 = time.perf_counter()
        action = self.policy.act(obs, self.world)
        self.last_policy_s = time.perf_counter() - t0
        return action


def _policy_class(name: str) -> type[FrontierNavigationPolicy]:
    if name == "r2f-vln":
        from r2f.policy.vln import R2FVLNPolicy

        return R2FVLNPolicy
    return {
        "r2f": R2FPolicy,
        "nearest-frontier": NearestFrontierPolicy,
        "value-map": ValueMapPolicy,
        "random": RandomFrontierPolicy,
    }[name]


StepCallback = Callable[[int, Observation, Action, Agent], None]


def run_episode(
    sim: Simulator,
    agent: Agent,
    episode: Episode,
    max_steps: int = 500,
    metrics_config: MetricsConfig = PAPER_METRICS,
    on_step: StepCallback | None = None,
) -> dict[str, Any]:
    """Run one episode to STOP or ``max_steps``; returns a JSON-ready record.

    The record has the metrics of :class:`r2f.eval.metrics.EpisodeMetricsResult`
    plus ``episode_id``, ``scene_id``, ``query``, ``object_category``, the
    median per-phase step times (``step_ms``) and the policy's stop reason.
    """
    t_start = time.perf_counter()
    obs = sim.reset(episode)
    metrics = EpisodeMetrics.for_episode(episode, metrics_config, sim=sim)
    metrics.on_reset(obs.agent_position)  # L* through the simulator, with the metric's own definition
    agent.reset(episode.query, obs, instruction=episode.instruction_text is not None)
    phases: dict[str, list[float]] = {
        k: []
        for k in (
            "encode",
            "integrate",
            "frontiers",
            "ray_frontiers",
            "detect",
            "policy",
            "planning",
            "non_encoder",
            "simulate",
            "total",
        )
    }
    stopped = False
    for step in range(max_steps):
        t0 = time.perf_counter()
        plan_before = agent.planner.elapsed_s
        action = agent.act(obs)
        t1 = time.perf_counter()
        obs = sim.step(action)
        t2 = time.perf_counter()
        metrics.on_step(obs.agent_position, action)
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
    )
    if not math.isfinite(record.get("episode_s") or 0.0):
        record["episode_s"] = None
    return record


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
