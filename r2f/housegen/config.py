"""Configuration of the procedural house generator (:mod:`r2f.housegen.house`).

Every size is in metres, every probability in [0, 1], every area in square metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

ROOM_TYPES: tuple[str, ...] = ("Bedroom", "Bathroom", "Kitchen", "LivingRoom")
"""ProcTHOR ``roomType`` names the generator writes."""

PLACEMENTS: tuple[str, ...] = ("wall", "corner", "middle", "on_wall", "front", "beside", "around", "on_top")
"""Placement kinds of a :class:`FurnitureRule` (see its ``placement`` field)."""


@dataclass
class LayoutConfig:
    """Floor plan: room sizes, doors, windows."""

    room_type_sequence: tuple[str, ...] = (
        "LivingRoom",
        "Bedroom",
        "Bathroom",
        "Kitchen",
        "Bedroom",
        "Bathroom",
        "Bedroom",
        "Bedroom",
        "Bathroom",
        "Bedroom",
        "LivingRoom",
        "Bedroom",
    )
    """Room types of an n-room house: the first n entries (so 3 rooms = living room,
    bedroom, bathroom; 4 adds the kitchen). Its length is the largest supported n."""

    room_area: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {
            "LivingRoom": (18.0, 30.0),
            "Kitchen": (10.0, 16.0),
            "Bedroom": (10.0, 17.0),
            "Bathroom": (4.5, 8.0),
        }
    )
    """Target floor area range per room type (drawn uniformly)."""

    min_room_side: dict[str, float] = field(
        default_factory=lambda: {"LivingRoom": 3.2, "Kitchen": 2.7, "Bedroom": 2.9, "Bathroom": 1.9}
    )
    """Shortest allowed room side per type; plans violating it are redrawn."""

    min_room_side_default: float = 2.5
    """Shortest allowed side of a room type missing from ``min_room_side``."""

    max_room_aspect: float = 2.3
    """Largest allowed long/short side ratio of a room."""

    house_aspect: tuple[float, float] = (1.0, 1.7)
    """Range of the house outline's width/depth ratio."""

    split_jitter: float = 0.25
    """Random score added to each candidate cut of the recursive split (variety)."""

    split_area_slack: float = 0.08
    """A cut may also move this share of the rectangle off the area-proportional
    position (room areas are targets, not exact)."""

    cross_split_penalty: float = 0.15
    """Score penalty of cutting a rectangle across its shorter side."""

    split_budget: int = 300
    """Most recursive calls of one floor-plan draw before it is redrawn."""

    void_min_side: float = 2.0
    """Shortest side of the corner left out of an L-shaped outline."""

    void_max_aspect: float = 3.0
    """Largest long/short side ratio of the corner left out of an L-shaped outline."""

    grid_step: float = 0.05
    """Room corners are snapped to multiples of this."""

    l_shape_probability: float = 0.35
    """Chance (houses with 3+ rooms) that one corner of the outline is left out (L shape)."""

    l_shape_area_fraction: tuple[float, float] = (0.12, 0.25)
    """Share of the bounding rectangle left out by an L shape."""

    wall_height: tuple[float, float] = (2.6, 3.2)
    """Range of the house's wall height."""

    first_room_number: int = 2
    """Number of the first room id (``room|2``): ProcTHOR numbers rooms from 2."""

    door_asset_prefixes: tuple[str, ...] = ("Doorway_", "Doorframe_")
    """Door assets used (single doorways; double ones are filtered out by width)."""

    door_width_range: tuple[float, float] = (0.9, 1.1)
    """Allowed door hole widths (from procthor's wall-holes data)."""

    door_corner_margin: float = 0.35
    """Least distance from a door hole to the end of its wall."""

    door_pair_cost: dict[str, float] = field(
        default_factory=lambda: {
            "Kitchen|LivingRoom": 0.1,
            "LivingRoom|LivingRoom": 0.2,
            "Bedroom|LivingRoom": 0.3,
            "Bathroom|LivingRoom": 0.6,
            "Bathroom|Bedroom": 0.5,
            "Bedroom|Bedroom": 1.2,
            "Bedroom|Kitchen": 1.4,
            "Bathroom|Kitchen": 2.5,
            "Bathroom|Bathroom": 4.0,
            "Kitchen|Kitchen": 1.0,
        }
    )
    """Cost of a door between two room types (key: the two types sorted, joined by
    ``|``); the doors form a minimum spanning tree of these costs."""

    door_pair_cost_default: float = 1.5
    """Cost of a type pair missing from ``door_pair_cost``."""

    door_cost_jitter: float = 0.6
    """Uniform random cost added to every candidate door (variety between houses)."""

    preferred_max_door_cost: float = 1.3
    """Plans whose door tree needs a pair dearer than this (e.g. bedroom-kitchen,
    bathroom-kitchen) are redrawn during the first ``strict_attempt_fraction`` of the
    attempts (so the kitchen opens onto the living room, bathrooms not onto kitchens);
    so are plans in which a bathroom needs two doors (a walk-through bathroom)."""

    preferred_max_bedroom_doors: int = 2
    """During the strict attempts, plans with a bedroom needing more doors than this are redrawn."""

    strict_attempt_fraction: float = 0.5
    """Share of ``max_layout_attempts`` during which ``preferred_max_door_cost`` holds."""

    extra_door_probability: float = 0.25
    """Chance of an extra door (beyond the spanning tree) between two non-bathroom rooms."""

    extra_door_max_cost: float = 0.9
    """Only pairs whose jittered cost is at most this get extra doors."""

    open_plan_probability: float = 0.3
    """Chance that a kitchen-living room connection is an open wall instead of a door."""

    front_door_probability: float = 1.0
    """Chance of a closed front door (``openness`` 0, as ProcTHOR's exterior doors) in an
    exterior wall of the living room (else the kitchen, else the first room)."""

    window_probability: float = 0.55
    """Chance of a window on each exterior wall of a room."""

    max_windows_per_room: int = 2
    """Most windows per room."""

    window_asset_prefixes: tuple[str, ...] = ("Window_Hung_", "Window_Slider_", "Window_Fixed_")
    """Window assets used (bay windows protrude and are left out)."""

    window_max_width: float = 1.6
    """Widest window hole used."""

    window_margin: float = 0.3
    """Least distance from a window hole to the end of its wall."""

    window_center_height: float = 1.5
    """Height of window centres (ProcTHOR's are at about 1.5 m)."""

    window_min_sill: float = 0.5
    """Lowest allowed window sill."""

    window_top_margin: float = 0.15
    """Least distance from a window's top to the ceiling."""

    max_layout_attempts: int = 200
    """Floor plans drawn before giving up."""


