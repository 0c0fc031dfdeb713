"""Procedural multi-room houses in ProcTHOR's house JSON schema (the built-in default scenes).

``generate_house(seed)`` returns a dict with exactly the keys a ProcTHOR house
has (``rooms``, ``walls``, ``doors``, ``windows``, ``objects``,
``proceduralParameters``, ``metadata``), so the same loader serves generated
and external houses. Conventions mirrored from ProcTHOR's houses:

* rooms ``room|<n>`` (n from 2), floor polygons clockwise in (x, z);
* one wall per room per polygon edge, ``wall|<n>|x0|z0|x1|z1`` with the two end
  points sorted and printed with two decimals; its ``polygon`` is the two
  bottom points in the room's polygon order, then the two top points; an
  interior wall therefore appears twice, once per room, with its end points in
  opposite order; exterior faces are separate ``wall|exterior|...`` entries
  (top points first, reversed);
* open connections (kitchen-living room open plans) are wall pairs with
  ``"empty": true`` and no door;
* doors ``door|<a>|<b>`` (room numbers sorted) name ``room0``/``wall0`` and
  ``room1``/``wall1``; ``holePolygon`` x offsets are measured along ``wall0``
  from the first point of its ``polygon``; ``assetPosition`` is the hole centre;
* the front door ``door|1|<n>`` (1 = outside) is closed (``openness`` 0,
  ``openable`` false) in an exterior wall of the living room, ``room0 == room1``,
  ``wall1`` the exterior face;
* windows ``window|<n>|<k>`` sit in exterior walls (``wall1`` the exterior face);
* objects ``<n>|<k>`` (children ``<n>|<k>|<j>``) with ``position`` the box centre
  and ``rotation.y`` the yaw in degrees (asset forward +z maps to
  ``(sin y, cos y)``), sized by procthor's asset database;
* ``metadata.agent``: a start pose on free floor of the living room.

Everything is drawn from one ``numpy`` generator seeded with ``seed``: the same
seed gives the same dict and byte-identical JSON.

procthor's asset database has no bathtub and no stove assets, so bathrooms get
toilet, sink, plunger, bin, hamper; kitchens fridge, counters (whose receptacle
items include toasters, coffee machines, microwaves), dining sets, bins, shelves.
"""

from __future__ import annotations

import gzip
import json
import logging
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from r2f.housegen.config import FurnitureConfig, FurnitureRule, HouseGenConfig, LayoutConfig
from r2f.housegen.data import GeneratorData, load_generator_data
from r2f.housegen.furniture import Placed, RoomFurnisher
from r2f.housegen.layout import FloorPlan, RoomRect, WallSeg, hole_offsets, plan_floor

__all__ = [
    "FurnitureConfig",
    "FurnitureRule",
    "HouseGenConfig",
    "LayoutConfig",
    "generate_house",
    "generate_house_file",
    "house_to_json",
    "write_houses",
]

log = logging.getLogger(__name__)


def _wall_id(owner: str, p0: tuple[float, float], p1: tuple[float, float]) -> str:
    a, b = sorted((p0, p1))
    return f"wall|{owner}|{a[0]:.2f}|{a[1]:.2f}|{b[0]:.2f}|{b[1]:.2f}"


def _pt(x: float, y: float, z: float, nd: int) -> dict[str, float]:
    return {"x": round(float(x), nd), "y": round(float(y), nd), "z": round(float(z), nd)}


def _room_wall_id(plan: FloorPlan, seg: WallSeg) -> str:
    return _wall_id(str(plan.rooms[seg.room].num), seg.p0, seg.p1)


def _materials(data: GeneratorData) -> dict[str, Any]:
    walls = data.materials.get("Wall", []) or ["PureWhite"]
    floors = (data.materials.get("Wood", []) + data.materials.get("Fabric", [])) or ["WhiteWood1"]
    return {"wall": walls, "floor": floors}


def _wall_material(
    rng: np.random.Generator, data: GeneratorData, names: list[str], plain_p: float
) -> dict[str, Any]:
    if data.wall_colors and rng.random() < plain_p:
        c = data.wall_colors[int(rng.integers(len(data.wall_colors)))]
        return {"color": {k: float(c[k]) for k in ("r", "g", "b")}, "name": "PureWhite"}
    return {"name": names[int(rng.integers(len(names)))]}


