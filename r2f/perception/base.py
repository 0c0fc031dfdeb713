"""The dense-encoder seam: images to language-aligned feature maps, texts to embeddings.

Every encoder maps an :class:`~r2f.types.Observation` to a
:class:`~r2f.types.FeatureMap` whose (h, w, D) features are float32 and unit
norm, and a list of texts to (n, D) unit-norm float32 embeddings in the same
space, so a cosine similarity is a dot product. Thresholds that depend on the
embedding space (the detector's tau_g, R2F-VLN's landmark tau_l and synonym
tau_syn) travel with the encoder as :class:`EncoderThresholds`.
"""

from __future__ import annotations

import abc
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)


class WeightsUnavailableError(RuntimeError, ValueError):
    """Pretrained weights (or the library that loads them) cannot be had on this machine.

    Raised before any download is attempted; the message names the cache path
    that was checked and the command that pre-fetches the weights. It is also a
    ``ValueError``: choosing an encoder whose weights are not here is a bad
    option value, and option validation (``EpisodeRunnerFactory.check``, the CLI)
    reports it as one, before any episode starts.
    """


@dataclass(frozen=True)
class EncoderThresholds:
    """Similarity thresholds calibrated for one embedding space.

    Cosine similarities between image features and text embeddings live in
    ranges that differ per model (SigLIP patch/text similarities sit around
    [-0.1, 0.15]; MiniLM text/text similarities reach 0.3-1.0), so these
    numbers belong to the encoder, not to the policy.
    """

    tau_g: float
    """Goal detector: a patch whose similarity to the query exceeds this counts as seeing the goal."""
    tau_l: float
    """R2F-VLN landmark confirmation: max similarity of a landmark embedding seen in the sweep."""
    tau_syn: float
    """R2F-VLN synonym filter: a WordNet variant is kept if its text embedding is this close to the
    landmark's (text-to-text similarity in the encoder's text space)."""
    source: str = ""
    """Where the numbers come from (paper, measurement command, or 'uncalibrated')."""


class DenseEncoder(abc.ABC):
    """Dense, language-aligned image encoder with a text encoder in the same space.

    Subclasses implement :meth:`_encode_image` and :meth:`_encode_texts`;
    :meth:`encode_text` adds a per-text cache.
    """

    image_features_are_text: bool = False
    """Whether image features are text embeddings (the ``label`` encoder), so that image-text and
    text-text similarities share one scale (ray-frontier relevancy ``auto`` reads this)."""

    def __init__(self) -> None:
        self._text_cache: dict[str, NDArray[np.float32]] = {}

    # -- identity --------------------------------------------------------
    @property
    @abc.abstractmethod
    def name(self) -> str:
        """Short encoder name as used by :func:`~r2f.perception.registry.make_encoder` ("label", ...)."""

    @property
    @abc.abstractmethod
    def dim(self) -> int:
        """Embedding dimension D."""

    @property
    @abc.abstractmethod
    def thresholds(self) -> EncoderThresholds:
        """Thresholds calibrated for this encoder's embedding space."""

    # -- images ----------------------------------------------------------
    def encode_image(self, obs: Observation) -> FeatureMap:
        """Feature map of one frame: features (h, w, D) float32, unit norm along D.

        The cells tile the H x W image uniformly (see :class:`~r2f.types.FeatureMap`).
        """
        fmap = self._encode_image(obs)
        feats = fmap.features
        if feats.ndim != 3 or feats.shape[2] != self.dim:
            raise RuntimeError(
                f"{self.name}: feature map has shape {feats.shape}, expected (h, w, {self.dim})"
            )
        if feats.dtype != np.float32:
            fmap.features = feats.astype(np.float32)
        return fmap

    @abc.abstractmethod
    def _encode_image(self, obs: Observation) -> FeatureMap:
        """Subclass hook: the (h, w, D) unit-norm feature map of ``obs``."""

    # -- texts -----------------------------------------------------------
    def encode_text(self, texts: list[str]) -> NDArray[np.float32]:
        """Unit-norm embeddings (n, D) float32 of ``texts`` (n,), cached per text."""
        if isinstance(texts, str):
            raise TypeError("encode_text takes a list of strings, not a string")
        missing = [t for t in dict.fromkeys(texts) if t not in self._text_cache]
        if missing:
            emb = np.asarray(self._encode_texts(missing), dtype=np.float32)
            if emb.shape != (len(missing), self.dim):
                raise RuntimeError(f"{self.name}: text embeddings have shape {emb.shape}")
            emb = emb / np.maximum(np.linalg.norm(emb, axis=-1, keepdims=True), 1e-12)
            for t, e in zip(missing, emb, strict=True):
                self._text_cache[t] = e.astype(np.float32)
        if not texts:
            return np.zeros((0, self.dim), dtype=np.float32)
        return np.stack([self._text_cache[t] for t in texts]).astype(np.float32, copy=False)

    @abc.abstractmethod
    def _encode_texts(self, texts: list[str]) -> NDArray[np.float32]:
        """Subclass hook: embeddings (n, D) of distinct, uncached ``texts`` (n,)."""

    def clear_text_cache(self) -> None:
        """Forget cached text embeddings."""
        self._text_cache.clear()

    # -- lifecycle -------------------------------------------------------
    def reset(self, **kwargs: Any) -> None:
        """Per-episode reset hook (the label encoder takes the scene's ``category_of``)."""
        if kwargs:
            log.debug("%s.reset ignores %s", self.name, sorted(kwargs))


def l2_normalize(x: NDArray[np.floating[Any]], axis: int = -1) -> NDArray[np.float32]:
    """``x`` scaled to unit L2 norm along ``axis`` (zero vectors stay zero), float32."""
    x = np.asarray(x, dtype=np.float32)
    n = np.linalg.norm(x, axis=axis, keepdims=True)
    return (x / np.maximum(n, 1e-12)).astype(np.float32, copy=False)
