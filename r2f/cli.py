"""The ``r2f`` command line."""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn

import typer
from typer.core import TyperGroup

from r2f.eval.validation import (
    UsageError,
    check_choice,
    check_count,
    check_input_file,
    check_output_dir,
    check_output_file,
    check_scene_ref,
)
from r2f.perception.weights import weights_app

if TYPE_CHECKING:
    from r2f.config import ExperimentConfig
    from r2f.experiment import EpisodeRunnerFactory
    from r2f.types import Episode

EXIT_EPISODE_ERRORS = 1
"""Exit code of ``r2f eval`` when some episodes errored (and of an unexpected internal error)."""
EXIT_USAGE = 2
"""Exit code of a bad argument or input file, a refused resume or a locked output folder."""
EXIT_BROKEN_PIPE = 128 + 13
"""Exit code when the reader of the output closed it (as if killed by SIGPIPE, 13)."""


class _OneLineErrors(TyperGroup):
    """Top-level group: an exception of any command becomes one ``error:`` line on stderr
    (exit 2 for bad input, 1 for an internal error) unless ``r2f --debug``."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            # The reader went away (``r2f eval --help | head``): end quietly, as a Unix tool does.
            # Output still buffered would fail again at exit: stdout goes to /dev/null instead.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            raise typer.Exit(EXIT_BROKEN_PIPE) from None
        except Exception as e:
            # typer's own exits, aborts and usage errors keep their messages and codes.
            if type(e).__module__.split(".")[0] in ("typer", "click") or ctx.params.get("debug"):
                raise
            from r2f.eval.lock import RunLockedError

            if isinstance(e, ValueError | OSError | RuntimeError):
                typer.secho(f"error: {e}", fg=typer.colors.RED, err=True)
                usage = isinstance(e, ValueError | OSError | RunLockedError)
                raise typer.Exit(EXIT_USAGE if usage else EXIT_EPISODE_ERRORS) from None
            typer.secho(
                f"error: internal {type(e).__name__}: {e} (rerun with r2f --debug for the traceback)",
                fg=typer.colors.RED,
                err=True,
            )
            raise typer.Exit(EXIT_EPISODE_ERRORS) from None


app = typer.Typer(
    cls=_OneLineErrors,
    add_completion=False,
    no_args_is_help=True,
    help="R2F: LLM-free open-vocabulary navigation.",
)
scene_app = typer.Typer(no_args_is_help=True, help="Inspect ProcTHOR-schema houses.")
houses_app = typer.Typer(no_args_is_help=True, help="Generate houses.")
episodes_app = typer.Typer(no_args_is_help=True, help="Make episode files.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks (see benchmarks/RESULTS.md).")
app.add_typer(scene_app, name="scene")
app.add_typer(houses_app, name="houses")
app.add_typer(episodes_app, name="episodes")
app.add_typer(bench_app, name="bench")
bag_app = typer.Typer(no_args_is_help=True, help="ROS 2 bags: export episodes, run bags (r2f.ros.bag).")
app.add_typer(bag_app, name="bag")
config_app = typer.Typer(no_args_is_help=True, help="The experiment configuration (r2f.config).")
app.add_typer(config_app, name="config")
app.add_typer(weights_app, name="weights")  # r2f.perception.weights: list / fetch / check

log = logging.getLogger("r2f")

PresetOption = Annotated[
    str | None,
    typer.Option(
        "--preset",
        help="Configuration preset: ours (default: the paper plus measured changes), paper, "
        "authors_code or habitat.",
    ),
]
ConfigOption = Annotated[
    Path | None,
    typer.Option("--config", help="YAML configuration (e.g. an eval folder's config.yaml) over the preset."),
]
SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override one key, KEY.PATH=VALUE (repeatable), e.g. run.max_steps=300."),
]
PolicyOption = Annotated[
    str | None, typer.Option(help="r2f, r2f-vln, nearest-frontier, value-map or random (agent.policy).")
]
PlanningOption = Annotated[
    str | None,
    typer.Option(
        help="grid (the simulator's shortest paths on its 5 cm navigable grid; 'navmesh' is its "
        "former name) or map (the agent's own occupancy map) (agent.planning)."
    ),
]
EpisodesOption = Annotated[
    Path | None,
    typer.Option(
        help="Episode file (Habitat ObjectNav / VLN .json.gz), or a folder of them such as a "
        "Habitat dataset's content/ (run.episodes)."
    ),
]
ScenesDirOption = Annotated[
    Path | None, typer.Option(help="Folder the scene ids are relative to (run.scenes_dir).")
]
MaxStepsOption = Annotated[int | None, typer.Option(help="Step budget per episode (run.max_steps; 500).")]


def _setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )


MAX_PER_HOUSE = 1000
"""Most episodes ``episodes make`` draws per house (a house holds a few dozen distinct goals)."""

SceneOption = Annotated[
    str | None,
    typer.Option("--scene", help="The episode's scene id, where its id is used in several scenes."),
]


def _one_episode(episodes: list[Any], episode_id: str, scene: str | None, source: object) -> Any:
    """The episode ``episode_id`` (of ``scene`` when given) of ``episodes``; an id that several
    scenes use needs ``--scene`` (Habitat files number episodes per scene)."""
    found = [e for e in episodes if str(e.episode_id) == episode_id]
    if scene is not None:
        found = [e for e in found if e.scene_id == scene or os.path.basename(e.scene_id) == scene]
    if not found:
        where = "" if scene is None else f" of scene {scene!r}"
        _fail(f"no episode {episode_id!r}{where} in {source}")
    if len(found) > 1:
        scenes = ", ".join(sorted({e.scene_id for e in found})[:5])
        _fail(
            f"episode {episode_id!r} is in {len(found)} scenes of {source} ({scenes}); name one with --scene"
        )
    return found[0]


def _fail(msg: str) -> NoReturn:
    typer.secho(f"error: {msg}", fg=typer.colors.RED, err=True)
    raise typer.Exit(2)


@app.callback()
def main(
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Debug logging.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show Python tracebacks of errors.")] = False,
) -> None:
    _setup_logging(verbose)
    # Hugging Face's download and "Loading weights" bars (read when those libraries are imported,
    # here and in worker processes) would interleave with r2f's own progress and flood logs.
    os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")


def _check(*checks: Any) -> None:
    """Run argument checks (zero-argument callables); the first :class:`UsageError` fails the command."""
    for c in checks:
        try:
            c()
        except UsageError as e:
            _fail(str(e))


@app.command()
def demo(
    seed: Annotated[int, typer.Option(help="Seed of the house, the episode and the agent.")] = 0,
    rooms: Annotated[int, typer.Option(help="Rooms in the generated house (3-10).")] = 6,
    policy: PolicyOption = None,
    planning: PlanningOption = None,
    max_steps: MaxStepsOption = None,
    out: Annotated[Path, typer.Option(help="Output folder for the replay.")] = Path("out/demo"),
    gif: Annotated[bool, typer.Option(help="Also write an animated GIF.")] = True,
    preset: PresetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    rerun: Annotated[Path | None, typer.Option(help="Also write a Rerun recording (FILE.rrd).")] = None,
) -> None:
    """One ObjectNav episode with R2F and the label encoder in a generated house, with a replay."""
    from r2f.agent import PLANNING_CHOICES
    from r2f.demo import run_demo
    from r2f.policy.registry import policy_names

    _check(
        lambda: check_count(seed, "--seed", 0),
        lambda: check_count(rooms, "--rooms", 3, 10),
        lambda: check_choice(policy, "--policy", policy_names()),
        lambda: check_choice(planning, "--planning", PLANNING_CHOICES),
        lambda: check_count(max_steps, "--max-steps", 1),
        lambda: check_output_dir(out),
    )
    cfg = _config(preset, config, set_, policy=policy, planning=planning, max_steps=max_steps, seed=seed)
    try:
        record = run_demo(seed=seed, n_rooms=rooms, config=cfg, out_dir=out, gif=gif, rerun=rerun)
    except ValueError as e:
        _fail(str(e))
    typer.echo(
        f"query={record['query']!r} success={record['success']} spl={record['spl']:.3f} "
        f"steps={record['steps']} seconds={record['wall_s']:.1f} "
        f"replay={out / 'replay.png'}"
    )


@app.command("eval")
def evaluate(
    out: Annotated[Path, typer.Option(help="Output folder (episodes.jsonl, summary.json, config.yaml).")],
    episodes: EpisodesOption = None,
    policy: PolicyOption = None,
    encoder: Annotated[
        str | None, typer.Option(help="label, naradio or naclip (agent.encoder.name).")
    ] = None,
    scenes_dir: ScenesDirOption = None,
    task: Annotated[str | None, typer.Option(help="objectnav or vln (default: from the file).")] = None,
    planning: PlanningOption = None,
    workers: Annotated[
        int, typer.Option(help="Parallel worker processes (Ray: actors; 1 means one per cluster CPU).")
    ] = 1,
    max_steps: MaxStepsOption = None,
    limit: Annotated[int | None, typer.Option(help="Only the first N episodes (run.limit).")] = None,
    episode_ids: Annotated[
        str | None,
        typer.Option(help="Only these episodes, comma-separated ids (run.episode_ids), e.g. 0-0,3-1."),
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Agent seed (agent.seed; 0).")] = None,
    retry_errors: Annotated[bool, typer.Option(help="Rerun the episodes recorded with an error.")] = False,
    backend: Annotated[str, typer.Option(help="local (process pool) or ray.")] = "local",
    address: Annotated[
        str | None,
        typer.Option(help="Ray cluster address (auto or HOST:6379; ray://HOST:10001 needs ray[client])."),
    ] = None,
    preset: PresetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    record: Annotated[
        int, typer.Option(help="Write Rerun recordings of the first N episodes (run in this call).")
    ] = 0,
    rerun: Annotated[
        Path | None, typer.Option(help="Folder of the --record recordings (default OUT/rerun).")
    ] = None,
) -> None:
    """Evaluate a policy on every episode of a file (resumable). The resolved configuration is
    saved as OUT/config.yaml; ``r2f eval --config OUT/config.yaml --out NEW`` reruns it.

    Exit code: 0 when every episode ran, 1 when some errored (their count is the
    last line; fix the cause and rerun with --retry-errors), 2 for bad input, a
    refused resume or a locked folder, 128 + N when stopped by signal N.
    """
    from r2f.agent import PLANNING_CHOICES
    from r2f.api import evaluate as api_evaluate
    from r2f.eval.runner import BACKENDS, EvaluationInterrupted
    from r2f.perception.registry import ENCODER_NAMES
    from r2f.policy.registry import policy_names

    _check(
        lambda: None if episodes is None else _check_episodes_path(episodes, "--episodes"),
        lambda: check_output_dir(out),
        lambda: check_choice(policy, "--policy", policy_names()),
        lambda: check_choice(encoder, "--encoder", ENCODER_NAMES),
        lambda: check_choice(task, "--task", ("objectnav", "vln")),
        lambda: check_choice(planning, "--planning", PLANNING_CHOICES),
        lambda: check_count(workers, "--workers", 1),
        lambda: check_count(max_steps, "--max-steps", 1),
        lambda: check_count(limit, "--limit", 1),
        lambda: check_count(seed, "--seed", 0),
        lambda: check_count(record, "--record", 0),
        lambda: check_choice(backend, "--backend", BACKENDS),
        lambda: _check_dir(scenes_dir, "--scenes-dir"),
    )
    if address is not None and backend != "ray":
        _fail("--address needs --backend ray")
    if address is not None:
        from r2f.eval.ray_backend import check_ray_address

        _check(lambda: check_ray_address(address))
    cfg = _config(
        preset,
        config,
        set_,
        episodes=episodes,
        scenes_dir=scenes_dir,
        policy=policy,
        encoder=encoder,
        planning=planning,
        max_steps=max_steps,
        seed=seed,
        limit=limit,
        episode_ids=None if episode_ids is None else [i.strip() for i in episode_ids.split(",") if i.strip()],
    )
    try:
        summary = api_evaluate(
            cfg,
            out,
            task=task,
            workers=workers,
            retry_errors=retry_errors,
            backend=backend,
            ray_address=address,
            record=record,
            rerun=rerun,
        )
    except EvaluationInterrupted as e:
        typer.secho(
            f"stopped by {e.signal_name}: {e.finished} of {e.total} episodes are recorded in "
            f"{out / 'episodes.jsonl'} and summarised in {out / 'summary.json'}; rerun the same "
            "command to resume",
            err=True,
        )
        signum = {"SIGINT": 2, "SIGTERM": 15}.get(e.signal_name, 2)
        raise typer.Exit(128 + signum) from None
    typer.echo(json.dumps({k: summary[k] for k in ("episodes", "success_rate", "spl") if k in summary}))
    n_err = int(summary.get("errors", 0) or 0)
    if n_err:
        typer.secho(
            f"error: {n_err} of {summary['episodes']} episodes errored (see 'error' in "
            f"{out / 'episodes.jsonl'}); fix the cause and rerun with --retry-errors",
            fg=typer.colors.RED,
            err=True,
        )
        raise typer.Exit(EXIT_EPISODE_ERRORS)


@config_app.command("show")
def config_show(
    preset: PresetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of YAML.")] = False,
) -> None:
    """Print the resolved configuration tree (preset, then --config, then --set) without running
    anything: what a run with the same options saves as config.yaml."""
    from r2f.config import as_dict, to_yaml

    cfg = _config(preset, config, set_)
    typer.echo(json.dumps(as_dict(cfg), indent=2) if as_json else to_yaml(cfg), nl=False)


@app.command()
def replay(
    episode_id: Annotated[str, typer.Option(help="The episode to run.")],
    out: Annotated[Path, typer.Option(help="Output folder for record.json, replay.png, replay.gif.")],
    episodes: EpisodesOption = None,
    policy: PolicyOption = None,
    scenes_dir: ScenesDirOption = None,
    planning: PlanningOption = None,
    max_steps: MaxStepsOption = None,
    gif: Annotated[bool, typer.Option(help="Also write an animated GIF.")] = True,
    preset: PresetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    rerun: Annotated[Path | None, typer.Option(help="Also write a Rerun recording (FILE.rrd).")] = None,
    scene: SceneOption = None,
) -> None:
    """Run one episode of a file and draw its top-down replay."""
    from r2f.agent import PLANNING_CHOICES
    from r2f.demo import run_with_replay
    from r2f.eval.validation import check_view_points
    from r2f.policy.registry import policy_names

    _check(
        lambda: None if episodes is None else _check_episodes_path(episodes, "--episodes"),
        lambda: check_output_dir(out),
        lambda: check_choice(policy, "--policy", policy_names()),
        lambda: check_choice(planning, "--planning", PLANNING_CHOICES),
        lambda: check_count(max_steps, "--max-steps", 1),
        lambda: _check_dir(scenes_dir, "--scenes-dir"),
    )
    cfg = _config(
        preset,
        config,
        set_,
        episodes=episodes,
        scenes_dir=scenes_dir,
        policy=policy,
        planning=planning,
        max_steps=max_steps,
    )
    eps = [_one_episode(_load_episodes(_episodes_file(cfg)), episode_id, scene, cfg.run.episodes)]
    _check(lambda: check_view_points(eps, cfg.metrics.success_mode, cfg.run.episodes))
    factory = _runner_factory(cfg)
    r = run_with_replay(factory, eps[0], out, gif=gif, rerun=rerun)
    typer.echo(
        f"query={r['query']!r} success={r['success']} spl={r['spl']:.3f} steps={r['steps']} "
        f"stop={r['stop_reason']!r} replay={out / 'replay.png'}"
    )


@houses_app.command("make")
def houses_make(
    out: Annotated[Path, typer.Option(help="Output .jsonl.gz (one house per line).")],
    n: Annotated[int, typer.Option(help="Number of houses.")] = 10,
    seed: Annotated[int, typer.Option(help="Seed of the first house; house i uses seed + i.")] = 0,
) -> None:
    """Generate ProcTHOR-schema houses."""
    from r2f.housegen.house import write_houses

    _check(
        lambda: check_output_file(out, "--out", (".jsonl.gz", ".jsonl")),
        lambda: check_count(n, "--n", 1),
        lambda: check_count(seed, "--seed", 0),
    )
    write_houses(out, list(range(seed, seed + n)))
    typer.echo(f"wrote {n} houses to {out}")


@episodes_app.command("make")
def episodes_make(
    houses: Annotated[Path, typer.Argument(help="Houses file (.jsonl.gz).")],
    out: Annotated[Path, typer.Option(help="Output episode file (.json.gz).")],
    task: Annotated[str, typer.Option(help="objectnav or vln.")] = "objectnav",
    per_house: Annotated[int | None, typer.Option(help="Episodes per house (6 ObjectNav / 5 VLN).")] = None,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
    house_indices: Annotated[
        str | None,
        typer.Option(
            "--houses",
            help="House indices to use: half-open ranges START:END or indices, comma-separated "
            "(e.g. 0:70,100:128); all by default. Disjoint ranges give disjoint splits.",
        ),
    ] = None,
) -> None:
    """Sample Habitat-schema episodes from a houses file."""
    from r2f.eval.generate import make_episodes
    from r2f.eval.validation import parse_index_ranges

    _check(
        lambda: check_input_file(houses, "HOUSES", (".jsonl.gz", ".jsonl")),
        lambda: check_output_file(out, "--out", (".json.gz", ".json")),
        lambda: check_choice(task, "--task", ("objectnav", "vln")),
        lambda: check_count(per_house, "--per-house", 1, MAX_PER_HOUSE),
        lambda: check_count(seed, "--seed", 0),
        lambda: house_indices is None or parse_index_ranges(house_indices, "--houses"),
    )
    indices = None if house_indices is None else parse_index_ranges(house_indices, "--houses")
    try:
        eps = make_episodes(houses, out, task=task, per_house=per_house, seed=seed, houses=indices)  # type: ignore[arg-type]
    except (OSError, ValueError) as e:
        _fail(str(e))
    typer.echo(f"wrote {len(eps)} {task} episodes to {out}")


@episodes_app.command("view-points")
def episodes_view_points(
    episodes: Annotated[Path, typer.Argument(help="Episode file (.json.gz / .json) or folder.")],
    out: Annotated[Path, typer.Option(help="Output episode file (.json.gz) with view points.")],
    scenes_dir: ScenesDirOption = None,
) -> None:
    """Add Habitat view points to every goal of an episode file (goals named by object id), for
    the presets that score success by view points (habitat, authors_code)."""
    from r2f.eval.episodes import rebase_scene_ids, save_episodes
    from r2f.eval.view_points import add_view_points

    _check(
        lambda: _check_episodes_path(episodes, "EPISODES"),
        lambda: check_output_file(out, "--out", (".json.gz", ".json")),
        lambda: _check_dir(scenes_dir, "--scenes-dir"),
    )
    eps = _load_episodes(episodes)
    source = episodes if episodes.is_file() else episodes / "_"
    try:
        with_vps = add_view_points(eps, source, scenes_dir)
    except (OSError, ValueError) as e:
        _fail(str(e))
    if scenes_dir is None:  # scene ids are relative to the episode file: keep them pointing there
        with_vps = rebase_scene_ids(with_vps, source, out)
    save_episodes(with_vps, out)
    n = sum(len(getattr(g, "view_points", [])) for e in with_vps for g in e.goals)
    typer.echo(f"wrote {len(with_vps)} episodes with {n} view points to {out}")


@scene_app.command("show")
def scene_show(
    scene_ref: Annotated[str, typer.Argument(help="FILE.jsonl.gz#INDEX or a .json house.")],
    out: Annotated[Path, typer.Option(help="Output PNG.")] = Path("scene.png"),
) -> None:
    """Top-down picture of a house: walls, doors, labelled objects, navigable area."""
    from r2f.scene.procthor import load_scene
    from r2f.sim.navigation import NavGrid
    from r2f.viz.scene_plot import plot_scene_topdown

    _check(lambda: check_scene_ref(scene_ref), lambda: check_output_file(out, "--out", (".png",)))
    try:
        _check_house(scene_ref)
        scene = load_scene(scene_ref)
    except (OSError, ValueError) as e:
        _fail(str(e))
    plot_scene_topdown(scene, out, navgrid=NavGrid(scene))
    typer.echo(
        f"wrote {out} ({len(scene.objects)} objects, {len(scene.rooms)} rooms, "
        f"{scene.n_unknown_assets} unknown assets)"
    )


@app.command()
def render(
    scene_ref: Annotated[str, typer.Argument(help="FILE.jsonl.gz#INDEX or a .json house.")],
    out: Annotated[Path, typer.Option(help="Output folder for rgb.png, depth.png, semantic.png.")] = Path(
        "render"
    ),
) -> None:
    """Render RGB, depth and semantic images at the house's start pose."""
    from r2f.viz.scene_plot import render_views

    _check(lambda: check_scene_ref(scene_ref), lambda: check_output_dir(out))
    try:
        _check_house(scene_ref)
        paths = render_views(scene_ref, out)
    except (OSError, ValueError) as e:
        _fail(str(e))
    typer.echo(f"wrote {', '.join(str(p) for p in paths)}")


