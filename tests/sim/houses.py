"""Small hand-made ProcTHOR-schema houses and bare meshes for the simulator tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from r2f.scene.model import MeshBuilder, Scene

SHARED_HOUSES = (
    Path(__file__).resolve().parents[2]
    / ".."
    / "shared"
    / "data"
    / "procthor"
    / "procthor_tiny_train.jsonl.gz"
)
"""The shared example houses (absent on machines without the shared data)."""

WALL_H = 2.5


def _pt(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}


def _wall(
    wid: str, room: str, a: tuple[float, float], b: tuple[float, float], **extra: Any
) -> dict[str, Any]:
    return {
        "id": wid,
        "roomId": room,
        "polygon": [_pt(a[0], 0, a[1]), _pt(b[0], 0, b[1]), _pt(a[0], WALL_H, a[1]), _pt(b[0], WALL_H, b[1])],
        "material": {"name": "TestWhite", "color": {"r": 0.9, "g": 0.9, "b": 0.9}},
        **extra,
    }


def _room_walls(room: str, poly: list[tuple[float, float]], tag: str = "") -> list[dict[str, Any]]:
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        out.append(
            _wall(f"wall|{room}{tag}|{a[0]:.2f}|{a[1]:.2f}|{b[0]:.2f}|{b[1]:.2f}", f"room|{room}", a, b)
        )
    return out


def box_room(w: float = 4.0, d: float = 4.0, objects: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """One room ``[0, w] x [0, d]`` with four walls, optional objects, start at the centre facing -Z."""
    poly = [(0.0, 0.0), (w, 0.0), (w, d), (0.0, d)]
    return {
        "rooms": [
            {
                "id": "room|1",
                "roomType": "LivingRoom",
                "floorPolygon": [_pt(x, 0, z) for x, z in poly],
                "children": [],
            }
        ],
        "walls": _room_walls("1", poly),
        "doors": [],
        "windows": [],
        "objects": objects or [],
        "metadata": {"agent": {"position": _pt(w / 2, 0.95, d / 2), "rotation": _pt(0, 180, 0)}},
    }


def two_rooms(door_u: tuple[float, float] = (1.0, 2.0), wall0_reversed: bool = False) -> dict[str, Any]:
    """Rooms A = [0,4]x[0,4] and B = [4,8]x[0,4] sharing the wall x = 4 with one door.

    The shared wall appears twice (once per room, endpoints in opposite order).
    The door hole spans ``door_u`` along ``wall0`` measured from the first
    point of wall0's polygon; ``wall0_reversed`` names room B's copy (which runs
    from z = 4 to z = 0) as wall0, so the same numbers give a different hole.
    Room A also has a window in its west wall (x = 0) at z in [1.5, 2.5], y in [1.0, 2.0].
    """
    a_poly = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]
    b_poly = [(4.0, 0.0), (8.0, 0.0), (8.0, 4.0), (4.0, 4.0)]
    walls = _room_walls("A", a_poly) + _room_walls("B", b_poly)
    wa = "wall|A|4.00|0.00|4.00|4.00"
    wb = "wall|B|4.00|4.00|4.00|0.00"
    assert any(w["id"] == wa for w in walls) and any(w["id"] == wb for w in walls)
    west = "wall|A|0.00|4.00|0.00|0.00"  # runs from z = 4 to z = 0
    return {
        "rooms": [
            {"id": "room|A", "roomType": "Bedroom", "floorPolygon": [_pt(x, 0, z) for x, z in a_poly]},
            {"id": "room|B", "roomType": "Kitchen", "floorPolygon": [_pt(x, 0, z) for x, z in b_poly]},
        ],
        "walls": walls,
        "doors": [
            {
                "id": "door|A|B",
                "room0": "room|B" if wall0_reversed else "room|A",
                "room1": "room|A" if wall0_reversed else "room|B",
                "wall0": wb if wall0_reversed else wa,
                "wall1": wa if wall0_reversed else wb,
                "assetId": "Doorway_1",
                "holePolygon": [_pt(door_u[0], 0, 0), _pt(door_u[1], 2.1, 0)],
                "openness": 1,
            }
        ],
        "windows": [
            {
                "id": "window|A|0",
                "room0": "room|A",
                "room1": "room|A",
                "wall0": west,
                "wall1": "wall|exterior|0.00|0.00|0.00|4.00",
                "assetId": "Window_1",
                "holePolygon": [_pt(1.5, 1.0, 0), _pt(2.5, 2.0, 0)],
            }
        ],
        "objects": [],
        "metadata": {"agent": {"position": _pt(2.0, 0.95, 2.0), "rotation": _pt(0, 90, 0)}},
    }


def obj(
    oid: str, asset: str, x: float, y: float, z: float, yaw_deg: float = 0.0, children: Any = None
) -> dict[str, Any]:
    """An object record (``position`` = box centre)."""
    o: dict[str, Any] = {
        "id": oid,
        "assetId": asset,
        "position": _pt(x, y, z),
        "rotation": _pt(0, yaw_deg, 0),
        "kinematic": True,
    }
    if children:
        o["children"] = children
    return o


def mesh_scene(builder: MeshBuilder, name: str = "test") -> Scene:
    """A scene of ``builder``'s triangles alone (no objects, rooms or walls), every id a "Thing"."""
    v, t, s, c = builder.build()
    return Scene(
        name=name,
        vertices=v,
        triangles=t,
        triangle_semantic=s,
        triangle_color=c,
        objects=[],
        rooms=[],
        walls=[],
        openings=[],
        categories={int(i): "Thing" for i in np.unique(s)},
    )
