"""An error model over the label encoder: perception that errs the way a zero-shot dense encoder does.

The label encoder reports each pixel's true category. :class:`LabelNoise` corrupts that per-pixel
report before the encoder averages it into patch features, with five components:

* **look-alike confusion**: part of an object instance is reported as a similar category (an
  armchair as a sofa). Which categories are similar comes from the text-embedding similarity of
  the category names (:class:`LookalikeTable`, ``r2f/data/lookalikes.json``), never from episodes.
  A share ``confusion_rate`` of the instances is confused persistently (the same look-alike, in
  every view of the episode), over an area share that flickers per frame around
  ``confusion_extent``; any other instance flickers into a look-alike with ``confusion_flicker``
  per frame;
* **misses**: a whole instance is reported as background, more often the smaller it appears
  (pixels) and the farther it is (metres);
* **hallucinated blobs**: a plausible category painted on structure (walls, floors, doors), at
  spots fixed in the world, so a real encoder's stubborn false positive (the picture it keeps
  taking for a plant) is seen again from every view;
* **edge errors**: object masks eroded or dilated by a few pixels at their boundaries;
* **score spread**: a per-instance share of pixels reported as background (a weaker response)
  and per-patch Gaussian feature noise, so cosine scores are spread rather than a step function.

Every random draw is a hash of (``seed``, episode key, frame index, instance id or world cell,
component): the corruption of a frame depends on nothing else, so it is reproducible per episode
and frame whatever ran before. ``level="clean"`` with no parameter set is no model at all
(:func:`make_label_noise` returns None): the encoder's output is unchanged bit for bit.
"""

from __future__ import annotations

import json
import logging
import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass, fields
from importlib import resources
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.types import Observation

log = logging.getLogger(__name__)

__all__ = [
    "HALLUCINATION_CATEGORIES",
    "LEVELS",
    "STRUCTURE_CATEGORIES",
    "LabelNoise",
    "LabelNoiseConfig",
    "LookalikeTable",
    "NoiseParams",
    "episode_noise_key",
    "make_label_noise",
]

NoiseLevel = Literal["clean", "realistic", "hard"]

STRUCTURE_CATEGORIES = frozenset({"Wall", "Floor", "Ceiling", "Door", "Window"})
"""Categories that are structure, not objects: never missed or confused; hallucinations land on them."""

HALLUCINATION_CATEGORIES: tuple[str, ...] = (
    "Television",
    "HousePlant",
    "Chair",
    "ArmChair",
    "Sofa",
    "Bed",
    "Toilet",
    "Painting",
)
"""Categories a hallucinated blob takes: the six ObjectNav targets' types (what a zero-shot encoder is
asked about) and paintings (the flat, framed thing walls show)."""


@dataclass(frozen=True)
class NoiseParams:
    """The resolved parameters of the error model (ranges in :class:`LabelNoiseConfig`)."""

    confusion_rate: float = 0.0
    confusion_extent: float = 0.0
    confusion_flicker: float = 0.0
    lookalike_k: int = 3
    miss_half_pixels: float = 0.0
    miss_start_m: float = 2.0
    miss_per_m: float = 0.0
    miss_persistence: float = 0.0
    hallucination_rate: float = 0.0
    hallucination_size_m: float = 0.5
    hallucination_cell_m: float = 1.0
    edge_px: int = 0
    score_dropout: float = 0.0
    feature_noise: float = 0.0

    @property
    def is_identity(self) -> bool:
        """Whether the model changes nothing (every component off)."""
        return not (
            self.confusion_rate > 0
            or self.confusion_flicker > 0
            or self.miss_half_pixels > 0
            or self.miss_per_m > 0
            or self.hallucination_rate > 0
            or self.edge_px > 0
            or self.score_dropout > 0
            or self.feature_noise > 0
        )


