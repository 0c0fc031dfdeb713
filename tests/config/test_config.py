"""The configuration tree: presets, YAML round trips, overrides, errors, derived values."""

from __future__ import annotations

from pathlib import Path

import pytest

from r2f.config import (
    DERIVED,
    PRESETS,
    ConfigError,
    compose,
    experiment_config,
    get_path,
    load_config,
    preset,
    save_config,
)
from r2f.experiment import EpisodeRunnerFactory


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_yaml_round_trip(name: str, tmp_path: Path) -> None:
    cfg = preset(name)
    path = save_config(cfg, tmp_path / "config.yaml")
    assert "preset: " + name in path.read_text()
    assert load_config(path) == cfg
    # A saved file reloads onto its own preset even when a different one is asked for first.
    assert compose(None, path) == cfg


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_derived_values_agree_under_each_preset(name: str) -> None:
    cfg = preset(name)
    for target, source in DERIVED.items():
        assert get_path(cfg, target) == get_path(cfg, source), (target, source)


def test_presets_differ_where_their_protocols_do() -> None:
    paper, authors, habitat = preset("paper"), preset("authors_code"), preset("habitat")
    assert (paper.sim.render.hfov_deg, authors.sim.render.hfov_deg) == (79.0, 90.0)
    assert authors.agent.controller.turn_angle_deg == 10.0 == authors.agent.vln.verification.turn_deg
    assert authors.agent.state_machine.initial_spin is False and paper.agent.state_machine.initial_spin
    assert authors.agent.vln.verification.rule == "fraction"
    # habitat: 5 m depth reaches every consumer of the range, the value map included
    assert habitat.agent.world.value_map.r_max == 5.0 == habitat.agent.world.detector.r_max
    assert habitat.metrics.success_mode == "view_points"
    assert habitat.sim.embodiment.turn_deg == 30.0 == habitat.agent.controller.turn_angle_deg
    # ours: large objects approached at their category footprint's centre; the paper stops at the face
    ours = preset("ours").agent.state_machine
    assert ours.approach_hidden_centre and ours.target.category_footprint_prior
    assert not paper.agent.state_machine.approach_hidden_centre
    assert not paper.agent.state_machine.target.category_footprint_prior
    # ours: R2F's room-prior tier between a glimpse and the nearest frontier; the paper has two tiers
    assert ours.room_prior.enabled
    assert not paper.agent.state_machine.room_prior.enabled


def test_overrides_and_short_options_apply_in_order(tmp_path: Path) -> None:
    (tmp_path / "c.yaml").write_text("agent:\n  policy: value-map\nrun:\n  max_steps: 200\n")
    cfg = compose("paper", tmp_path / "c.yaml")
    assert (cfg.agent.policy, cfg.run.max_steps, cfg.metrics.max_steps) == ("value-map", 200, 200)
    cfg = compose("paper", tmp_path / "c.yaml", ["run.max_steps=300"], {"policy": "r2f-vln"})
    assert (cfg.agent.policy, cfg.run.max_steps, cfg.metrics.max_steps) == ("r2f-vln", 300, 300)
    cfg = experiment_config(overrides=["sim.render.r_max=5.0", "agent.seed=7"])
    assert cfg.agent.world.mapping.occupancy.r_max == 5.0 and cfg.agent.world.ray_frontiers.seed == 7
    # frozen leaf configs (MetricsConfig) accept overrides too and stay frozen
    cfg = experiment_config(overrides=["metrics.success_radius=1.0"])
    assert cfg.metrics.success_radius == 1.0
    with pytest.raises(AttributeError):
        cfg.metrics.success_radius = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["agent.polcy=r2f"], "Key 'polcy' not in 'AgentConfig'"),
        (["run.max_steps=many"], "could not be converted to Integer"),
        (["agent.world.detector.r_max=5.0"], "derived from sim.render.r_max"),
        (["agent.controller.turn_angle_deg=30"], "set sim.embodiment.turn_deg instead"),
        (["agent.policy=foo"], "unknown policy 'foo'"),
        (["run.max_steps=0"], r"run.max_steps must be in \[1, "),
        (["just-a-word"], "expected key.path=value"),
    ],
)
def test_bad_overrides_are_clear_errors(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        compose(None, None, overrides)


def test_bad_files_and_presets_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown preset 'nope'"):
        preset("nope")
    with pytest.raises(ConfigError, match="does not exist"):
        compose(None, tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="is a directory"):
        compose(None, tmp_path)
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        compose(None, tmp_path / "list.yaml")
    (tmp_path / "bad.yaml").write_text("agent: {policy: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        compose(None, tmp_path / "bad.yaml")
    (tmp_path / "unknown.yaml").write_text("simulator:\n  fps: 3\n")
    with pytest.raises(ConfigError, match="simulator"):
        compose(None, tmp_path / "unknown.yaml")
    with pytest.raises(TypeError, match="unknown option"):
        experiment_config(polic="r2f")


def test_the_factory_is_built_from_the_tree() -> None:
    cfg = experiment_config(policy="nearest-frontier", max_steps=50, encoder="label")
    factory = EpisodeRunnerFactory(cfg)
    factory.check()
    assert factory.config.metrics.max_steps == 50
    bad = EpisodeRunnerFactory(experiment_config(encoder="nope"))
    with pytest.raises(ValueError, match="unknown encoder 'nope'"):
        bad.check()


def test_planning_navmesh_is_the_former_name_of_grid(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from r2f.config import experiment_config, load_config

    assert experiment_config().agent.planning == "grid"
    assert experiment_config(planning="navmesh").agent.planning == "grid"
    old = tmp_path / "old.yaml"
    old.write_text("agent:\n  planning: navmesh\n")
    assert load_config(old).agent.planning == "grid"
    with pytest.raises(ValueError, match="choose grid or map"):
        experiment_config(planning="recast")
