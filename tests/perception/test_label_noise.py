"""The label encoder's error model: clean is the identity, draws are per episode and frame, and
each component is there at ``realistic``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from r2f.config import ConfigError, experiment_config
from r2f.perception.label import LabelEncoder, LabelEncoderConfig
from r2f.perception.label_noise import (
    HALLUCINATION_CATEGORIES,
    LEVELS,
    LabelNoise,
    LabelNoiseConfig,
    LookalikeTable,
    NoiseParams,
    episode_noise_key,
)
from r2f.perception.text import MiniLMTextModel
from r2f.types import Observation

from .helpers import make_obs

WALL, FLOOR = 0, 1


def room(n_chairs: int = 6, height_px: int = 60) -> tuple[np.ndarray, dict[int, str]]:
    """Wall above, floor below, ``n_chairs`` armchairs (ids 10...) of 40 x ``height_px`` px in a row."""
    sem = np.full((240, 320), WALL, np.int32)
    sem[120:] = FLOOR
    cats = {WALL: "Wall", FLOOR: "Floor"}
    for k in range(n_chairs):
        sem[100 : 100 + height_px, 10 + 50 * k : 50 + 50 * k] = 10 + k
        cats[10 + k] = "ArmChair"
    return sem, cats


def encoder(config: LabelEncoderConfig, cats: dict[int, str], centres: dict | None = None) -> LabelEncoder:
    centres = centres or {}
    return LabelEncoder(
        category_of=cats,
        config=config,
        text_model=MiniLMTextModel.shared(),
        centre_of=lambda i: centres.get(i),
    )


def noise_model(
    params: NoiseParams, cats: dict[int, str], centres: dict | None = None
) -> tuple[LabelNoise, dict]:
    """A model whose rows are category names' indices in ``names`` (returned, filled on demand)."""
    names: dict[str, int] = {"<background>": 0}
    for c in sorted(set(cats.values())):
        names.setdefault(c, len(names))
    centres = centres or {}

    def row_of(name: str) -> int:
        return names.setdefault(name, len(names))

    return LabelNoise(params, 0, cats.get, lambda i: centres.get(i), row_of, LookalikeTable.packaged()), names


def true_rows(sem: np.ndarray, cats: dict[int, str], names: dict[str, int]) -> np.ndarray:
    return np.vectorize(lambda i: names[cats[i]] if i in cats else 0)(sem).astype(np.int64)


def frame(sem: np.ndarray, step: int = 0, depth: float = 2.0) -> Observation:
    """A frame of ``sem`` at index ``step`` with uniform depth (m)."""
    obs = make_obs(semantic=sem)
    return dataclasses.replace(obs, step=step, depth=np.full(sem.shape, depth, np.float32))


def test_clean_is_no_model_and_gives_the_same_features() -> None:
    sem, cats = room()
    assert LabelNoiseConfig().params().is_identity and LEVELS["clean"].is_identity
    plain = encoder(LabelEncoderConfig(), cats)
    clean = encoder(LabelEncoderConfig(noise=LabelNoiseConfig(level="clean", seed=5)), cats)
    assert clean._noise is None
    clean.reset(episode_key=123)
    obs = make_obs(semantic=sem)
    # Same arithmetic on the same inputs: bit-equal.
    assert np.array_equal(plain.encode_image(obs).features, clean.encode_image(obs).features)


def test_a_parameter_set_on_its_own_overrides_the_level() -> None:
    cfg = LabelNoiseConfig(level="clean", confusion_rate=0.5)
    assert cfg.params().confusion_rate == 0.5 and not cfg.params().is_identity
    real = LabelNoiseConfig(level="realistic", edge_px=0).params()
    assert real.edge_px == 0 and real.confusion_rate == LEVELS["realistic"].confusion_rate