@app.command()
def parse(
    instructions: Annotated[
        list[str] | None,
        typer.Argument(
            help="Free-form instructions ('-' or none with --stdin: one per line of stdin).",
            show_default=False,
        ),
    ] = None,
    full: Annotated[bool, typer.Option(help="Every field of the parse (token spans, heads).")] = False,
    stdin: Annotated[bool, typer.Option("--stdin", help="Read one instruction per line from stdin.")] = False,
) -> None:
    """Show R2F-VLN's parse: target phrase, landmarks, relations. One instruction prints one JSON
    object; several (arguments or stdin lines, spaCy loaded once) print one JSON line each, with
    its ``instruction``."""
    from r2f.language.parser import InstructionParseError, parse_instruction

    texts = list(instructions or [])
    if texts == ["-"]:
        texts, stdin = [], True
    if stdin:
        if texts:
            _fail("give instructions as arguments or with --stdin, not both")
        texts = [line.strip() for line in sys.stdin if line.strip()]
    if not texts:
        _fail("no INSTRUCTION: give one or more, or --stdin")
    for i, text in enumerate(texts):
        if not text.strip():
            _fail(f"INSTRUCTION {i + 1} is empty" if len(texts) > 1 else "INSTRUCTION is empty")
    batch = len(texts) > 1 or stdin
    for text in texts:
        try:
            parsed = parse_instruction(text)
        except InstructionParseError as e:
            _fail(f"{text!r}: {e}" if batch else str(e))
        if full:
            out: dict[str, Any] = dataclasses.asdict(parsed)
        else:
            out = {
                "target": parsed.target.text,
                "landmarks": parsed.landmark_texts,
                "relations": [
                    [r.subject.text if r.subject else None, r.relation, r.anchor.text]
                    for r in parsed.relations
                ],
                "rule": parsed.rule,
                "fallback": parsed.fallback,
            }
        if batch:
            typer.echo(json.dumps({"instruction": text, **out}))
        else:
            typer.echo(json.dumps(out, indent=2) if full else json.dumps(out))


