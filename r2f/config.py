"""The experiment configuration: one tree, named presets, YAML files and ``key.path=value`` overrides.

:class:`ExperimentConfig` is the root. Its groups are the existing typed dataclasses:

* ``sim``: the built-in simulator (:class:`r2f.sim.config.SimConfig`: scene, render, nav,
  embodiment);
* ``agent``: what the agent is (:class:`r2f.agent.AgentConfig`: encoder, query understanding,
  world model, policy and its state machine, R2F-VLN, planner, controller, seed);
* ``metrics``: how an episode is scored (:class:`r2f.eval.metrics.MetricsConfig`);
* ``run``: what is run (episode file, step budget).

The trees are OmegaConf structured configs over those dataclasses (the family habitat-lab and
RayFronts use through Hydra), so unknown keys and wrongly typed values are errors that name
the key. A resolved tree is saved as ``config.yaml`` beside every evaluation's results; loading
it back gives an equal object.

Values that must agree are stored once and derived (:data:`DERIVED`): the depth range comes
from the sensor, the turn angle and step from the action space, the body radius from the
navigable-grid agent, the ray subsampling seed from the agent's seed, the metric's step budget
from the run. Setting a derived key yourself is an error that names its source.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from r2f.agent import AgentConfig
from r2f.checks import Checked, FieldError, check_tree, deferred, ranged
from r2f.eval.metrics import AUTHORS_CODE_METRICS, HABITAT_METRICS, PAPER_METRICS, MetricsConfig
from r2f.eval.validation import PlausibilityConfig
from r2f.files import atomic_write
from r2f.mapping.config import MappingConfig
from r2f.mapping.ray_frontiers import RayFrontierConfig
from r2f.policy.config import authors_policy_config
from r2f.policy.verification import VerificationConfig
from r2f.sim.config import SimConfig
from r2f.world.detector import DetectorConfig

__all__ = [
    "DEFAULT_PRESET",
    "DERIVED",
    "PRESETS",
    "SHORTCUTS",
    "ConfigError",
    "ExperimentConfig",
    "RunConfig",
    "compose",
    "experiment_config",
    "load_config",
    "preset",
    "save_config",
]


class ConfigError(ValueError):
    """A configuration file, preset name or override is wrong; the message names the key."""


@dataclass
class RunConfig(Checked):
    """What is run."""

    max_steps: int = ranged(500, ge=1, le=10**7)
    """Step budget per episode (T_max). The paper's is 1000; the project's evaluations, like
    habitat-lab's ObjectNav, use 500. The one default of the step budget."""
    episodes: str | None = None
    """Episode file (Habitat objectnav / VLN json.gz) of ``r2f eval`` and ``r2f replay``. Stored
    absolute; a relative path in a YAML file is relative to that file's folder."""
    scenes_dir: str | None = None
    """Folder the episodes' scene ids are relative to; None: the episode file's folder."""
    episode_ids: list[str] | None = None
    """Evaluate only these episodes of the file (in the file's order); None: all of them."""
    limit: int | None = ranged(None, ge=1, le=10**9)
    """Evaluate only the first N episodes (after ``episode_ids``); None: all of them."""
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)
    """Bounds on houses and episodes, checked when a scene loads and before an episode's first step."""


