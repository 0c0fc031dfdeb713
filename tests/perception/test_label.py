"""Label encoder with the real all-MiniLM-L6-v2 text model."""

from __future__ import annotations

import time

import numpy as np
import pytest

from r2f.perception import LABEL_MINILM_THRESHOLDS, make_encoder
from r2f.perception.label import LabelEncoder, LabelEncoderConfig, category_text
from r2f.perception.text import MiniLMTextModel
from r2f.types import FeatureMap

from .helpers import make_obs

WALL, FLOOR, TOILET, SINK, UNKNOWN = 0, 1, 2, 3, 99
CATS = {WALL: "Wall", FLOOR: "Floor", TOILET: "Toilet", SINK: "Sink"}


@pytest.fixture(scope="module")
def text_model() -> MiniLMTextModel:
    return MiniLMTextModel.shared()


@pytest.fixture
def enc(text_model: MiniLMTextModel) -> LabelEncoder:
    return LabelEncoder(category_of=CATS, text_model=text_model)


def bathroom(h: int = 480, w: int = 640) -> np.ndarray:
    """Wall above, floor below, a toilet and a sink on the floor line, nothing in a corner."""
    sem = np.full((h, w), WALL, np.int32)
    sem[h // 2 :] = FLOOR
    sem[200:380, 100:260] = TOILET
    sem[150:300, 400:560] = SINK
    sem[:40, :64] = -1
    return sem


def test_category_text_splits_procthor_types() -> None:
    assert category_text("ArmChair") == "arm chair"
    assert category_text("TVStand") == "tv stand"
    assert category_text("HousePlant") == "house plant"
    assert category_text("Television") == "television"
    assert category_text("dining table") == "dining table"
    assert category_text("ArmChair", split_camel_case=False) == "armchair"


def test_toilet_pixels_score_highest_for_toilet(enc: LabelEncoder) -> None:
    sem = bathroom()
    fm = enc.encode_image(make_obs(semantic=sem))
    assert isinstance(fm, FeatureMap)
    assert fm.features.shape == (30, 40, 384) and fm.features.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(fm.features, axis=-1), 1.0, atol=1e-5)
    q = enc.encode_text(["toilet"])[0]
    vv, uu = np.mgrid[0:480, 0:640]
    sim = fm.at_pixels(uu.ravel(), vv.ravel()) @ q
    on = sem.ravel() == TOILET
    # Toilet pixels score far higher on average than pixels off the toilet (some of which share
    # blended boundary patches with it).
    assert sim[on].mean() > 0.9 and sim[~on].mean() < 0.5
    # The detector's best patch lies on the toilet and passes tau_g; no patch without toilet does.
    s = fm.features @ q
    r, c = np.unravel_index(int(s.argmax()), s.shape)
    cell_has_toilet = np.zeros((30, 40), bool)
    rows, cols = fm.cells_of_pixels(uu.ravel()[on], vv.ravel()[on])
    cell_has_toilet[rows, cols] = True
    assert cell_has_toilet[r, c] and s[r, c] == pytest.approx(1.0, abs=1e-5)
    assert s[~cell_has_toilet].max() < enc.thresholds.tau_g


def test_chair_scores_armchair_over_sofa_over_bed(text_model: MiniLMTextModel) -> None:
    cats = {0: "ArmChair", 1: "Sofa", 2: "Bed"}
    enc = LabelEncoder(category_of=cats, text_model=text_model)
    sem = np.repeat(np.arange(3, dtype=np.int32), 64)[None].repeat(32, 0)  # three 64 px wide stripes
    fm = enc.encode_image(make_obs(semantic=sem))
    s = fm.features @ enc.encode_text(["chair"])[0]  # (2, 12)
    arm, sofa, bed = s[:, 0:4].mean(), s[:, 4:8].mean(), s[:, 8:12].mean()
    # Measured (scripts/calibrate_label_encoder.py): 0.830 > 0.610 > 0.360.
    assert arm > sofa > bed
    assert (arm, sofa, bed) == pytest.approx((0.830, 0.610, 0.360), abs=0.01)
    assert arm > enc.thresholds.tau_g > sofa


def test_objectnav_words_match_procthor_types(text_model: MiniLMTextModel) -> None:
    cats = {0: "HousePlant", 1: "Television", 2: "ToiletPaper", 3: "TVStand"}
    enc = LabelEncoder(category_of=cats, text_model=text_model)
    sem = np.repeat(np.arange(4, dtype=np.int32), 16)[None].repeat(16, 0)
    f = enc.encode_image(make_obs(semantic=sem)).features[0]  # (4, 384), one pure patch per id
    q = enc.encode_text(["plant", "tv", "toilet"])
    tau = enc.thresholds.tau_g
    assert f[0] @ q[0] > tau  # plant ~ house plant (0.726)
    assert f[1] @ q[1] > tau  # tv ~ television (0.958)
    assert f[2] @ q[2] < tau  # toilet vs toilet paper (0.720): no detection
    assert f[3] @ q[1] < tau  # tv vs tv stand (0.629)