@dataclass(frozen=True)
class FurnitureRule:
    """One kind of furniture in a room type's recipe.

    ``placement`` is one of :data:`PLACEMENTS`:

    * ``wall``: back against a wall, facing into the room;
    * ``corner``: back against one wall, side against the adjoining one;
    * ``middle``: free-standing, away from the walls;
    * ``on_wall``: hung on a wall (paintings, televisions): no floor footprint;
    * ``front``: in front of an ``anchor`` object (coffee table before the sofa,
      chair before the desk);
    * ``beside``: next to an ``anchor`` along its wall (night stands);
    * ``around``: around an ``anchor`` table, facing it (dining chairs);
    * ``on_top``: on the ``anchor``'s top surface, as one of its children.
    """

    object_type: str
    """ProcTHOR ``objectType`` (asset database key)."""

    placement: str
    """Placement kind (see the class docstring)."""

    probability: float = 1.0
    """Chance that the rule applies at all in a room."""

    count: tuple[int, int] = (1, 1)
    """Range of instances placed when it applies."""

    anchor: str | None = None
    """Object type the placement is relative to (front/beside/around/on_top)."""

    required: bool = False
    """A room lacking it is re-furnished (up to ``FurnitureConfig.room_attempts`` times)."""

    min_height: float = 0.0
    """Only assets at least this tall (e.g. pedestal sinks, not basins)."""

    max_height: float = math.inf
    """Only assets at most this tall."""

    asset_prefixes: tuple[str, ...] = ()
    """Only assets whose id starts with one of these (empty: any)."""

    dining_group: bool = False
    """Only assets of ProcTHOR's chair/dining-table asset group."""

    mount_height: tuple[float, float] = (1.45, 1.85)
    """``on_wall``: range of the centre height."""

    gap: tuple[float, float] = (0.02, 0.05)
    """``front``/``beside``/``around``: range of the gap to the anchor."""

    face_anchor: bool = False
    """``front``: turn to face the anchor (a chair at a desk) instead of facing its way."""

    opposite_of: str | None = None
    """``wall``/``on_wall``: prefer the wall opposite this type's (the TV faces the sofa),
    and never use that object's own wall."""

    skip_if_present: bool = False
    """Skip when the room already holds this type (a wall TV only without a TV stand)."""

    min_room_area: float = 0.0
    """Apply only in rooms at least this large."""

    fallback: tuple[str, ...] = ()
    """Placements tried in turn when ``placement`` finds no pose (a sofa that finds no
    free wall in a living room full of doors may stand free)."""

    region: str = "center"
    """``on_top``: ``center`` (anywhere on top) or ``back`` (along the back edge: pillows)."""