def test_the_same_episode_and_frame_give_the_same_corruption_and_another_frame_flickers() -> None:
    sem, cats = room()
    cfg = LabelEncoderConfig(noise=LabelNoiseConfig(level="realistic"))
    a, b = encoder(cfg, cats), encoder(cfg, cats)
    obs = make_obs(semantic=sem)
    for e in (a, b):
        e.reset(episode_key=episode_noise_key("houses.jsonl.gz#3", "3-0"))
    fa = a.encode_image(obs).features
    # b first encodes another frame: draws depend on the frame index, not on what ran before.
    b.encode_image(dataclasses.replace(obs, step=7))
    assert np.array_equal(fa, b.encode_image(obs).features)
    other_frame = a.encode_image(dataclasses.replace(obs, step=1)).features
    assert not np.allclose(fa, other_frame, atol=1e-3)
    a.reset(episode_key=episode_noise_key("houses.jsonl.gz#3", "3-1"))
    assert not np.allclose(fa, a.encode_image(obs).features, atol=1e-3)


def test_look_alike_confusion_persists_per_instance_and_flickers_per_frame() -> None:
    sem, cats = room(n_chairs=6)
    params = NoiseParams(confusion_rate=0.5, confusion_extent=0.6, lookalike_k=3)
    model, names = noise_model(params, cats)
    model.reset(episode_key=1)
    rows = true_rows(sem, cats, names)
    lookalikes = {n for n, _ in LookalikeTable.packaged().lookalikes("ArmChair", 3)}
    confused_in: dict[int, list[float]] = {10 + k: [] for k in range(6)}
    which: dict[int, set[int]] = {10 + k: set() for k in range(6)}
    for step in range(20):
        out = model.corrupt(sem, rows, frame(sem, step=step), 0)
        for inst in confused_in:
            px = out[sem == inst]
            other = px[px != names["ArmChair"]]
            confused_in[inst].append(len(other) / len(px))
            which[inst] |= set(other.tolist())
    inv = {v: k for k, v in names.items()}
    confused = [i for i, shares in confused_in.items() if min(shares) > 0]
    clean = [i for i, shares in confused_in.items() if max(shares) == 0]
    assert confused and clean  # some instances persistently confused, others never (no flicker set)
    for inst in confused:
        assert len(which[inst]) == 1 and inv[which[inst].pop()] in lookalikes  # one look-alike, kept
        assert np.std(confused_in[inst]) > 0.02  # its extent flickers per frame


def test_misses_rise_with_distance_and_with_smaller_apparent_size() -> None:
    sem, cats = room(n_chairs=6)
    near = {10 + k: np.array([0.0, 0.0, 1.0]) for k in range(6)}
    far = {10 + k: np.array([0.0, 0.0, 6.0]) for k in range(6)}
    params = NoiseParams(miss_per_m=0.15, miss_start_m=2.0)

    def miss_rate(centres: dict, sem: np.ndarray, params: NoiseParams) -> float:
        missed = total = 0
        for key in range(30):
            model, names = noise_model(params, cats, centres)
            model.reset(episode_key=key)
            out = model.corrupt(sem, true_rows(sem, cats, names), frame(sem), 0)
            for inst in range(10, 16):
                if (sem == inst).any():
                    total += 1
                    missed += bool(np.all(out[sem == inst] == 0))
        return missed / total

    assert miss_rate(near, sem, params) == 0.0
    assert miss_rate(far, sem, params) > 0.4  # 0.15 / m over 4 m beyond the start
    small, _ = room(n_chairs=6, height_px=10)  # 400 px per chair instead of 2400
    size_params = NoiseParams(miss_half_pixels=600.0)
    assert miss_rate(near, small, size_params) > miss_rate(near, sem, size_params) + 0.2


