"""``r2f bench perception``: the label encoder's error statistics on frames along episodes' paths.

For each episode, frames are rendered along the simulator's shortest path from the start to the
nearest goal, every ``spacing`` metres, looking along the path and ``views - 1`` more headings
evenly spread around the circle (the frame index within the episode seeds the error model, as in
an episode). Each frame goes through the configured encoder (``agent.encoder``, with its
``noise``); the statistics compare what the encoder reports with the simulator's ground truth:

* **IoU per target category** (the episodes' categories, each the union of its object types:
  chair = Chair + ArmChair): a pixel is predicted as the vocabulary entry its patch feature is
  most similar to (the vocabulary: every object type of the look-alike table and of the houses,
  structure, and the background text), pooled over all frames; **mIoU** is their mean;
* **precision and recall of the goal detector** per category, per frame: the detector fires when
  a patch's similarity to the category's query word reaches tau_g; the category is present when
  one of its instances covers at least ``min_pixels`` pixels;
* **instance recall by distance band** (planar distance from the camera to the object's centre):
  a present instance is recalled when a patch at or above tau_g has at least a quarter of its
  pixels on it;
* **false-positive blobs per 100 frames**: 4-connected groups of patches predicted as a target
  category whose pixels are mostly not that category (``detector_fp_blobs_per_100_frames``: the
  same over the patches at or above tau_g for the category's query word);
* **look-alike share**: of the pixels predicted as a target category that are not, the share on
  objects whose look-alikes (:class:`r2f.perception.label_noise.LookalikeTable`, the model's
  ``lookalike_k``) include one of that category's types.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.config import ExperimentConfig
from r2f.eval.generate import DEFAULT_CATEGORIES
from r2f.perception.label import category_text
from r2f.perception.label_noise import STRUCTURE_CATEGORIES, LookalikeTable, episode_noise_key
from r2f.types import Episode

log = logging.getLogger(__name__)

DISTANCE_BANDS: tuple[tuple[str, float, float], ...] = (
    ("0-2m", 0.0, 2.0),
    ("2-4m", 2.0, 4.0),
    ("4m+", 4.0, math.inf),
)
"""Instance-recall distance bands (planar metres from the camera to the object's centre)."""


def path_views(
    path: NDArray[np.float64], spacing: float, views: int
) -> list[tuple[NDArray[np.float64], float]]:
    """(position, yaw) pairs every ``spacing`` m along ``path`` (N, 3), ``views`` headings each:
    along the path (yaw 0 looks along -Z, ``r2f.geometry``), then evenly around the circle."""
    if len(path) == 0:
        return []
    seg = np.diff(path, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 2])
    cum = np.concatenate([[0.0], np.cumsum(length)])
    out: list[tuple[NDArray[np.float64], float]] = []
    for s in np.arange(0.0, cum[-1] + 1e-9, spacing):
        i = min(int(np.searchsorted(cum, s, side="right")) - 1, max(len(seg) - 1, 0))
        if len(seg) == 0 or length[i] == 0:
            pos, d = path[0], np.array([0.0, 0.0, -1.0])
        else:
            t = (s - cum[i]) / length[i]
            pos, d = path[i] + t * seg[i], seg[i]
        yaw = math.atan2(-d[0], -d[2])
        out.extend((pos.copy(), yaw + 2.0 * math.pi * k / views) for k in range(views))
    return out


def components(mask: NDArray[np.bool_]) -> list[NDArray[np.int64]]:
    """4-connected components of a 2-D mask, each as its flat indices (raster order of discovery)."""
    h, w = mask.shape
    flat = mask.reshape(-1)
    seen = np.zeros(flat.shape, dtype=bool)
    out: list[NDArray[np.int64]] = []
    for start in np.flatnonzero(flat):
        if seen[start]:
            continue
        seen[start] = True
        stack, members = [int(start)], []
        while stack:
            c = stack.pop()
            members.append(c)
            r, q = divmod(c, w)
            for nr, nq in ((r - 1, q), (r + 1, q), (r, q - 1), (r, q + 1)):
                if 0 <= nr < h and 0 <= nq < w:
                    n = nr * w + nq
                    if flat[n] and not seen[n]:
                        seen[n] = True
                        stack.append(n)
        out.append(np.array(sorted(members), dtype=np.int64))
    return out


