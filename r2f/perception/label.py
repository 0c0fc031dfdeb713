"""Ground-truth label encoder: rendered semantic ids -> category names -> text embeddings.

The embedded default for the built-in simulator, an explicit perception mode
for controlled experiments. It reads only what a camera would deliver in a
simulator — the rendered per-pixel instance-id image ``obs.semantic`` — and a
``category_of`` lookup (instance id -> category name, from the scene), never
object positions.

Per frame:

1. each instance id present in the frame is mapped to its category name
   (ProcTHOR objectTypes such as ``"ArmChair"`` are split into words,
   ``"arm chair"``), and the name to its all-MiniLM-L6-v2 embedding (cached);
2. pixels with id ``-1`` (the ray hit nothing) or an id ``category_of`` does not
   know get the embedding of ``LabelEncoderConfig.background_text``
   ("nothing"; structure such as walls and floors has its own ids and names in
   the built-in simulator, so it embeds as "wall", "floor", "ceiling", "door");
3. per-pixel embeddings are averaged over 16 x 16 px patches (so patches on a
   boundary blend their categories, like a ViT's) and renormalised;
4. optional seeded Gaussian noise is added per patch, then renormalised.

With an error model (``LabelEncoderConfig.noise`` other than ``clean``,
:mod:`r2f.perception.label_noise`), step 1's per-pixel categories are corrupted first
(look-alike confusion, misses, hallucinations, edge errors, score spread) and the patch
features get its feature noise; ``clean`` takes the path above unchanged.

Room context (``LabelEncoderConfig.room_context``, off by default): structure
ids (a room's floor, ceiling, wall copies) are embedded with their room's type
before the structure word, ``"bathroom floor"``, ``"kitchen wall"``, the room
type coming from a second lookup ``room_of`` (structure id -> ProcTHOR
``roomType`` such as ``"LivingRoom"`` -> ``"living room"``; ``Scene.room_type_of``).
Dense VLM features of a bathroom floor carry "bathroom"; with the option the
label encoder's do too. Ids ``room_of`` gives no room (objects, door panels,
exterior walls) keep their own category text.

Queries go through the same text model, so a patch of a pure category has
similarity 1.0 to its own name. The work is vectorised: ids are mapped
through a lookup table and patch means are one ``bincount`` over
(patch, id) pairs followed by a (patches x ids) @ (ids x D) product.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.perception.base import DenseEncoder, EncoderThresholds, l2_normalize
from r2f.perception.label_noise import LabelNoise, LabelNoiseConfig, make_label_noise
from r2f.perception.presets import LABEL_MINILM_THRESHOLDS
from r2f.perception.text import MiniLMTextModel, TextModelConfig
from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)

CategoryLookup = Callable[[int], str | None] | Mapping[int, str]
"""Instance id -> category name (``None`` or missing = unknown)."""

RoomLookup = Callable[[int], str | None] | Mapping[int, str]
"""Structure id -> room type (``None`` or missing = no room: objects, unknown ids)."""

CentreLookup = Callable[[int], NDArray[np.float64] | None]
"""Instance id -> (3,) world centre of the object (``None`` = structure or unknown); read by the
error model only (misses by distance)."""

PROCTHOR_ROOM_TYPES = ("Bathroom", "Bedroom", "Kitchen", "LivingRoom")
"""ProcTHOR's ``roomType`` names (the generator writes the same four): the room-type vocabulary of
the label encoder's channel and of the zero-shot one (:mod:`r2f.perception.room_classifier`)."""


