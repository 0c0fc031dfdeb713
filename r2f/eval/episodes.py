"""ObjectNav / VLN episode files in the Habitat schema (``.json.gz`` or ``.json``).

ObjectNav (Habitat ``objectnav_hm3d_v1``)::

    {"episodes": [{"episode_id", "scene_id", "start_position": [x, y, z],
                   "start_rotation": [x, y, z, w], "object_category",
                   "info": {"geodesic_distance", "euclidean_distance",
                            "closest_goal_object_id"}}],
     "goals_by_category": {"<basename(scene_id)>_<category>":
                           [{"object_id", "object_name", "object_category",
                             "position": [x, y, z],
                             "view_points": [{"agent_state": {"position": [x, y, z],
                                                              "rotation": [x, y, z, w]},
                                              "iou": share of the image}]}]},
     "category_to_task_category_id": {"<category>": int},
     "category_to_scene_annotation_category_id": {"<category>": int}}

``object_name`` may be ``null`` (habitat-lab declares it optional). The category maps are
written (ids index the generator's category list: ProcTHOR houses have no numeric category
annotation of their own) and not needed for reading.

VLN (VLN-Game ``vlobjectnav_hm3d_v4``) adds ``instruction_text`` per episode and
keys the goals of each episode by ``<scene_id>_<episode_id>`` (one goal
instance). The reader accepts the full ``scene_id`` or its basename in either
kind of key.

``scene_id`` is ``<houses file>#<zero-based line index>`` (or a plain scene
path); :func:`resolve_scene_ref` turns it into a loadable reference.

Every structural problem raises :class:`EpisodeFileError`, which names the
file, the episode index and the field.
"""

from __future__ import annotations

import gzip
import json
import logging
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from r2f.files import InputFileError, atomic_write, read_bounded
from r2f.types import Episode, Goal

log = logging.getLogger(__name__)

Task = Literal["objectnav", "vln"]

__all__ = [
    "EpisodeFileError",
    "GoalWithViewPoints",
    "ViewPoint",
    "episodes_to_dict",
    "goal_key",
    "load_episodes",
    "parse_episodes",
    "rebase_scene_ids",
    "resolve_scene_ref",
    "save_episodes",
    "select_episodes",
]


