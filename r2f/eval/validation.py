"""Up-front checks of command-line inputs, houses and episodes: one clear error, before any work.

Two kinds of error:

* :class:`UsageError` (a ``ValueError``): a bad argument (count, range, name,
  path, scene reference). The CLI prints its message on one line and exits 2.
* ``ValueError`` naming the house or episode: a house or episode that is not
  physically plausible (:class:`PlausibilityConfig`): a coordinate or an extent
  beyond the bounds, an episode whose category is not in its house, or whose
  stored geodesic distance disagrees with the one the simulator computes.

The Python API runs the same house and episode checks:
:func:`load_plausible_scene` is the scene loader of
:class:`r2f.experiment.EpisodeRunnerFactory`, and the episode loop calls
:func:`check_episode_geodesic` before the first step.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from r2f.checks import Checked, ranged
from r2f.types import Episode

__all__ = [
    "PlausibilityConfig",
    "UsageError",
    "check_choice",
    "check_count",
    "check_episode_geodesic",
    "check_episodes_preflight",
    "check_house_bounds",
    "check_input_file",
    "check_output_dir",
    "check_output_file",
    "check_range",
    "check_scene_ref",
    "check_view_points",
    "house_object_ids",
    "house_object_types",
    "load_plausible_scene",
    "parse_index_ranges",
]


class UsageError(ValueError):
    """A bad command-line argument (the CLI exits 2 with this message)."""


@dataclass(frozen=True)
class PlausibilityConfig(Checked):
    """Bounds a house or an episode must meet to be evaluated."""

    max_abs_coordinate_m: float = ranged(1000.0, gt=0.0, le=1e6)
    """No coordinate of a house (rooms, walls, doors, objects) may lie further than this from the
    origin (m). Real houses span tens of metres; 1 km rejects corrupt values (1e9) long before
    the rasterised grids would need absurd memory."""
    max_extent_m: float = ranged(300.0, gt=0.0, le=1e6)
    """Largest side of the bounding box of the house's world-frame points (m). Houses span
    tens of metres (the 120 shared ProcTHOR houses at most 32.2 m); 300 m leaves a wide
    margin while bounding the navigation grid (5 cm cells, ``NavConfig.resolution``) to
    6000 x 6000 = 36 M cells."""
    geodesic_abs_tolerance_m: float = ranged(0.5, ge=0.0, le=1e6)
    """A stored ``info["geodesic_distance"]`` may differ from the simulator's L* by this much (m)
    plus :attr:`geodesic_rel_tolerance` of L*. The project's generator stores the simulator's own
    L* (identical on the baseline files); the margin admits episodes made with another grid
    resolution or simulator version, while a stale or foreign episode is off by metres."""
    geodesic_rel_tolerance: float = ranged(0.1, ge=0.0, le=100.0)
    """Relative part of the geodesic tolerance (fraction of the simulator's L*)."""


# --------------------------------------------------------------------------- arguments


def check_count(value: int | None, flag: str, minimum: int = 1, maximum: int | None = None) -> None:
    """``value`` (when given) is an integer in ``[minimum, maximum]``."""
    if value is None:
        return
    if value < minimum or (maximum is not None and value > maximum):
        want = f">= {minimum}" if maximum is None else f"between {minimum} and {maximum}"
        raise UsageError(f"{flag} must be {want}, got {value}")


def check_range(value: float, flag: str, low: float, high: float) -> None:
    """``low <= value <= high`` (and finite)."""
    if not (math.isfinite(value) and low <= value <= high):
        raise UsageError(f"{flag} must be between {low} and {high}, got {value}")


def check_choice(value: str | None, flag: str, choices: Iterable[str]) -> None:
    """``value`` (when given) is one of ``choices``."""
    options = tuple(choices)
    if value is not None and value not in options:
        raise UsageError(f"{flag} must be one of {', '.join(options)}; got {value!r}")


def parse_index_ranges(text: str, flag: str) -> list[int]:
    """Indices named by comma-separated half-open ranges ``START:END`` or single indices, e.g.
    ``"0:70,100:128"`` (in the given order, each index once)."""
    out: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        try:
            if ":" in part:
                a, b = (int(x) for x in part.split(":"))
            else:
                a = int(part)
                b = a + 1
        except ValueError:
            raise UsageError(f"{flag}: {part!r} is not START:END or an index (e.g. 0:70,100:128)") from None
        if a < 0 or b <= a:
            raise UsageError(f"{flag}: range {part!r} must satisfy 0 <= START < END")
        out.extend(i for i in range(a, b) if i not in out)
    return out


def _suffix_ok(path: Path, suffixes: Sequence[str]) -> bool:
    name = path.name.lower()
    return any(name.endswith(s) for s in suffixes)


def check_input_file(path: Path, flag: str, suffixes: Sequence[str] = ()) -> None:
    """``path`` is an existing, readable file (ending in one of ``suffixes`` when given)."""
    if not path.exists():
        raise UsageError(f"{flag} {path} does not exist")
    if path.is_dir():
        raise UsageError(f"{flag} {path} is a directory, expected a file")
    if not path.is_file():  # a FIFO or a device would block the reader, or never end
        raise UsageError(f"{flag} {path} is not a regular file; give a file")
    if not os.access(path, os.R_OK):
        raise UsageError(f"{flag} {path} is not readable")
    if suffixes and not _suffix_ok(path, suffixes):
        raise UsageError(f"{flag} {path} must end in {' or '.join(suffixes)}")


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_writable_dir(d: Path, flag: str, target: Path) -> None:
    if not d.is_dir():
        raise UsageError(f"{flag} {target}: {d} is a file, not a folder")
    if not os.access(d, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {target}: {d} is not writable")
    try:  # os.access trusts mode bits; a read-only mount or an ACL can still refuse
        with tempfile.TemporaryFile(dir=d):
            pass
    except OSError as e:
        raise UsageError(f"{flag} {target}: cannot write in {d} ({e.strerror})") from None


def check_output_dir(path: Path, flag: str = "--out") -> None:
    """``path`` is a folder, or can be created as one, and is writable."""
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path} is a file, expected a folder")
    _check_writable_dir(_nearest_existing(path), flag, path)


def check_output_file(path: Path, flag: str = "--out", suffixes: Sequence[str] = ()) -> None:
    """``path`` can be written as a file (not a folder; its folder writable; suffix when given)."""
    if path.is_dir():
        raise UsageError(f"{flag} {path} is a folder, expected a file name")
    if suffixes and not _suffix_ok(path, suffixes):
        raise UsageError(f"{flag} {path} must end in {' or '.join(suffixes)}")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{flag} {path} exists and is not writable")
    _check_writable_dir(_nearest_existing(path.parent), flag, path)


HOUSE_FILE_SUFFIXES = (".jsonl.gz", ".jsonl")
SINGLE_HOUSE_SUFFIXES = (".json", ".json.gz")


def check_scene_ref(ref: str, flag: str = "SCENE_REF") -> None:
    """``FILE.jsonl[.gz]#INDEX`` with INDEX in range, or an existing ``.json[.gz]`` house file."""
    from r2f.scene.procthor import count_houses, split_scene_ref

    try:
        path, index = split_scene_ref(ref)
    except ValueError as e:
        raise UsageError(f"{flag}: {e}") from None
    if path.is_dir():
        raise UsageError(f"{flag} {ref!r} is a directory; expected FILE.jsonl.gz#INDEX or a .json house")
    if not path.exists():
        raise UsageError(f"{flag} {ref!r}: {path} does not exist")
    if _suffix_ok(path, HOUSE_FILE_SUFFIXES):
        try:
            n = count_houses(path)
        except ValueError as e:
            raise UsageError(f"{flag} {ref!r}: {e}") from None
        if index is None:
            raise UsageError(f"{flag} {ref!r}: name the house with #INDEX (0 to {n - 1}), e.g. {path}#0")
        if index >= n:
            raise UsageError(f"{flag} {ref!r}: index {index} out of range (the file has {n} houses)")
    elif _suffix_ok(path, SINGLE_HOUSE_SUFFIXES):
        if index not in (None, 0):
            raise UsageError(f"{flag} {ref!r}: a .json file holds one house; drop #{index}")
    else:
        raise UsageError(
            f"{flag} {ref!r}: expected FILE.jsonl.gz#INDEX, FILE.jsonl#INDEX or a .json / .json.gz house"
        )


# --------------------------------------------------------------------------- houses


def _points(v: Any, where: str) -> Iterator[tuple[str, float, float]]:
    """Every ``{"x", "z"}`` point of a house (nested anywhere), with its JSON path."""
    if isinstance(v, dict):
        x, z = v.get("x"), v.get("z")
        if isinstance(x, int | float) and isinstance(z, int | float) and not isinstance(x, bool):
            yield where, float(x), float(z)
        for k, item in v.items():
            if isinstance(item, dict | list):
                yield from _points(item, f"{where}.{k}" if where else str(k))
    elif isinstance(v, list):
        for i, item in enumerate(v):
            yield from _points(item, f"{where}[{i}]")


def _coordinates(v: Any, where: str) -> Iterator[tuple[str, float]]:
    """Every number of a house under a key ``x``, ``y`` or ``z`` (points, heights, sizes), and
    every non-finite number anywhere, with its JSON path."""
    items = v.items() if isinstance(v, dict) else enumerate(v) if isinstance(v, list) else ()
    for k, item in items:
        path = f"{where}[{k}]" if isinstance(k, int) else f"{where}.{k}" if where else str(k)
        if isinstance(item, float | int) and not isinstance(item, bool):
            value = float(item) if abs(item) < 1e308 else math.inf  # JSON ints have no size limit
            if k in ("x", "y", "z") or not math.isfinite(value):
                yield path, value
        elif isinstance(item, dict | list):
            yield from _coordinates(item, path)


_WORLD_POINT = re.compile(r"(\.position|floorPolygon\[\d+\]|^walls\[\d+\]\.polygon\[\d+\])$")
"""JSON paths of the points of a ProcTHOR house given in world coordinates."""


def check_house_bounds(house: dict[str, Any], where: str, config: PlausibilityConfig | None = None) -> None:
    """A ProcTHOR-schema house's coordinates and floor extent are within :class:`PlausibilityConfig`.

    Raises:
        ValueError: naming ``where``, the JSON path of the first offending point and the bound.
    """
    cfg = config or PlausibilityConfig()
    lim = cfg.max_abs_coordinate_m
    for path, value in _coordinates(house, ""):
        if not abs(value) <= lim:  # also catches nan; heights (y) and sizes count as well
            raise ValueError(
                f"{where}: {path} = {value:g} is beyond the plausible +-{lim:g} m "
                "(PlausibilityConfig.max_abs_coordinate_m)"
            )
    # The extent counts world-frame points only: rotations are angles, and door / window
    # ``holePolygon`` / ``assetPosition`` are offsets along their wall.
    pts = [(x, z) for path, x, z in _points(house, "") if _WORLD_POINT.search(path)]
    if pts:
        xs, zs = [p[0] for p in pts], [p[1] for p in pts]
        extent = max(max(xs) - min(xs), max(zs) - min(zs))
        if extent > cfg.max_extent_m:
            raise ValueError(
                f"{where}: the house spans {extent:g} m, more than the plausible {cfg.max_extent_m:g} m "
                "(PlausibilityConfig.max_extent_m)"
            )


def house_object_ids(house: dict[str, Any]) -> set[str]:
    """The ``id`` of every object of a house, children included."""
    out: set[str] = set()
    stack = list(house.get("objects", []) or [])
    while stack:
        o = stack.pop()
        if isinstance(o, dict):
            if o.get("id") is not None:
                out.add(str(o["id"]))
            stack += list(o.get("children", []) or [])
    return out


def house_object_types(house: dict[str, Any]) -> set[str]:
    """Object type of every object of a house, children included: the asset database's type of
    its ``assetId`` (as the scene loader reads it), else its own ``objectType``."""
    from r2f.scene.assets import load_asset_database

    db = load_asset_database()
    out: set[str] = set()
    stack = list(house.get("objects", []) or [])
    while stack:
        o = stack.pop()
        if isinstance(o, dict):
            info = db.get(str(o.get("assetId")))
            if info is not None:
                out.add(info.object_type)
            elif isinstance(o.get("objectType"), str):
                out.add(o["objectType"])
            stack += list(o.get("children", []) or [])
    return out


def _category_present(category: str, object_types: set[str]) -> bool:
    from r2f.eval.generate import EpisodeGenConfig

    cfg = EpisodeGenConfig()
    want = category.lower().replace(" ", "")
    return any(cfg.category_of(t) == category or t.lower().replace(" ", "") == want for t in object_types)


def load_plausible_scene(ref: str, scene_config: Any = None, config: PlausibilityConfig | None = None) -> Any:
    """:func:`r2f.scene.procthor.load_scene` after :func:`check_house_bounds` on the raw house."""
    from r2f.scene.procthor import house_to_scene, read_house, split_scene_ref

    house, source = read_house(ref)
    path, index = split_scene_ref(ref)
    label = f"{path}, line {(index or 0) + 1} (index {index or 0})" if index is not None else source
    check_house_bounds(house, label, config)
    return house_to_scene(house, source, config=scene_config, label=label)


# --------------------------------------------------------------------------- episodes


def check_episodes_preflight(
    episodes: Sequence[Episode],
    episodes_file: str | os.PathLike[str] | None,
    scenes_dir: str | os.PathLike[str] | None,
    config: PlausibilityConfig | None = None,
) -> None:
    """Before a run: every scene resolves, loads as JSON, is within the bounds and holds its
    episodes' categories. Each distinct house is read once (no simulator is built).

    Raises:
        ValueError: naming the episode, its scene and the problem.
    """
    from r2f.eval.episodes import resolve_scene_ref
    from r2f.scene.procthor import read_house

    cfg = config or PlausibilityConfig()
    types_of: dict[str, set[str]] = {}
    ids_of: dict[str, set[str]] = {}
    for e in episodes:
        what = f"episode {e.episode_id!r} (scene {e.scene_id!r})"
        points = [("start_position", e.start_position)] + [
            (f"goal {g.object_id!r}", g.position) for g in e.goals
        ]
        for name, p in points:
            if not all(math.isfinite(float(v)) and abs(float(v)) <= cfg.max_abs_coordinate_m for v in p):
                raise ValueError(
                    f"{what}: {name} {[float(v) for v in p]} is beyond the plausible "
                    f"+-{cfg.max_abs_coordinate_m:g} m (PlausibilityConfig.max_abs_coordinate_m)"
                )
        try:
            ref = resolve_scene_ref(e.scene_id, episodes_file, scenes_dir)
            if ref not in types_of:
                house, source = read_house(ref)
                check_house_bounds(house, source, config)
                types_of[ref] = house_object_types(house)
                ids_of[ref] = house_object_ids(house)
        except ValueError as err:
            raise ValueError(f"{what}: {err}") from None
        named = [str(g.object_id) for g in e.goals if g.object_id not in (None, "")]
        if named:  # open vocabulary: goals named by the house's object ids need no category list
            absent = [i for i in named if i not in ids_of[ref]]
            if absent:
                raise ValueError(f"{what}: its goal object {absent[0]!r} is not an object of the house")
            continue
        kind = "target category" if e.instruction_text is not None else "category"
        goal_types = {e.object_category}
        if e.instruction_text is not None:  # a VLN target may be named by its goal's category
            goal_types |= {g.object_category for g in e.goals}
        if not any(_category_present(c, types_of[ref]) for c in goal_types):
            raise ValueError(f"{what}: its {kind} {e.object_category!r} is not in the house")


def check_view_points(
    episodes: Sequence[Episode], success_mode: str, episodes_file: str | os.PathLike[str] | None
) -> None:
    """Success by view points (``metrics.success_mode='view_points'``: the presets ``habitat`` and
    ``authors_code``) needs view points on every episode's goals: checked before the first one.

    Raises:
        UsageError: naming how many episodes lack them and the two fixes.
    """
    if success_mode != "view_points":
        return
    lacking = [e for e in episodes if not any(getattr(g, "view_points", None) for g in e.goals)]
    if lacking:
        name = episodes_file if episodes_file is not None else "FILE"
        raise UsageError(
            f"{name}: {len(lacking)} of {len(episodes)} episodes (first: {lacking[0].episode_id!r}) "
            "have goals without view points, which metrics.success_mode=view_points needs; add them "
            f"with 'r2f episodes view-points {name} --out NEW.json.gz' (or score by goal centres: "
            "--set metrics.success_mode=planar)"
        )


def check_episode_geodesic(
    episode: Episode,
    optimal_path_length: float,
    config: PlausibilityConfig | None = None,
    success_mode: str = "planar",
) -> None:
    """The episode's stored ``info["geodesic_distance"]`` (if any) matches the simulator's L*.

    With ``success_mode="view_points"`` L* is the distance to the nearest view point: it is
    compared with ``info["view_point_geodesic_distance"]`` when the file has it (the project's
    generator stores both), else with ``geodesic_distance`` (Habitat's files store that one).

    Raises:
        ValueError: when they differ by more than the tolerance of :class:`PlausibilityConfig`.
    """
    cfg = config or PlausibilityConfig()
    info = episode.info if isinstance(episode.info, dict) else {}
    key = "geodesic_distance"
    if success_mode == "view_points" and "view_point_geodesic_distance" in info:
        key = "view_point_geodesic_distance"
    stored = info.get(key)
    if stored is None:
        return
    stored = float(stored)
    ok = math.isfinite(optimal_path_length) and abs(stored - optimal_path_length) <= (
        cfg.geodesic_abs_tolerance_m + cfg.geodesic_rel_tolerance * optimal_path_length
    )
    if not ok:
        raise ValueError(
            f"episode {episode.episode_id!r} (scene {episode.scene_id!r}): stored geodesic distance "
            f"{stored:.2f} m disagrees with the simulator's {optimal_path_length:.2f} m (tolerance "
            f"{cfg.geodesic_abs_tolerance_m:g} m + {cfg.geodesic_rel_tolerance:.0%}, PlausibilityConfig)"
        )