@dataclass
class ExperimentConfig(Checked):
    """The root of the configuration (see the module docstring)."""

    preset: str = "paper"
    """Name of the preset this tree started from (see :data:`PRESETS`); it also picks NA-RADIO's
    input handling (:meth:`r2f.perception.naradio.NARadioConfig.preset`)."""
    sim: SimConfig = field(default_factory=SimConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    metrics: MetricsConfig = field(default_factory=lambda: PAPER_METRICS)
    run: RunConfig = field(default_factory=RunConfig)

    def resolved(self) -> ExperimentConfig:
        """A copy with every derived value taken from its source (:data:`DERIVED`)."""
        out = copy.deepcopy(self)
        for target, source in DERIVED.items():
            out = _set_path(out, target.split("."), get_path(out, source))
        return out


DERIVED: dict[str, str] = {
    "agent.world.mapping.occupancy.r_max": "sim.render.r_max",
    "agent.world.ray_frontiers.r_max": "sim.render.r_max",
    "agent.world.detector.r_max": "sim.render.r_max",
    "agent.world.value_map.r_max": "sim.render.r_max",
    "agent.controller.turn_angle_deg": "sim.embodiment.turn_deg",
    "agent.vln.verification.turn_deg": "sim.embodiment.turn_deg",
    "agent.controller.forward_step": "sim.embodiment.forward_step",
    "agent.planner.agent_radius": "sim.nav.agent_radius",
    "agent.world.ray_frontiers.seed": "agent.seed",
    "metrics.max_steps": "run.max_steps",
}
"""Derived key -> the key it is taken from. Only the source may be set."""


def _paper() -> ExperimentConfig:
    return ExperimentConfig(preset="paper")


def _authors_code() -> ExperimentConfig:
    cfg = ExperimentConfig(preset="authors_code", sim=SimConfig.preset("authors_code"))
    cfg.metrics = AUTHORS_CODE_METRICS
    a = cfg.agent
    a.state_machine = authors_policy_config()
    a.world.mapping = MappingConfig.authors_code()
    a.world.ray_frontiers = RayFrontierConfig.authors_code()
    a.world.detector = DetectorConfig.authors_code()
    a.vln.verification = VerificationConfig.authors_code()
    return cfg


def _habitat() -> ExperimentConfig:
    cfg = ExperimentConfig(preset="habitat", sim=SimConfig.preset("habitat"))
    cfg.metrics = HABITAT_METRICS
    return cfg


def _ours() -> ExperimentConfig:
    # The paper's agent with this project's measured changes: a ray frontier bin keeps its
    # most query-like ray (max pooling) and counts as evidence only where that ray reached the
    # detector's own threshold tau_g (a glimpse of the target beyond depth range; elsewhere R2F
    # explores the nearest frontier), and frontier goals must be reachable in the own map.
    # Each rule below is listed with its measured gain in benchmarks/RESULTS.md, "What the
    # `ours` preset adds".
    cfg = ExperimentConfig(preset="ours")
    a = cfg.agent
    a.world.ray_frontiers = dataclasses.replace(a.world.ray_frontiers, pooling="max")
    a.world.glimpse_evidence = True
    # Frontier goals must be joined to the agent by free floor of its own map (frontiers seen
    # through windows are not), for every policy.
    a.state_machine.frontier_validity = dataclasses.replace(a.state_machine.frontier_validity, connected=True)
    # A large object seen by one end is approached at the centre its category's footprint puts
    # behind that end (r2f/data/footprint_priors.json, measured on the tuning houses), where the
    # detour to it is short; success counts from the centre.
    a.state_machine.approach_hidden_centre = True
    a.state_machine.target = dataclasses.replace(a.state_machine.target, category_footprint_prior=True)
    # Two instances in view that score alike (dining chairs) do not pull the approach back and
    # forth: the anchor stays on its object unless another scores strictly higher.
    a.state_machine.target = dataclasses.replace(a.state_machine.target, keep_instance=True)
    # Before STOP at a large object whose centre may lie out of reach (a long bed seen by its
    # foot), a last leg to where the centre is within reach however deep the object runs behind
    # what was seen.
    a.state_machine.final_leg = dataclasses.replace(
        a.state_machine.final_leg, enabled=True, rule="worst-case", distance=1.4
    )
    # A frontier goal given up for stalls is not chosen again when its region regrows.
    a.state_machine.avoid_stalled_goals = True
    # A spot where a forward step bumped is left by the free heading nearest the path, not by
    # turning between two blocked headings.
    a.state_machine.bump_sweep = True
    # Without a glimpse, R2F takes the nearest frontier whose rays landed in a room that usually
    # holds the target (r2f/data/room_priors.json, counted on the tuning houses), before the
    # nearest frontier.
    # Only for categories whose room says where they are (min_lift 2: beds, sofas, toilets,
    # screens; not plants and chairs, found in most rooms alike).
    a.state_machine.room_prior = dataclasses.replace(a.state_machine.room_prior, enabled=True, min_lift=2.0)
    return cfg


PRESETS = {"paper": _paper, "authors_code": _authors_code, "habitat": _habitat, "ours": _ours}
"""Named presets, each a composition of the leaf presets of its groups: ``paper`` (the paper's
values), ``authors_code`` (the authors' released code), ``habitat`` (habitat-lab ObjectNav),
``ours`` (the default: the paper plus the measured changes of :func:`_ours`)."""

DEFAULT_PRESET = "ours"
"""The preset a run starts from when none is named (``--preset paper`` reproduces the paper)."""


def preset(name: str) -> ExperimentConfig:
    """The resolved preset ``name``."""
    make = PRESETS.get(name)
    if make is None:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return make().resolved()


def compose(
    preset_name: str | None = None,
    config_file: str | Path | None = None,
    overrides: Sequence[str] = (),
    shortcuts: Mapping[str, Any] | None = None,
) -> ExperimentConfig:
    """The resolved configuration: a preset, then a YAML file, then the short options
    (:data:`SHORTCUTS`, values not None), then ``key.path=value`` overrides.

    The file's ``preset`` key picks the base preset when ``preset_name`` is None (a saved
    ``config.yaml`` therefore reloads onto its own preset); default :data:`DEFAULT_PRESET`.

    Raises:
        ConfigError: unknown preset, unreadable or malformed file, unknown key, wrong type, a
            derived key set to a value other than its source's.
    """
    file_layer = _read_yaml(Path(config_file)) if config_file is not None else None
    base_name = preset_name
    if base_name is None and file_layer is not None and "preset" in file_layer:
        base_name = str(file_layer["preset"])
    cfg = preset(base_name or DEFAULT_PRESET)
    if file_layer is not None and config_file is not None:
        cfg = _merge(cfg, str(config_file), _paths_from(file_layer, Path(config_file).parent))
    unknown = sorted(set(shortcuts or {}) - set(SHORTCUTS))
    if unknown:
        raise TypeError(f"unknown option(s) {', '.join(unknown)}; known: {', '.join(SHORTCUTS)}")
    for name, value in (shortcuts or {}).items():
        if value is not None:
            cfg = _set_path(cfg, SHORTCUTS[name].split("."), str(value) if isinstance(value, Path) else value)
    if overrides:
        cfg = _merge(cfg, "--set", _dotlist(overrides))
    for key in RUN_PATHS:  # absolute, so that a saved config.yaml runs from any folder
        value = getattr(cfg.run, key)
        if value is not None:
            setattr(cfg.run, key, os.path.abspath(value))
    with deferred():
        resolved = cfg.resolved()
    return _validated(resolved)


def _merge(base: ExperimentConfig, where: str, layer: DictConfig) -> ExperimentConfig:
    """``base`` with ``layer`` merged over it (typed, unknown keys refused), resolved."""
    try:
        with deferred():  # checked below as a tree, so that an error names the full key
            merged = OmegaConf.to_object(OmegaConf.merge(_tree(base), layer))
            assert isinstance(merged, ExperimentConfig)
            merged.preset = base.preset
            resolved = merged.resolved()
    except OmegaConfBaseException as e:
        raise ConfigError(f"{where}: {_describe(e)}") from None
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}: {e}") from None
    _check_derived(where, layer, resolved)
    return _validated(resolved, where)