def _object_dict(p: Placed, oid: str, layer: str, data: GeneratorData, nd: int) -> dict[str, Any]:
    out: dict[str, Any] = {
        "id": oid,
        "position": _pt(p.foot.cx, 0.5 * (p.y0 + p.y1), p.foot.cz, nd),
        "rotation": {"x": 0, "y": round(p.foot.yaw % 360.0, nd), "z": 0},
        "assetId": p.asset.asset_id,
        "kinematic": bool(data.annotation(p.object_type, "isKinematic")),
    }
    if p.children:
        out["children"] = [
            {
                "id": f"{oid}|{j}",
                "position": _pt(c.foot.cx, 0.5 * (c.y0 + c.y1), c.foot.cz, nd),
                "rotation": {"x": 0, "y": round(c.foot.yaw % 360.0, nd), "z": 0},
                "assetId": c.asset.asset_id,
                "kinematic": False,
                "layer": layer,
            }
            for j, c in enumerate(p.children)
        ]
    out["layer"] = layer
    return out


def _room_spec_id(rooms: list[RoomRect]) -> str:
    beds = sum(r.room_type == "Bedroom" for r in rooms)
    baths = sum(r.room_type == "Bathroom" for r in rooms)
    return f"r2f-{len(rooms)}-room-{beds}-bed-{baths}-bath"


def _furnish(
    plan: FloorPlan, rng: np.random.Generator, cfg: FurnitureConfig, data: GeneratorData
) -> list[RoomFurnisher]:
    out = []
    for room in plan.rooms:
        recipe = cfg.recipes.get(room.room_type, ())
        best: RoomFurnisher | None = None
        best_missing: list[str] | None = None
        for _ in range(max(1, cfg.room_attempts)):
            f = RoomFurnisher(room, plan.openings[room.index], plan.wall_height, data, cfg, rng)
            missing = f.furnish(recipe)
            if best_missing is None or len(missing) < len(best_missing):
                best, best_missing = f, missing
            if not missing:
                break
        assert best is not None
        if best_missing:
            log.warning("%s %s: could not place required %s", room.room_id, room.room_type, best_missing)
        out.append(best)
    return out


def _start_pose(
    plan: FloorPlan, furnishers: list[RoomFurnisher], rng: np.random.Generator, cfg: FurnitureConfig
) -> tuple[float, float, int]:
    order = sorted(
        range(len(plan.rooms)), key=lambda i: (plan.rooms[i].room_type != cfg.start_room_type, i)
    )
    for i in order:
        f = furnishers[i]
        xs, zs = f.start_cells()
        if xs.size == 0:
            continue
        g = cfg.start_grid
        gx = np.round(xs / g) * g
        gz = np.round(zs / g) * g
        # Grid points whose nearest cell is a start cell (within half a grid cell of it).
        half = 0.5 * cfg.grid_resolution + 1e-9
        close = (np.abs(gx - xs) <= half) & (np.abs(gz - zs) <= half)
        if close.any():
            pts = np.unique(np.stack([gx[close], gz[close]], axis=1), axis=0)
        else:
            pts = np.stack([xs, zs], axis=1)
        k = int(rng.integers(len(pts)))
        x, z = float(pts[k, 0]), float(pts[k, 1])
        # Face the longest free view (ProcTHOR yaw: forward = (sin y, cos y)); ties broken at random.
        yaws = [90 * int(v) for v in rng.permutation(4)]
        runs = [f.free_run(x, z, float(np.sin(np.radians(y))), float(np.cos(np.radians(y)))) for y in yaws]
        return x, z, yaws[int(np.argmax(runs))]
    raise ValueError("internal error: no free floor for the agent start in any room")