def test_patches_average_pixels_and_tile_like_featuremap(enc: LabelEncoder) -> None:
    # A patch half wall, half toilet is the renormalised mean of the two embeddings.
    sem = np.full((16, 32), WALL, np.int32)
    sem[:, 8:16] = TOILET
    f = enc.encode_image(make_obs(semantic=sem)).features
    w, t = enc.encode_text(["wall", "toilet"])
    mix = (w + t) / np.linalg.norm(w + t)
    np.testing.assert_allclose(f[0, 0], mix, atol=1e-5)
    np.testing.assert_allclose(f[0, 1], w, atol=1e-5)
    # Non-multiple image size: cells follow FeatureMap.cells_of_pixels exactly.
    h, wd = 100, 150
    probe = FeatureMap(np.zeros((round(h / 16), round(wd / 16), 1), np.float32), h, wd)
    vv, uu = np.mgrid[0:h, 0:wd]
    r, c = probe.cells_of_pixels(uu.ravel(), vv.ravel())
    sem2 = ((r * 7 + c) % 4).reshape(h, wd).astype(np.int32)  # pure cells, 4 categories
    fm = enc.encode_image(make_obs(semantic=sem2))
    assert fm.grid_shape == probe.grid_shape == (6, 9)
    names = enc.encode_text(["wall", "floor", "toilet", "sink"])
    for rr in range(6):
        for cc in range(9):
            np.testing.assert_allclose(fm.features[rr, cc], names[(rr * 7 + cc) % 4], atol=1e-5)


def test_background_and_unknown_ids(enc: LabelEncoder) -> None:
    sem = np.full((16, 48), -1, np.int32)
    sem[:, 16:32] = UNKNOWN
    sem[:, 32:] = TOILET
    f = enc.encode_image(make_obs(semantic=sem)).features[0]
    bg = enc.encode_text([enc.config.background_text])[0]
    np.testing.assert_allclose(f[0], bg, atol=1e-5)
    np.testing.assert_allclose(f[1], bg, atol=1e-5)
    assert enc.text_of_pixels(sem) == ["nothing", "toilet", "nothing"]  # ids -1, 2, 99


def test_noise_is_seeded_and_unit_norm(text_model: MiniLMTextModel) -> None:
    cfg = LabelEncoderConfig(noise_std=0.3, seed=3)
    a = LabelEncoder(CATS, cfg, text_model).encode_image(make_obs(semantic=bathroom())).features
    b = LabelEncoder(CATS, cfg, text_model).encode_image(make_obs(semantic=bathroom())).features
    clean = LabelEncoder(CATS, text_model=text_model).encode_image(make_obs(semantic=bathroom())).features
    np.testing.assert_array_equal(a, b)  # exact: one seed, one computation, one machine
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=1e-5)
    cos = np.sum(a * clean, axis=-1)
    assert cos.mean() == pytest.approx(1 / np.sqrt(1 + 0.3**2), abs=0.01)
    assert cos.min() > 0.85


def test_reset_switches_scene_and_needs_semantic(text_model: MiniLMTextModel) -> None:
    enc = make_encoder("label", text_model=text_model)
    with pytest.raises(RuntimeError, match="category_of"):
        enc.encode_image(make_obs(semantic=np.zeros((16, 16), np.int32)))
    enc.reset(category_of=lambda i: "Bed")
    f1 = enc.encode_image(make_obs(semantic=np.zeros((16, 16), np.int32))).features[0, 0]
    enc.reset(category_of={0: "Sofa"})
    f2 = enc.encode_image(make_obs(semantic=np.zeros((16, 16), np.int32))).features[0, 0]
    np.testing.assert_allclose(f1, enc.encode_text(["bed"])[0], atol=1e-6)
    np.testing.assert_allclose(f2, enc.encode_text(["sofa"])[0], atol=1e-6)
    with pytest.raises(ValueError, match="semantic"):
        enc.encode_image(make_obs(16, 16))
    assert enc.thresholds == LABEL_MINILM_THRESHOLDS and enc.dim == 384 and enc.name == "label"