class EpisodeFileError(ValueError):
    """A corrupt or malformed episode file.

    Attributes:
        path: the episode file.
        episode_index: zero-based index in ``"episodes"`` (``None`` for file-level problems).
        field: the offending field (``None`` when the whole file is unreadable).
        line: line number in the decoded JSON text for JSON syntax errors.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        message: str,
        *,
        episode_index: int | None = None,
        field: str | None = None,
        line: int | None = None,
    ) -> None:
        self.path = str(path)
        self.episode_index = episode_index
        self.field = field
        self.line = line
        where = self.path
        if line is not None:
            where += f":{line}"
        if episode_index is not None:
            where += f": episode {episode_index}"
        if field is not None:
            where += f": field '{field}'"
        super().__init__(f"{where}: {message}")


@dataclass
class ViewPoint:
    """A Habitat goal view point: an agent pose from which the goal is visible.

    Attributes:
        position: (3,) agent base position.
        rotation: (4,) quaternion x, y, z, w.
        iou: visible fraction of the object from this pose (Habitat's ``iou``).
    """

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    iou: float = 0.0


@dataclass
class GoalWithViewPoints(Goal):
    """A :class:`~r2f.types.Goal` that also carries Habitat ``view_points``."""

    view_points: list[ViewPoint] = field(default_factory=list)

    def view_point_positions(self) -> NDArray[np.float64]:
        """(N, 3) view point positions (N may be 0)."""
        if not self.view_points:
            return np.zeros((0, 3))
        return np.stack([vp.position for vp in self.view_points])


# --------------------------------------------------------------------------- scene refs


def resolve_scene_ref(
    scene_id: str,
    episode_file: str | os.PathLike[str] | None = None,
    scenes_dir: str | os.PathLike[str] | None = None,
) -> str:
    """Turn an episode's ``scene_id`` into a loadable scene reference.

    ``scene_id`` is ``<path>#<index>`` (a line of a houses ``.jsonl[.gz]``) or a
    plain path. A relative path is resolved against ``scenes_dir`` when given
    (falling back to ``scenes_dir/basename(path)`` when the full relative path
    does not exist there), else against the episode file's folder, else kept
    as is. The ``#<index>`` suffix is kept.

    Raises:
        ValueError: if the index after ``#`` is not a non-negative integer.
    """
    path, sep, index = scene_id.rpartition("#") if "#" in scene_id else (scene_id, "", "")
    if sep:
        if not index.isdigit():
            raise ValueError(f"scene_id {scene_id!r}: line index after '#' must be a non-negative integer")
    if not path:
        raise ValueError(f"scene_id {scene_id!r} has no path")
    p = Path(path)
    if not p.is_absolute():
        if scenes_dir is not None:
            candidate = Path(scenes_dir) / p
            if not candidate.exists() and (Path(scenes_dir) / p.name).exists():
                candidate = Path(scenes_dir) / p.name
            p = candidate
        elif episode_file is not None:  # a folder of episode files (``content/``) is their folder
            base = Path(episode_file)
            p = (base if base.is_dir() else base.parent) / p
    return f"{p}#{index}" if sep else str(p)


def rebase_scene_ids(
    episodes: Sequence[Episode], from_file: str | os.PathLike[str], to_file: str | os.PathLike[str]
) -> list[Episode]:
    """``episodes`` of ``from_file`` with relative scene paths rewritten relative to
    ``to_file``'s folder, so that the same houses load from a file written elsewhere."""
    from dataclasses import replace

    out: list[Episode] = []
    for e in episodes:
        path, sep, index = e.scene_id.rpartition("#") if "#" in e.scene_id else (e.scene_id, "", "")
        if Path(path).is_absolute():
            out.append(e)
            continue
        target = (Path(from_file).parent / path).resolve()
        rel = Path(os.path.relpath(target, Path(to_file).resolve().parent)).as_posix()
        out.append(replace(e, scene_id=f"{rel}{sep}{index}"))
    return out


def _scene_basename(scene_id: str) -> str:
    return os.path.basename(scene_id)


def goal_key(episode: Episode, task: Task) -> str:
    """The ``goals_by_category`` key this module writes for ``episode``."""
    if task == "vln":
        return f"{episode.scene_id}_{episode.episode_id}"
    return f"{_scene_basename(episode.scene_id)}_{episode.object_category}"


# --------------------------------------------------------------------------- reading


def _read_text(path: Path) -> str:
    try:
        raw = read_bounded(path, what="episode file")  # gzip inflated in chunks, up to a size limit
    except InputFileError as e:
        raise EpisodeFileError(path, e.problem) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise EpisodeFileError(path, f"not UTF-8 text: {e}") from e


class _Ctx:
    """Where we are in the file, for error messages."""

    def __init__(self, path: Path, index: int | None = None) -> None:
        self.path = path
        self.index = index

    def error(self, fld: str, message: str) -> EpisodeFileError:
        return EpisodeFileError(self.path, message, episode_index=self.index, field=fld)


def _get(d: dict[str, Any], key: str, ctx: _Ctx, prefix: str = "") -> Any:
    if key not in d:
        raise ctx.error(f"{prefix}{key}", "missing")
    return d[key]


def _vector(value: Any, n: int, ctx: _Ctx, fld: str) -> NDArray[np.float64]:
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise ctx.error(fld, f"expected a list of {n} numbers, got {value!r}")
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ctx.error(fld, f"non-finite value in {value!r}")
    return arr


def _string(value: Any, ctx: _Ctx, fld: str, *, allow_int: bool = False) -> str:
    if isinstance(value, str):
        if not value and not allow_int:
            raise ctx.error(fld, "empty string")
        return value
    if allow_int and isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    kind = "a string or integer" if allow_int else "a string"
    raise ctx.error(fld, f"expected {kind}, got {type(value).__name__} {value!r}")


def _parse_goal(g: Any, ctx: _Ctx, fld: str, default_category: str) -> Goal:
    if not isinstance(g, dict):
        raise ctx.error(fld, f"expected an object, got {type(g).__name__}")
    object_id = _string(_get(g, "object_id", ctx, fld + "."), ctx, fld + ".object_id", allow_int=True)
    position = _vector(_get(g, "position", ctx, fld + "."), 3, ctx, fld + ".position")
    category = _string(g.get("object_category", default_category), ctx, fld + ".object_category")
    name = g.get("object_name")
    if name is None:
        name = ""
    if not isinstance(name, str):
        raise ctx.error(fld + ".object_name", f"expected a string, got {type(name).__name__}")
    vps_raw = g.get("view_points")
    if vps_raw is None:
        return Goal(object_id, name, category, position)
    if not isinstance(vps_raw, list):
        raise ctx.error(fld + ".view_points", f"expected a list, got {type(vps_raw).__name__}")
    vps: list[ViewPoint] = []
    for k, vp in enumerate(vps_raw):
        vf = f"{fld}.view_points[{k}]"
        if not isinstance(vp, dict):
            raise ctx.error(vf, f"expected an object, got {type(vp).__name__}")
        state = vp.get("agent_state", vp)
        if not isinstance(state, dict):
            raise ctx.error(vf + ".agent_state", "expected an object")
        pos_raw = _get(state, "position", ctx, vf + ".agent_state.")
        pos = _vector(pos_raw, 3, ctx, vf + ".agent_state.position")
        rot_raw = state.get("rotation", [0.0, 0.0, 0.0, 1.0])
        rot = _vector(rot_raw, 4, ctx, vf + ".agent_state.rotation")
        iou = vp.get("iou", 0.0)
        if not isinstance(iou, int | float) or isinstance(iou, bool) or not math.isfinite(iou):
            raise ctx.error(vf + ".iou", f"expected a finite number, got {iou!r}")
        vps.append(ViewPoint(pos, rot, float(iou)))
    return GoalWithViewPoints(object_id, name, category, position, vps)


def _lookup_goals(
    goals_by_category: dict[str, Any], keys: Sequence[str], ctx: _Ctx, category: str
) -> list[Goal]:
    for key in keys:
        if key in goals_by_category:
            raw = goals_by_category[key]
            fld = f"goals_by_category[{key!r}]"
            if not isinstance(raw, list) or not raw:
                raise ctx.error(fld, "expected a non-empty list of goals")
            return [_parse_goal(g, ctx, f"{fld}[{k}]", category) for k, g in enumerate(raw)]
    raise ctx.error(
        "goals_by_category", f"no goals for this episode (looked for keys {', '.join(map(repr, keys))})"
    )


def parse_episodes(data: Any, path: str | os.PathLike[str] = "<memory>") -> list[Episode]:
    """Episodes (goals attached) from an already decoded episode-file dict.

    VLN episodes are recognised per episode by an ``instruction_text`` field.

    Raises:
        EpisodeFileError: naming ``path``, the episode index and the field.
    """
    p = Path(path)
    top = _Ctx(p)
    if not isinstance(data, dict):
        raise top.error("<root>", f"expected a JSON object, got {type(data).__name__}")
    raw_eps = _get(data, "episodes", top)
    if not isinstance(raw_eps, list):
        raise top.error("episodes", f"expected a list, got {type(raw_eps).__name__}")
    gbc = data.get("goals_by_category", {})
    if not isinstance(gbc, dict):
        raise top.error("goals_by_category", f"expected an object, got {type(gbc).__name__}")
    episodes: list[Episode] = []
    seen: dict[tuple[str, str], int] = {}
    for i, e in enumerate(raw_eps):
        ctx = _Ctx(p, i)
        if not isinstance(e, dict):
            raise ctx.error("<episode>", f"expected an object, got {type(e).__name__}")
        episode_id = _string(_get(e, "episode_id", ctx), ctx, "episode_id", allow_int=True)
        scene_id = _string(_get(e, "scene_id", ctx), ctx, "scene_id")
        start_position = _vector(_get(e, "start_position", ctx), 3, ctx, "start_position")
        start_rotation = _vector(_get(e, "start_rotation", ctx), 4, ctx, "start_rotation")
        if float(np.linalg.norm(start_rotation)) < 1e-9:
            raise ctx.error("start_rotation", "zero-norm quaternion")
        category = _string(_get(e, "object_category", ctx), ctx, "object_category")
        info = e.get("info", {})
        if info is None:
            info = {}
        if not isinstance(info, dict):
            raise ctx.error("info", f"expected an object, got {type(info).__name__}")
        for key in ("geodesic_distance", "euclidean_distance"):
            v = info.get(key)
            if v is not None and (not isinstance(v, int | float) or isinstance(v, bool)):
                raise ctx.error(f"info.{key}", f"expected a number, got {v!r}")
        instruction = e.get("instruction_text")
        if instruction is not None:
            instruction = _string(instruction, ctx, "instruction_text")
        key_id = (scene_id, episode_id)
        if key_id in seen:
            first = seen[key_id]
            raise ctx.error("episode_id", f"duplicate id {episode_id!r} in scene (first: episode {first})")
        seen[key_id] = i
        base = _scene_basename(scene_id)
        if instruction is not None:
            keys = [f"{scene_id}_{episode_id}", f"{base}_{episode_id}"]
        else:
            keys = [f"{base}_{category}", f"{scene_id}_{category}"]
        inline = e.get("goals")
        if isinstance(inline, list) and inline:
            goals = [_parse_goal(g, ctx, f"goals[{k}]", category) for k, g in enumerate(inline)]
        else:
            goals = _lookup_goals(gbc, list(dict.fromkeys(keys)), ctx, category)
        episodes.append(
            Episode(
                episode_id=episode_id,
                scene_id=scene_id,
                start_position=start_position,
                start_rotation=start_rotation,
                object_category=category,
                goals=goals,
                instruction_text=instruction,
                info=dict(info),
            )
        )
    return episodes


def episode_files(folder: Path) -> list[Path]:
    """The episode files of a dataset folder (e.g. Habitat's ``content/``), in file-name order."""
    return sorted(f for f in folder.iterdir() if f.name.endswith((".json.gz", ".json")))


def load_episodes(path: str | os.PathLike[str]) -> list[Episode]:
    """Read an episode file (``.json.gz`` or ``.json``), or every such file of a folder.

    A folder (e.g. Habitat's ``content/``) is read in sorted file-name order.

    Raises:
        EpisodeFileError: for unreadable, non-gzip, non-JSON or malformed files.
    """
    p = Path(path)
    if p.is_dir():
        files = episode_files(p)
        if not files:
            raise EpisodeFileError(p, "folder holds no .json or .json.gz episode files")
        out: list[Episode] = []
        for f in files:
            out.extend(load_episodes(f))
        return out
    text = _read_text(p)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise EpisodeFileError(p, f"invalid JSON: {e.msg} (column {e.colno})", line=e.lineno) from e
    episodes = parse_episodes(data, p)
    log.debug("read %d episodes from %s", len(episodes), p)
    return episodes


def select_episodes(
    episodes: Sequence[Episode], episode_ids: Sequence[str] | None = None, limit: int | None = None
) -> list[Episode]:
    """The episodes named by ``episode_ids`` (all when ``None``), in the file's order, then the
    first ``limit`` of them (all when ``None``).

    Raises:
        ValueError: naming an id the episodes lack.
    """
    chosen = list(episodes)
    if episode_ids is not None:
        wanted = {str(i) for i in episode_ids}
        missing = sorted(wanted - {str(e.episode_id) for e in chosen})
        if missing:
            shown = ", ".join(map(repr, missing[:3])) + (" ..." if len(missing) > 3 else "")
            raise ValueError(f"no episode {shown} in the file ({len(missing)} of {len(wanted)} ids missing)")
        chosen = [e for e in chosen if str(e.episode_id) in wanted]
    return chosen[:limit] if limit is not None else chosen


# --------------------------------------------------------------------------- writing


def _vec_list(v: Iterable[float]) -> list[float]:
    return [float(x) for x in v]


def _goal_to_dict(g: Goal) -> dict[str, Any]:
    d: dict[str, Any] = {
        "object_id": g.object_id,
        "object_name": g.object_name,
        "object_category": g.object_category,
        "position": _vec_list(g.position),
    }
    if isinstance(g, GoalWithViewPoints) and g.view_points:
        d["view_points"] = [
            {
                "agent_state": {"position": _vec_list(vp.position), "rotation": _vec_list(vp.rotation)},
                "iou": float(vp.iou),
            }
            for vp in g.view_points
        ]
    return d


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    return v


def episodes_to_dict(
    episodes: Sequence[Episode], task: Task | None = None, categories: Sequence[str] | None = None
) -> dict[str, Any]:
    """The episode-file dict of ``episodes``.

    ``task`` defaults to ``"vln"`` when every episode has an instruction, else
    ``"objectnav"``. ObjectNav episodes of one scene and category must share
    the same goals (they share one ``goals_by_category`` entry). ``categories`` orders the
    category maps' ids (default: the episodes' categories, sorted); categories of the
    episodes missing from it are appended.

    Raises:
        ValueError: for mixed tasks, duplicate episode ids, or conflicting goal lists.
    """
    if task is None:
        task = "vln" if episodes and all(e.instruction_text for e in episodes) else "objectnav"
    out_eps: list[dict[str, Any]] = []
    gbc: dict[str, list[dict[str, Any]]] = {}
    seen: set[tuple[str, str]] = set()
    for i, e in enumerate(episodes):
        if (e.scene_id, e.episode_id) in seen:
            raise ValueError(f"episode {i}: duplicate episode_id {e.episode_id!r} in scene {e.scene_id!r}")
        seen.add((e.scene_id, e.episode_id))
        if task == "vln" and not e.instruction_text:
            raise ValueError(f"episode {i} ({e.episode_id}): VLN episode without instruction_text")
        if not e.goals:
            raise ValueError(f"episode {i} ({e.episode_id}): no goals")
        d: dict[str, Any] = {
            "episode_id": e.episode_id,
            "scene_id": e.scene_id,
            "start_position": _vec_list(e.start_position),
            "start_rotation": _vec_list(e.start_rotation),
            "object_category": e.object_category,
            "info": _jsonable(e.info),
        }
        if task == "vln":
            d["instruction_text"] = e.instruction_text
        out_eps.append(d)
        key = goal_key(e, task)
        goals = [_goal_to_dict(g) for g in e.goals]
        if key in gbc and gbc[key] != goals:
            raise ValueError(
                f"episode {i} ({e.episode_id}): goals differ from an earlier episode sharing key {key!r}"
            )
        gbc[key] = goals
    names = list(dict.fromkeys(categories or ()))
    names += sorted({e.object_category for e in episodes} - set(names))
    ids = {c: i for i, c in enumerate(names)}
    return {
        "episodes": out_eps,
        "goals_by_category": gbc,
        "category_to_task_category_id": ids,
        "category_to_scene_annotation_category_id": dict(ids),
    }


def save_episodes(
    episodes: Sequence[Episode],
    path: str | os.PathLike[str],
    task: Task | None = None,
    categories: Sequence[str] | None = None,
) -> Path:
    """Write ``episodes`` to ``path`` (gzip when the name ends in ``.gz``); atomically.
    ``categories``: see :func:`episodes_to_dict`.

    Returns the path written.
    """
    p = Path(path)
    data = episodes_to_dict(episodes, task, categories)
    text = json.dumps(data, allow_nan=False).encode("utf-8")
    if p.name.endswith(".gz"):
        text = gzip.compress(text, mtime=0)
    p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(p, text)
    log.info("wrote %d episodes to %s", len(episodes), p)
    return p