LEVELS: dict[str, NoiseParams] = {
    "clean": NoiseParams(),
    "realistic": NoiseParams(
        confusion_rate=0.3,
        confusion_extent=0.7,
        confusion_flicker=0.15,
        lookalike_k=3,
        miss_half_pixels=400.0,
        miss_start_m=2.0,
        miss_per_m=0.15,
        miss_persistence=0.5,
        hallucination_rate=0.04,
        hallucination_size_m=0.5,
        hallucination_cell_m=1.0,
        edge_px=3,
        score_dropout=0.3,
        feature_noise=0.3,
    ),
    "hard": NoiseParams(
        confusion_rate=0.41,
        confusion_extent=0.775,
        confusion_flicker=0.19,
        lookalike_k=4,
        miss_half_pixels=850.0,
        miss_start_m=1.6,
        miss_per_m=0.19,
        miss_persistence=0.5,
        hallucination_rate=0.07,
        hallucination_size_m=0.5,
        hallucination_cell_m=1.0,
        edge_px=4,
        score_dropout=0.375,
        feature_noise=0.3,
    ),
}
"""Each level's parameters; ``realistic`` and ``hard`` calibrated with ``r2f bench perception``
(``benchmarks/RESULTS.md``, the error model's section)."""


@dataclass(frozen=True)
class LabelNoiseConfig(Checked):
    """The label encoder's error model (``agent.encoder.noise``): a level, and any parameter of it
    set on its own. A parameter left ``None`` takes the level's value (:data:`LEVELS`)."""

    level: NoiseLevel = "clean"
    """``clean`` (no error: the label encoder as it is), ``realistic`` (mIoU about 0.45 over the
    ObjectNav categories, like a zero-shot dense encoder on a few large indoor categories) or
    ``hard`` (about 0.30, like NA-RADIO over Replica's many classes)."""
    seed: int = ranged(0, ge=0, le=2**32 - 1)
    """Seed of every draw (hashed with the episode key, the frame index and the instance id)."""
    confusion_rate: float | None = ranged(None, ge=0.0, le=1.0)
    """[0, 1]: share of object instances persistently reported (in part) as a look-alike."""
    confusion_extent: float | None = ranged(None, ge=0.0, le=1.0)
    """[0, 1]: mean share of a confused instance's area shown as the look-alike; it flickers per
    frame uniformly within +-50% of itself."""
    confusion_flicker: float | None = ranged(None, ge=0.0, le=1.0)
    """[0, 1]: probability per frame that an instance not persistently confused shows a look-alike."""
    lookalike_k: int | None = ranged(None, ge=1, le=10)
    """[1, 10]: an instance's look-alike is drawn among its category's k most similar categories."""
    miss_half_pixels: float | None = ranged(None, ge=0.0, le=1e7)
    """[0, 1e7] pixels: apparent size at which half the instances are missed (p = h / (h + pixels));
    0 = no size misses."""
    miss_start_m: float | None = ranged(None, ge=0.0, le=100.0)
    """[0, 100] m: distance from which misses by distance begin."""
    miss_per_m: float | None = ranged(None, ge=0.0, le=1.0)
    """[0, 1] per metre: rise of the miss probability per metre beyond ``miss_start_m``."""
    miss_persistence: float | None = ranged(None, ge=0.0, le=1.0)
    """[0, 1]: share of a miss draw kept per instance over the episode (the rest is drawn per frame)."""
    hallucination_rate: float | None = ranged(None, ge=0.0, le=1.0)
    """[0, 1]: probability that a world cell of structure shows a hallucinated blob."""
    hallucination_size_m: float | None = ranged(None, gt=0.0, le=5.0)
    """(0, 5] m: diameter of a hallucinated blob (its pixel radius follows the depth)."""
    hallucination_cell_m: float | None = ranged(None, gt=0.0, le=10.0)
    """(0, 10] m: side of the world cells a hallucination is anchored to."""
    edge_px: int | None = ranged(None, ge=0, le=16)
    """[0, 16] pixels: largest erosion or dilation of an object mask per frame."""
    score_dropout: float | None = ranged(None, ge=0.0, le=0.99)
    """[0, 1): largest share of an instance's pixels reported as background (per instance, fixed
    over the episode): spreads the patch scores of true objects."""
    feature_noise: float | None = ranged(None, ge=0.0, le=10.0)
    """[0, 10]: expected norm of the Gaussian vector added to each unit patch feature (then
    renormalised); the cosine to the clean feature is about 1 / sqrt(1 + x**2)."""

    def params(self) -> NoiseParams:
        """The level's parameters with the ones set here in place."""
        base = LEVELS[self.level]
        given = {
            f.name: getattr(self, f.name) for f in fields(NoiseParams) if getattr(self, f.name) is not None
        }
        return NoiseParams(**{**{f.name: getattr(base, f.name) for f in fields(NoiseParams)}, **given})