def _assemble(
    plan: FloorPlan, furnishers: list[RoomFurnisher], rng: np.random.Generator, cfg: HouseGenConfig,
    data: GeneratorData,
) -> dict[str, Any]:
    nd = cfg.coordinate_decimals
    h = plan.wall_height
    mats = _materials(data)
    layers = [f"Procedural{(i % 3) + 1}" for i in range(len(plan.rooms))]
    rooms_out = []
    for r, segs in zip(plan.rooms, plan.walls, strict=True):
        rooms_out.append(
            {
                "id": r.room_id,
                "roomType": r.room_type,
                "children": [],
                "ceilings": [],
                "floorPolygon": [_pt(s.p0[0], 0.0, s.p0[1], nd) for s in segs],
                "floorMaterial": {"name": mats["floor"][int(rng.integers(len(mats["floor"])))]},
                "layer": layers[r.index],
            }
        )
    walls_out: list[dict[str, Any]] = []
    exterior: list[dict[str, Any]] = []
    ext_material = {"name": mats["wall"][int(rng.integers(len(mats["wall"])))]}
    for r, segs in zip(plan.rooms, plan.walls, strict=True):
        material = _wall_material(rng, data, mats["wall"], cfg.plain_wall_color_probability)
        for s in segs:
            w: dict[str, Any] = {
                "id": _room_wall_id(plan, s),
                "roomId": r.room_id,
                "polygon": [
                    _pt(s.p0[0], 0.0, s.p0[1], nd),
                    _pt(s.p1[0], 0.0, s.p1[1], nd),
                    _pt(s.p0[0], h, s.p0[1], nd),
                    _pt(s.p1[0], h, s.p1[1], nd),
                ],
            }
            if s.empty:
                w["empty"] = True
            w["material"] = dict(material)
            w["layer"] = layers[r.index]
            walls_out.append(w)
            if s.neighbor is None:
                exterior.append(
                    {
                        "id": _wall_id("exterior", s.p0, s.p1),
                        "polygon": [
                            _pt(s.p1[0], h, s.p1[1], nd),
                            _pt(s.p0[0], h, s.p0[1], nd),
                            _pt(s.p1[0], 0.0, s.p1[1], nd),
                            _pt(s.p0[0], 0.0, s.p0[1], nd),
                        ],
                        "roomId": r.room_id,
                        "material": dict(ext_material),
                        "layer": layers[r.index],
                    }
                )
    walls_out.extend(exterior)

    doors_out = []
    for d in plan.doors:
        r0, r1 = plan.rooms[d.room0], plan.rooms[d.room1]
        a, b = sorted((r0.num, r1.num))
        x0, x1 = hole_offsets(d.seg0, d.u0, d.u1)
        doors_out.append(
            {
                "id": f"door|{a}|{b}",
                "room0": r0.room_id,
                "room1": r1.room_id,
                "wall0": _room_wall_id(plan, d.seg0),
                "wall1": _room_wall_id(plan, d.seg1),
                "assetId": d.hole.asset_id,
                "assetPosition": {"x": round(0.5 * (x0 + x1), nd), "y": round(d.hole.height / 2, nd), "z": 0},
                "holePolygon": [
                    {"x": round(x0, nd), "y": 0, "z": 0},
                    {"x": round(x1, nd), "y": round(d.hole.height, nd), "z": 0},
                ],
                "openable": True,
                "openness": 1,
            }
        )

    if plan.front_door is not None:
        d = plan.front_door
        r = plan.rooms[d.room0]
        x0, x1 = hole_offsets(d.seg0, d.u0, d.u1)
        doors_out.append(
            {
                "id": f"door|1|{r.num}",
                "room0": r.room_id,
                "room1": r.room_id,
                "wall0": _room_wall_id(plan, d.seg0),
                "wall1": _wall_id("exterior", d.seg0.p0, d.seg0.p1),
                "assetId": d.hole.asset_id,
                "assetPosition": {"x": round(0.5 * (x0 + x1), nd), "y": round(d.hole.height / 2, nd), "z": 0},
                "holePolygon": [
                    {"x": round(x0, nd), "y": 0, "z": 0},
                    {"x": round(x1, nd), "y": round(d.hole.height, nd), "z": 0},
                ],
                "openable": False,
                "openness": 0,
            }
        )

    windows_out = []
    counts: dict[int, int] = {}
    for wp in plan.windows:
        r = plan.rooms[wp.room]
        k = counts.get(wp.room, 0)
        counts[wp.room] = k + 1
        x0, x1 = hole_offsets(wp.seg, wp.u0, wp.u1)
        windows_out.append(
            {
                "id": f"window|{r.num}|{k}",
                "assetId": wp.hole.asset_id,
                "room0": r.room_id,
                "room1": r.room_id,
                "wall0": _room_wall_id(plan, wp.seg),
                "wall1": _wall_id("exterior", wp.seg.p0, wp.seg.p1),
                "holePolygon": [
                    {"x": round(x0, nd), "y": round(wp.y0, nd), "z": 0},
                    {"x": round(x1, nd), "y": round(wp.y1, nd), "z": 0},
                ],
                "assetPosition": {
                    "x": round(0.5 * (x0 + x1), nd),
                    "y": round(0.5 * (wp.y0 + wp.y1), nd),
                    "z": 0,
                },
            }
        )

    objects_out = []
    for f in furnishers:
        r = f.room
        for k, p in enumerate(f.placed):
            objects_out.append(_object_dict(p, f"{r.num}|{k}", layers[r.index], data, nd))

    sx, sz, syaw = _start_pose(plan, furnishers, rng, cfg.furniture)
    sky = data.skyboxes[int(rng.integers(len(data.skyboxes)))] if data.skyboxes else "SkyTropical"
    lights: list[dict[str, Any]] = [
        {
            "id": "DirectionalLight",
            "position": {"x": 0.84, "y": 0.1855, "z": -1.09},
            "rotation": {"x": 66, "y": 75, "z": 0},
            "shadow": {"type": "Soft", "strength": 1, "normalBias": 0, "bias": 0, "nearPlane": 0.2,
                       "resolution": "FromQualitySettings"},
            "type": "directional",
            "intensity": 0.35,
            "indirectMultiplier": 1.0,
            "rgb": {"r": 1.0, "g": 1.0, "b": 1.0},
        }
    ]
    for r in plan.rooms:
        lights.append(
            {
                "id": f"light_{r.num}",
                "type": "point",
                "position": _pt(0.5 * (r.x0 + r.x1), h - 0.2, 0.5 * (r.z0 + r.z1), nd),
                "intensity": 0.75,
                "range": 15,
                "rgb": {"r": 1.0, "g": 0.855, "b": 0.722},
                "shadow": {"type": "Soft", "strength": 1, "normalBias": 0, "bias": 0.05, "nearPlane": 0.2,
                           "resolution": "FromQualitySettings"},
                "layer": layers[r.index],
                "cullingMaskOff": sorted({x for x in layers if x != layers[r.index]}),
            }
        )
    return {
        "rooms": rooms_out,
        "doors": doors_out,
        "windows": windows_out,
        "objects": objects_out,
        "walls": walls_out,
        "proceduralParameters": {
            "floorColliderThickness": 1.0,
            "receptacleHeight": 0.7,
            "lights": lights,
            "reflections": [],
            "ceilingMaterial": {"name": mats["wall"][int(rng.integers(len(mats["wall"])))]},
            "skyboxId": sky,
        },
        "metadata": {
            "agent": {
                "position": _pt(sx, cfg.furniture.agent_height, sz, nd),
                "rotation": {"x": 0, "y": syaw, "z": 0},
                "standing": True,
                "horizon": 0,
            },
            "roomSpecId": _room_spec_id(plan.rooms),
            "schema": "1.0.0",
            "warnings": {},
        },
    }


