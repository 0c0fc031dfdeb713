"""The policy registry: names -> how to build each policy and what it needs.

A new policy registers a :class:`PolicySpec`; the agent, the CLI and the evaluation look
policies up here and nowhere else.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from r2f.perception.base import DenseEncoder
from r2f.planning.backends import PlannerBackend
from r2f.planning.config import ControllerConfig
from r2f.policy.config import PolicyConfig
from r2f.policy.state_machine import FrontierNavigationPolicy
from r2f.policy.vln import VLNConfig

__all__ = ["POLICIES", "PolicyParts", "PolicySpec", "make_policy", "policy_names", "policy_spec", "register"]


@dataclass(frozen=True)
class PolicyParts:
    """What a policy is built from."""

    planner: PlannerBackend
    encoder: DenseEncoder
    state_machine: PolicyConfig
    controller: ControllerConfig
    vln: VLNConfig
    seed: int


@dataclass(frozen=True)
class PolicySpec:
    """A registered policy.

    Attributes:
        name: the name users type (``--policy NAME``).
        build: builds the policy from its parts.
        needs_value_map: the world model keeps a VLFM-style 2D value map for it.
        reads_instructions: on instruction episodes the query is parsed (target phrase +
            landmarks) before the policy sees it; baselines search for the text as given.
        uses_room_prior: whether the policy runs R2F's room-prior tier (when
            ``PolicyConfig.room_prior`` is enabled), given its VLN settings; the room-type channel
            is computed only for such policies.
        summary: one line for help texts.
    """

    name: str
    build: Callable[[PolicyParts], FrontierNavigationPolicy]
    needs_value_map: bool = False
    reads_instructions: bool = False
    uses_room_prior: Callable[[VLNConfig], bool] = lambda vln: False
    summary: str = ""


POLICIES: dict[str, PolicySpec] = {}
"""Registered policies by name, in registration order."""


def register(spec: PolicySpec) -> PolicySpec:
    """Add ``spec`` to :data:`POLICIES` (a name can be registered once)."""
    if spec.name in POLICIES:
        raise ValueError(f"policy {spec.name!r} is already registered")
    POLICIES[spec.name] = spec
    return spec


def policy_names() -> tuple[str, ...]:
    """Registered policy names."""
    return tuple(POLICIES)


def policy_spec(name: str) -> PolicySpec:
    """The spec registered as ``name``; a clear error names the choices otherwise."""
    spec = POLICIES.get(name)
    if spec is None:
        raise ValueError(f"unknown policy {name!r}; choose one of {', '.join(POLICIES)}")
    return spec


def make_policy(name: str, parts: PolicyParts) -> FrontierNavigationPolicy:
    """Build the policy registered as ``name``."""
    return policy_spec(name).build(parts)


def _r2f(p: PolicyParts) -> FrontierNavigationPolicy:
    from r2f.policy.r2f_policy import r2f_policy

    return r2f_policy(p.planner, p.state_machine, p.controller)


def _r2f_vln(p: PolicyParts) -> FrontierNavigationPolicy:
    from r2f.policy.landmark_check import r2f_vln_policy

    return r2f_vln_policy(p.planner, p.encoder, p.state_machine, p.controller, p.vln)


def _nearest(p: PolicyParts) -> FrontierNavigationPolicy:
    from r2f.policy.baselines import nearest_frontier_policy

    return nearest_frontier_policy(p.planner, p.state_machine, p.controller)


def _value_map(p: PolicyParts) -> FrontierNavigationPolicy:
    from r2f.policy.baselines import value_map_policy

    return value_map_policy(p.planner, p.state_machine, p.controller)


def _random(p: PolicyParts) -> FrontierNavigationPolicy:
    from r2f.policy.baselines import random_policy

    return random_policy(p.planner, p.state_machine, p.controller, seed=p.seed)


register(
    PolicySpec(
        "r2f",
        _r2f,
        reads_instructions=True,
        uses_room_prior=lambda vln: True,
        summary="Semantic Ray Frontiers (the paper)",
    )
)
register(
    PolicySpec(
        "r2f-vln",
        _r2f_vln,
        reads_instructions=True,
        uses_room_prior=lambda vln: vln.room_prior,
        summary="R2F + instruction parse + landmark checks",
    )
)
register(PolicySpec("nearest-frontier", _nearest, summary="closest frontier first (Yamauchi)"))
register(PolicySpec("value-map", _value_map, needs_value_map=True, summary="VLFM-style 2D value map"))
register(PolicySpec("random", _random, summary="a random reachable frontier (seeded)"))
