"""The agent: query understanding, world model, policy and planner for one simulator."""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

from r2f.checks import Checked, ranged
from r2f.language.query import QueryConfig, TargetQuery, understand_query
from r2f.perception.base import DenseEncoder
from r2f.perception.label_noise import LabelNoiseConfig
from r2f.perception.registry import canonical_name
from r2f.planning.backends import OccupancyGridPlanner, PlannerBackend, SimulatorPlanner
from r2f.planning.config import ControllerConfig, PlannerConfig
from r2f.planning.grid_planner import GridPlanner
from r2f.policy.config import PolicyConfig
from r2f.policy.registry import PolicyParts, make_policy, policy_spec
from r2f.policy.vln import VLNConfig
from r2f.sim.base import Simulator
from r2f.types import Action, Observation
from r2f.world import WorldConfig, WorldModel

log = logging.getLogger(__name__)

PLANNING_MODES = ("grid", "map")
"""``grid``: the simulator's shortest paths on its navigable grid (5 cm cells, 8-connected,
Dijkstra; the paper's setting, which it runs on Habitat's navmesh); ``map``: the agent's own
occupancy map."""
PLANNING_ALIASES = {"navmesh": "grid"}
"""Former names of planning modes, still read (configurations saved before the rename)."""
PLANNING_CHOICES = (*PLANNING_MODES, *PLANNING_ALIASES)
"""What ``--planning`` accepts: the modes and their former names."""


@dataclass
class EncoderConfig:
    """Which dense encoder the agent perceives with."""

    name: str = "label"
    """``label`` (ground-truth semantic ids -> text embeddings of the category names; the built-in
    simulator's controlled perception mode), ``naradio`` or ``naclip`` (the paper's encoders)."""
    room_context: bool = False
    """``label`` only: embed structure pixels (floor, ceiling, walls) with their room's type from the
    scene's room annotations ("bathroom floor", "kitchen wall"); objects keep their category text.
    Off (the default) = each id embeds its category name alone: room words did not help with
    MiniLM (benchmarks/RESULTS.md, "Tried and not adopted");
    :attr:`r2f.perception.label.LabelEncoderConfig.room_context`."""
    noise: LabelNoiseConfig = field(default_factory=LabelNoiseConfig)
    """``label`` only: the error model over the ground-truth labels (look-alike confusion, misses,
    hallucinations, edge errors, score spread; :mod:`r2f.perception.label_noise`), e.g.
    ``agent.encoder.noise.level=realistic``. ``clean`` (the default) = none."""


@dataclass
class AgentConfig(Checked):
    """Everything that defines an agent; defaults are the paper's."""

    policy: str = "r2f"
    """A registered policy (:mod:`r2f.policy.registry`)."""
    planning: str = "grid"
    """``grid`` (the simulator's planner on its navigable grid, the paper's setting) or ``map``
    (own occupancy map); see :data:`PLANNING_MODES`. ``navmesh``, the former name, reads as
    ``grid``."""
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    query: QueryConfig = field(default_factory=QueryConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    state_machine: PolicyConfig = field(default_factory=PolicyConfig)
    """The frontier-navigation state machine shared by every policy."""
    vln: VLNConfig = field(default_factory=VLNConfig)
    """R2F-VLN's verification and variants (policy ``r2f-vln`` only)."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    seed: int = ranged(0, ge=0, le=2**32 - 1)
    """Seed of everything random in the agent (ray subsampling, random baseline)."""
    planning_clearance: float = ranged(0.1, ge=0.0, le=5.0)
    """``grid`` planning keeps this extra clearance (m) beyond the body radius where the scene
    allows: 15 deg turns and 0.25 m steps cannot follow a passage only as wide as the body."""

    @property
    def room_prior_in_use(self) -> bool:
        """Whether R2F's room-prior tier runs: enabled, for a policy that uses it (R2F; R2F-VLN
        only with ``vln.room_prior``), and with map planning only when
        ``room_prior.with_map_planning`` (measured to cost SR with the own-map planner)."""
        rp = self.state_machine.room_prior
        planning_ok = self.planning != "map" or rp.with_map_planning
        return rp.enabled and planning_ok and policy_spec(self.policy).uses_room_prior(self.vln)

    def check(self) -> None:
        policy_spec(self.policy)  # a clear error for an unknown name
        self.planning = PLANNING_ALIASES.get(self.planning, self.planning)
        if self.planning not in PLANNING_MODES:
            raise ValueError(f"unknown planning mode {self.planning!r}; choose {' or '.join(PLANNING_MODES)}")
        if self.encoder.room_context and canonical_name(self.encoder.name) != "label":
            # Refused with the configuration, before any worker starts (build_encoder checks again
            # for agents built by hand).
            raise ValueError(
                f"agent.encoder.room_context applies to the 'label' encoder only, not {self.encoder.name!r}"
            )
        if not self.encoder.noise.params().is_identity and canonical_name(self.encoder.name) != "label":
            raise ValueError(
                f"agent.encoder.noise applies to the 'label' encoder only, not {self.encoder.name!r}"
            )


class Agent:
    """World model + policy + planner for one simulator."""

    def __init__(self, config: AgentConfig, encoder: DenseEncoder, sim: Simulator) -> None:
        self.config = config
        self.encoder = encoder
        self.sim = sim
        self.spec = policy_spec(config.policy)
        room_prior = config.state_machine.room_prior
        if room_prior.enabled and not config.room_prior_in_use:
            # One switch for the whole agent: no table, no room channel, no tier.
            if config.planning == "map" and self.spec.uses_room_prior(config.vln):
                log.info("room prior off with map planning (set room_prior.with_map_planning to keep it)")
            config = dataclasses.replace(
                config,
                state_machine=dataclasses.replace(
                    config.state_machine, room_prior=dataclasses.replace(room_prior, enabled=False)
                ),
            )
            self.config = config
        # R2F's room prior reads a room-type channel: the label encoder's own, else zero-shot.
        self.world = WorldModel(
            config.world,
            encoder,
            use_value_map=self.spec.needs_value_map,
            room_channel=config.state_machine.room_prior.enabled,
        )
        if config.planning == "grid":
            self.planner: PlannerBackend = SimulatorPlanner(sim, config.planning_clearance)
        else:
            self.planner = OccupancyGridPlanner(GridPlanner(config.planner), self.world.navigability_grid)
        c = config
        self.policy = make_policy(
            c.policy, PolicyParts(self.planner, encoder, c.state_machine, c.controller, c.vln, c.seed)
        )
        self.last_policy_s = 0.0

    def understand(self, text: str, instruction: bool) -> TargetQuery:
        """The episode's :class:`TargetQuery`: ``text`` is a category or, with ``instruction``, a
        free-form instruction, parsed when the policy reads instructions."""
        return understand_query(
            text, instruction=instruction and self.spec.reads_instructions, config=self.config.query
        )

    def reset(self, query: TargetQuery, obs: Observation, episode_key: int = 0) -> None:
        """Start an episode (after the simulator's reset) searching for ``query``; ``episode_key``
        seeds the label encoder's error model (:func:`r2f.perception.label_noise.episode_noise_key`)."""
        self.encoder.reset(episode_key=episode_key)
        self.policy.reset(query)
        self.world.reset(list(query.forms), obs)

    def act(self, obs: Observation) -> Action:
        """Update the world model with ``obs`` and return the policy's action."""
        self.world.update(obs)
        if isinstance(self.planner, OccupancyGridPlanner):
            self.planner.refresh()
        t0 = time.perf_counter()
        action = self.policy.act(obs, self.world)
        self.last_policy_s = time.perf_counter() - t0
        return action