RUN_PATHS = ("episodes", "scenes_dir")
"""The path keys of :class:`RunConfig`."""


def _paths_from(layer: DictConfig, folder: Path) -> DictConfig:
    """``layer`` with its relative run paths taken relative to ``folder`` (the YAML file's),
    where that path exists (a path that exists only from the working directory is kept:
    configs saved before paths were stored absolute)."""
    run = layer.get("run")
    if not isinstance(run, DictConfig):
        return layer
    for key in RUN_PATHS:
        value = run.get(key)
        if isinstance(value, str) and not os.path.isabs(value):
            candidate = folder / value
            if candidate.exists() or not os.path.exists(value):
                run[key] = str(candidate)
    return layer


def _validated(cfg: ExperimentConfig, where: str = "") -> ExperimentConfig:
    """``cfg`` after :func:`r2f.checks.check_tree`; a bad derived value is named by its source."""
    try:
        check_tree(cfg)
    except FieldError as e:
        key = DERIVED.get(e.key, e.key)
        raise ConfigError(f"{where + ': ' if where else ''}{FieldError(key, e.problem)}") from None
    except ValueError as e:  # a check between fields
        raise ConfigError(f"{where + ': ' if where else ''}{e}") from None
    return cfg


def _check_derived(where: str, layer: DictConfig, resolved: ExperimentConfig) -> None:
    for target, source in DERIVED.items():
        given = OmegaConf.select(layer, target, default=_MISSING)
        if given is _MISSING:
            continue
        value = get_path(resolved, target)
        if given != value:
            raise ConfigError(
                f"{where}: {target} is derived from {source} (= {value!r}); set {source} instead"
            )


