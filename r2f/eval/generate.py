"""ObjectNav and VLN episode generation on ProcTHOR-schema houses.

The generator needs, per house, a :class:`GenerationWorld`: the object
instances (category, centre, size, room), room types, a navigation oracle
(geodesic distances and navigability, see
:class:`r2f.eval.metrics.NavigationOracle`) and a sampler of start points on
the largest navigable component. :func:`builtin_world` builds one from the
built-in simulator; tests pass small fake worlds.

ObjectNav: an episode targets a category; its goals are all instances of the
category in the house; the start is kept when ``L*`` (geodesic distance to the
nearest navigable point within the success radius of a goal) lies in
``[min_geodesic, max_geodesic]``.

VLN: the target is one instance that has at least one *distractor* (an
instance of the same category elsewhere in the house) and at least one
*distinctive landmark*: an object type within ``landmark_radius`` of the
target that no distractor has within the same radius. The instruction names
the target and 1-4 distinctive landmarks. ``EpisodeGenConfig.phrasing`` picks how:
``"natural"`` (default) composes people's phrasings from parts: a leading verb or none,
a / an / the / no article, a relation ("near", "located close to", "by", "beside",
"in front of", ...) on its own or in a relative clause ("that is next to"), and
comma lists with "and"; small objects (down to ``min_landmark_size``) count as
landmarks, and a landmark type with several instances near the target is named in
the plural ("the chairs"). ``"templates"`` uses the fixed :data:`INSTRUCTION_TEMPLATES`.
"""

from __future__ import annotations

import logging
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from r2f.eval.episodes import GoalWithViewPoints, ViewPoint, save_episodes
from r2f.eval.metrics import (
    GridOracle,
    NavigationOracle,
    geodesic_distance_to_points,
    success_points,
    view_point_positions,
)
from r2f.geometry import yaw_to_quaternion
from r2f.types import Episode, Goal

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_CATEGORIES",
    "INSTRUCTION_TEMPLATES",
    "EpisodeGenConfig",
    "GenerationWorld",
    "ObjectLike",
    "builtin_world",
    "humanize",
    "make_episodes",
    "make_objectnav_episodes",
    "make_vln_episodes",
    "objectnav_episodes_for_world",
    "vln_episodes_for_world",
]

DEFAULT_CATEGORIES: Mapping[str, tuple[str, ...]] = {
    "chair": ("Chair", "ArmChair"),
    "bed": ("Bed",),
    "toilet": ("Toilet",),
    "sofa": ("Sofa",),
    "plant": ("HousePlant",),
    "tv": ("Television",),
}
"""Episode category -> ProcTHOR object types (the paper's six ObjectNav categories)."""

_NON_LANDMARKS = frozenset(
    {"floor", "wall", "ceiling", "door", "doorway", "doorframe", "window", "lightswitch", "stairs"}
)

_NAME_OVERRIDES: Mapping[str, tuple[str, ...]] = {
    "armchair": ("armchair",),
    "houseplant": ("plant", "house plant"),
    "television": ("tv", "television"),
    "countertop": ("countertop", "counter"),
    "tvstand": ("tv stand",),
    "garbagecan": ("trash can", "garbage can"),
    "sofa": ("sofa", "couch"),
    "shelvingunit": ("shelving unit", "shelf"),
}

_ROOM_NAMES: Mapping[str, str] = {"livingroom": "living room", "bedroom": "bedroom", "bathroom": "bathroom"}


def humanize(name: str, rng: np.random.Generator | None = None) -> str:
    """A ProcTHOR type or room name in plain words: ``ArmChair`` -> ``armchair``,
    ``HousePlant`` -> ``plant``, ``Television`` -> ``tv`` / ``television``,
    ``DiningTable`` -> ``dining table``. With ``rng``, a seeded choice among synonyms."""
    key = name.replace(" ", "").replace("_", "").lower()
    options = _NAME_OVERRIDES.get(key)
    if options is None:
        if key in _ROOM_NAMES:
            return _ROOM_NAMES[key]
        words = re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", " ", name.replace("_", " "))
        return " ".join(words.lower().split())
    if rng is None or len(options) == 1:
        return options[0]
    return options[int(rng.integers(len(options)))]


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def _join(items: Sequence[str]) -> str:
    if len(items) == 1:
        return items[0]
    if len(items) == 2:
        return f"{items[0]} and {items[1]}"
    return ", ".join(items[:-1]) + f", and {items[-1]}"