def generate_house(
    seed: int, n_rooms: int | None = None, config: HouseGenConfig | None = None
) -> dict[str, Any]:
    """A procedural house in ProcTHOR's house JSON schema (see the module docstring).

    Args:
        seed: seeds every random draw; the same seed (and config) gives an identical house.
        n_rooms: number of rooms; ``None`` draws it from ``[config.min_rooms, config.max_rooms]``.
        config: generator settings (defaults: :class:`HouseGenConfig`).

    Raises:
        ValueError: on a negative seed, an unsupported ``n_rooms``, or missing procthor data files.
    """
    cfg = config if config is not None else HouseGenConfig()
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    n = int(rng.integers(cfg.min_rooms, cfg.max_rooms + 1)) if n_rooms is None else int(n_rooms)
    data = load_generator_data()
    plan = plan_floor(rng, n, cfg.layout, data)
    furnishers = _furnish(plan, rng, cfg.furniture, data)
    house = _assemble(plan, furnishers, rng, cfg, data)
    log.debug("generated house seed=%d: %d rooms, %d objects", seed, n, len(house["objects"]))
    return house


def house_to_json(house: dict[str, Any]) -> str:
    """One-line JSON text of a house (the ``.jsonl`` line format)."""
    return json.dumps(house, separators=(", ", ": "))


def write_houses(
    path: str | os.PathLike[str],
    seeds: Iterable[int],
    n_rooms: int | None = None,
    config: HouseGenConfig | None = None,
) -> Path:
    """Write one generated house per seed as a ``.jsonl.gz`` (one house JSON per line).

    Line ``i`` (zero-based) holds the house of the ``i``-th seed, so ``FILE.jsonl.gz#i``
    refers to it. The gzip header carries no file name or time stamp: the same seeds
    give a byte-identical file.

    Raises:
        ValueError: if ``path`` does not end in ``.jsonl.gz`` or ``seeds`` is empty.
    """
    p = Path(path)
    if not p.name.endswith(".jsonl.gz"):
        raise ValueError(f"houses file must end in .jsonl.gz, got {p}")
    seed_list = [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("write_houses needs at least one seed")
    lines = [house_to_json(generate_house(s, n_rooms, config)) for s in seed_list]
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as gz:
        for line in lines:
            gz.write(line.encode("utf-8") + b"\n")
    log.info("wrote %d houses to %s", len(lines), p)
    return p


def generate_house_file(
    path: str | os.PathLike[str], n: int, seed: int = 0, config: HouseGenConfig | None = None
) -> Path:
    """Write ``n`` houses (seeds ``seed .. seed + n - 1``) to a ``.jsonl.gz`` file.

    Raises:
        ValueError: if ``n`` < 1 (and as :func:`write_houses`).
    """
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    return write_houses(path, range(seed, seed + n), config=config)
