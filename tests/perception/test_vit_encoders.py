"""NA-RADIO and NACLIP end to end on the real timm / open_clip classes with random weights."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from r2f.perception import make_encoder
from r2f.perception._torch_utils import input_size_for
from r2f.perception.attention import NeighbourhoodBlock, OpenClipNeighbourhoodBlock
from r2f.perception.base import WeightsUnavailableError
from r2f.perception.naclip import NAClipConfig, NAClipEncoder
from r2f.perception.naradio import NARadioConfig, NARadioEncoder
from r2f.perception.presets import NARADIO_THRESHOLDS
from r2f.testing.clip import tiny_open_clip
from r2f.testing.radio import tiny_naradio_model

from .helpers import make_obs


@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("tiny-radio")


def _radio(folder: Path, **cfg: Any) -> NARadioEncoder:
    return NARadioEncoder(NARadioConfig(device="cpu", **cfg), model=tiny_naradio_model(folder))


def _assert_unit(feats: np.ndarray) -> None:
    assert feats.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(feats, axis=-1), 1.0, atol=1e-5)


def test_input_size_keeps_aspect_at_patch_multiples() -> None:
    assert input_size_for(480, 640, 16, None) == (480, 640)  # the paper's camera: 30 x 40 patches
    assert input_size_for(480, 640, 16, 224) == (224, 304)  # 298.7 -> 304
    h, w = input_size_for(481, 643, 16, None)
    assert h % 16 == 0 and w % 16 == 0 and abs(w / h - 643 / 481) < 16 / h
    with pytest.raises(ValueError):
        input_size_for(0, 640, 16, None)


def test_naradio_end_to_end_on_a_radio_checkpoint(tiny_folder: Path) -> None:
    model = tiny_naradio_model(tiny_folder)
    blocks_before = list(model.backbone.blocks)
    enc = NARadioEncoder(NARadioConfig(device="cpu"), model=model)
    assert isinstance(model.backbone.blocks[-1], NeighbourhoodBlock)
    assert all(a is b for a, b in zip(list(model.backbone.blocks)[:-1], blocks_before[:-1], strict=True))
    assert enc.na_attention.num_prefix_tokens == 8  # 4 class tokens + 4 registers, as RADIO v2.5
    assert enc.name == "naradio" and enc.dim == 24 and enc.thresholds == NARADIO_THRESHOLDS

    obs = make_obs(96, 128)  # non-square: 6 x 8 patches
    fm = enc.encode_image(obs)
    assert fm.features.shape == (6, 8, 24) and (fm.image_height, fm.image_width) == (96, 128)
    _assert_unit(fm.features)
    assert enc.na_attention.grid_shape == (6, 8)
    # Content-dependent: another image gives other features.
    assert not np.allclose(fm.features, enc.encode_image(make_obs(96, 128, seed=1)).features)

    txt = enc.encode_text(["chair", "a king size bed", "chair"])
    assert txt.shape == (3, 24)
    _assert_unit(txt)
    np.testing.assert_array_equal(txt[0], txt[2])  # exact: one cache entry per text
    assert not np.allclose(txt[0], txt[1])


def test_naradio_normalises_input_exactly_once(tiny_folder: Path) -> None:
    enc = _radio(tiny_folder)
    seen: list[torch.Tensor] = []
    enc.model.backbone.embedder.register_forward_pre_hook(lambda _m, a: seen.append(a[0].clone()))
    obs = make_obs(64, 96)
    enc.encode_image(obs)
    x01 = torch.from_numpy(obs.rgb).permute(2, 0, 1)[None].float() / 255.0
    mean, std = enc.model.conditioner.mean, enc.model.conditioner.std  # the checkpoint's (fp16) values
    clip_mean = torch.tensor((0.48145466, 0.4578275, 0.40821073)).view(1, 3, 1, 1)
    torch.testing.assert_close(mean, clip_mean, atol=1e-3, rtol=0)
    want = F.unfold((x01 - mean) / std, kernel_size=16, stride=16).transpose(1, 2)
    torch.testing.assert_close(seen[0], want, atol=1e-5, rtol=1e-5)


def test_naradio_resizes_to_configured_height(tiny_folder: Path) -> None:
    enc = _radio(tiny_folder, input_height=48)
    fm = enc.encode_image(make_obs(96, 128))
    assert fm.features.shape[:2] == (3, 4)
    u, v = np.array([0, 127]), np.array([0, 95])
    assert fm.at_pixels(u, v).shape == (2, 24)


def test_authors_code_preset_squashes_to_336_without_antialiasing(tiny_folder: Path) -> None:
    cfg = NARadioConfig.preset("authors_code")
    assert (cfg.square_input, cfg.antialias) == (336, False)
    assert NARadioConfig.preset("paper") == NARadioConfig() == NARadioConfig.preset("ours")
    enc = _radio(tiny_folder, square_input=64, antialias=False)
    obs = make_obs(96, 128)
    got = enc.encode_image(obs).features
    assert got.shape == (4, 4, 24)
    x = torch.from_numpy(obs.rgb).permute(2, 0, 1)[None].float() / 255.0
    x = F.interpolate(x, size=(64, 64), mode="bilinear", align_corners=False)  # no antialiasing
    np.testing.assert_allclose(got, enc.encode_tensor(x)[0].numpy(), atol=1e-6)


def test_naradio_projects_patches_through_summary_head(tiny_folder: Path) -> None:
    enc = _radio(tiny_folder)
    x = torch.rand(1, 3, 32, 48, generator=torch.Generator().manual_seed(0))
    got = enc.encode_tensor(x)
    with torch.no_grad():
        tokens = enc.model.backbone(enc.model.conditioner(x))[:, 8:]
        want = F.normalize(enc.model.head(tokens), dim=-1).reshape(1, 2, 3, -1)
    torch.testing.assert_close(got, want)


def test_naradio_missing_weights_fail_fast(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    with pytest.raises(WeightsUnavailableError) as ei:
        NARadioEncoder(NARadioConfig(hub_dir=str(tmp_path), hf_cache_dir=str(tmp_path / "hf"), device="cpu"))
    assert time.perf_counter() - t0 < 1.0
    msg = str(ei.value)
    assert str(tmp_path / "checkpoints" / "radio-v2.5-b_half.pth.tar") in msg
    assert "timm/ViT-SO400M-14-SigLIP-384" in msg and "hubconf" not in msg
    assert "r2f weights fetch naradio" in msg and "'label'" in msg


def test_make_encoder_takes_a_built_model(tiny_folder: Path) -> None:
    enc = make_encoder("naradio", model=tiny_naradio_model(tiny_folder), config=NARadioConfig(device="cpu"))
    assert enc.encode_image(make_obs(32, 48)).features.shape == (2, 3, 24)
    with pytest.raises(ValueError, match="unknown encoder"):
        make_encoder("dino")


def _tiny_naclip(**cfg: Any) -> NAClipEncoder:
    import open_clip

    clip = tiny_open_clip(embed_dim=16, width=32, layers=3, heads=4, image_size=64)
    return NAClipEncoder(
        NAClipConfig(device="cpu", input_height=None, **cfg),
        model=clip,
        tokenizer=open_clip.get_tokenizer("ViT-B-16"),
    )


def test_naclip_end_to_end_on_open_clip() -> None:
    import open_clip

    clip = tiny_open_clip(embed_dim=16, width=32, layers=3, heads=4, image_size=64)
    assert isinstance(clip, open_clip.CLIP)
    first_blocks = list(clip.visual.transformer.resblocks)
    enc = NAClipEncoder(NAClipConfig(device="cpu", input_height=None), model=clip)
    blocks = list(clip.visual.transformer.resblocks)
    assert isinstance(blocks[-1], OpenClipNeighbourhoodBlock)
    assert all(a is b for a, b in zip(blocks[:-1], first_blocks[:-1], strict=True))
    fm = enc.encode_image(make_obs(80, 112))  # 5 x 7 patches; the learned grid is 4 x 4
    assert fm.features.shape == (5, 7, 16) and enc.dim == 16
    _assert_unit(fm.features)
    t = enc.encode_text(["sofa", "tv"])
    assert t.shape == (2, 16)
    _assert_unit(t)
    # Text embeddings are the model's own text tower, normalised.
    with torch.no_grad():
        want = F.normalize(clip.encode_text(open_clip.get_tokenizer("ViT-B-16")(["sofa"])), dim=-1)
    np.testing.assert_allclose(t[0], want[0].numpy(), atol=1e-5)


def test_naclip_patch_features_follow_naclip_recipe() -> None:
    enc = _tiny_naclip()
    v: Any = enc.model.visual
    x = torch.rand(
        1, 3, 64, 64, generator=torch.Generator().manual_seed(0)
    )  # the base grid: no interpolation
    got = enc.encode_tensor(x)
    with torch.no_grad():
        mean = torch.tensor(enc.config.mean).view(1, 3, 1, 1)
        std = torch.tensor(enc.config.std).view(1, 3, 1, 1)
        t = v.conv1((x - mean) / std).flatten(2).transpose(1, 2)
        t = torch.cat([v.class_embedding.expand(1, 1, -1), t], 1) + v.positional_embedding
        t = v.ln_pre(t)
        for blk in list(v.transformer.resblocks)[:-1]:
            t = blk(t)
        last: Any = v.transformer.resblocks[-1]
        t = last.attn(last.ln_1(t))  # NA attention only (no residual, no MLP)
        want = F.normalize(v.ln_post(t[:, 1:]) @ v.proj, dim=-1).reshape(1, 4, 4, 16)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


def test_naclip_random_weights_build_the_real_open_clip_model() -> None:
    import open_clip

    enc = make_encoder("naclip", random_weights=True, config=NAClipConfig(device="cpu", input_height=32))
    assert isinstance(enc, NAClipEncoder) and isinstance(enc.model, open_clip.CLIP)
    assert enc.base_grid == (14, 14) and enc.dim == 512  # ViT-B-16
    # OpenAI's CLIP weights (the 'openai' tag) were trained with QuickGELU, which open_clip's
    # ViT-B-16 config leaves off unless asked.
    acts = {type(m).__name__ for m in enc.model.modules() if "GELU" in type(m).__name__}
    assert acts == {"QuickGELU"}
    fm = enc.encode_image(make_obs(48, 64))  # -> 32 x 48: 2 x 3 patches
    assert fm.features.shape == (2, 3, 512)
    _assert_unit(fm.features)
    _assert_unit(enc.encode_text(["a chair"]))


def test_naclip_missing_weights_fail_fast(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    with pytest.raises(WeightsUnavailableError) as ei:
        NAClipEncoder(NAClipConfig(checkpoint_path=str(tmp_path / "missing.pt"), device="cpu"))
    assert time.perf_counter() - t0 < 1.0
    assert "missing.pt" in str(ei.value) and "r2f weights fetch naclip" in str(ei.value)
    with pytest.raises(WeightsUnavailableError) as ei:
        NAClipEncoder(NAClipConfig(hf_cache_dir=str(tmp_path), device="cpu"))
    assert "timm/vit_base_patch16_clip_224.openai" in str(ei.value)


def test_radio_l_is_selectable() -> None:
    from r2f.perception.naradio import radio_weight_files
    from r2f.perception.radio_model import RADIO_RELEASES

    cfg = NARadioConfig(version="radio_v2.5-l")
    release = RADIO_RELEASES[cfg.version]
    assert (release.embed_dim, release.depth) == (1024, 24)
    assert any(str(f.path).endswith("radio-v2.5-l_half.pth.tar") for f in radio_weight_files(cfg))
    with pytest.raises(ValueError, match="unknown RADIO version"):
        radio_weight_files(NARadioConfig(version="radio_v9"))


def test_naradio_feature_maps_gain_the_zero_shot_room_channel_in_the_world_model(tiny_folder: Path) -> None:
    """R2F's room prior with NA-RADIO (random weights, the real classes): the world model adds the
    room-type channel from the encoder's own text tower, and the ray frontiers count it."""
    from r2f.perception.room_classifier import ZeroShotRoomClassifier
    from r2f.world.model import WorldConfig, WorldModel

    enc = _radio(tiny_folder)
    obs = make_obs(96, 128)
    world = WorldModel(WorldConfig(), enc, room_channel=True)
    world.reset("toilet", obs)
    world.update(obs)
    fm = world.features
    assert fm is not None and fm.room_ids is not None and fm.room_ids.shape == (6, 8)
    reference = ZeroShotRoomClassifier(enc.encode_text).classify(enc.encode_image(obs).features)
    np.testing.assert_array_equal(fm.room_ids, reference)  # same computation on the same input
    assert world.ray_frontiers.region_room_weights().shape[0] == len(world.region_ids())


def test_the_experiment_preset_picks_naradio_input_handling(monkeypatch: pytest.MonkeyPatch) -> None:
    import r2f.experiment as experiment
    from r2f.config import experiment_config

    built: list[Any] = []
    monkeypatch.setattr(experiment, "make_encoder", lambda name, **kw: built.append(kw["config"]))
    for preset in ("authors_code", "paper", "ours"):
        cfg = experiment_config(preset, encoder="naradio")
        experiment.build_encoder(cfg, sim=None)  # type: ignore[arg-type]
    assert [(c.square_input, c.antialias) for c in built] == [(336, False), (None, True), (None, True)]