@dataclass(frozen=True)
class _Template:
    name: str
    text: str
    n_landmarks: int  # 0 = any number (uses {l_list})
    needs_room: bool = False


INSTRUCTION_TEMPLATES: tuple[_Template, ...] = (
    _Template("list", "{attrs}{target} near the {l_list}", 0),
    _Template("located", "{attrs}{target} located near the {l_list}", 0),
    _Template("next_to", "the {target} next to the {l1}", 1),
    _Template("beside", "find the {target} that is beside {a_l1} {l1}", 1),
    _Template("room", "go to the {target} in the {room} with {a_l1} {l1} nearby", 1, needs_room=True),
    _Template("close_two", "navigate to the {attrs}{target} close to the {l1} and the {l2}", 2),
    _Template("looking", "I am looking for the {target} by the {l1}", 1),
    _Template("has", "head to the {attrs}{target} that has {a_l1} {l1} next to it", 1),
    _Template("around", "the {target} with the {l1} and {l2} around it", 2),
)
"""VLN instruction phrasings; ``{l_list}`` takes 1-3 landmarks, ``{l1}``/``{l2}`` exactly those."""

NATURAL_VERBS: tuple[str, ...] = (
    "",
    "go to",
    "find",
    "walk to",
    "navigate to",
    "head to",
    "take me to",
    "move to",
    "search for",
    "locate",
    "I want to go to",
    "can you find",
)
"""Leading verbs of ``"natural"`` phrasings ("" = none: a bare noun phrase)."""

NATURAL_RELATIONS: tuple[str, ...] = (
    "near",
    "close to",
    "next to",
    "by",
    "beside",
    "in front of",
    "located near",
    "located close to",
    "located next to",
    "located by",
    "located beside",
    "that is near",
    "that is next to",
    "that is close to",
    "which is beside",
    "which is by",
    "that's near",
    "that is located near",
    "that is in front of",
    "sitting next to",
)
"""Relations of ``"natural"`` phrasings, on their own or in a relative clause."""

_IRREGULAR_PLURALS: Mapping[str, str] = {"shelf": "shelves", "knife": "knives", "person": "people"}


def pluralize(phrase: str) -> str:
    """The plural of a noun phrase's last word (``"floor lamp"`` -> ``"floor lamps"``)."""
    *head, last = phrase.split()
    if last in _IRREGULAR_PLURALS:
        plural = _IRREGULAR_PLURALS[last]
    elif re.search(r"(s|x|z|ch|sh)$", last):
        plural = last + "es"
    elif re.search(r"[^aeiou]y$", last):
        plural = last[:-1] + "ies"
    else:
        plural = last + "s"
    return " ".join([*head, plural])


def _natural_join(items: Sequence[str], rng: np.random.Generator) -> str:
    """Comma list with "and", with or without the serial comma."""
    if len(items) == 1:
        return items[0]
    if len(items) == 2:
        return f"{items[0]} and {items[1]}"
    serial = "," if rng.random() < 0.5 else ""
    return ", ".join(items[:-1]) + f"{serial} and {items[-1]}"


def _noun_phrase(word: str, rng: np.random.Generator, plural: bool = False) -> str:
    """``word`` with "the" (half the time), "a"/"an" (singular) or no article."""
    r = float(rng.random())
    if plural:
        return f"the {word}" if r < 0.6 else word
    if r < 0.5:
        return f"the {word}"
    if r < 0.85:
        return f"{_article(word)} {word}"
    return word