def test_text_cache(enc: LabelEncoder, monkeypatch: pytest.MonkeyPatch) -> None:
    enc.encode_text(["bed"])
    calls: list[list[str]] = []
    orig = enc._encode_texts

    def spy(texts: list[str]) -> np.ndarray:
        calls.append(texts)
        return orig(texts)

    monkeypatch.setattr(enc, "_encode_texts", spy)
    out = enc.encode_text(["bed", "plant", "bed"])
    assert calls == [["plant"]] and out.shape == (3, 384)
    np.testing.assert_array_equal(out[0], out[2])  # exact: one cached row
    with pytest.raises(TypeError):
        enc.encode_text("bed")  # type: ignore[arg-type]


def test_frame_cost_is_a_few_ms(enc: LabelEncoder) -> None:
    obs = make_obs(semantic=bathroom())
    enc.encode_image(obs)
    t0 = time.perf_counter()
    for _ in range(10):
        enc.encode_image(obs)
    ms = (time.perf_counter() - t0) * 100
    assert ms < 60, f"{ms:.1f} ms per 640x480 frame"


def test_lookup_table_paths_match_the_bincount_path_and_a_brute_force_mean(
    text_model: MiniLMTextModel,
) -> None:
    """The patch counts come from one numba pass once every id of a frame is in the lookup
    table; a frame with new ids resolves them first (in increasing id order) and passes again.
    Both must give what the general bincount path gives (ids outside the table's range) and the
    per-patch mean of a loop: exactly on a repeat, within 1e-6 across paths, whose table rows
    may come in another order and so be summed in another order by BLAS."""
    rng = np.random.default_rng(3)
    cats = {i: name for i, name in enumerate(["Wall", "Floor", "Sofa", "Bed", "ArmChair", "Toilet"])}
    blocks = rng.integers(-1, len(cats) + 2, size=(15, 20))  # includes -1 and unknown ids
    sem = np.kron(blocks, np.ones((16, 16), dtype=np.int64))[:240, :320]
    sem[rng.random(sem.shape) < 0.03] = 2
    enc = LabelEncoder(category_of=cats, text_model=text_model)
    first = enc.encode_semantic(sem)  # resolves the new ids, then the one-pass kernel
    again = enc.encode_semantic(sem)  # every id known: the one-pass kernel only
    np.testing.assert_array_equal(again, first)
    general = LabelEncoder(category_of=cats, config=LabelEncoderConfig(max_lut_id=1), text_model=text_model)
    # Every id beyond the table.
    np.testing.assert_allclose(general.encode_semantic(sem), first, rtol=0, atol=1e-6)
    # A frame that brings one new id (the bed, after a frame without it) resolves only that one.
    enc.reset(category_of=cats)
    enc.encode_semantic(np.where(sem == 3, 0, sem))
    assert enc._lut[3 + 1] == -1
    np.testing.assert_allclose(enc.encode_semantic(sem), first, rtol=0, atol=1e-6)
    # Brute force: mean of the pixels' embeddings per 16 x 16 patch, renormalised.
    table = {int(i): enc.encode_text([category_text(cats[int(i)])])[0] if int(i) in cats else None
             for i in np.unique(sem)}
    bg = enc.encode_text([enc.config.background_text])[0]
    ref = np.zeros((15, 20, enc.dim), dtype=np.float64)
    for r in range(15):
        for c in range(20):
            patch = sem[16 * r : 16 * r + 16, 16 * c : 16 * c + 16].reshape(-1)
            emb = [table[int(i)] if table[int(i)] is not None else bg for i in patch]
            m = np.mean(emb, axis=0)
            ref[r, c] = m / np.linalg.norm(m)
    np.testing.assert_allclose(again, ref, atol=1e-5)


def test_id_image_dtype_and_layout_do_not_change_features(text_model: MiniLMTextModel) -> None:
    """int32 (the renderer's), int64, int16 and non-contiguous id images give the same features,
    and the one-thread BLAS section leaves the process's BLAS thread limit as it was."""
    from threadpoolctl import threadpool_info

    rng = np.random.default_rng(5)
    cats = {i: name for i, name in enumerate(["Wall", "Floor", "Sofa", "Bed"])}
    sem64 = np.kron(rng.integers(-1, len(cats), size=(15, 20)), np.ones((16, 16), dtype=np.int64))
    enc = LabelEncoder(category_of=cats, text_model=text_model)
    enc.encode_semantic(sem64)  # resolve every id
    before = [(i["filepath"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]
    ref = enc.encode_semantic(sem64)
    wide = np.zeros((240, 640), dtype=np.int32)
    wide[:, ::2] = sem64
    for sem in (sem64.astype(np.int32), wide[:, ::2], sem64.astype(np.int16)):
        np.testing.assert_array_equal(enc.encode_semantic(np.asarray(sem)), ref)  # same weights, same product
    after = [(i["filepath"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]
    assert after == before
