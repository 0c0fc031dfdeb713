"""Load ProcTHOR-schema houses into :class:`r2f.scene.model.Scene`.

Scene references:

* ``FILE.jsonl.gz#INDEX`` / ``FILE.jsonl#INDEX``: the house on zero-based line INDEX;
  without ``#INDEX`` the first line.
* ``FILE.json`` / ``FILE.json.gz``: one house.
* a ``dict``: a house already parsed (the generator's output).

Schema pitfalls handled here (``../shared/data/procthor/PROVENANCE.md``):
each interior wall appears twice, once per room, with endpoints in opposite
order; a hole's ``holePolygon`` x-offsets run along the wall named in
``wall0`` from the first point of *that wall's polygon*; walls with
``"empty": true`` are open connections and are not built; object ``position``
is the box centre and ``rotation.y`` a yaw in degrees; objects nest
``children``; wall-mounted objects are not floor obstacles.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from r2f.files import read_bounded
from r2f.geometry import wrap_angle
from r2f.scene.assets import AssetDatabase, load_asset_database
from r2f.scene.config import SceneConfig
from r2f.scene.model import (
    F64,
    Hole,
    MeshBuilder,
    Opening,
    Room,
    Scene,
    SceneObject,
    Wall,
    category_color,
    points_in_polygon,
)

log = logging.getLogger(__name__)

SceneRef = str | os.PathLike[str] | dict[str, Any]


# --------------------------------------------------------------------------- reading


def split_scene_ref(ref: str | os.PathLike[str]) -> tuple[Path, int | None]:
    """Split ``FILE#INDEX`` into the path and the index (``None`` when absent).

    Raises:
        ValueError: when the index is not a non-negative integer.
    """
    s = os.fspath(ref)
    if "#" in s:
        path, _, idx = s.rpartition("#")
        try:
            i = int(idx)
        except ValueError:
            raise ValueError(f"scene ref {s!r}: index {idx!r} after '#' is not an integer") from None
        if i < 0:
            raise ValueError(f"scene ref {s!r}: index must be >= 0, got {i}")
        return Path(path), i
    return Path(s), None


def _is_jsonl(p: Path) -> bool:
    name = p.name.lower()
    return name.endswith(".jsonl") or name.endswith(".jsonl.gz")


def _read_text(p: Path) -> str:
    if not p.exists():
        raise ValueError(f"scene file {p} does not exist")
    raw = read_bounded(p, what="scene file")  # gzip inflated in chunks, up to a size limit
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"scene file {p} cannot be read: {e}") from e


@functools.lru_cache(maxsize=8)
def _jsonl_lines(path: str, mtime_ns: int) -> tuple[str, ...]:
    text = _read_text(Path(path))
    return tuple(line for line in text.splitlines() if line.strip())


def count_houses(path: str | os.PathLike[str]) -> int:
    """Number of houses in a ``.jsonl[.gz]`` file (1 for a ``.json`` file)."""
    p = Path(path)
    if not _is_jsonl(p):
        return 1
    return len(_jsonl_lines(str(p.resolve()), p.stat().st_mtime_ns))


HOUSE_SUFFIXES = (".jsonl.gz", ".jsonl", ".json.gz", ".json")
"""File names a house is read from (:func:`read_house`)."""


def read_house(ref: str | os.PathLike[str]) -> tuple[dict[str, Any], str]:
    """The house dict named by a scene ref, and a printable source name.

    Raises:
        ValueError: naming the file, line and problem (missing file, bad index, bad JSON).
    """
    path, index = split_scene_ref(ref)
    if not path.name.lower().endswith(HOUSE_SUFFIXES):
        raise ValueError(
            f"scene {os.fspath(ref)!r}: not a house file; r2f's simulator reads ProcTHOR houses "
            "(FILE.jsonl.gz#INDEX, FILE.jsonl#INDEX or a .json / .json.gz house), not Habitat-sim "
            "scene meshes (.glb, .basis.glb, .ply)"
        )
    if _is_jsonl(path):
        if not path.exists():
            raise ValueError(f"scene file {path} does not exist")
        lines = _jsonl_lines(str(path.resolve()), path.stat().st_mtime_ns)
        i = 0 if index is None else index
        if i >= len(lines):
            raise ValueError(f"{path}: house index {i} out of range (the file has {len(lines)} houses)")
        where = f"{path}, line {i + 1} (index {i})"
        try:
            house = json.loads(lines[i])
        except json.JSONDecodeError as e:
            raise ValueError(f"{where}: invalid JSON: {e}") from e
        source = f"{path}#{i}"
    else:
        if index not in (None, 0):
            raise ValueError(
                f"scene ref {os.fspath(ref)!r}: a .json file holds one house; index {index} is invalid"
            )
        where = str(path)
        try:
            house = json.loads(_read_text(path))
        except json.JSONDecodeError as e:
            raise ValueError(f"{where}: invalid JSON: {e}") from e
        source = str(path)
    if not isinstance(house, dict):
        raise ValueError(f"{where}: a house must be a JSON object, got {type(house).__name__}")
    return house, source


# --------------------------------------------------------------------------- parsing helpers


def _req(d: Any, key: str, where: str) -> Any:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected an object, got {type(d).__name__}")
    if key not in d:
        raise ValueError(f"{where}: missing key {key!r}")
    return d[key]


def _num(v: Any, where: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected a number, got {v!r}") from None
    if not math.isfinite(f):
        raise ValueError(f"{where}: expected a finite number, got {v!r}")
    return f


def _vec3(d: Any, where: str) -> F64:
    return np.array([_num(_req(d, k, where), f"{where}.{k}") for k in ("x", "y", "z")])


def _color(c: Any) -> tuple[int, int, int] | None:
    if not isinstance(c, dict):
        return None
    try:
        return tuple(round(255 * min(max(float(c[k]), 0.0), 1.0)) for k in ("r", "g", "b"))  # type: ignore[return-value]
    except (KeyError, TypeError, ValueError):
        return None


def _material_color(material: Any, fallback: str) -> tuple[int, int, int]:
    if isinstance(material, dict):
        c = _color(material.get("color"))
        if c is not None:
            return c
        name = material.get("name")
        if isinstance(name, str) and name:
            return category_color(name)
    return category_color(fallback)


def unity_yaw_to_agent_yaw(rotation_y_deg: float) -> float:
    """Agent heading (radians, r2f convention: 0 faces -Z) of a ProcTHOR agent ``rotation.y``.

    ProcTHOR's agent at ``rotation.y = theta`` faces ``(sin theta, 0, cos theta)``
    (Unity forward is +Z); r2f's heading ``yaw`` faces ``(-sin yaw, 0, -cos yaw)``,
    so ``yaw = theta + pi``.
    """
    return wrap_angle(math.radians(rotation_y_deg) + math.pi)


# --------------------------------------------------------------------------- building


class _HouseBuilder:
    def __init__(
        self, house: dict[str, Any], source: str, db: AssetDatabase, cfg: SceneConfig, name: str | None = None
    ) -> None:
        self.house = house
        self.source = source  # how error messages name the house (file, line)
        self.name = name or source
        self.db = db
        self.cfg = cfg
        self.mesh = MeshBuilder()
        self.categories: dict[int, str] = {}
        self.next_id = 0
        self.unknown: Counter[str] = Counter()

    def new_id(self, category: str) -> int:
        i = self.next_id
        self.next_id += 1
        self.categories[i] = category
        return i

    def rooms(self) -> list[Room]:
        rooms_raw = _req(self.house, "rooms", self.source)
        if not isinstance(rooms_raw, list) or not rooms_raw:
            raise ValueError(f"{self.source}: 'rooms' must be a non-empty list")
        rooms = []
        for i, r in enumerate(rooms_raw):
            where = f"{self.source}: rooms[{i}]"
            rid = str(_req(r, "id", where))
            where = f"{where} ({rid!r})"
            pts = _req(r, "floorPolygon", where)
            if not isinstance(pts, list) or len(pts) < 3:
                raise ValueError(f"{where}: floorPolygon needs at least 3 points")
            poly3 = np.array([_vec3(p, f"{where}.floorPolygon[{j}]") for j, p in enumerate(pts)])
            rooms.append(
                Room(
                    room_id=rid,
                    room_type=str(r.get("roomType", "Room")),
                    polygon=poly3[:, [0, 2]],
                    floor_y=float(poly3[:, 1].mean()),
                    ceiling_y=math.nan,
                )
            )
        return rooms

    def walls(self, rooms: list[Room]) -> list[Wall]:
        walls_raw = _req(self.house, "walls", self.source)
        if not isinstance(walls_raw, list):
            raise ValueError(f"{self.source}: 'walls' must be a list")
        by_room = {r.room_id: r for r in rooms}
        walls: list[Wall] = []
        for i, w in enumerate(walls_raw):
            where = f"{self.source}: walls[{i}]"
            wid = str(_req(w, "id", where))
            where = f"{where} ({wid!r})"
            if w.get("empty", False):
                continue
            pts = _req(w, "polygon", where)
            if not isinstance(pts, list) or len(pts) < 2:
                raise ValueError(f"{where}: polygon needs at least 2 points")
            poly = np.array([_vec3(p, f"{where}.polygon[{j}]") for j, p in enumerate(pts)])
            floor_y = float(poly[:, 1].min())
            top = float(poly[:, 1].max())
            base = poly[np.abs(poly[:, 1] - floor_y) < 1e-6]
            if len(base) < 2:
                raise ValueError(f"{where}: polygon has fewer than two points on its bottom edge")
            start, end = base[0, [0, 2]], base[1, [0, 2]]
            if float(np.linalg.norm(end - start)) < 1e-6:
                raise ValueError(f"{where}: wall has zero length")
            height = top - floor_y if top - floor_y > 1e-6 else self.cfg.default_wall_height
            room_id = str(w.get("roomId", ""))
            is_ext = "exterior" in wid.split("|")[:2]
            wall = Wall(
                wall_id=wid,
                room_id=room_id,
                start=start,
                end=end,
                floor_y=floor_y,
                height=height,
                color=_material_color(w.get("material"), "Wall"),
                is_exterior=is_ext,
                thickness=self.cfg.wall_thickness,
            )
            wall.offset = self._wall_offset(wall, by_room.get(room_id), rooms)
            walls.append(wall)
            room = by_room.get(room_id)
            if room is not None and not is_ext:
                room.ceiling_y = top if math.isnan(room.ceiling_y) else max(room.ceiling_y, top)
        for r in rooms:
            if math.isnan(r.ceiling_y):
                r.ceiling_y = r.floor_y + self.cfg.default_wall_height
        return walls

    def _wall_offset(self, wall: Wall, room: Room | None, rooms: list[Room]) -> F64:
        d = wall.direction
        n = np.array([-d[1], d[0]])
        mid = (wall.start + wall.end) / 2.0
        probe = np.stack([mid + 0.05 * n, mid - 0.05 * n])
        if room is not None and not wall.is_exterior:
            inside = room.contains_xz(probe)
            sign = 1.0 if inside[0] and not inside[1] else (-1.0 if inside[1] and not inside[0] else 0.0)
        else:
            in_any = np.zeros(2, dtype=bool)
            for r in rooms:
                in_any |= r.contains_xz(probe)
            sign = -1.0 if in_any[0] and not in_any[1] else (1.0 if in_any[1] and not in_any[0] else 0.0)
        return np.asarray(sign * self.cfg.wall_thickness / 2.0 * n)

    def openings(self, walls: list[Wall]) -> list[Opening]:
        by_id = {w.wall_id: w for w in walls}
        # Walls skipped as empty still define hole coordinates: keep their raw polygons.
        raw_walls = {str(w.get("id")): w for w in self.house.get("walls", []) if isinstance(w, dict)}
        result: list[Opening] = []
        for kind, key in (("door", "doors"), ("window", "windows")):
            items = self.house.get(key, [])
            if not isinstance(items, list):
                raise ValueError(f"{self.source}: {key!r} must be a list")
            for i, o in enumerate(items):
                where = f"{self.source}: {key}[{i}]"
                oid = str(_req(o, "id", where))
                where = f"{where} ({oid!r})"
                wall0 = str(_req(o, "wall0", where))
                hole = _req(o, "holePolygon", where)
                if not isinstance(hole, list) or len(hole) < 2:
                    raise ValueError(f"{where}: holePolygon needs two corner points")
                h = np.array([_vec3(p, f"{where}.holePolygon[{j}]") for j, p in enumerate(hole)])
                if wall0 in by_id:
                    start, d = by_id[wall0].start, by_id[wall0].direction
                elif wall0 in raw_walls:
                    poly = np.array([_vec3(p, f"{where} wall0 polygon") for p in raw_walls[wall0]["polygon"]])
                    base = poly[np.abs(poly[:, 1] - poly[:, 1].min()) < 1e-6]
                    start = base[0, [0, 2]]
                    d = base[1, [0, 2]] - start
                    d = d / max(float(np.linalg.norm(d)), 1e-12)
                else:
                    raise ValueError(f"{where}: wall0 {wall0!r} is not among the house's walls")
                u0, u1 = float(h[:, 0].min()), float(h[:, 0].max())
                y0, y1 = float(h[:, 1].min()), float(h[:, 1].max())
                openness = o.get("openness", 1.0)
                is_open = kind == "window" or not (
                    isinstance(openness, (int, float)) and float(openness) <= self.cfg.closed_door_openness
                )
                result.append(
                    Opening(
                        opening_id=oid,
                        kind=kind,
                        asset_id=str(o.get("assetId", "")),
                        wall_id=wall0,
                        start=start + u0 * d,
                        end=start + u1 * d,
                        y0=y0,
                        y1=y1,
                        is_open=is_open,
                        rooms=(str(o.get("room0", "")), str(o.get("room1", ""))),
                    )
                )
        # Cut every opening into every wall copy on its line.
        tol = self.cfg.hole_wall_tolerance
        for op in result:
            a, b = op.start, op.end
            for w in walls:
                d = w.direction
                n = np.array([-d[1], d[0]])
                if abs(float((a - w.start) @ n)) > tol or abs(float((b - w.start) @ n)) > tol:
                    continue
                ua, ub = sorted((float((a - w.start) @ d), float((b - w.start) @ d)))
                if ub <= 0.0 or ua >= w.length:
                    continue
                w.holes.append(Hole(ua, ub, op.y0, op.y1, op.kind, op.opening_id, op.is_open))
        return result

    def objects(self, rooms: list[Room]) -> list[SceneObject]:
        raw = self.house.get("objects", [])
        if not isinstance(raw, list):
            raise ValueError(f"{self.source}: 'objects' must be a list")
        floor_y = min(r.floor_y for r in rooms)
        out: list[SceneObject] = []
        stack: list[tuple[Any, str, str | None]] = [
            (o, f"{self.source}: objects[{i}]", None) for i, o in reversed(list(enumerate(raw)))
        ]
        mounted = set(self.cfg.wall_mounted_categories)
        while stack:
            o, where, parent = stack.pop()
            oid = str(_req(o, "id", where))
            where = f"{where} ({oid!r})"
            asset_id = str(_req(o, "assetId", where))
            children = o.get("children") or []
            if not isinstance(children, list):
                raise ValueError(f"{where}: 'children' must be a list")
            for j, c in reversed(list(enumerate(children))):
                stack.append((c, f"{where}.children[{j}]", oid))
            info = self.db.get(asset_id)
            if info is None:
                self.unknown[asset_id] += 1
                continue
            center = _vec3(_req(o, "position", where), f"{where}.position")
            rot = o.get("rotation", {"x": 0, "y": 0, "z": 0})
            yaw = (
                math.radians(_num(rot.get("y", 0.0), f"{where}.rotation.y")) if isinstance(rot, dict) else 0.0
            )
            size = info.size_array()
            bottom = center[1] - size[1] / 2.0
            obstacle = (
                info.object_type not in mounted and bottom - floor_y <= self.cfg.floor_obstacle_max_base
            )
            out.append(
                SceneObject(
                    semantic_id=self.new_id(info.object_type),
                    object_id=oid,
                    category=info.object_type,
                    asset_id=asset_id,
                    center=center,
                    size=size,
                    yaw=yaw,
                    is_floor_obstacle=bool(obstacle),
                    parent_id=parent,
                    room_id=_room_of(center, rooms),
                )
            )
        return out

    def door_panels(self, openings: list[Opening], rooms: list[Room]) -> list[SceneObject]:
        panels = []
        for op in openings:
            if op.kind != "door" or op.is_open:
                continue
            d = op.end - op.start
            length = float(np.linalg.norm(d))
            if length <= 0:
                continue
            floor_y = min(r.floor_y for r in rooms)
            center = np.array(
                [(op.start[0] + op.end[0]) / 2, floor_y + (op.y0 + op.y1) / 2, (op.start[1] + op.end[1]) / 2]
            )
            yaw = math.atan2(-d[1], d[0])  # own x axis along the door
            panels.append(
                SceneObject(
                    semantic_id=self.new_id("Door"),
                    object_id=op.opening_id,
                    category="Door",
                    asset_id=op.asset_id,
                    center=center,
                    size=np.array([length, op.y1 - op.y0, self.cfg.door_panel_thickness]),
                    yaw=yaw,
                    is_floor_obstacle=op.y0 <= self.cfg.floor_obstacle_max_base,
                    room_id=op.rooms[0] or None,
                )
            )
        return panels

    def start_pose(self, rooms: list[Room]) -> tuple[F64 | None, float | None]:
        meta = self.house.get("metadata")
        agent = meta.get("agent") if isinstance(meta, dict) else None
        if not isinstance(agent, dict) or "position" not in agent:
            return None, None
        where = f"{self.source}: metadata.agent"
        p = _vec3(agent["position"], f"{where}.position")
        room = _room_of(p, rooms)
        floor = next((r.floor_y for r in rooms if r.room_id == room), min(r.floor_y for r in rooms))
        rot = agent.get("rotation")
        yaw = (
            unity_yaw_to_agent_yaw(_num(rot.get("y", 0.0), f"{where}.rotation.y"))
            if isinstance(rot, dict)
            else 0.0
        )
        return np.array([p[0], floor, p[2]]), yaw

    def build(self) -> Scene:
        rooms = self.rooms()
        walls = self.walls(rooms)
        openings = self.openings(walls)
        objects = self.objects(rooms)
        objects += self.door_panels(openings, rooms)
        for r in rooms:
            r.floor_semantic_id = self.new_id("Floor")
            r.ceiling_semantic_id = self.new_id("Ceiling")
        for w in walls:
            w.semantic_id = self.new_id("Wall")
        floor_mat = {
            str(r.get("id")): r.get("floorMaterial") for r in self.house["rooms"] if isinstance(r, dict)
        }
        for r in rooms:
            where = f"{self.source}: room {r.room_id!r}"
            try:
                self.mesh.add_polygon(
                    r.polygon, r.floor_y, r.floor_semantic_id, _floor_color(floor_mat.get(r.room_id))
                )
                self.mesh.add_polygon(r.polygon, r.ceiling_y, r.ceiling_semantic_id, (240, 240, 236))
            except ValueError as e:
                raise ValueError(f"{where}: floorPolygon: {e}") from e
        for w in walls:
            self.mesh.add_wall(w)
        for o in objects:
            self.mesh.add_box(o.corners(), o.semantic_id, category_color(o.category))
        verts, tris, sem, col = self.mesh.build()
        start, yaw = self.start_pose(rooms)
        if self.unknown:
            log.warning(
                "%s: %d object instances with %d unknown asset ids skipped: %s",
                self.source,
                sum(self.unknown.values()),
                len(self.unknown),
                ", ".join(sorted(self.unknown)[:10]),
            )
        return Scene(
            name=self.name,
            vertices=verts,
            triangles=tris,
            triangle_semantic=sem,
            triangle_color=col,
            objects=objects,
            rooms=rooms,
            walls=walls,
            openings=openings,
            categories=dict(self.categories),
            start_position=start,
            start_yaw=yaw,
            unknown_assets=dict(self.unknown),
        )


def _floor_color(material: Any) -> tuple[int, int, int]:
    base = np.array(_material_color(material, "Floor"), dtype=np.float64)
    # Floors read as floors: pull towards a warm grey.
    mixed = 0.5 * base + 0.5 * np.array([170.0, 150.0, 125.0])
    return int(mixed[0]), int(mixed[1]), int(mixed[2])


def _room_of(p: F64, rooms: list[Room]) -> str | None:
    q = np.asarray(p, dtype=np.float64)[[0, 2]][None]
    for r in rooms:
        if points_in_polygon(q, r.polygon)[0]:
            return r.room_id
    return None


def house_to_scene(
    house: dict[str, Any],
    name: str = "<house>",
    asset_db: AssetDatabase | None = None,
    config: SceneConfig | None = None,
    label: str | None = None,
) -> Scene:
    """Build a :class:`Scene` named ``name`` from a ProcTHOR-schema house dict.

    Raises:
        ValueError: naming ``label`` (default ``name``), the element and the problem
            when the house is malformed.
    """
    where = label or name
    if not isinstance(house, dict):
        raise ValueError(f"{where}: a house must be a dict, got {type(house).__name__}")
    db = asset_db if asset_db is not None else load_asset_database()
    return _HouseBuilder(house, where, db, config or SceneConfig(), name=name).build()


def load_scene(
    ref: SceneRef,
    asset_db: AssetDatabase | None = None,
    config: SceneConfig | None = None,
    base_dir: str | os.PathLike[str] | None = None,
) -> Scene:
    """Load a scene from a ref (``FILE.jsonl.gz#INDEX``, ``FILE.json``) or a house dict.

    Relative paths are resolved against ``base_dir`` when given.
    """
    if isinstance(ref, dict):
        name = (
            str(ref.get("id") or ref.get("metadata", {}).get("name", "<house dict>"))
            if isinstance(ref.get("metadata", {}), dict)
            else "<house dict>"
        )
        return house_to_scene(ref, name, asset_db, config)
    path, index = split_scene_ref(ref)
    if base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
    full = f"{path}#{index}" if index is not None else str(path)
    house, source = read_house(full)
    label = source
    if _is_jsonl(path):
        i = 0 if index is None else index
        label = f"{path}, line {i + 1} (index {i})"
    return house_to_scene(house, source, asset_db, config, label=label)
