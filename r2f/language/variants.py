"""WordNet lexical variants of landmark phrases, filtered in embedding space.

For each landmark the candidates are the lemma names (underscores -> spaces,
lower case) of WordNet 3.0 noun synsets of the phrase; a multi-word phrase that
WordNet does not know ("chest drawer", "white sheets") uses the synsets of its
head noun, with the phrase's attributes kept in front ("white bed sheet").
Candidates whose cosine similarity to the landmark phrase is below ``tau_syn``
are dropped; the landmark itself is always the first variant and at most
``k_syn`` variants (the landmark included) are kept, ranked by similarity.
The landmark's name without adjectives and the other spelling of a compound noun
("armchair" / "arm chair", :func:`r2f.language.targets.target_forms`) are not
synonyms but the same words; with ``VariantConfig.spellings`` they follow the
landmark unfiltered (they count towards ``k_syn``).

The embedding comes from a :data:`TextEmbedder`: any callable mapping a list of
``n`` strings to an ``(n, D)`` array of unit-norm rows (e.g.
``r2f.perception.text.MiniLMTextModel.shared().embed`` or a dense encoder's
``encode_text``). ``tau_syn = 0.60`` is the paper's value for SigLIP text
embeddings; other encoders need their own value (see :class:`VariantConfig`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.language.parser import NounPhrase
from r2f.language.targets import target_forms
from r2f.language.wordnet import load_wordnet

logger = logging.getLogger(__name__)

PHYSICAL_LEXNAMES: tuple[str, ...] = (
    "noun.artifact", "noun.object", "noun.plant", "noun.animal", "noun.food", "noun.substance"
)
"""WordNet lexicographer files of physical things (an option of :class:`VariantConfig`)."""

TextEmbedder = Callable[[list[str]], NDArray[np.floating[Any]]]
"""``(texts: list[str] of n) -> (n, D)`` unit-norm float array."""


@dataclass(frozen=True)
class VariantConfig(Checked):
    """Parameters of lexical variant generation.

    Attributes:
        tau_syn: minimum cosine similarity between a WordNet candidate and the
            landmark phrase (paper: 0.60, in SigLIP text space; calibrate per
            encoder: with all-MiniLM-L6-v2 true synonyms score about 0.5-0.9).
        k_syn: maximum number of variants kept per landmark, the landmark included
            (paper: 5).
        max_synsets: consider at most this many noun synsets (WordNet orders them
            by frequency); ``None`` = all.
        keep_attributes: put the landmark's attributes in front of head-noun
            synonyms ("white sheets" -> "white bed sheet").
        lexnames: keep only synsets of these lexicographer files (e.g.
            :data:`PHYSICAL_LEXNAMES` to drop senses such as "drawer" the person);
            ``None`` = every noun sense (paper). Note WordNet files "television"
            (the medium) under noun.communication, so a physical-only filter
            loses tv -> television.
        cache_size: landmark phrases whose variants are memoised (0 disables).
        spellings: keep the landmark's bare name and compound spellings as variants,
            unfiltered (see the module docstring).
    """

    tau_syn: float = ranged(0.60, ge=-1.0, le=1.0)
    k_syn: int = ranged(5, ge=0, le=1000)
    max_synsets: int | None = ranged(None, ge=0, le=10**6)
    keep_attributes: bool = True
    lexnames: tuple[str, ...] | None = None
    cache_size: int = ranged(1024, ge=0, le=10**8)
    spellings: bool = True


@dataclass(frozen=True)
class LandmarkVariants:
    """The kept variants of one landmark.

    Attributes:
        landmark: the landmark phrase (lower case).
        variants: kept texts, the landmark first, then by decreasing similarity.
        similarities: (k,) cosine similarity of each kept variant to the landmark.
        embeddings: (k, D) float32 unit-norm embeddings of ``variants``.
        candidates: every WordNet candidate with its similarity, best first
            (kept or not), for diagnostics and threshold calibration.
    """

    landmark: str
    variants: list[str]
    similarities: NDArray[np.float32]
    embeddings: NDArray[np.float32]
    candidates: list[tuple[str, float]] = field(default_factory=list)


def _normalise(name: str) -> str:
    return " ".join(name.replace("_", " ").lower().split())


def wordnet_candidates(
    landmark: str | NounPhrase,
    max_synsets: int | None = None,
    keep_attributes: bool = True,
    lexnames: Collection[str] | None = None,
) -> list[str]:
    """WordNet 3.0 noun-synset lemma names for ``landmark`` (not including itself).

    Args:
        landmark: a phrase, or a parsed :class:`NounPhrase` (its head lemma and
            attributes are used when WordNet lacks the whole phrase).
        max_synsets: use only the first synsets (most frequent senses).
        keep_attributes: prefix the phrase's attributes to head-noun synonyms.
        lexnames: keep only synsets from these lexicographer files (``None``: all).

    Returns:
        Unique lower-case candidates in WordNet order.
    """
    wn = load_wordnet()
    if isinstance(landmark, NounPhrase):
        phrase, head, attrs = landmark.text, landmark.head_lemma, list(landmark.attributes)
    else:
        phrase = _normalise(landmark)
        words = phrase.split()
        head, attrs = (words[-1], words[:-1]) if words else ("", [])
    phrase = _normalise(phrase)
    if not phrase:
        return []
    synsets = wn.synsets(phrase.replace(" ", "_"), pos="n")
    prefix = ""
    if not synsets and head:
        synsets = wn.synsets(head, pos="n")
        if keep_attributes and attrs and " of " not in phrase:
            prefix = " ".join(attrs) + " "
    if lexnames is not None:
        synsets = [s for s in synsets if s.lexname() in lexnames]
    if max_synsets is not None:
        synsets = synsets[:max_synsets]
    out: list[str] = []
    seen = {phrase}
    for s in synsets:
        for name in s.lemma_names():
            cand = prefix + _normalise(name)
            if cand not in seen:
                seen.add(cand)
                out.append(cand)
    return out


class VariantGenerator:
    """Generates embedding-filtered WordNet variants with a given text embedder."""

    def __init__(self, embedder: TextEmbedder, config: VariantConfig | None = None) -> None:
        self.embedder = embedder
        self.config = config or VariantConfig()
        if self.config.k_syn < 1:
            raise ValueError(f"k_syn must be >= 1, got {self.config.k_syn}")
        self._cache: dict[tuple[str, tuple[str, ...]], LandmarkVariants] = {}

    def _embed(self, texts: list[str]) -> NDArray[np.float32]:
        emb = np.asarray(self.embedder(texts), dtype=np.float32)
        if emb.ndim != 2 or emb.shape[0] != len(texts):
            raise ValueError(f"embedder returned shape {emb.shape} for {len(texts)} texts")
        norms = np.linalg.norm(emb, axis=1, keepdims=True)
        return emb / np.maximum(norms, 1e-12)

    def variants(self, landmark: str | NounPhrase) -> LandmarkVariants:
        """Variants of one landmark (see the module docstring)."""
        return self.variants_many([landmark])[0]

    def variants_many(self, landmarks: Sequence[str | NounPhrase]) -> list[LandmarkVariants]:
        """Variants of several landmarks with one embedder call for all uncached ones."""
        cfg = self.config
        keys: list[tuple[str, tuple[str, ...]]] = []
        todo: dict[tuple[str, tuple[str, ...]], tuple[list[str], list[str]]] = {}
        for lm in landmarks:
            text = lm.text if isinstance(lm, NounPhrase) else _normalise(lm)
            attrs = lm.attributes if isinstance(lm, NounPhrase) else ()
            key = (text, attrs)
            keys.append(key)
            if key not in self._cache and key not in todo:
                fixed = target_forms(lm) if cfg.spellings and text else [text]
                cands = wordnet_candidates(lm, cfg.max_synsets, cfg.keep_attributes, cfg.lexnames)
                todo[key] = (fixed, [c for c in cands if c not in fixed])
        if todo:
            texts: list[str] = []
            spans: list[tuple[tuple[str, tuple[str, ...]], int, int, int]] = []
            for key, (fixed, cands) in todo.items():
                start = len(texts)
                texts.extend(fixed)
                texts.extend(cands)
                spans.append((key, start, len(fixed), len(texts)))
            emb = self._embed(texts)
            for key, a, n_fixed, b in spans:
                result = self._select(texts[a:b], emb[a:b], n_fixed)
                if cfg.cache_size > 0:
                    if len(self._cache) >= cfg.cache_size:
                        self._cache.pop(next(iter(self._cache)))
                    self._cache[key] = result
                else:
                    self._cache[key] = result  # removed again below
        out = [self._cache[k] for k in keys]
        if cfg.cache_size <= 0:
            self._cache.clear()
        return out

    def _select(self, texts: list[str], emb: NDArray[np.float32], n_fixed: int = 1) -> LandmarkVariants:
        """Keep ``texts[:n_fixed]`` (the landmark and its spellings) and the WordNet candidates
        after them that pass ``tau_syn``, best first, up to ``k_syn`` in all."""
        cfg = self.config
        n_fixed = min(max(n_fixed, 1), cfg.k_syn, len(texts))
        sims = emb[1:] @ emb[0] if len(texts) > 1 else np.zeros((0,), dtype=np.float32)
        cand = np.arange(n_fixed - 1, sims.size)
        order = cand[np.argsort(-sims[cand], kind="stable")]
        candidates = [(texts[1 + int(j)], float(sims[j])) for j in order]
        others = [1 + int(j) for j in order if sims[j] >= cfg.tau_syn][: cfg.k_syn - n_fixed]
        keep = [*range(n_fixed), *others]
        kept_sims = np.array([1.0, *(float(sims[i - 1]) for i in keep[1:])], dtype=np.float32)
        logger.debug("variants of %r: %s", texts[0], [texts[i] for i in keep])
        return LandmarkVariants(
            landmark=texts[0],
            variants=[texts[i] for i in keep],
            similarities=kept_sims,
            embeddings=np.ascontiguousarray(emb[keep]),
            candidates=candidates,
        )

    def clear_cache(self) -> None:
        self._cache.clear()