_MISSING = object()


def get_path(config: Any, key: str) -> Any:
    """The value at dotted ``key`` of a dataclass tree."""
    node = config
    for part in key.split("."):
        node = getattr(node, part)
    return node


def _set_path(node: Any, path: list[str], value: Any) -> Any:
    """``node`` with ``path`` set to ``value``; frozen dataclasses on the way are replaced."""
    head, *rest = path
    child = value if not rest else _set_path(getattr(node, head), rest, value)
    params = getattr(node, "__dataclass_params__", None)
    if params is not None and params.frozen:
        return dataclasses.replace(node, **{head: child})
    setattr(node, head, child)
    return node


def _tree(config: ExperimentConfig) -> DictConfig:
    """The structured config of ``config``, writable throughout (frozen leaf dataclasses such as
    :class:`MetricsConfig` come back read-only from OmegaConf; their Python objects stay frozen)."""
    tree = OmegaConf.structured(config)
    _writable(tree)
    return tree


def _writable(node: Any) -> None:
    if isinstance(node, DictConfig):
        OmegaConf.set_readonly(node, None)
        for key in node:
            child = node._get_node(key)
            if isinstance(child, DictConfig):
                _writable(child)


def _read_yaml(path: Path) -> DictConfig:
    if path.is_dir():
        raise ConfigError(f"{path} is a directory; give a YAML file (e.g. {path / 'config.yaml'})")
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        loaded = OmegaConf.load(path)
    except Exception as e:  # yaml.YAMLError and friends: report the file
        raise ConfigError(f"{path}: not valid YAML ({e})") from None
    if not isinstance(loaded, DictConfig):
        raise ConfigError(f"{path}: the top level must be a mapping of groups (sim, agent, ...)")
    return loaded


def _dotlist(overrides: Sequence[str]) -> DictConfig:
    for item in overrides:
        key, sep, _ = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected key.path=value (e.g. run.max_steps=300)")
    try:
        return OmegaConf.from_dotlist(list(overrides))
    except OmegaConfBaseException as e:
        raise ConfigError(f"--set: {_describe(e)}") from None


def _describe(e: OmegaConfBaseException) -> str:
    """OmegaConf's message without its multi-line object dump."""
    msg = str(e).splitlines()[0] if str(e) else type(e).__name__
    key = getattr(e, "full_key", None)
    return f"{msg} (key: {key})" if key and str(key) not in msg else msg


def to_yaml(config: ExperimentConfig) -> str:
    """The YAML text of ``config`` (every key, resolved)."""
    return OmegaConf.to_yaml(OmegaConf.structured(config))


def save_config(config: ExperimentConfig, path: str | Path) -> Path:
    """Write ``config`` as YAML to ``path`` (atomically); returns the path."""
    p = Path(path)
    return atomic_write(p, to_yaml(config))


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """A saved ``config.yaml`` (onto its own preset), with optional overrides."""
    return compose(None, path, overrides)


def as_dict(config: ExperimentConfig) -> dict[str, Any]:
    """Plain nested dict of ``config`` (JSON-ready)."""
    out = OmegaConf.to_container(OmegaConf.structured(config), resolve=True)
    assert isinstance(out, dict)
    return {str(k): v for k, v in out.items()}


SHORTCUTS: dict[str, str] = {
    "policy": "agent.policy",
    "encoder": "agent.encoder.name",
    "planning": "agent.planning",
    "seed": "agent.seed",
    "max_steps": "run.max_steps",
    "episodes": "run.episodes",
    "scenes_dir": "run.scenes_dir",
    "limit": "run.limit",
    "episode_ids": "run.episode_ids",
}
"""The command line's short options and the keys they set (``--policy X`` = ``--set agent.policy=X``)."""


def experiment_config(
    preset_name: str | None = None,
    config_file: str | Path | None = None,
    overrides: Sequence[str] = (),
    **shortcuts: Any,
) -> ExperimentConfig:
    """:func:`compose` with the short options as keywords:
    ``experiment_config(policy="r2f-vln", max_steps=300)``."""
    return compose(preset_name, config_file, overrides, shortcuts)
