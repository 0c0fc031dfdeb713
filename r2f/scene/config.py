"""How a ProcTHOR-schema house becomes geometry (scene loading settings)."""

from __future__ import annotations

from dataclasses import dataclass

from r2f.checks import Checked, ranged


@dataclass
class SceneConfig(Checked):
    """How a ProcTHOR-schema house becomes geometry."""

    wall_thickness: float = ranged(0.02, ge=0.0, le=1.0)
    """Each wall copy is moved ``wall_thickness / 2`` (m) off the wall line towards
    its own room (exterior walls: away from the house), so the two copies of an
    interior wall never share a plane and each room sees its own wall colour."""

    default_wall_height: float = ranged(2.5, gt=0.0, le=100.0)
    """Ceiling height (m) of a room none of whose walls gives a height."""

    floor_obstacle_max_base: float = ranged(0.1, ge=0.0, le=100.0)
    """An object is a floor obstacle only if its box bottom is at most this high (m)
    above the floor: items on furniture (children) are inside their parent's footprint."""

    wall_mounted_categories: tuple[str, ...] = (
        "Painting",
        "Television",
        "Mirror",
        "LightSwitch",
        "Window",
        "Poster",
    )
    """Object types mounted on walls; never floor obstacles even when low."""

    closed_door_openness: float = ranged(0.0, ge=0.0, le=1.0)
    """A door whose ``openness`` is at or below this value is closed: its hole is
    filled with a door panel (an obstacle) instead of left open."""

    door_panel_thickness: float = ranged(0.04, gt=0.0, le=1.0)
    """Thickness (m) of the panel that fills a closed door's hole."""

    hole_wall_tolerance: float = ranged(0.05, ge=0.0, le=1.0)
    """A door/window hole is cut into every wall lying within this distance (m) of
    the hole's wall line (both copies of an interior wall, the exterior copy)."""