def _living_room() -> tuple[FurnitureRule, ...]:
    return (
        FurnitureRule("Sofa", "wall", required=True, fallback=("corner", "middle")),
        FurnitureRule("CoffeeTable", "front", 0.75, anchor="Sofa", gap=(0.35, 0.5)),
        FurnitureRule("TVStand", "wall", 0.7, opposite_of="Sofa"),
        FurnitureRule("Television", "on_top", 1.0, anchor="TVStand"),
        FurnitureRule("SideTable", "beside", 0.45, anchor="Sofa", gap=(0.05, 0.15)),
        FurnitureRule("ArmChair", "corner", 0.7, (1, 2)),
        FurnitureRule("HousePlant", "corner", 0.95, (1, 2), required=True, fallback=("wall",)),
        FurnitureRule("FloorLamp", "corner", 0.45),
        FurnitureRule("DiningTable", "middle", 0.4, dining_group=True, min_room_area=22.0),
        FurnitureRule("Chair", "around", 1.0, (2, 4), anchor="DiningTable", dining_group=True),
        FurnitureRule("ShelvingUnit", "wall", 0.35),
        FurnitureRule("GarbageCan", "corner", 0.2),
        FurnitureRule("Television", "on_wall", 1.0, skip_if_present=True, opposite_of="Sofa",
                      mount_height=(1.2, 1.5), required=True),
        FurnitureRule("Painting", "on_wall", 0.9, (1, 3)),
    )


def _bedroom() -> tuple[FurnitureRule, ...]:
    return (
        FurnitureRule("Bed", "wall", required=True, fallback=("corner", "middle")),
        FurnitureRule("Pillow", "on_top", 1.0, (1, 2), anchor="Bed", region="back"),
        FurnitureRule("SideTable", "beside", 0.7, (1, 2), anchor="Bed", gap=(0.03, 0.1), max_height=0.8),
        FurnitureRule("Dresser", "wall", 0.8),
        FurnitureRule("Desk", "wall", 0.4),
        FurnitureRule("Chair", "front", 1.0, anchor="Desk", face_anchor=True, gap=(0.03, 0.1)),
        FurnitureRule("ArmChair", "corner", 0.25),
        FurnitureRule("HousePlant", "corner", 0.45),
        FurnitureRule("FloorLamp", "corner", 0.3),
        FurnitureRule("GarbageCan", "corner", 0.3),
        FurnitureRule("Television", "on_wall", 0.25, opposite_of="Bed", mount_height=(1.2, 1.5)),
        FurnitureRule("Painting", "on_wall", 0.9, (1, 2)),
    )


