"""The on-disk text embedding cache returns what the model returns, keyed by model and text.

Two model instances (or one model at two times) may differ in the last bits on some CPUs, since
the kernels' reduction order depends on the machine; such values are compared within 1e-6. A
cache hit returns the stored float32 bytes, so cache against cache is compared exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from r2f.perception.label import LabelEncoder
from r2f.perception.text import EmbeddingCache, MiniLMTextModel, TextModelConfig, default_cache_dir

TEXTS = ["sofa", "arm chair", "tv stand", "nothing", "a lamp beside the bed"]


@pytest.fixture(scope="module")
def reference() -> MiniLMTextModel:
    """The model itself, no disk cache."""
    return MiniLMTextModel(TextModelConfig(cache_dir=""))


def test_cache_returns_what_the_model_returns(tmp_path: Path, reference: MiniLMTextModel) -> None:
    expected = np.stack([reference.embed([t])[0] for t in TEXTS])
    cold = MiniLMTextModel(TextModelConfig(cache_dir=str(tmp_path)))
    first = cold.embed_cached(TEXTS)
    assert cold.model_calls == len(TEXTS)
    np.testing.assert_allclose(first, expected, rtol=0, atol=1e-6)
    warm = MiniLMTextModel(TextModelConfig(cache_dir=str(tmp_path)))  # a new process, in effect
    second = warm.embed_cached(TEXTS[::-1])
    assert warm.model_calls == 0 and not warm.loaded
    np.testing.assert_array_equal(second, first[::-1])  # stored bytes, bit-exact


def test_label_encoder_on_a_warm_cache_needs_no_model(tmp_path: Path, reference: MiniLMTextModel) -> None:
    cfg = TextModelConfig(cache_dir=str(tmp_path))
    cats = {1: "ArmChair", 2: "Sofa"}
    sem = np.array([[1, 1, 2, 2], [1, 1, 2, -1]], dtype=np.int64)
    enc_cold = LabelEncoder(category_of=cats, text_model=MiniLMTextModel(cfg))
    q_cold = enc_cold.encode_text(["sofa", "couch"])
    f_cold = enc_cold.encode_semantic(sem)
    warm_model = MiniLMTextModel(cfg)
    enc_warm = LabelEncoder(category_of=cats, text_model=warm_model)
    # The warm encoder reads the bytes the cold one stored: bit-exact by construction.
    np.testing.assert_array_equal(enc_warm.encode_text(["sofa", "couch"]), q_cold)
    np.testing.assert_array_equal(enc_warm.encode_semantic(sem), f_cold)
    assert warm_model.model_calls == 0 and not warm_model.loaded
    # What the cold encoder computed is the model's own single-text embedding.
    np.testing.assert_allclose(q_cold[1], reference.embed(["couch"])[0], rtol=0, atol=1e-6)


def test_cache_key_separates_models_and_rejects_damaged_files(tmp_path: Path) -> None:
    a = EmbeddingCache(tmp_path, "model-a", 4)
    b = EmbeddingCache(tmp_path, "model-b", 4)
    a.put("chair", np.arange(4, dtype=np.float32))
    assert b.get("chair") is None
    np.testing.assert_array_equal(a.get("chair"), np.arange(4, dtype=np.float32))  # stored bytes
    a._file("chair").write_bytes(b"\x00" * 7)  # truncated write from elsewhere
    assert a.get("chair") is None
    with pytest.raises(ValueError, match="shape"):
        a.put("table", np.zeros(3, dtype=np.float32))


def test_unwritable_cache_folder_is_not_an_error(tmp_path: Path) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")  # mkdir below it fails, even as root
    c = EmbeddingCache(blocker, "m", 2)
    c.put("new", np.ones(2, dtype=np.float32))  # no error: the cache turns read-only
    assert c.get("new") is None and not c._writable


def test_default_cache_dir_follows_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("R2F_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path / "embeddings"
    monkeypatch.setenv("R2F_CACHE_DIR", "off")
    assert default_cache_dir() is None
    monkeypatch.delenv("R2F_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "r2f" / "embeddings"