@dataclass(frozen=True)
class LabelEncoderConfig(Checked):
    """Settings of :class:`LabelEncoder`."""

    patch_size: int = ranged(16, ge=1, le=4096)
    """Patch side in pixels; the grid is (round(H / p), round(W / p)) cells tiling the image."""
    background_text: str = "nothing"
    """Text embedded for id -1 and unknown ids. "nothing" has the lowest similarity to the
    six ObjectNav queries of the candidates measured (max 0.344 vs 0.378 "background",
    0.469 "wall", 0.485 "floor"; scripts/calibrate_label_encoder.py)."""
    split_camel_case: bool = True
    """Turn ProcTHOR objectTypes into words ("ArmChair" -> "arm chair", "TVStand" -> "tv stand")."""
    noise_std: float = ranged(0.0, ge=0.0, le=100.0)
    """Feature noise: each unit patch feature gets a Gaussian vector added whose expected norm
    is ``noise_std`` (per-dimension std ``noise_std / sqrt(D)``), then is renormalised; the
    expected cosine to the clean feature is about ``1 / sqrt(1 + noise_std**2)``. 0 = none."""
    seed: int = ranged(0, ge=0, le=2**32 - 1)
    """Seed of the noise generator (re-seeded by :meth:`LabelEncoder.reset`)."""
    max_lut_id: int = ranged(1 << 22, ge=0, le=1 << 30)
    """Largest instance id mapped with a dense lookup table; larger ids fall back to np.unique."""
    room_context: bool = False
    """Embed structure ids (floor, ceiling, wall copies) as "<room type> <structure>" ("bathroom
    floor") from the ``room_of`` lookup; objects keep their category text. Off: every id embeds its
    category alone (the thresholds in ``LABEL_MINILM_THRESHOLDS`` were measured that way)."""
    room_channel: bool = False
    """Also return a room-type channel (:attr:`r2f.types.FeatureMap.room_ids`): each patch's most
    frequent room among its structure pixels, from the ``room_of`` lookup (the scene's room
    annotations, as for ``room_context``), -1 where the patch shows no structure of a known room.
    The features are unchanged. A room classifier's output with perfect accuracy: an upper bound
    of what a real one gives (read by R2F's room-prior tier, :mod:`r2f.world.room_prior`)."""
    room_types: tuple[str, ...] = PROCTHOR_ROOM_TYPES
    """Room types of the channel (ProcTHOR ``roomType``; the generator writes the same four);
    a room of another type counts as no room (logged once per type)."""
    room_sample_stride: int = ranged(8, ge=1, le=4096)
    """The room channel reads every this-many-th pixel along rows and columns (4 per 16 px patch
    at 8): a patch's room is a majority vote, and the full image would cost ~1 ms per frame."""
    text: TextModelConfig = field(default_factory=TextModelConfig)
    """Text model settings."""
    noise: LabelNoiseConfig = field(default_factory=LabelNoiseConfig)
    """The error model (:mod:`r2f.perception.label_noise`); ``clean`` = none."""

    def check(self) -> None:
        if self.room_channel and len(set(self.room_types)) != len(self.room_types):
            raise ValueError(f"LabelEncoderConfig.room_types must be distinct, got {self.room_types}")


@nb.njit(cache=True, nogil=True)
def _patch_row_weights(sem, lut, cell_rows, cell_cols, gw, n_cells, n_rows):
    """Pixel counts of the embedding-table rows used by an (H, W) id image, per patch cell.

    The row of pixel ``(v, u)`` is ``lut[sem[v, u] + 1]``; its cell is
    ``cell_rows[v] * gw + cell_cols[u]``. Returns (ok, counts, used): ``used`` the rows that
    occur, increasing, and ``counts`` (n_cells, len(used)) float32 (exact integers), i.e.
    ``full_counts[:, used]``; ``ok`` is False when a pixel's id is outside the table or not
    resolved yet (the caller resolves it and takes the general path)."""
    h, w = sem.shape
    full = np.zeros((n_cells, n_rows), dtype=np.int32)
    n_lut = lut.shape[0]
    for v in range(h):
        base = cell_rows[v] * gw
        for u in range(w):
            i = sem[v, u] + 1
            if i < 0 or i >= n_lut:
                return False, np.zeros((0, 0), dtype=np.float32), np.zeros(0, dtype=np.int64)
            r = lut[i]
            if r < 0:
                return False, np.zeros((0, 0), dtype=np.float32), np.zeros(0, dtype=np.int64)
            full[base + cell_cols[u], r] += 1
    seen = np.zeros(n_rows, dtype=np.bool_)
    for c in range(n_cells):
        for r in range(n_rows):
            if full[c, r]:
                seen[r] = True
    used = np.flatnonzero(seen)
    out = np.empty((n_cells, used.shape[0]), dtype=np.float32)
    for c in range(n_cells):
        for k in range(used.shape[0]):
            out[c, k] = full[c, used[k]]
    return True, out, used


