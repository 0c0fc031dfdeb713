"""PolicyConfig and VLNConfig refuse numbers that make no sense, naming the field."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from r2f.config import compose
from r2f.policy.config import PolicyConfig
from r2f.policy.vln import VLNConfig


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("stop_distance", -0.1),
        ("accept_distance", math.nan),
        ("revisit_radius", math.inf),
        ("goal_snap_max", -1.0),
        ("distance_weight", -0.01),
        ("hidden_centre_min_shift", -0.25),
        ("evidence_margin", -0.05),
        ("precise_goal_radius", -0.1),
        ("precise_goal_radius", math.nan),
        ("max_approach_steps", 0),
        ("replan_every", 0),
        ("max_planning_candidates", 0),
        ("no_goal_turns", -1),
    ],
)
def test_policy_config_refuses_bad_numbers(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"PolicyConfig.{field}"):
        PolicyConfig(**{field: value})


def test_accept_distance_below_stop_distance_is_refused() -> None:
    with pytest.raises(ValueError, match=r"accept_distance .* must be >= stop_distance"):
        PolicyConfig(stop_distance=1.0, accept_distance=0.5)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("tau_l", math.nan),
        ("revisit_spacing", -1.5),
        ("spatial_tau_l_scale", 0.0),
        ("min_valid_depth_fraction", 1.5),
        ("look_around_turns", -1),
        ("max_visits", 0),
    ],
)
def test_vln_config_refuses_bad_numbers(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"VLNConfig.{field}"):
        VLNConfig(**{field: value})


@pytest.mark.parametrize("preset", ["paper", "authors_code", "habitat", "ours"])
def test_every_preset_passes_validation(preset: str) -> None:
    cfg = compose(preset)
    assert isinstance(cfg.agent.state_machine, PolicyConfig)
    assert isinstance(cfg.agent.vln, VLNConfig)


def test_a_bad_override_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"agent\.state_machine\.stop_distance must be in \[0, 100\]"):
        compose("ours", overrides=["agent.state_machine.stop_distance=-1"])


def test_a_missing_or_corrupt_footprint_table_is_one_config_error(tmp_path: Path) -> None:
    key = "agent.state_machine.target.footprint_priors"
    with pytest.raises(ValueError, match=r"cannot read footprint prior table .*nope\.json"):
        compose("ours", overrides=[f"{key}={tmp_path / 'nope.json'}"])
    bad = tmp_path / "bad.json"
    bad.write_text('{"categories": {"bed": {"long_median": -2}}}')
    with pytest.raises(ValueError, match="bad entry 'bed'"):
        compose("ours", overrides=[f"{key}={bad}"])