@bench_app.command("mapping")
def bench_mapping(
    as_json: Annotated[bool, typer.Option("--json", help="Last line is one JSON object.")] = False,
    frames: Annotated[int, typer.Option(help="Depth frames along the trajectory.")] = 120,
) -> None:
    """Occupancy integration vs OctoMap on the same frames; frontier extraction time."""
    _check(lambda: check_count(frames, "--frames", 1))
    from benchmarks.mapping import run_mapping_benchmark

    run_mapping_benchmark(frames=frames, as_json=as_json)


@bench_app.command("step")
def bench_step(
    as_json: Annotated[bool, typer.Option("--json", help="Last line is one JSON object.")] = False,
    seed: Annotated[int, typer.Option(help="Demo seed of the episode.")] = 0,
    max_steps: MaxStepsOption = None,
    episodes: Annotated[
        Path | None, typer.Option(help="Time an episode of this file instead of the demo episode.")
    ] = None,
    episode_id: Annotated[str | None, typer.Option(help="The episode of --episodes to time.")] = None,
    scene: SceneOption = None,
    policy: PolicyOption = None,
    preset: PresetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Median ms per step for each phase over a real episode (the demo's, or one of a file).

    ``episode_s`` is the episode's wall time from reset (scene load included) to STOP or the
    budget, with the models already loaded; ``total_s`` adds house generation and model loading.
    """
    from r2f.policy.registry import policy_names

    _check(
        lambda: check_count(seed, "--seed", 0),
        lambda: check_count(max_steps, "--max-steps", 1),
        lambda: check_choice(policy, "--policy", policy_names()),
        lambda: None if episodes is None else check_input_file(episodes, "--episodes", (".json.gz", ".json")),
    )
    t0 = time.perf_counter()
    cfg = _config(preset, config, set_, episodes=episodes, policy=policy, max_steps=max_steps, seed=seed)
    if episodes is None:
        from r2f.demo import run_demo

        record = run_demo(seed=seed, config=cfg, out_dir=None, gif=False, progress=False)
    else:
        if episode_id is None:
            _fail("--episodes needs --episode-id")
        chosen = _one_episode(_load_episodes(episodes), episode_id, scene, episodes)
        run = _runner_factory(cfg)()
        record = run(chosen)
    result: dict[str, Any] = {
        "steps": record["steps"],
        "episode_s": round(float(record["wall_s"]), 3),
        "total_s": round(time.perf_counter() - t0, 3),
    }
    result.update({f"{k}_ms": round(v, 3) for k, v in record["step_ms"].items()})
    for k, v in result.items():
        typer.echo(f"{k:>20}: {v}")
    if as_json:
        typer.echo(json.dumps(result))


@app.command()
def report(
    dirs: Annotated[list[Path], typer.Argument(help="Evaluation folders (the first is the baseline).")],
    out: Annotated[Path, typer.Option(help="Output HTML file.")] = Path("report.html"),
    episodes: Annotated[
        str | None, typer.Option(help="Episode file shown in the per-row r2f replay commands.")
    ] = None,
    resamples: Annotated[int, typer.Option(help="Bootstrap resamples.")] = 2000,
    seed: Annotated[int, typer.Option(help="Bootstrap seed.")] = 0,
) -> None:
    """One self-contained HTML page over evaluation folders (offline; plotly inlined)."""
    from r2f.report.html import ReportConfig, write_report
    from r2f.report.stats import BootstrapConfig

    try:
        boot = BootstrapConfig(n_resamples=resamples, seed=seed)
        config = ReportConfig(bootstrap=boot, episodes_file=episodes)
        path = write_report(dirs, out, config)
    except (OSError, ValueError) as e:
        _fail(str(e))
    typer.echo(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")


@app.command()
def compare(
    folders: Annotated[
        list[Path],
        typer.Argument(
            help="DIR_A DIR_B: the evaluation folders of run A (the baseline) and run B. More pairs "
            "(DIR_A2 DIR_B2 ...: the other parts of a split) are pooled with the first: episodes pair "
            "within each pair of folders.",
            show_default=False,
        ),
    ],
    json_out: Annotated[bool, typer.Option("--json", help="Print the comparison as JSON.")] = False,
    resamples: Annotated[int, typer.Option(help="Bootstrap resamples.")] = 2000,
    seed: Annotated[int, typer.Option(help="Bootstrap seed.")] = 0,
    common: Annotated[
        bool, typer.Option("--common", help="Compare only the episodes both folders hold.")
    ] = False,
) -> None:
    """Run B against run A on the same episodes: SR, SPL, paired 95% intervals of B - A, wins /
    losses / ties, outcome transitions and the most different episodes with their replay commands.
    Different episode sets are refused unless --common. Several pairs of folders are pooled."""
    import json

    from r2f.report.compare import CompareConfig, compare_folders, format_comparison
    from r2f.report.stats import BootstrapConfig

    if len(folders) < 2 or len(folders) % 2:
        _fail(f"give folders in pairs, DIR_A DIR_B [DIR_A2 DIR_B2 ...]; got {len(folders)}")
    names = [f"DIR_{side}{'' if i == 0 else i + 1}" for i in range(len(folders) // 2) for side in "AB"]
    _check(*(lambda f=f, n=n: _check_dir(f, n) for f, n in zip(folders, names, strict=True)))
    pairs = [(folders[i], folders[i + 1]) for i in range(0, len(folders), 2)]
    try:
        config = CompareConfig(
            bootstrap=BootstrapConfig(n_resamples=resamples, seed=seed), common_only=common
        )
        result = compare_folders(*pairs[0], config, more_pairs=pairs[1:])
    except (OSError, ValueError) as e:
        _fail(str(e))
    typer.echo(json.dumps(result, indent=2) if json_out else format_comparison(result))


@bag_app.command("export")
def bag_export(
    episodes: Annotated[Path, typer.Option(help="Episode file (Habitat objectnav / VLN json.gz).")],
    episode_id: Annotated[str, typer.Option(help="The episode to run and record.")],
    out: Annotated[Path, typer.Option(help="Bag folder to create.")],
    max_steps: MaxStepsOption = None,
    policy: PolicyOption = None,
    scenes_dir: Annotated[Path | None, typer.Option(help="Folder the scene ids are relative to.")] = None,
    storage: Annotated[str, typer.Option(help="mcap or sqlite3.")] = "mcap",
    compression: Annotated[
        str, typer.Option(help="zstd (mcap: compressed chunks; sqlite3: compressed messages) or none.")
    ] = "zstd",
    rgb_format: Annotated[
        str, typer.Option(help="png (lossless sensor_msgs/CompressedImage on RGB_TOPIC/compressed) or raw.")
    ] = "png",
    scene: SceneOption = None,
    preset: PresetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Run an episode and record what its agent integrated as a ROS 2 bag."""
    from r2f.ros.bag import BagRunConfig, export_episode

    _check(
        lambda: check_choice(storage, "--storage", ("mcap", "sqlite3")),
        lambda: check_choice(compression, "--compression", ("zstd", "none")),
        lambda: check_choice(rgb_format, "--rgb-format", ("png", "raw")),
    )
    eps = [_one_episode(_load_episodes(episodes), episode_id, scene, episodes)]
    cfg = _config(
        preset, config, set_, episodes=episodes, scenes_dir=scenes_dir, policy=policy, max_steps=max_steps
    )
    factory = _runner_factory(cfg)
    try:
        record, _ = export_episode(
            factory,
            eps[0],
            out,
            BagRunConfig(storage=storage, compression=compression, rgb_format=rgb_format),
        )
    except ValueError as e:
        _fail(str(e))
    typer.echo(f"wrote {out} ({record['steps']} frames, query={eps[0].query!r})")


@bag_app.command("run")
def bag_run(
    bag: Annotated[Path, typer.Argument(help="A ROS 2 bag folder (mcap or sqlite3).")],
    query: Annotated[str | None, typer.Option(help="What to look for (default: the bag's query).")] = None,
    out: Annotated[Path, typer.Option(help="Output folder (bag_run.json, topdown.png).")] = Path(
        "out/bag_run"
    ),
    topics: Annotated[
        list[str] | None, typer.Option(help="key=/topic overrides of r2f.ros.bag.BagTopics (topics, frames).")
    ] = None,
    encoder: Annotated[str, typer.Option(help="label (needs semantic topics), naradio, naclip.")] = "label",
    rerun: Annotated[Path | None, typer.Option(help="Also write a Rerun recording (FILE.rrd).")] = None,
) -> None:
    """Feed a bag through the world model, open loop: map, scored frontiers, detections, goal pose."""
    from r2f.ros.bag import BagRunConfig, BagTopics, iter_topic_overrides, run_bag_to_folder

    try:
        names = BagTopics().with_overrides(dict(iter_topic_overrides(topics or [])))
        result = run_bag_to_folder(bag, out, query, BagRunConfig(topics=names, encoder=encoder), rerun=rerun)
    except (OSError, ValueError) as e:
        _fail(str(e))
    goal = result.summary["goal"]
    typer.echo(
        f"query={result.query!r} frames={result.summary['frames']} "
        f"regions={len(result.summary['frontier_regions'])} detections={len(result.summary['detections'])} "
        f"goal={None if goal is None else goal['source']} wrote {out / 'bag_run.json'}"
    )


@bench_app.command("perception")
def bench_perception(
    episodes: Annotated[Path, typer.Option(help="Episode file whose paths the frames are taken along.")],
    as_json: Annotated[bool, typer.Option("--json", help="Last line is one JSON object.")] = False,
    limit: Annotated[int | None, typer.Option(help="First N episodes only.")] = None,
    spacing: Annotated[float, typer.Option(help="Metres between frame positions along a path.")] = 0.5,
    views: Annotated[int, typer.Option(help="Headings per position (along the path, then around).")] = 3,
    preset: PresetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """The encoder's error statistics along the episodes' shortest paths: IoU per target category
    and mIoU, the goal detector's precision and recall at tau_g, instance recall by distance,
    false-positive blobs per 100 frames, the look-alike share of false-positive pixels
    (e.g. --set agent.encoder.noise.level=realistic)."""
    _check(
        lambda: check_input_file(episodes, "--episodes", (".json.gz", ".json")),
        lambda: check_count(limit, "--limit", 1),
        lambda: check_count(views, "--views", 1),
    )
    if not (math.isfinite(spacing) and spacing > 0):
        _fail(f"--spacing must be a positive number of metres, got {spacing}")
    cfg = _config(preset, config, set_, episodes=episodes)
    chosen = _load_episodes(episodes)[:limit]
    if not chosen:
        _fail(f"{episodes} holds no episodes")
    from benchmarks.output import write_result
    from benchmarks.perception import run_perception_benchmark

    _runner_factory(cfg)  # a missing encoder or bad name fails here, before any frame
    result = run_perception_benchmark(cfg, chosen, spacing=spacing, views=views)
    if as_json:
        write_result(result, as_json=True)
        return
    flat = {k: v for k, v in result.items() if k not in ("per_category", "params")}
    write_result(flat, as_json=False)
    for name, row in result["per_category"].items():
        typer.echo(f"  {name:<10} " + "  ".join(f"{k} {_fmt(v)}" for k, v in row.items()))


def _fmt(v: Any) -> str:
    return "-" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)


@bench_app.command("startup")
def bench_startup(
    as_json: Annotated[bool, typer.Option("--json", help="Last line is one JSON object.")] = False,
    repeat: Annotated[int, typer.Option(help="Warm runs (fresh processes) to take the median of.")] = 3,
    cold: Annotated[bool, typer.Option(help="First one run on an empty embedding cache.")] = False,
) -> None:
    """Seconds from a fresh ``r2f demo`` process to its first step: import, build, reset, first step."""
    from benchmarks.startup import run_startup_benchmark

    run_startup_benchmark(repeat=repeat, cold=cold, as_json=as_json)


@bench_app.command("eval")
def bench_eval(
    episodes: Annotated[Path, typer.Option(help="Episode file to run.")],
    as_json: Annotated[bool, typer.Option("--json", help="Last line is one JSON object.")] = False,
    limit: Annotated[int | None, typer.Option(help="First N episodes only.")] = None,
    compare_threads: Annotated[bool, typer.Option(help="Also 2 workers with all threads each.")] = False,
) -> None:
    """Evaluation throughput (episodes/min) with 1 and 2 workers, per-stage time, pool overhead."""
    from benchmarks.throughput import run_throughput_benchmark

    run_throughput_benchmark(str(episodes), limit, compare_threads=compare_threads, as_json=as_json)


def _load_episodes(path: Path) -> list[Episode]:
    from r2f.eval.episodes import load_episodes

    try:
        return load_episodes(path)
    except (OSError, ValueError) as e:
        _fail(str(e))


def _config(
    preset: str | None, config: Path | None, sets: list[str] | None, **shortcuts: Any
) -> ExperimentConfig:
    """The resolved configuration of a command: preset, --config file, short options, --set."""
    from r2f.config import ConfigError, compose

    try:
        return compose(preset, config, sets or (), shortcuts)
    except ConfigError as e:
        _fail(str(e))


def _episodes_file(config: ExperimentConfig) -> Path:
    """The configuration's episode file (``run.episodes``), which must exist."""
    if config.run.episodes is None:
        _fail("no episode file: give --episodes FILE (or run.episodes in --config)")
    path = Path(config.run.episodes)
    _check(lambda: _check_episodes_path(path, "run.episodes"))
    return path


def _runner_factory(config: ExperimentConfig) -> EpisodeRunnerFactory:
    from r2f.experiment import EpisodeRunnerFactory

    factory = EpisodeRunnerFactory(config)
    try:
        factory.check()
    except ValueError as e:
        _fail(str(e))
    return factory


def _check_episodes_path(path: Path, flag: str) -> None:
    """An episode file, or a folder of them (Habitat's ``content/``)."""
    if not path.is_dir():
        check_input_file(path, flag, (".json.gz", ".json"))


def _check_dir(path: Path | None, flag: str) -> None:
    if path is not None and not path.is_dir():
        raise UsageError(f"{flag} {path} is not an existing folder")


def _check_house(scene_ref: str) -> None:
    """The house of a scene ref is within the plausibility bounds (before building any grid)."""
    from r2f.eval.validation import check_house_bounds
    from r2f.scene.procthor import read_house

    house, source = read_house(scene_ref)
    check_house_bounds(house, source)


if __name__ == "__main__":  # pragma: no cover
    app()