@nb.njit(cache=True, nogil=True)
def _unresolved_entries(sem, lut):
    """Lookup-table entries (``id + 1``, increasing) of the ids of an (H, W) id image that are
    not resolved yet (``lut[id + 1] < 0``); every ``id + 1`` must be a valid index of ``lut``."""
    h, w = sem.shape
    missing = np.zeros(lut.shape[0], dtype=np.bool_)
    for v in range(h):
        for u in range(w):
            i = sem[v, u] + 1
            if lut[i] < 0:
                missing[i] = True
    return np.flatnonzero(missing)


_BLAS_CONTROLLER: Any = None


def _one_blas_thread() -> Any:
    """Context that runs BLAS calls on one thread (the previous limits are restored after)."""
    global _BLAS_CONTROLLER
    if _BLAS_CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _BLAS_CONTROLLER = ThreadpoolController().select(user_api="blas")
    return _BLAS_CONTROLLER.limit(limits=1)


_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")


def category_text(name: str, split_camel_case: bool = True) -> str:
    """Text for a category name: ``"ArmChair"`` -> ``"arm chair"``, ``"TVStand"`` -> ``"tv stand"``.

    Names that already contain spaces or underscores are only lower-cased
    (underscores become spaces).
    """
    n = name.strip().replace("_", " ")
    if split_camel_case and " " not in n:
        words = _CAMEL.findall(n)
        if words:
            n = " ".join(words)
    return n.lower()