def test_hallucinations_appear_on_structure_in_plausible_categories_at_fixed_world_spots() -> None:
    sem = np.full((240, 320), WALL, np.int32)
    cats = {WALL: "Wall"}
    params = NoiseParams(hallucination_rate=0.3, hallucination_cell_m=0.5)
    model, names = noise_model(params, cats)
    model.reset(episode_key=4)
    rows = true_rows(sem, cats, names)
    first = model.corrupt(sem, rows, frame(sem, step=0), 0)
    inv = {v: k for k, v in names.items()}
    painted = {inv[r] for r in np.unique(first)} - {"Wall"}
    assert painted and painted <= set(HALLUCINATION_CATEGORIES)
    # The same view in a later frame shows the same blobs: they are anchored to world cells.
    assert np.array_equal(first, model.corrupt(sem, rows, frame(sem, step=9), 0))


def test_edges_are_eroded_or_dilated_within_edge_px_of_the_boundary() -> None:
    sem, cats = room(n_chairs=6)
    params = NoiseParams(edge_px=3)
    model, names = noise_model(params, cats)
    model.reset(episode_key=2)
    rows = true_rows(sem, cats, names)
    chair = names["ArmChair"]
    changed_frames = 0
    for step in range(12):
        out = model.corrupt(sem, rows, frame(sem, step=step), 0)
        diff = out != rows
        changed_frames += bool(diff.any())
        # Every change lies within 3 px of a chair boundary (a 7 x 7 box around a changed pixel
        # holds both chair and non-chair truth).
        for v, u in zip(*np.nonzero(diff), strict=True):
            box = rows[max(0, v - 3) : v + 4, max(0, u - 3) : u + 4]
            assert (box == chair).any() and (box != chair).any()
        grew, shrank = (out == chair) & (rows != chair), (out != chair) & (rows == chair)
        assert grew.any() or shrank.any() or not diff.any()
    assert changed_frames >= 6


def test_score_spread_lowers_and_spreads_the_target_similarity() -> None:
    sem, cats = room(n_chairs=6)
    clean = encoder(LabelEncoderConfig(), cats)
    spread = encoder(LabelEncoderConfig(noise=LabelNoiseConfig(score_dropout=0.4, feature_noise=0.3)), cats)
    spread.reset(episode_key=3)
    q = clean.encode_text(["arm chair"])[0]
    inside = np.zeros((15, 20), bool)
    inside[7:9, 1:3] = True  # whole patches inside the first chair
    s_clean = (clean.encode_image(frame(sem)).features @ q)[inside]
    scores = []
    for step in range(5):
        scores.append((spread.encode_image(frame(sem, step=step)).features @ q)[inside])
    s = np.concatenate(scores)
    np.testing.assert_allclose(s_clean, 1.0, atol=1e-5)
    assert s.mean() < 0.97 and s.std() > 0.005


def test_realistic_is_set_from_the_command_line_and_bad_values_are_named() -> None:
    cfg = experiment_config(
        overrides=["agent.encoder.noise.level=realistic", "agent.encoder.noise.edge_px=0"]
    )
    assert cfg.agent.encoder.noise.level == "realistic" and cfg.agent.encoder.noise.params().edge_px == 0
    with pytest.raises(ConfigError, match="level"):
        experiment_config(overrides=["agent.encoder.noise.level=noisy"])
    with pytest.raises(ConfigError, match="confusion_rate"):
        experiment_config(overrides=["agent.encoder.noise.confusion_rate=1.5"])
    with pytest.raises(ConfigError, match="label"):
        experiment_config(overrides=["agent.encoder.noise.level=hard"], encoder="naradio")


def test_the_lookalike_table_comes_from_name_similarity_and_leaves_structure_out() -> None:
    table = LookalikeTable.packaged()
    names = [n for n, _ in table.lookalikes("ArmChair", 3)]
    assert names[0] == "Chair" and "Sofa" in names
    assert all(n not in ("Wall", "Floor", "Ceiling", "Door", "Window") for n in table.lookalikes("Bed", 10))
    sims = [s for _, s in table.lookalikes("Television", 5)]
    assert sims == sorted(sims, reverse=True)