def episode_noise_key(scene_id: str, episode_id: str) -> int:
    """The episode's key in the error model's draws: a stable 32-bit hash of its scene and id."""
    return zlib.crc32(f"{scene_id}\n{episode_id}".encode())


# -- hashing -----------------------------------------------------------------------------------

_STREAMS = {name: i + 1 for i, name in enumerate(
    ("confused", "which", "extent", "offset", "flicker", "miss_p", "miss_f", "dropout",
     "hall_on", "hall_cat", "edge_sign", "frame")
)}  # fmt: skip


def _mix(x: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """splitmix64's finaliser: a bijective scramble of 64-bit words."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def _uniform(*parts: Any) -> NDArray[np.float64]:
    """Uniform [0, 1) values, one per element of the broadcast ``parts`` (integers, any sign)."""
    arrays = np.broadcast_arrays(*[np.asarray(p, dtype=np.int64) for p in parts])
    h = np.full(arrays[0].shape, 0x9E3779B97F4A7C15, dtype=np.uint64)
    with np.errstate(over="ignore"):
        for a in arrays:
            h = _mix(h ^ a.astype(np.uint64))
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


# -- look-alikes -------------------------------------------------------------------------------


class LookalikeTable:
    """Category -> its most similar categories by the text-embedding similarity of their names.

    The table ``r2f/data/lookalikes.json`` lists, for each ProcTHOR objectType (and the structure
    types), the most similar other types in the all-MiniLM-L6-v2 space the label encoder embeds
    with (``scripts/build_lookalike_table.py``). A category the table does not list is looked up
    against the table's vocabulary with ``embed`` (texts -> unit embeddings) when one is given.
    """

    def __init__(
        self,
        neighbours: dict[str, list[tuple[str, float]]],
        embed: Callable[[list[str]], NDArray[np.float32]] | None = None,
        text_of: Callable[[str], str] | None = None,
    ) -> None:
        self._neighbours = {k: sorted(v, key=lambda p: -p[1]) for k, v in neighbours.items()}
        self._embed = embed
        self._text_of = text_of or (lambda s: s)
        self._vocab_emb: NDArray[np.float32] | None = None

    @classmethod
    def packaged(cls, **kwargs: Any) -> LookalikeTable:
        """The table shipped with the package."""
        data = json.loads(resources.files("r2f").joinpath("data", "lookalikes.json").read_text())
        return cls({k: [(str(n), float(s)) for n, s in v] for k, v in data["neighbours"].items()}, **kwargs)

    @property
    def vocabulary(self) -> list[str]:
        return sorted(self._neighbours)

    def lookalikes(self, category: str, k: int) -> list[tuple[str, float]]:
        """The ``k`` object categories most similar to ``category`` (name, cosine), most similar
        first. Structure is left out: an object taken for a wall is a miss, not a look-alike."""
        found = self._neighbours.get(category)
        if found is None:
            found = self._computed(category)
        return [p for p in found if p[0] not in STRUCTURE_CATEGORIES][:k]

    def _computed(self, category: str) -> list[tuple[str, float]]:
        if self._embed is None:
            self._neighbours[category] = []
            return []
        vocab = self.vocabulary
        if self._vocab_emb is None:
            self._vocab_emb = self._embed([self._text_of(v) for v in vocab])
        e = self._embed([self._text_of(category)])[0]
        sims = self._vocab_emb @ e
        order = [int(i) for i in np.argsort(-sims, kind="stable") if vocab[int(i)] != category]
        found = [(vocab[i], float(sims[i])) for i in order[:10]]
        self._neighbours[category] = found
        return found


# -- the model ---------------------------------------------------------------------------------


class LabelNoise:
    """Corrupts the label encoder's per-pixel category rows of one frame (see the module docstring).

    Args:
        params: the resolved parameters.
        seed: the seed of every draw.
        category_of: instance id -> category name (None: unknown, reported as background).
        centre_of: instance id -> (3,) world centre of the object, or None (structure).
        row_of_category: category name -> row of the encoder's embedding table (adds it if new).
        lookalikes: the look-alike table.
    """

    def __init__(
        self,
        params: NoiseParams,
        seed: int,
        category_of: Callable[[int], str | None],
        centre_of: Callable[[int], NDArray[np.float64] | None],
        row_of_category: Callable[[str], int],
        lookalikes: LookalikeTable,
    ) -> None:
        self.params = params
        self.seed = int(seed)
        self.category_of = category_of
        self.centre_of = centre_of
        self.row_of_category = row_of_category
        self.lookalikes = lookalikes
        self.episode_key = 0
        self._instances: dict[int, tuple[bool, int, NDArray[np.float64] | None]] = {}

    def reset(self, episode_key: int, category_of: Any = None, centre_of: Any = None) -> None:
        """Start an episode: its key seeds every draw; ids are per scene."""
        self.episode_key = int(episode_key)
        if category_of is not None:
            self.category_of = category_of
        if centre_of is not None:
            self.centre_of = centre_of
        self._instances.clear()

    def _instance(self, inst: int) -> tuple[bool, int, NDArray[np.float64] | None]:
        """(is an object, row of its persistent look-alike or -1, world centre) of id ``inst``."""
        found = self._instances.get(inst)
        if found is None:
            name = self.category_of(inst) if inst >= 0 else None
            is_object = name is not None and name not in STRUCTURE_CATEGORIES
            row = -1
            if is_object:
                assert name is not None
                options = self.lookalikes.lookalikes(name, self.params.lookalike_k)
                if options:
                    w = np.array([max(s, 1e-3) for _, s in options])
                    u = float(_uniform(self.seed, self.episode_key, _STREAMS["which"], inst)[()])
                    pick = int(np.searchsorted(np.cumsum(w) / w.sum(), u, side="right"))
                    row = self.row_of_category(options[min(pick, len(options) - 1)][0])
            centre = self.centre_of(inst) if is_object else None
            found = (is_object, row, None if centre is None else np.asarray(centre, dtype=np.float64))
            self._instances[inst] = found
        return found

    def corrupt(
        self, sem: NDArray[np.integer], rows: NDArray[np.int64], obs: Observation, background_row: int
    ) -> NDArray[np.int64]:
        """The corrupted rows (H, W) of a frame whose instance ids are ``sem`` (H, W) and true
        category rows ``rows`` (H, W); ``obs`` gives depth, pose, intrinsics and the frame index."""
        p = self.params
        frame = int(obs.step)
        key = (self.seed, self.episode_key)
        h, w = sem.shape
        flat = np.ascontiguousarray(sem, dtype=np.int64).reshape(-1)
        counts = np.bincount(flat + 1)
        ids = np.flatnonzero(counts) - 1
        n_px = counts[ids + 1].astype(np.float64)
        lut = np.zeros(len(counts), dtype=np.int64)
        lut[ids + 1] = np.arange(len(ids))
        index = lut[flat + 1]  # instance index of each pixel (H*W,)
        info = [self._instance(int(i)) for i in ids]
        is_object = np.array([o for o, _, _ in info], dtype=bool)
        look_row = np.array([r for _, r, _ in info], dtype=np.int64)
        camera = obs.pose[:3, 3]
        dist = np.array(
            [np.nan if c is None else math.hypot(c[0] - camera[0], c[2] - camera[2]) for _, _, c in info]
        )
        out = np.array(rows, dtype=np.int64).reshape(-1)

        # Look-alike confusion: persistent per instance, extent and stray confusions per frame.
        confusable = is_object & (look_row >= 0)
        persistent = _uniform(*key, _STREAMS["confused"], ids) < p.confusion_rate
        stray = _uniform(*key, _STREAMS["flicker"], ids, frame) < p.confusion_flicker
        extent = p.confusion_extent * (0.5 + _uniform(*key, _STREAMS["extent"], ids, frame))
        extent = np.where(persistent, extent, np.where(stray, p.confusion_extent, 0.0))
        extent = np.where(confusable, np.minimum(extent, 1.0), 0.0)
        if extent.any():
            field = self._region_field(h, w, frame).reshape(-1)
            offset = _uniform(*key, _STREAMS["offset"], ids)
            px_field = (field + offset[index]) % 1.0
            take = px_field < extent[index]
            out[take] = look_row[index[take]]

        # Score spread: a fixed share of each instance's pixels reads as background.
        if p.score_dropout > 0:
            share = p.score_dropout * _uniform(*key, _STREAMS["dropout"], ids)
            share = np.where(is_object, share, 0.0)
            rng = np.random.default_rng([self.seed, self.episode_key, frame, _STREAMS["dropout"]])
            drop = rng.random(flat.shape[0], dtype=np.float32) < share[index]
            out[drop] = background_row

        # Misses by apparent size and distance: the whole instance reads as background.
        p_miss = np.zeros(len(ids))
        if p.miss_half_pixels > 0:
            p_miss = p.miss_half_pixels / (p.miss_half_pixels + n_px)
        if p.miss_per_m > 0:
            p_far = np.clip(p.miss_per_m * (np.nan_to_num(dist, nan=0.0) - p.miss_start_m), 0.0, 1.0)
            p_miss = 1.0 - (1.0 - p_miss) * (1.0 - p_far)
        if p_miss.any():
            keep = _uniform(*key, _STREAMS["miss_p"], ids) < p.miss_persistence
            u = np.where(
                keep,
                _uniform(*key, _STREAMS["miss_p"], ids, -1),
                _uniform(*key, _STREAMS["miss_f"], ids, frame),
            )
            missed = is_object & (u < p_miss)
            if missed.any():
                out[missed[index]] = background_row

        out2 = out.reshape(h, w)
        if p.edge_px > 0:
            out2 = self._edges(out2, index.reshape(h, w), is_object, ids, frame)
        if p.hallucination_rate > 0:
            self._hallucinate(out2, index.reshape(h, w), is_object, obs)
        return out2

    def _region_field(self, h: int, w: int, frame: int) -> NDArray[np.float64]:
        """(H, W) uniform values constant over 32 px blocks: confused regions are contiguous."""
        block = 32
        gw = -(-w // block)
        cells = (np.arange(h)[:, None] // block) * gw + np.arange(w)[None, :] // block
        coarse = _uniform(self.seed, self.episode_key, _STREAMS["frame"], frame, np.arange(cells.max() + 1))
        return coarse[cells]

    def _edges(
        self,
        out: NDArray[np.int64],
        index: NDArray[np.int64],
        is_object: NDArray[np.bool_],
        ids: NDArray[np.int64],
        frame: int,
    ) -> NDArray[np.int64]:
        """Each object's mask dilated (onto structure) or eroded (by its neighbours) by a per-frame
        width of 0..edge_px pixels; the sign is drawn per instance and frame."""
        key = (self.seed, self.episode_key)
        width = int(_uniform(*key, _STREAMS["edge_sign"], -1, frame)[()] * (self.params.edge_px + 1))
        if width == 0:
            return out
        dilate = is_object & (_uniform(*key, _STREAMS["edge_sign"], ids, frame) < 0.5)
        erode = is_object & ~dilate
        from r2f.perception._noise_kernels import grow_edges

        return grow_edges(out, np.ascontiguousarray(index), is_object, dilate, erode, width)

    def _hallucinate(
        self, out: NDArray[np.int64], index: NDArray[np.int64], is_object: NDArray[np.bool_], obs: Observation
    ) -> None:
        """Blobs of a plausible category on structure, anchored to world cells (in place)."""
        p = self.params
        depth = obs.depth
        k = obs.intrinsics
        h, w = out.shape
        stride = 24
        vs, us = np.mgrid[stride // 2 : h : stride, stride // 2 : w : stride]
        vs, us = vs.reshape(-1), us.reshape(-1)
        z = np.asarray(depth[vs, us], dtype=np.float64)
        ok = np.isfinite(z) & (z > 0) & ~is_object[index[vs, us]]
        if not ok.any():
            return
        vs, us, z = vs[ok], us[ok], z[ok]
        cam = np.stack([(us - k.cx) / k.fx * z, (vs - k.cy) / k.fy * z, z], axis=1)
        world = cam @ obs.pose[:3, :3].T + obs.pose[:3, 3]
        cell = np.floor(world / p.hallucination_cell_m).astype(np.int64)
        key = (self.seed, self.episode_key)
        on = _uniform(*key, _STREAMS["hall_on"], cell[:, 0], cell[:, 1], cell[:, 2]) < p.hallucination_rate
        if not on.any():
            return
        seen: set[tuple[int, int, int]] = set()
        n_cat = len(HALLUCINATION_CATEGORIES)
        for j in np.flatnonzero(on):
            c = (int(cell[j, 0]), int(cell[j, 1]), int(cell[j, 2]))
            if c in seen:
                continue
            seen.add(c)
            pick = int(_uniform(*key, _STREAMS["hall_cat"], *c)[()] * n_cat)
            row = self.row_of_category(HALLUCINATION_CATEGORIES[pick])
            r = max(2, round(k.fx * 0.5 * p.hallucination_size_m / z[j]))
            v0, v1, u0, u1 = (
                max(0, vs[j] - r),
                min(h, vs[j] + r + 1),
                max(0, us[j] - r),
                min(w, us[j] + r + 1),
            )
            yy, xx = np.ogrid[v0:v1, u0:u1]
            disc = (yy - vs[j]) ** 2 + (xx - us[j]) ** 2 <= r * r
            disc &= ~is_object[index[v0:v1, u0:u1]]
            out[v0:v1, u0:u1][disc] = row

    def perturb(self, feats: NDArray[np.float32], frame: int) -> NDArray[np.float32]:
        """Unit patch features (n, D) with the Gaussian feature noise of ``frame`` added (not
        renormalised)."""
        sigma = self.params.feature_noise
        if sigma <= 0:
            return feats
        rng = np.random.default_rng([self.seed, self.episode_key, frame, _STREAMS["frame"]])
        sd = sigma / math.sqrt(feats.shape[1])
        return feats + np.float32(sd) * rng.standard_normal(feats.shape, dtype=np.float32)


def make_label_noise(
    config: LabelNoiseConfig,
    category_of: Callable[[int], str | None],
    centre_of: Callable[[int], NDArray[np.float64] | None],
    row_of_category: Callable[[str], int],
    lookalikes: LookalikeTable | None = None,
) -> LabelNoise | None:
    """The error model of ``config``, or None when it changes nothing (``clean``)."""
    params = config.params()
    if params.is_identity:
        return None
    return LabelNoise(
        params, config.seed, category_of, centre_of, row_of_category, lookalikes or LookalikeTable.packaged()
    )