class PerceptionStats:
    """Accumulates the statistics of the module docstring over frames.

    Args:
        targets: target category -> its object types.
        vocabulary: object types, structure and background texts the prediction chooses among
            (as category names; the background is ``None``).
        lookalike_types: target category -> the object types whose look-alikes include it.
        tau_g: the goal detector's threshold.
        min_pixels: pixels an instance needs to count as present.
    """

    def __init__(
        self,
        targets: Mapping[str, Sequence[str]],
        lookalike_types: Mapping[str, set[str]],
        tau_g: float,
        min_pixels: int = 100,
    ) -> None:
        self.targets = {t: tuple(v) for t, v in targets.items()}
        self.names = list(self.targets)
        self.lookalike_types = lookalike_types
        self.tau_g = tau_g
        self.min_pixels = min_pixels
        n = len(self.names)
        self.inter = np.zeros(n)
        self.union = np.zeros(n)
        self.tp = np.zeros(n)
        self.fp = np.zeros(n)
        self.fn = np.zeros(n)
        self.present = np.zeros(n)
        self.fp_pixels = 0
        self.fp_lookalike_pixels = 0
        self.fp_blobs = 0
        self.detector_fp_blobs = 0
        self.frames = 0
        self.band_seen = np.zeros(len(DISTANCE_BANDS))
        self.band_hit = np.zeros(len(DISTANCE_BANDS))

    def add(
        self,
        semantic: NDArray[np.integer],
        category_of: Any,
        centre_of: Any,
        camera: NDArray[np.float64],
        pred_target: NDArray[np.int64],
        scores: NDArray[np.float64],
    ) -> None:
        """One frame.

        Args:
            semantic: (H, W) ground-truth instance ids.
            category_of: instance id -> category name (None: none).
            centre_of: instance id -> (3,) object centre or None.
            camera: (3,) camera position.
            pred_target: (h, w) predicted target index per patch (-1: not a target).
            scores: (T, h, w) similarity of each patch to each target's query word.
        """
        hi, wi = semantic.shape
        gh, gw = pred_target.shape
        n_t = len(self.names)
        rows = (np.arange(hi) * gh) // hi
        cols = (np.arange(wi) * gw) // wi
        cell = (rows[:, None] * gw + cols[None, :]).reshape(-1)
        sem = np.asarray(semantic, dtype=np.int64).reshape(-1)
        ids, inv = _dense_ids(sem)
        n_ids = len(ids)
        names = [category_of(int(i)) if i >= 0 else None for i in ids]
        target_of_id = np.array([self._target_index(n) for n in names], dtype=np.int64)
        pred = pred_target.reshape(-1)[cell]
        # Pixels per (predicted target, true id) and per (patch, true id): every count below.
        by_pred = np.bincount((pred + 1) * n_ids + inv, minlength=(n_t + 1) * n_ids).reshape(n_t + 1, n_ids)
        per_cell = np.bincount(cell * n_ids + inv, minlength=gh * gw * n_ids).reshape(gh * gw, n_ids)
        cell_px = per_cell.sum(axis=1)
        id_px = per_cell.sum(axis=0)
        self.frames += 1
        for t, name in enumerate(self.names):
            is_t = target_of_id == t
            predicted = by_pred[t + 1]
            inter = int(predicted[is_t].sum())
            self.inter[t] += inter
            self.union[t] += int(predicted.sum()) + int(id_px[is_t].sum()) - inter
            look = np.array([n in self.lookalike_types[name] for n in names], dtype=bool)
            self.fp_pixels += int(predicted.sum()) - inter
            self.fp_lookalike_pixels += int(predicted[look & ~is_t].sum())
            det = scores[t].reshape(-1) >= self.tau_g
            present_ids = np.flatnonzero(is_t & (id_px >= self.min_pixels))
            fired = bool(det.any())
            if len(present_ids):
                self.present[t] += 1
                self.tp[t] += fired
                self.fn[t] += not fired
            else:
                self.fp[t] += fired
            for j in present_ids:
                centre = centre_of(int(ids[j]))
                if centre is None:
                    continue
                d = math.hypot(centre[0] - camera[0], centre[2] - camera[2])
                band = next(b for b, (_, lo, hi_) in enumerate(DISTANCE_BANDS) if lo <= d < hi_)
                self.band_seen[band] += 1
                covered = per_cell[:, j] >= 0.25 * np.maximum(cell_px, 1)
                self.band_hit[band] += bool(np.any(covered & det))
            truly = per_cell[:, is_t].sum(axis=1)
            self.fp_blobs += self._false_blobs(pred_target == t, truly, cell_px)
            self.detector_fp_blobs += self._false_blobs(det.reshape(gh, gw), truly, cell_px)

    def _target_index(self, name: str | None) -> int:
        for t, types in enumerate(self.targets.values()):
            if name in types:
                return t
        return -1

    @staticmethod
    def _false_blobs(mask: NDArray[np.bool_], truly: NDArray[np.int64], cell_px: NDArray[np.int64]) -> int:
        """Components of ``mask`` (h, w) whose pixels are mostly not the category (``truly``
        (h*w,) its pixels per patch)."""
        return sum(1 for comp in components(mask) if 2 * truly[comp].sum() < cell_px[comp].sum())

    def result(self) -> dict[str, Any]:
        """The statistics as a JSON-ready dict."""
        per_category: dict[str, Any] = {}
        for t, name in enumerate(self.names):
            per_category[name] = {
                "iou": _ratio(self.inter[t], self.union[t]),
                "precision": _ratio(self.tp[t], self.tp[t] + self.fp[t]),
                "recall": _ratio(self.tp[t], self.tp[t] + self.fn[t]),
                "frames_present": int(self.present[t]),
            }
        ious = [c["iou"] for c in per_category.values() if c["iou"] is not None]
        recall = {
            name: _ratio(self.band_hit[b], self.band_seen[b]) for b, (name, _, _) in enumerate(DISTANCE_BANDS)
        }
        near, far = recall[DISTANCE_BANDS[0][0]], recall[DISTANCE_BANDS[-1][0]]
        per_100 = 100.0 / max(self.frames, 1)
        return {
            "frames": self.frames,
            "miou": float(np.mean(ious)) if ious else None,
            "lookalike_share": _ratio(self.fp_lookalike_pixels, self.fp_pixels),
            "fp_blobs_per_100_frames": self.fp_blobs * per_100,
            "detector_fp_blobs_per_100_frames": self.detector_fp_blobs * per_100,
            "recall_by_distance": recall,
            "instances_by_distance": {
                n: int(self.band_seen[b]) for b, (n, _, _) in enumerate(DISTANCE_BANDS)
            },
            "far_over_near_recall": None if not near or far is None else far / near,
            "per_category": per_category,
            "tau_g": self.tau_g,
        }


