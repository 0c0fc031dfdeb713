"""WordNet lexical variants from the real WordNet 3.0 data and the real MiniLM embedder."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from r2f.language.parser import parse_instruction
from r2f.language.variants import PHYSICAL_LEXNAMES, VariantConfig, VariantGenerator, wordnet_candidates
from tests.language.embedder import minilm_embedder


@pytest.fixture(scope="module")
def gen() -> VariantGenerator:
    return VariantGenerator(minilm_embedder(), VariantConfig())


def test_wordnet_candidates_real_data() -> None:
    assert wordnet_candidates("drawer") == ["draftsman"]
    assert wordnet_candidates("painting") == ["picture", "house painting"]  # WordNet sense order
    assert wordnet_candidates("pillow") == []
    assert wordnet_candidates("pillows") == ["pillow"]  # morphy finds the singular lemma
    assert "couch" in wordnet_candidates("sofa")
    assert "dresser" in wordnet_candidates("chest of drawers")
    # unknown compound: head-noun synonyms keep the attributes
    assert "white bed sheet" in wordnet_candidates("white sheets")
    # physical senses only: "drawer" the person and "house painting" the act go away
    assert wordnet_candidates("drawer", lexnames=PHYSICAL_LEXNAMES) == []
    assert wordnet_candidates("painting", lexnames=PHYSICAL_LEXNAMES) == ["picture"]


def test_drawer_painting_pillow(gen: VariantGenerator) -> None:
    drawer, painting, pillow = gen.variants_many(["drawer", "painting", "pillow"])
    # "draftsman" (a person who draws) scores ~0.30 with MiniLM and is filtered out
    assert drawer.variants == ["drawer"]
    assert drawer.candidates[0][0] == "draftsman" and drawer.candidates[0][1] < 0.6
    assert painting.variants[0] == "painting"
    assert "house painting" in painting.variants  # ~0.84
    assert "picture" not in painting.variants  # ~0.40 < tau_syn
    assert pillow.variants == ["pillow"] and pillow.candidates == []
    for v in (drawer, painting, pillow):
        assert v.embeddings.shape == (len(v.variants), 384)
        np.testing.assert_allclose(np.linalg.norm(v.embeddings, axis=1), 1.0, atol=1e-5)
        assert v.similarities[0] == pytest.approx(1.0)


def test_threshold_is_a_parameter() -> None:
    loose = VariantGenerator(minilm_embedder(), VariantConfig(tau_syn=0.35))
    assert loose.variants("painting").variants == ["painting", "house painting", "picture"]


def test_k_syn_caps_and_ranks(gen: VariantGenerator) -> None:
    tv = gen.variants("tv")
    assert len(tv.variants) == 5  # K_syn, the landmark included
    assert tv.variants[0] == "tv" and tv.variants[1] == "television"
    assert np.all(np.diff(tv.similarities[1:]) <= 0)
    assert np.all(tv.similarities[1:] >= 0.6)
    three = VariantGenerator(minilm_embedder(), VariantConfig(k_syn=3)).variants("tv")
    assert three.variants == tv.variants[:3]
    one = VariantGenerator(minilm_embedder(), VariantConfig(k_syn=1)).variants("tv")
    assert one.variants == ["tv"]


def test_embeddings_match_the_embedder(gen: VariantGenerator) -> None:
    sofa = gen.variants("sofa")
    assert sofa.variants[:2] == ["sofa", "couch"]
    direct = minilm_embedder()(sofa.variants)
    np.testing.assert_allclose(sofa.embeddings, direct, atol=1e-4)


def test_noun_phrase_landmarks_from_the_parser(gen: VariantGenerator) -> None:
    parsed = parse_instruction("king size bed located near the chest drawer, painting, curtain, and pillow")
    out = gen.variants_many(parsed.landmarks)
    assert [v.landmark for v in out] == ["chest drawer", "painting", "curtain", "pillow"]
    assert all(v.variants[0] == v.landmark for v in out)


class _CountingEmbedder:
    """Deterministic fake: hashes texts to unit vectors; counts calls."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, texts: list[str]) -> NDArray[np.float32]:
        self.calls += 1
        rows = []
        for t in texts:
            rng = np.random.default_rng(sum(ord(c) * (i + 1) for i, c in enumerate(t)))
            v = rng.normal(size=16)
            rows.append(v / np.linalg.norm(v))
        return np.asarray(rows, dtype=np.float32)


def test_one_embedder_call_per_batch_and_cache() -> None:
    fake = _CountingEmbedder()
    g = VariantGenerator(fake, VariantConfig(tau_syn=-1.0, k_syn=50))
    out = g.variants_many(["sofa", "television", "sofa"])
    assert fake.calls == 1
    assert out[0] is out[2]
    assert set(out[0].variants[1:]) == set(wordnet_candidates("sofa"))
    g.variants("sofa")
    assert fake.calls == 1  # cached
    g.clear_cache()
    g.variants("sofa")
    assert fake.calls == 2


def test_bad_embedder_output_is_reported() -> None:
    g = VariantGenerator(lambda texts: np.zeros((1, 4), dtype=np.float32))
    with pytest.raises(ValueError, match="embedder returned shape"):
        g.variants("sofa")
    with pytest.raises(ValueError, match="k_syn"):
        VariantGenerator(minilm_embedder(), VariantConfig(k_syn=0))


def test_landmark_variants_keep_compound_spellings() -> None:
    with_spellings = VariantGenerator(minilm_embedder(), VariantConfig()).variants("armchair")
    # "arm chair" scores 0.635 against "armchair", below tau_syn, but is the same word
    assert with_spellings.variants[:2] == ["armchair", "arm chair"]
    without = VariantGenerator(minilm_embedder(), VariantConfig(spellings=False)).variants("armchair")
    assert "arm chair" not in without.variants