class LabelEncoder(DenseEncoder):
    """Ground-truth semantic encoder in the all-MiniLM-L6-v2 text space (D = 384).

    Args:
        category_of: instance id -> category name (a callable such as
            ``Scene.category_of`` or a mapping); can be (re)set with :meth:`reset`.
        room_of: structure id -> room type (``Scene.room_type_of`` or a mapping), read only
            with ``config.room_context``; can be (re)set with :meth:`reset`.
        centre_of: instance id -> world centre of the object, read only by the error model
            (``config.noise``); can be (re)set with :meth:`reset`.
        config: encoder settings.
        text_model: a text model (the process-wide shared one by default; it loads its
            weights only for texts missing from the on-disk embedding cache).
        thresholds: override of the measured thresholds.
    """

    def __init__(
        self,
        category_of: CategoryLookup | None = None,
        config: LabelEncoderConfig | None = None,
        text_model: MiniLMTextModel | None = None,
        thresholds: EncoderThresholds | None = None,
        room_of: RoomLookup | None = None,
        centre_of: CentreLookup | None = None,
    ) -> None:
        super().__init__()
        self.config = config or LabelEncoderConfig()
        self.text_model = text_model or MiniLMTextModel.shared(self.config.text)
        self._thresholds = thresholds or LABEL_MINILM_THRESHOLDS
        self._category_of: CategoryLookup | None = category_of
        self._room_of: RoomLookup | None = room_of
        self._id_rows: dict[int, int] = {}  # instance id -> row of self._table
        self._lut = np.full(1, -1, dtype=np.int64)  # instance id + 1 -> row (-1: unresolved)
        self._table = np.zeros((0, self.dim), dtype=np.float32)
        self._text_rows: dict[str, int] = {}
        self._cells: dict[tuple[int, int], tuple[int, int, NDArray[np.int64], NDArray[np.int64]]] = {}
        self._rng = np.random.default_rng(self.config.seed)
        self._background_row = self._row_for_text(self.config.background_text)
        self._room_index_of: dict[int, int] = {}  # instance id -> index into room_types, -1 none
        self._unknown_room_types: set[str] = set()
        self._centre_of = centre_of
        split = self.config.split_camel_case
        self._noise: LabelNoise | None = make_label_noise(
            self.config.noise,
            self._name_of,
            lambda inst: None if self._centre_of is None else self._centre_of(inst),
            lambda name: self._row_for_text(category_text(name, split)),
        )

    image_features_are_text = True  # patch features are means of category-text embeddings

    @property
    def name(self) -> str:
        return "label"

    @property
    def dim(self) -> int:
        return self.text_model.dim

    @property
    def thresholds(self) -> EncoderThresholds:
        return self._thresholds

    def reset(
        self,
        category_of: CategoryLookup | None = None,
        seed: int | None = None,
        room_of: RoomLookup | None = None,
        centre_of: CentreLookup | None = None,
        episode_key: int = 0,
        **kwargs: object,
    ) -> None:
        """Start a new scene/episode: set ``category_of``, ``room_of`` and ``centre_of`` (ids are
        per scene) and re-seed the noise; ``episode_key`` seeds the error model's draws
        (:func:`r2f.perception.label_noise.episode_noise_key`)."""
        super().reset(**kwargs)
        if category_of is not None:
            self._category_of = category_of
        if room_of is not None:
            self._room_of = room_of
        if centre_of is not None:
            self._centre_of = centre_of
        if self._noise is not None:
            self._noise.reset(episode_key)
        self._id_rows.clear()
        self._room_index_of.clear()
        self._lut = np.full(1, -1, dtype=np.int64)
        self._rng = np.random.default_rng(self.config.seed if seed is None else seed)

    # -- helpers ---------------------------------------------------------
    def _name_of(self, inst: int) -> str | None:
        if inst < 0 or self._category_of is None:
            return None
        lookup = self._category_of
        name = lookup.get(inst) if isinstance(lookup, Mapping) else lookup(inst)
        return name if name else None

    def _room_type_of(self, inst: int) -> str | None:
        lookup = self._room_of
        if lookup is None:
            raise RuntimeError(
                "LabelEncoder: room_context is on but there is no room_of lookup "
                "(structure id -> room type): pass it at construction or to reset()"
            )
        room = lookup.get(inst) if isinstance(lookup, Mapping) else lookup(inst)
        return room if room else None

    def text_of_id(self, inst: int) -> str | None:
        """Text embedded for instance id ``inst``; ``None`` when it gets the background text."""
        name = self._name_of(inst)
        if name is None:
            return None
        split = self.config.split_camel_case
        text = category_text(name, split)
        if self.config.room_context:
            room = self._room_type_of(inst)
            if room is not None:
                text = f"{category_text(room, split)} {text}"
        return text

    def _row_for_text(self, text: str) -> int:
        row = self._text_rows.get(text)
        if row is None:
            emb = self.encode_text([text])
            row = len(self._table)
            self._table = np.concatenate([self._table, emb], axis=0)
            self._text_rows[text] = row
        return row

    def _row_for_id(self, inst: int) -> int:
        row = self._id_rows.get(inst)
        if row is None:
            text = self.text_of_id(inst)
            if text is None:
                if inst >= 0:
                    log.debug("label encoder: no category for instance %d, using background", inst)
                row = self._background_row
            else:
                row = self._row_for_text(text)
            self._id_rows[inst] = row
        return row

    def _cell_index(self, h_img: int, w_img: int) -> tuple[int, int, NDArray[np.int64], NDArray[np.int64]]:
        """(gh, gw, patch-grid row of each image row, patch-grid column of each image column)."""
        key = (h_img, w_img)
        if key not in self._cells:
            p = self.config.patch_size
            gh, gw = max(1, round(h_img / p)), max(1, round(w_img / p))
            rows = (np.arange(h_img, dtype=np.int64) * gh) // h_img
            cols = (np.arange(w_img, dtype=np.int64) * gw) // w_img
            self._cells[key] = (gh, gw, rows, cols)
        return self._cells[key]

    # -- encoding ----------------------------------------------------------
    def text_of_pixels(self, semantic: NDArray[np.integer]) -> list[str]:
        """Texts embedded for the distinct ids of a semantic image (for inspection and tests)."""
        rows = [self._row_for_id(int(i)) for i in np.unique(semantic)]  # resolves new texts first
        inv = {r: t for t, r in self._text_rows.items()}
        return [inv[r] for r in rows]

    def _resolve_new_ids(self, sem: NDArray[np.integer]) -> bool:
        """Resolve the ids of ``sem`` (H, W) that the lookup table (id + 1 -> row, -1 = not
        resolved yet) does not know, growing it on demand, in increasing id order. False (and
        nothing done) when an id lies outside the table's range (``max_lut_id``)."""
        lo, hi = int(sem.min()), int(sem.max())
        if lo < -1 or hi >= self.config.max_lut_id:
            return False
        if hi + 2 > len(self._lut):
            grown = np.full(max(hi + 2, 2 * len(self._lut)), -1, dtype=np.int64)
            grown[: len(self._lut)] = self._lut
            self._lut = grown
        for i in _unresolved_entries(sem, self._lut):
            self._lut[i] = self._row_for_id(int(i) - 1)
        return True

    def _pixel_rows(self, sem: NDArray[np.integer]) -> NDArray[np.int64]:
        """Row of the embedding table (H*W,) for each pixel, for ids outside the lookup table."""
        uniq, inv = np.unique(sem.reshape(-1), return_inverse=True)
        table = np.array([self._row_for_id(int(i)) for i in uniq], dtype=np.int64)
        return table[inv.reshape(-1)]

    def encode_semantic(self, semantic: NDArray[np.integer]) -> NDArray[np.float32]:
        """Patch features (h, w, 384) float32, unit norm, of an (H, W) instance-id image."""
        if semantic.ndim != 2:
            raise ValueError(f"semantic must be (H, W), got {semantic.shape}")
        hi, wi = semantic.shape
        gh, gw, cell_rows, cell_cols = self._cell_index(hi, wi)
        sem = semantic if semantic.dtype in (np.int32, np.int64) else semantic.astype(np.int64)
        # One pass over the pixels when every id is already in the lookup table (the usual
        # case after the first frames); otherwise resolve the new ids and pass again.
        sem = np.ascontiguousarray(sem)
        index = (cell_rows, cell_cols, gw, gh * gw)
        ok, weights, used = _patch_row_weights(sem, self._lut, *index, len(self._table))
        if not ok and self._resolve_new_ids(sem):
            ok, weights, used = _patch_row_weights(sem, self._lut, *index, len(self._table))
        if not ok:
            weights, used = self._row_counts(self._pixel_rows(semantic), gh, gw, cell_rows, cell_cols)
        # The product is small (cells x used rows x 384): BLAS threads only add hand-off and
        # spinning (measured 10x the single-thread CPU time), and give the same result.
        with _one_blas_thread():
            feats = weights @ self._table[used]  # (cells, D)
        if self.config.noise_std > 0:
            feats = l2_normalize(feats)
            sd = self.config.noise_std / np.sqrt(self.dim)
            feats += self._rng.normal(0.0, sd, size=feats.shape).astype(np.float32)
        return l2_normalize(feats).reshape(gh, gw, self.dim)

    def _row_counts(
        self,
        rows: NDArray[np.int64],
        gh: int,
        gw: int,
        cell_rows: NDArray[np.int64],
        cell_cols: NDArray[np.int64],
    ) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        """(pixel counts (cells, len(used)) float32, used table rows) of per-pixel rows (H*W,)."""
        n_rows = len(self._table)
        cells = (cell_rows[:, None] * gw + cell_cols[None, :]).reshape(-1)
        counts = np.bincount(cells * n_rows + rows, minlength=gh * gw * n_rows).reshape(gh * gw, n_rows)
        used = np.flatnonzero(counts.any(axis=0))
        return counts[:, used].astype(np.float32), used

    def encode_noisy(self, obs: Observation) -> NDArray[np.float32]:
        """Patch features (h, w, 384) float32, unit norm, of ``obs.semantic`` through the error model."""
        assert self._noise is not None and obs.semantic is not None
        sem = np.ascontiguousarray(obs.semantic, dtype=np.int64)
        hi, wi = sem.shape
        gh, gw, cell_rows, cell_cols = self._cell_index(hi, wi)
        rows = self._lut[sem + 1] if self._resolve_new_ids(sem) else self._pixel_rows(sem).reshape(hi, wi)
        rows = self._noise.corrupt(sem, rows, obs, self._background_row)
        weights, used = self._row_counts(rows.reshape(-1), gh, gw, cell_rows, cell_cols)
        with _one_blas_thread():
            feats = l2_normalize(weights @ self._table[used])
        return l2_normalize(self._noise.perturb(feats, int(obs.step))).reshape(gh, gw, self.dim)

    def _encode_image(self, obs: Observation) -> FeatureMap:
        if obs.semantic is None:
            raise ValueError("the label encoder needs obs.semantic (a rendered instance-id image)")
        if self._category_of is None:
            raise RuntimeError("LabelEncoder has no category_of: pass it at construction or to reset()")
        cfg = self.config
        if (cfg.room_context or cfg.room_channel) and self._room_of is None:
            raise RuntimeError(
                "LabelEncoder: room_context or room_channel is on but there is no room_of lookup: "
                "pass it at construction or to reset()"
            )
        feats = self.encode_semantic(obs.semantic) if self._noise is None else self.encode_noisy(obs)
        hi, wi = int(obs.semantic.shape[0]), int(obs.semantic.shape[1])
        if not cfg.room_channel:
            return FeatureMap(feats, hi, wi)
        return FeatureMap(feats, hi, wi, room_ids=self.room_cells(obs.semantic), room_types=cfg.room_types)

    def _room_index(self, inst: int) -> int:
        """Index into ``config.room_types`` of the room of structure id ``inst`` (-1: none)."""
        index = self._room_index_of.get(inst)
        if index is None:
            room = self._room_type_of(inst) if inst >= 0 else None
            index = -1
            if room is not None:
                if room in self.config.room_types:
                    index = self.config.room_types.index(room)
                elif room not in self._unknown_room_types:
                    self._unknown_room_types.add(room)
                    log.info("label encoder: room type %r is not in room_types; counted as no room", room)
            self._room_index_of[inst] = index
        return index

    def room_cells(self, semantic: NDArray[np.integer]) -> NDArray[np.int16]:
        """Room-type channel (h, w) int16 of an (H, W) instance-id image: each patch's most frequent
        room (index into ``config.room_types``; ties to the lower index) among the sampled pixels
        that show a room's structure, -1 where none does."""
        hi, wi = semantic.shape
        gh, gw, cell_rows, cell_cols = self._cell_index(hi, wi)
        s = self.config.room_sample_stride
        r0, c0 = min(s // 2, hi - 1), min(s // 2, wi - 1)
        sub = np.asarray(semantic[r0::s, c0::s])
        ids, inv = np.unique(sub, return_inverse=True)
        rooms = np.array([self._room_index(int(i)) for i in ids], dtype=np.int64)[inv.reshape(-1)]
        cells = (cell_rows[r0::s, None] * gw + cell_cols[None, c0::s]).reshape(-1)
        n_types = len(self.config.room_types)
        has = rooms >= 0
        counts = np.bincount(cells[has] * n_types + rooms[has], minlength=gh * gw * n_types)
        counts = counts.reshape(gh * gw, n_types)
        out = np.where(counts.any(axis=1), counts.argmax(axis=1), -1)
        return out.astype(np.int16).reshape(gh, gw)

    def _encode_texts(self, texts: list[str]) -> NDArray[np.float32]:
        # One text per forward pass through the on-disk cache: a text's embedding is the same
        # whichever batch asked for it first, and known texts need no model (nor torch) at all.
        return self.text_model.embed_cached(list(texts))