def _dense_ids(sem: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(distinct ids, increasing; index of each pixel's id) of a flat id image (ids >= -1):
    ``np.unique(sem, return_inverse=True)`` by one count and one gather when the ids are small."""
    if len(sem) == 0 or sem.min() < -1 or sem.max() >= 1 << 22:
        ids, inv = np.unique(sem, return_inverse=True)
        return ids, inv.reshape(-1)
    counts = np.bincount(sem + 1)
    ids = np.flatnonzero(counts) - 1
    lut = np.zeros(len(counts), dtype=np.int64)
    lut[ids + 1] = np.arange(len(ids))
    return ids, lut[sem + 1]


def _ratio(a: float, b: float) -> float | None:
    return float(a) / float(b) if b else None


def _targets_of(episodes: Sequence[Episode]) -> dict[str, tuple[str, ...]]:
    """Target category -> its object types: the paper's table, else the goal objects' category."""
    out: dict[str, tuple[str, ...]] = {}
    for ep in episodes:
        cat = ep.object_category
        if cat not in out:
            out[cat] = DEFAULT_CATEGORIES.get(cat) or tuple(sorted({g.object_category for g in ep.goals}))
    return dict(sorted(out.items()))


def run_perception_benchmark(
    config: ExperimentConfig,
    episodes: Sequence[Episode],
    spacing: float = 0.5,
    views: int = 3,
    min_pixels: int = 100,
    progress: bool = True,
) -> dict[str, Any]:
    """The statistics of the module docstring over ``episodes`` with ``config``'s encoder."""
    from r2f.experiment import EpisodeRunnerFactory
    from r2f.sim.builtin import BuiltinSimulator

    factory = EpisodeRunnerFactory(config)
    factory.check()
    runner = factory()
    sim: BuiltinSimulator = runner.sim
    encoder = runner.agent.encoder
    noise = config.agent.encoder.noise
    params = noise.params()
    table = LookalikeTable.packaged()
    targets = _targets_of(episodes)
    # Object types whose look-alikes (at the model's k) include a target's type.
    lookalike_types: dict[str, set[str]] = {}
    for name, types in targets.items():
        lookalike_types[name] = {
            c
            for c in table.vocabulary
            if c not in types and any(n in types for n, _ in table.lookalikes(c, params.lookalike_k))
        }
    tau_g = config.agent.world.detector_tau_g
    tau_g = encoder.thresholds.tau_g if tau_g is None else tau_g
    stats = PerceptionStats(targets, lookalike_types, tau_g, min_pixels)
    queries = encoder.encode_text(list(targets))  # the query words the detector compares with
    vocab_names = sorted(set(table.vocabulary) | STRUCTURE_CATEGORIES)
    t0 = time.perf_counter()
    for n, ep in enumerate(episodes):
        obs = sim.reset(ep)
        scene_names = sorted({o.category for o in sim.scene.objects} - set(vocab_names))
        vocab: list[str | None] = [*vocab_names, *scene_names, None]
        texts = [encoder.config.background_text if v is None else category_text(v) for v in vocab]
        vocab_emb = encoder.encode_text(texts)
        vocab_target = np.array([stats._target_index(v) for v in vocab], dtype=np.int64)
        encoder.reset(episode_key=episode_noise_key(ep.scene_id, ep.episode_id))
        goals = [sim.snap_to_navigable(g.position) for g in ep.goals]
        if not goals:
            continue
        start = obs.agent_position
        nearest = min(goals, key=lambda g: sim.geodesic_distance(start, g))
        scene = sim.scene

        def centre_of(inst: int, scene: Any = scene) -> NDArray[np.float64] | None:
            obj = scene.object_by_semantic_id(inst)
            return None if obj is None else obj.center

        for k, (pos, yaw) in enumerate(path_views(sim.shortest_path(start, nearest), spacing, views)):
            frame = sim.render_at(pos, yaw)
            frame.step = k
            fmap = encoder.encode_image(frame)
            feats = fmap.features
            pred = vocab_target[np.argmax(feats @ vocab_emb.T, axis=-1)]
            scores = np.moveaxis(feats @ queries.T, -1, 0)
            assert frame.semantic is not None
            stats.add(frame.semantic, sim.category_of, centre_of, frame.pose[:3, 3], pred, scores)
        if progress:
            sys.stderr.write(
                f"bench perception: {n + 1}/{len(episodes)} episodes, {stats.frames} frames, "
                f"{time.perf_counter() - t0:.0f} s\n"
            )
            sys.stderr.flush()
    out = stats.result()
    out = {
        "episodes": len(episodes),
        "level": noise.level,
        **out,
        "params": asdict(params),
        "spacing_m": spacing,
        "views": views,
    }
    return out