def _bathroom() -> tuple[FurnitureRule, ...]:
    return (
        FurnitureRule("Toilet", "wall", required=True, fallback=("corner",)),
        FurnitureRule("Sink", "wall", 1.0, min_height=0.6, required=True, fallback=("corner",)),
        FurnitureRule("Plunger", "beside", 0.6, anchor="Toilet", gap=(0.05, 0.15)),
        FurnitureRule("GarbageCan", "corner", 0.6),
        FurnitureRule("LaundryHamper", "corner", 0.2),
        FurnitureRule("HousePlant", "corner", 0.2),
        FurnitureRule("Painting", "on_wall", 0.6),
    )


def _kitchen() -> tuple[FurnitureRule, ...]:
    return (
        FurnitureRule("Fridge", "corner", required=True, fallback=("wall",)),
        FurnitureRule(
            "CounterTop", "wall", 1.0, (1, 2), asset_prefixes=("Countertop_I_",), required=True,
            fallback=("corner",),
        ),
        FurnitureRule("DiningTable", "middle", 0.75, dining_group=True, min_room_area=11.0),
        FurnitureRule("Chair", "around", 1.0, (2, 4), anchor="DiningTable", dining_group=True),
        FurnitureRule("GarbageCan", "corner", 0.7),
        FurnitureRule("ShelvingUnit", "wall", 0.3),
        FurnitureRule("HousePlant", "corner", 0.3),
        FurnitureRule("Television", "on_wall", 0.1, mount_height=(1.2, 1.5)),
        FurnitureRule("Painting", "on_wall", 0.5),
    )


@dataclass
class FurnitureConfig:
    """Furniture: per-room-type recipes and the clearances they must respect."""

    recipes: dict[str, tuple[FurnitureRule, ...]] = field(
        default_factory=lambda: {
            "LivingRoom": _living_room(),
            "Bedroom": _bedroom(),
            "Bathroom": _bathroom(),
            "Kitchen": _kitchen(),
        }
    )
    """Rules per ProcTHOR room type, applied in order (anchors before what refers to them)."""

    agent_radius: float = 0.18
    """Radius of the agent body the walkable space is kept for (the paper's 0.18 m)."""

    clearance_margin: float = 0.1
    """Extra clearance added to ``agent_radius`` when checking walkable space (covers
    the simulator's wall thickness and its one-cell navigation margin)."""

    grid_resolution: float = 0.05
    """Cell size of the per-room free-space grid used for the walkability checks."""

    wall_gap: float = 0.03
    """Gap between furniture and the wall it stands against."""

    object_gap: float = 0.02
    """Least gap between two floor objects."""

    middle_wall_clearance: float = 0.6
    """Least distance from a free-standing (``middle``) object to the walls."""

    door_clearance: float = 0.9
    """Depth, on both sides of every door, of the floor kept free of objects (door swing)."""

    door_side_margin: float = 0.15
    """How far the kept-free zone extends beyond each side of a door hole."""

    open_wall_clearance: float = 0.5
    """Depth of the floor strip kept free along an open (``empty``) wall."""

    window_check_depth: float = 0.35
    """Objects within this distance of a window's wall and taller than its sill may not
    stand in front of it."""

    window_sill_tolerance: float = 0.1
    """Objects reaching at most this far above a window's sill may stand in front of it."""

    goal_types: tuple[str, ...] = (
        "Chair",
        "ArmChair",
        "Bed",
        "Toilet",
        "Sofa",
        "HousePlant",
        "Television",
        "TVStand",
    )
    """Types whose centre must stay within ``goal_reach`` of the walkable area (ObjectNav
    goals, and the stands carrying televisions)."""

    min_free_fraction: float = 0.3
    """Least share of a room's floor that must stay in its connected walkable area
    (keeps rooms from being crammed full)."""

    goal_reach: float = 1.3
    """Largest planar distance from a goal object's centre to walkable floor (below the
    1.5 m success radius)."""

    placement_attempts: int = 30
    """Candidate poses tried per object instance."""

    asset_attempts: int = 4
    """Assets tried per object instance (each with ``placement_attempts`` poses)."""

    room_attempts: int = 4
    """Times a room is furnished anew when a required rule failed."""

    receptacle_types: tuple[str, ...] = (
        "Bed",
        "Dresser",
        "SideTable",
        "DiningTable",
        "CoffeeTable",
        "CounterTop",
        "TVStand",
        "Desk",
        "ShelvingUnit",
    )
    """Types that get small items on top (drawn from procthor's receptacles data)."""

    child_exclude: tuple[str, ...] = ("Pillow", "Television", "HousePlant", "Box", "Laptop", "Safe")
    """Types never drawn as generic items on top (pillows and TVs have their own rules;
    large items look wrong on small tables)."""

    child_probability_scale: float = 1.0
    """Multiplier on procthor's per-type frequency of an item lying on a receptacle."""

    max_children: int = 4
    """Most generic items on one receptacle."""

    child_edge_margin: float = 0.03
    """Least distance from an item on top to the edge of its receptacle's top."""

    child_gap: float = 0.01
    """Least gap between two items on the same receptacle."""

    pillow_jitter: float = 0.02
    """Random sideways shift of ``back``-region items (pillows) from their even spacing."""

    ceiling_clearance: float = 0.05
    """Least gap between the top of anything and the ceiling."""

    chair_spacing: float = 0.15
    """Least free width between two chairs along one side of a table."""

    wall_mount_opening_margin: float = 0.1
    """Least distance along the wall from a wall-mounted object to a door/window hole."""

    start_room_type: str = "LivingRoom"
    """Room type the agent starts in (the first room when absent)."""

    start_clearance: float = 0.3
    """Least free distance around the start pose beyond the body clearance."""

    start_grid: float = 0.25
    """The start position is snapped to multiples of this (as ProcTHOR's are)."""

    agent_height: float = 0.95
    """``metadata.agent.position.y`` written (ProcTHOR's agents report 0.95)."""