@dataclass(frozen=True)
class EpisodeGenConfig:
    """Episode generation settings.

    Attributes:
        categories: episode category -> object types counted as that category.
        min_geodesic: shortest accepted L* (m).
        max_geodesic: longest accepted L* (m).
        success_radius: planar success radius (m) used for L* (paper: 1.5).
        success_point_spacing: grid spacing (m) of the success-region sampling.
        max_start_tries: start samples tried per episode before giving up on it.
        landmark_radius: VLN: planar centre distance (m) within which an object is a landmark.
        min_landmark_size: VLN: smallest largest-box-side (m) of a landmark: 0.15 keeps small
            objects people name (a remote control, a laptop, a vase) and drops pens and forks.
            An object whose centre lies inside another object's box (an egg in the fridge, a
            spoon in a drawer) is never a landmark: nobody can see it.
        min_distractor_separation: VLN: a same-category instance closer than this (m)
            to the target is "the same place", not a distractor (a target needs a distractor).
            A named landmark must also be absent around every same-category instance farther
            than ``success_radius`` from the target (a neighbour in a dining set counts), within
            ``landmark_exclusion_radius``, so the instruction names one place.
        landmark_exclusion_radius: VLN: (m) a landmark type whose instance lies this close
            (centres, planar) to another instance of the target category does not tell the
            target apart. Larger than ``landmark_radius`` (2.0) so that a pair named "near" is
            clearly nearer than any pair at another instance (at 2.0 a painting can stand 2.0 m
            from the target and 2.01 m from the distractor).
        max_instruction_landmarks: VLN: at most this many landmarks are named.
        phrasing: VLN: ``"natural"`` composes people's phrasings (module docstring),
            ``"templates"`` the fixed :data:`INSTRUCTION_TEMPLATES`.
        size_attribute_ratio: VLN: footprint area ratio to all distractors above which
            the target is called "large" (below its inverse, "small").
        min_geodesic_to_euclid_ratio: Habitat's filter of near-straight episodes: a start
            whose L* over its straight-line distance to the success region is below this is
            kept only with probability ``20 (ratio - 0.98)^2`` (0.008 at 1.0, 0.288 at 1.1),
            so most episodes need a turn, a door or a detour; habitat-lab's episode
            generators use 1.1. ``None`` keeps every start.
    """

    categories: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: dict(DEFAULT_CATEGORIES))
    min_geodesic: float = 2.0
    max_geodesic: float = 25.0
    success_radius: float = 1.5
    success_point_spacing: float = 0.1
    max_start_tries: int = 200
    landmark_radius: float = 2.0
    min_landmark_size: float = 0.15
    min_distractor_separation: float = 3.0
    landmark_exclusion_radius: float = 3.5
    max_instruction_landmarks: int = 4
    phrasing: Literal["natural", "templates"] = "natural"
    size_attribute_ratio: float = 1.3
    min_geodesic_to_euclid_ratio: float | None = 1.1

    def category_of(self, object_type: str) -> str | None:
        """Episode category of an object type (case-insensitive), if any."""
        t = object_type.lower()
        for cat, types in self.categories.items():
            if t in (x.lower() for x in types):
                return cat
        return None


class ObjectLike(Protocol):
    """What the generator reads of an object instance (:class:`r2f.scene.model.SceneObject` fits)."""

    object_id: str
    category: str
    asset_id: str
    center: NDArray[np.float64]
    size: NDArray[np.float64]
    room_id: str | None


@dataclass
class GenerationWorld:
    """One house as the generator sees it.

    Attributes:
        objects: object instances.
        rooms: room id -> room type (ProcTHOR ``roomType``).
        nav: navigation oracle (geodesic distance, navigability, snapping).
        sample_start: draws a navigable start (3,) on the largest navigable
            component from the generator it is given.
        view_points: Habitat view points of the object with a given id
            (:mod:`r2f.eval.view_points`); ``None`` writes goals without them.
    """

    objects: Sequence[ObjectLike]
    rooms: Mapping[str, str]
    nav: NavigationOracle
    sample_start: Callable[[np.random.Generator], NDArray[np.float64]]
    view_points: Callable[[str], list[ViewPoint]] | None = None


WorldLoader = Callable[[str], GenerationWorld]