@dataclass
class HouseGenConfig:
    """Everything the house generator draws from."""

    min_rooms: int = 3
    """Fewest rooms when ``n_rooms`` is not given."""

    max_rooms: int = 10
    """Most rooms when ``n_rooms`` is not given."""

    layout: LayoutConfig = field(default_factory=LayoutConfig)
    """Floor plan settings."""

    furniture: FurnitureConfig = field(default_factory=FurnitureConfig)
    """Furniture settings."""

    plain_wall_color_probability: float = 0.6
    """Chance that a room's walls are ProcTHOR's ``PureWhite`` with a solid colour
    (else a named wall material)."""

    coordinate_decimals: int = 4
    """Positions are rounded to this many decimals (exact JSON round trips)."""

    def __post_init__(self) -> None:
        if not 1 <= self.min_rooms <= self.max_rooms:
            raise ValueError(f"need 1 <= min_rooms <= max_rooms, got {self.min_rooms}, {self.max_rooms}")
        if self.max_rooms > len(self.layout.room_type_sequence):
            raise ValueError(
                f"max_rooms {self.max_rooms} exceeds the room_type_sequence length "
                f"{len(self.layout.room_type_sequence)}"
            )
        for rt, rules in self.furniture.recipes.items():
            for r in rules:
                if r.placement not in PLACEMENTS or not set(r.fallback) <= set(PLACEMENTS):
                    raise ValueError(f"{rt} rule {r.object_type}: unknown placement {r.placement!r}")
                if r.placement in ("front", "beside", "around", "on_top") and r.anchor is None:
                    raise ValueError(f"{rt} rule {r.object_type}: placement {r.placement!r} needs an anchor")
                if not 0.0 <= r.probability <= 1.0:
                    raise ValueError(f"{rt} rule {r.object_type}: probability must be in [0, 1]")