def builtin_world(scene_ref: str) -> GenerationWorld:
    """:class:`GenerationWorld` of a house (scene ref) on the built-in navigable grid."""
    from r2f.eval.view_points import ViewPointFinder
    from r2f.scene.procthor import load_scene
    from r2f.sim.navigation import NavGrid

    scene = load_scene(scene_ref)
    grid = NavGrid(scene)
    oracle = GridOracle(grid)
    return GenerationWorld(
        objects=[o for o in scene.objects if o.category != "Door"],
        rooms={r.room_id: r.room_type for r in scene.rooms},
        nav=oracle,
        sample_start=oracle.sample_largest_component,
        view_points=ViewPointFinder(scene, navgrid=grid),
    )


# --------------------------------------------------------------------------- shared helpers


def _planar(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(math.hypot(a[0] - b[0], a[2] - b[2]))


def _goal(o: ObjectLike, category: str, world: GenerationWorld) -> Goal:
    centre = np.asarray(o.center, dtype=np.float64).copy()
    if world.view_points is None:
        return Goal(str(o.object_id), str(o.asset_id), category, centre)
    vps = world.view_points(str(o.object_id))
    return GoalWithViewPoints(str(o.object_id), str(o.asset_id), category, centre, vps)


@dataclass
class _Target:
    goals: list[Goal]
    per_goal_points: list[NDArray[np.float64]]
    points: NDArray[np.float64]


def _target(world: GenerationWorld, goals: list[Goal], cfg: EpisodeGenConfig) -> _Target | None:
    per = [
        success_points(world.nav, g.position[None], cfg.success_radius, cfg.success_point_spacing)
        for g in goals
    ]
    pts = np.concatenate(per) if per else np.zeros((0, 3))
    if len(pts) == 0:
        return None
    return _Target(goals, per, pts)


def _sample_start(
    world: GenerationWorld, target: _Target, rng: np.random.Generator, cfg: EpisodeGenConfig
) -> tuple[NDArray[np.float64], dict[str, Any]] | None:
    """A start with L* in range and the episode's info, or ``None`` after ``max_start_tries``."""
    for _ in range(cfg.max_start_tries):
        start = np.asarray(world.sample_start(rng), dtype=np.float64).reshape(3)
        if min(_planar(start, g.position) for g in target.goals) <= cfg.success_radius:
            continue
        d = geodesic_distance_to_points(world.nav, start, target.points)
        if not (cfg.min_geodesic <= d <= cfg.max_geodesic):
            continue
        if not _keeps_ratio(start, d, target.points, rng, cfg.min_geodesic_to_euclid_ratio):
            continue
        per = [geodesic_distance_to_points(world.nav, start, p) for p in target.per_goal_points]
        closest = target.goals[int(np.argmin(per))]
        info = {
            "geodesic_distance": float(d),
            "euclidean_distance": float(min(np.linalg.norm(g.position - start) for g in target.goals)),
            "closest_goal_object_id": closest.object_id,
        }
        vps = view_point_positions(target.goals)
        if len(vps):  # Habitat's L* (to the nearest view point), for success by view points
            info["view_point_geodesic_distance"] = geodesic_distance_to_points(world.nav, start, vps)
        return start, info
    return None


def straight_episode_keep_probability(ratio: float) -> float:
    """Probability of keeping a start whose geodesic-to-euclidean ratio is below the threshold
    (Habitat's episode generators: ``20 (ratio - 0.98)^2``, capped at 1)."""
    return min(1.0, 20.0 * (ratio - 0.98) ** 2)


def _keeps_ratio(
    start: NDArray[np.float64],
    geodesic: float,
    points: NDArray[np.float64],
    rng: np.random.Generator,
    threshold: float | None,
) -> bool:
    """Habitat's near-straight-episode filter (see ``EpisodeGenConfig.min_geodesic_to_euclid_ratio``)."""
    if threshold is None:
        return True
    euclid = float(np.min(np.linalg.norm((points - start)[:, [0, 2]], axis=1)))
    ratio = geodesic / max(euclid, 1e-9)
    return ratio >= threshold or float(rng.random()) < straight_episode_keep_probability(ratio)


def _scene_id_for(houses_file: Path, index: int, out_file: Path) -> str:
    rel = os.path.relpath(houses_file.resolve(), out_file.resolve().parent)
    return f"{Path(rel).as_posix()}#{index}"


def _count_houses(houses_file: Path) -> int:
    from r2f.scene.procthor import count_houses

    return count_houses(houses_file)


# --------------------------------------------------------------------------- objectnav


def objectnav_episodes_for_world(
    world: GenerationWorld,
    scene_id: str,
    n: int,
    rng: np.random.Generator,
    config: EpisodeGenConfig | None = None,
    id_prefix: str = "",
) -> list[Episode]:
    """Up to ``n`` ObjectNav episodes in one house, categories taken in a seeded round robin."""
    cfg = config or EpisodeGenConfig()
    targets: dict[str, _Target] = {}
    for cat in cfg.categories:
        goals = [_goal(o, cat, world) for o in world.objects if cfg.category_of(o.category) == cat]
        if not goals:
            continue
        t = _target(world, goals, cfg)
        if t is None:
            log.info("%s: no navigable point within %.2f m of any %s", scene_id, cfg.success_radius, cat)
            continue
        targets[cat] = t
    order = [str(c) for c in rng.permutation(sorted(targets))] if targets else []
    episodes: list[Episode] = []
    k = 0
    while len(episodes) < n and order:
        cat = order[k % len(order)]
        got = _sample_start(world, targets[cat], rng, cfg)
        if got is None:
            lo, hi = cfg.min_geodesic, cfg.max_geodesic
            log.info("%s: no start with L* in [%g, %g] m for %s", scene_id, lo, hi, cat)
            order.remove(cat)
            continue
        start, info = got
        episodes.append(
            Episode(
                episode_id=f"{id_prefix}{len(episodes)}",
                scene_id=scene_id,
                start_position=start,
                start_rotation=yaw_to_quaternion(float(rng.uniform(-math.pi, math.pi))),
                object_category=cat,
                goals=targets[cat].goals,
                info=info,
            )
        )
        k += 1
    return episodes


# --------------------------------------------------------------------------- vln


def _inside_box(point: NDArray[np.float64], o: ObjectLike) -> bool:
    """Whether ``point`` (3,) lies inside ``o``'s box (oriented by its ``yaw`` when it has one)."""
    c = np.asarray(o.center, dtype=np.float64)
    half = 0.5 * np.asarray(o.size, dtype=np.float64).reshape(-1)
    if half.size < 3:
        return False
    d = point - c
    yaw = float(getattr(o, "yaw", 0.0) or 0.0)
    cs, sn = math.cos(yaw), math.sin(yaw)
    local = np.array([cs * d[0] - sn * d[2], d[1], sn * d[0] + cs * d[2]])
    return bool(np.all(np.abs(local) < half))


def _hidden(p: ObjectLike, objects: Sequence[ObjectLike]) -> bool:
    """Whether ``p``'s centre lies inside a larger object's box (in a fridge, a drawer)."""
    c = np.asarray(p.center, dtype=np.float64)
    vol = float(np.prod(np.asarray(p.size, dtype=np.float64)))
    return any(
        q is not p and float(np.prod(np.asarray(q.size, dtype=np.float64))) > vol and _inside_box(c, q)
        for q in objects
    )


def _landmark_counts(
    o: ObjectLike,
    objects: Sequence[ObjectLike],
    cfg: EpisodeGenConfig,
    category: str,
    radius: float | None = None,
) -> dict[str, int]:
    """Landmark type -> instances within ``radius`` (default ``landmark_radius``) of ``o`` (not
    of ``category``, large enough, not hidden inside another object)."""
    radius = cfg.landmark_radius if radius is None else radius
    c = np.asarray(o.center, dtype=np.float64)
    out: dict[str, int] = {}
    for p in objects:
        if p is o or p.category.lower() in _NON_LANDMARKS or cfg.category_of(p.category) == category:
            continue
        size = np.asarray(p.size, dtype=np.float64)
        if size.size and float(size.max()) < cfg.min_landmark_size:
            continue
        if _planar(c, np.asarray(p.center, dtype=np.float64)) > radius:
            continue
        if _hidden(p, objects):
            continue
        out[p.category] = out.get(p.category, 0) + 1
    return out


def _landmarks(
    o: ObjectLike,
    objects: Sequence[ObjectLike],
    cfg: EpisodeGenConfig,
    category: str,
    radius: float | None = None,
) -> set[str]:
    """Landmark types within ``radius`` of ``o`` (see :func:`_landmark_counts`)."""
    return set(_landmark_counts(o, objects, cfg, category, radius))


def _footprint_area(o: ObjectLike) -> float:
    s = np.asarray(o.size, dtype=np.float64).reshape(-1)
    return float(s[0] * s[2]) if s.size >= 3 else 0.0


def _size_attribute(target: ObjectLike, distractors: Sequence[ObjectLike], cfg: EpisodeGenConfig) -> str:
    """ "large " / "small " when the target's footprint stands out from every distractor's, else ""."""
    area = _footprint_area(target)
    others = [_footprint_area(d) for d in distractors]
    if area > 0 and others and all(a > 0 for a in others):
        if area >= cfg.size_attribute_ratio * max(others):
            return "large "
        if area * cfg.size_attribute_ratio <= min(others):
            return "small "
    return ""


def _instruction(
    target: ObjectLike,
    distractors: Sequence[ObjectLike],
    landmarks: list[str],
    room: str | None,
    rng: np.random.Generator,
    cfg: EpisodeGenConfig,
    counts: Mapping[str, int] | None = None,
) -> tuple[str, str, list[str], list[str], str, list[str]]:
    """(instruction, phrasing name, landmark types used, their words, the target phrase and the
    landmark phrases as written without articles: what a correct parse returns)."""
    if cfg.phrasing == "natural":
        return _natural_instruction(target, distractors, landmarks, rng, cfg, counts or {})
    if cfg.phrasing != "templates":
        raise ValueError(f"phrasing must be 'natural' or 'templates', got {cfg.phrasing!r}")
    most = min(cfg.max_instruction_landmarks, len(landmarks))
    usable = [
        t for t in INSTRUCTION_TEMPLATES if t.n_landmarks <= most and (room is not None or not t.needs_room)
    ]
    tpl = usable[int(rng.integers(len(usable)))]  # phrasing first, so every style is equally likely
    n_lm = tpl.n_landmarks or int(rng.integers(1, most + 1))
    chosen = [landmarks[i] for i in sorted(rng.choice(len(landmarks), size=n_lm, replace=False))]
    words = [humanize(t, rng) for t in chosen]
    attrs = _size_attribute(target, distractors, cfg)
    target_word = humanize(target.category, rng)
    text = tpl.text.format(
        attrs=attrs,
        target=target_word,
        l_list=_join(words),
        l1=words[0],
        l2=words[1] if len(words) > 1 else "",
        a_l1=_article(words[0]),
        room=room or "",
    )
    return text, tpl.name, chosen, words, attrs + target_word, words


def _natural_instruction(
    target: ObjectLike,
    distractors: Sequence[ObjectLike],
    landmarks: list[str],
    rng: np.random.Generator,
    cfg: EpisodeGenConfig,
    counts: Mapping[str, int],
) -> tuple[str, str, list[str], list[str], str, list[str]]:
    """A people-like phrasing composed of parts (module docstring); the name says which parts."""
    most = min(cfg.max_instruction_landmarks, len(landmarks))
    n_lm = int(rng.integers(1, most + 1))
    chosen = [landmarks[i] for i in sorted(rng.choice(len(landmarks), size=n_lm, replace=False))]
    words, bare, phrases = [], [], []
    for t in chosen:
        word = humanize(t, rng)
        plural = counts.get(t, 1) >= 2 and float(rng.random()) < 0.5
        words.append(word)
        bare.append(pluralize(word) if plural else word)
        phrases.append(_noun_phrase(bare[-1], rng, plural=plural))
    verb = NATURAL_VERBS[int(rng.integers(len(NATURAL_VERBS)))]
    relation = NATURAL_RELATIONS[int(rng.integers(len(NATURAL_RELATIONS)))]
    attrs = _size_attribute(target, distractors, cfg) if float(rng.random()) < 0.5 else ""
    target_phrase = attrs + humanize(target.category, rng)
    text = " ".join(
        x for x in (verb, _noun_phrase(target_phrase, rng), relation, _natural_join(phrases, rng)) if x
    )
    clause = relation.split()[0] in ("that", "which", "that's")
    name = f"natural/{'verb' if verb else 'bare'}/{'clause' if clause else 'relation'}/{n_lm}"
    return text, name, chosen, words, target_phrase, bare


def vln_episodes_for_world(
    world: GenerationWorld,
    scene_id: str,
    n: int,
    rng: np.random.Generator,
    config: EpisodeGenConfig | None = None,
    id_prefix: str = "",
) -> list[Episode]:
    """Up to ``n`` VLN episodes in one house (see the module docstring for target rules)."""
    cfg = config or EpisodeGenConfig()
    objs = list(world.objects)
    candidates: list[tuple[ObjectLike, str, list[ObjectLike], list[str], dict[str, int]]] = []
    for o in objs:
        cat = cfg.category_of(o.category)
        if cat is None:
            continue
        c = np.asarray(o.center, dtype=np.float64)
        distractors = [
            d
            for d in objs
            if d is not o
            and cfg.category_of(d.category) == cat
            and _planar(c, np.asarray(d.center, dtype=np.float64)) >= cfg.min_distractor_separation
        ]
        if not distractors:
            continue
        own = _landmark_counts(o, objs, cfg, cat)
        theirs: set[str] = set()
        # Every other instance a stop could be mistaken at (beyond the success radius, the
        # neighbours of a dining set included) must lack the landmark, not only the far ones.
        for d in objs:
            if (
                d is not o
                and cfg.category_of(d.category) == cat
                and _planar(c, np.asarray(d.center, dtype=np.float64)) > cfg.success_radius
            ):
                theirs |= _landmarks(d, objs, cfg, cat, cfg.landmark_exclusion_radius)
        distinctive = sorted(set(own) - theirs)
        if distinctive:
            candidates.append((o, cat, distractors, distinctive, own))
    if not candidates:
        log.info("%s: no VLN target (needs a distractor and a distinctive landmark)", scene_id)
        return []
    order = list(rng.permutation(len(candidates)))
    episodes: list[Episode] = []
    k = 0
    while len(episodes) < n and order:
        ci = int(order[k % len(order)])
        o, cat, distractors, distinctive, counts = candidates[ci]
        goal = _goal(o, cat, world)
        t = _target(world, [goal], cfg)
        got = _sample_start(world, t, rng, cfg) if t is not None else None
        if got is None:
            order.remove(ci)
            continue
        start, info = got
        room_type = world.rooms.get(o.room_id) if o.room_id is not None else None
        room = humanize(room_type) if room_type else None
        text, tpl, used, words, target_phrase, phrases = _instruction(
            o, distractors, distinctive, room, rng, cfg, counts
        )
        info.update(
            {
                "target_object_id": goal.object_id,
                "landmarks": used,
                "landmark_words": words,
                "target_phrase": target_phrase,
                "landmark_phrases": phrases,
                "template": tpl,
                "distractors": [
                    {"object_id": str(d.object_id), "position": [float(x) for x in d.center]}
                    for d in distractors
                ],
            }
        )
        episodes.append(
            Episode(
                episode_id=f"{id_prefix}{len(episodes)}",
                scene_id=scene_id,
                start_position=start,
                start_rotation=yaw_to_quaternion(float(rng.uniform(-math.pi, math.pi))),
                object_category=cat,
                goals=[goal],
                instruction_text=text,
                info=info,
            )
        )
        k += 1
    return episodes


# --------------------------------------------------------------------------- files


def _make(
    task: Literal["objectnav", "vln"],
    houses_file: str | os.PathLike[str],
    out_file: str | os.PathLike[str],
    n_per_house: int,
    seed: int,
    config: EpisodeGenConfig,
    world_loader: WorldLoader | None,
    houses: Sequence[int] | None,
) -> list[Episode]:
    if n_per_house < 1:
        raise ValueError(f"n_per_house must be >= 1, got {n_per_house}")
    hf, of = Path(houses_file), Path(out_file)
    if not hf.is_file():
        raise FileNotFoundError(f"houses file {hf} does not exist")
    loader = world_loader or builtin_world
    indices = list(houses) if houses is not None else list(range(_count_houses(hf)))
    per_world = objectnav_episodes_for_world if task == "objectnav" else vln_episodes_for_world
    episodes: list[Episode] = []
    for i in indices:
        world = loader(f"{hf}#{i}")
        rng = np.random.default_rng([seed, i])
        eps = per_world(world, _scene_id_for(hf, i, of), n_per_house, rng, config, id_prefix=f"{i}-")
        if len(eps) < n_per_house:
            log.warning("house %d: %d of %d %s episodes", i, len(eps), n_per_house, task)
        episodes.extend(eps)
    if not episodes:
        raise ValueError(f"no {task} episode could be generated from {hf}")
    save_episodes(episodes, of, task=task, categories=list(config.categories))
    return episodes


def make_objectnav_episodes(
    houses_file: str | os.PathLike[str],
    out_file: str | os.PathLike[str],
    n_per_house: int = 6,
    seed: int = 0,
    categories: Mapping[str, tuple[str, ...]] | None = None,
    *,
    config: EpisodeGenConfig | None = None,
    world_loader: WorldLoader | None = None,
    houses: Sequence[int] | None = None,
) -> list[Episode]:
    """Generate ObjectNav episodes for every house of ``houses_file`` and write ``out_file``.

    Episode ids are ``<house index>-<k>``; ``scene_id`` is the houses file's
    path relative to ``out_file``'s folder plus ``#<index>``. Each house uses
    its own generator seeded by ``(seed, index)``.

    Raises:
        FileNotFoundError: when ``houses_file`` does not exist.
        ValueError: for ``n_per_house < 1``, a malformed house, or when no
            house yields a single episode.
    """
    cfg = config or EpisodeGenConfig()
    if categories is not None:
        cfg = EpisodeGenConfig(**{**cfg.__dict__, "categories": dict(categories)})
    return _make("objectnav", houses_file, out_file, n_per_house, seed, cfg, world_loader, houses)


def make_vln_episodes(
    houses_file: str | os.PathLike[str],
    out_file: str | os.PathLike[str],
    n_per_house: int = 5,
    seed: int = 0,
    categories: Mapping[str, tuple[str, ...]] | None = None,
    *,
    config: EpisodeGenConfig | None = None,
    world_loader: WorldLoader | None = None,
    houses: Sequence[int] | None = None,
) -> list[Episode]:
    """Generate VLN episodes (VLN-Game schema) for every house and write ``out_file``."""
    cfg = config or EpisodeGenConfig()
    if categories is not None:
        cfg = EpisodeGenConfig(**{**cfg.__dict__, "categories": dict(categories)})
    return _make("vln", houses_file, out_file, n_per_house, seed, cfg, world_loader, houses)


def make_episodes(
    houses_file: str | os.PathLike[str],
    out_file: str | os.PathLike[str],
    task: Literal["objectnav", "vln"] = "objectnav",
    per_house: int | None = None,
    seed: int = 0,
    houses: Sequence[int] | None = None,
) -> list[Episode]:
    """Entry point of ``r2f episodes make HOUSES --out FILE [--task] [--per-house] [--seed]
    [--houses RANGES]``.

    ``per_house`` defaults to the paper's 6 (ObjectNav) / 5 (VLN) per scene. ``houses`` picks the
    house indices (all by default); a house's episodes depend only on ``seed`` and its index, so
    disjoint index sets give disjoint splits of the same episodes.

    Raises:
        ValueError: when an index in ``houses`` is beyond the file's houses.
    """
    if houses is not None:
        n = _count_houses(Path(houses_file))
        beyond = [i for i in houses if not 0 <= i < n]
        if beyond:
            raise ValueError(f"{houses_file} holds {n} houses (indices 0-{n - 1}); no house {beyond[0]}")
    if task == "objectnav":
        return make_objectnav_episodes(houses_file, out_file, per_house or 6, seed, houses=houses)
    if task == "vln":
        return make_vln_episodes(houses_file, out_file, per_house or 5, seed, houses=houses)
    raise ValueError(f"task must be 'objectnav' or 'vln', got {task!r}")
