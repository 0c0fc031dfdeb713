"""NA-RADIO and NACLIP wrappers end to end on small random ViTs; missing-weights errors."""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from r2f.perception import make_encoder
from r2f.perception.attention import NeighbourhoodBlock, OpenClipNeighbourhoodBlock
from r2f.perception.base import WeightsUnavailableError
from r2f.perception.naclip import NAClipConfig, NAClipEncoder
from r2f.perception.naradio import NARadioConfig, NARadioEncoder
from r2f.perception.presets import NARADIO_THRESHOLDS
from r2f.perception.vit import ViTSpec, input_size_for, random_open_clip, random_radio_model

from .helpers import make_obs

SPEC = ViTSpec(width=32, depth=2, num_heads=4, num_registers=2, base_grid=4)


def _radio(**cfg: object) -> NARadioEncoder:
    model = random_radio_model(SPEC, adaptor_hidden=40, adaptor_dim=24, seed=0)
    return NARadioEncoder(NARadioConfig(device="cpu", **cfg), model=model)  # type: ignore[arg-type]


def _assert_unit(feats: np.ndarray) -> None:
    assert feats.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(feats, axis=-1), 1.0, atol=1e-5)


def test_input_size_keeps_aspect_at_patch_multiples() -> None:
    assert input_size_for(480, 640, 16, None) == (480, 640)
    assert input_size_for(480, 640, 16, 224) == (224, 304)  # 298.7 -> 304
    h, w = input_size_for(481, 643, 16, None)
    assert h % 16 == 0 and w % 16 == 0 and abs(w / h - 643 / 481) < 16 / h


def test_naradio_end_to_end_shapes_norms_and_structure() -> None:
    model = random_radio_model(SPEC, adaptor_hidden=40, adaptor_dim=24, seed=0)
    blocks_before = list(model.model.blocks)
    enc = NARadioEncoder(NARadioConfig(device="cpu"), model=model)
    # The adaptor is taken out so RADIO's forward does not run it.
    assert "siglip" not in model.adaptors and enc.adaptor is not None
    assert isinstance(model.model.blocks[-1], NeighbourhoodBlock)
    assert all(a is b for a, b in zip(list(model.model.blocks)[:-1], blocks_before[:-1], strict=True))
    assert enc.na_attention.num_prefix_tokens == 3  # class + 2 registers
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
    np.testing.assert_array_equal(txt[0], txt[2])


def test_naradio_normalises_input_exactly_once() -> None:
    enc = _radio()
    seen: list[torch.Tensor] = []
    enc.radio.model.patch_embed.register_forward_pre_hook(lambda _m, a: seen.append(a[0].clone()))
    obs = make_obs(64, 96)
    enc.encode_image(obs)
    x01 = torch.from_numpy(obs.rgb).permute(2, 0, 1)[None].float() / 255.0
    cond = enc.radio.input_conditioner
    want = (x01 - cond.norm_mean) / cond.norm_std
    torch.testing.assert_close(seen[0], want, atol=1e-5, rtol=1e-5)


def test_naradio_resizes_to_configured_height() -> None:
    enc = _radio(input_height=48)
    fm = enc.encode_image(make_obs(96, 128))
    assert fm.features.shape[:2] == (3, 4)
    u, v = np.array([0, 127]), np.array([0, 95])
    assert fm.at_pixels(u, v).shape == (2, 24)


def test_naradio_projects_patches_through_summary_head() -> None:
    enc = _radio()
    x = torch.rand(1, 3, 32, 48)
    got = enc.encode_tensor(x)
    with torch.no_grad():
        _, feats = enc.radio(x)
        want = F.normalize(enc.adaptor.head_mlp(feats), dim=-1).reshape(1, 2, 3, -1)
    torch.testing.assert_close(got, want)


def test_naradio_missing_weights_fail_fast(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    with pytest.raises(WeightsUnavailableError) as ei:
        NARadioEncoder(NARadioConfig(hub_dir=str(tmp_path), device="cpu"))
    assert time.perf_counter() - t0 < 1.0
    msg = str(ei.value)
    assert str(tmp_path) in msg and "radio-v2.5-b_half.pth.tar" in msg
    assert "torch.hub.load('NVlabs/RADIO', 'radio_model'" in msg and "label" in msg


def test_make_encoder_random_vits() -> None:
    enc = make_encoder("naradio", random_weights=True, config=NARadioConfig(device="cpu"))
    assert enc.encode_image(make_obs(32, 48)).features.shape[:2] == (2, 3)
    enc2 = make_encoder("naclip", random_weights=True, config=NAClipConfig(device="cpu", input_height=None))
    assert enc2.encode_image(make_obs(32, 48)).features.shape[:2] == (2, 3)
    with pytest.raises(ValueError, match="unknown encoder"):
        make_encoder("dino")


def test_naclip_end_to_end() -> None:
    clip = random_open_clip(ViTSpec(width=32, depth=3, num_heads=4, base_grid=4), embed_dim=16)
    first_blocks = list(clip.visual.transformer.resblocks)
    enc = NAClipEncoder(NAClipConfig(device="cpu", input_height=None), model=clip)
    blocks = list(clip.visual.transformer.resblocks)
    assert isinstance(blocks[-1], OpenClipNeighbourhoodBlock)
    assert all(a is b for a, b in zip(blocks[:-1], first_blocks[:-1], strict=True))
    fm = enc.encode_image(make_obs(80, 112))
    assert fm.features.shape == (5, 7, 16) and enc.dim == 16
    _assert_unit(fm.features)
    t = enc.encode_text(["sofa", "tv"])
    assert t.shape == (2, 16)
    _assert_unit(t)


def test_naclip_patch_features_follow_naclip_recipe() -> None:
    clip = random_open_clip(ViTSpec(width=32, depth=2, num_heads=4, base_grid=2), embed_dim=16)
    enc = NAClipEncoder(NAClipConfig(device="cpu", input_height=None), model=clip)
    x = torch.rand(1, 3, 32, 32)  # 2 x 2 = the base grid: no positional interpolation
    got = enc.encode_tensor(x)
    v = clip.visual
    with torch.no_grad():
        mean = torch.tensor(enc.config.mean).view(1, 3, 1, 1)
        std = torch.tensor(enc.config.std).view(1, 3, 1, 1)
        t = v.conv1((x - mean) / std).flatten(2).transpose(1, 2)
        t = torch.cat([v.class_embedding.expand(1, 1, -1), t], 1) + v.positional_embedding
        t = v.ln_pre(t)
        t = v.transformer.resblocks[0](t)
        last: Any = v.transformer.resblocks[1]
        t = last.attn(last.ln_1(t))  # NA attention only (no residual, no MLP)
        want = F.normalize(v.ln_post(t[:, 1:]) @ v.proj, dim=-1).reshape(1, 2, 2, 16)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


def test_naclip_missing_weights_fail_fast(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    with pytest.raises(WeightsUnavailableError) as ei:
        NAClipEncoder(NAClipConfig(checkpoint_path=str(tmp_path / "missing.pt"), device="cpu"))
    assert time.perf_counter() - t0 < 1.0
    assert "missing.pt" in str(ei.value) and "create_model_and_transforms" in str(ei.value)


@pytest.mark.skipif(importlib.util.find_spec("open_clip") is not None, reason="open_clip is installed")
def test_naclip_without_open_clip_fails_fast() -> None:
    t0 = time.perf_counter()
    with pytest.raises(WeightsUnavailableError, match="open_clip"):
        NAClipEncoder(NAClipConfig(device="cpu"))
    assert time.perf_counter() - t0 < 1.0


def _fake_hub(tmp_path: Path, with_checkpoint: bool = True) -> Path:
    """A torch hub cache holding a stand-in RADIO repo whose entry point builds a random model."""
    repo = tmp_path / "NVlabs_RADIO_main"
    repo.mkdir(parents=True)
    (repo / "hubconf.py").write_text(
        "from r2f.perception.vit import ViTSpec, random_radio_model\n"
        "CALLS = []\n"
        "def radio_model(version='', adaptor_names=None, progress=True, **kw):\n"
        "    CALLS.append((version, tuple(adaptor_names or ())))\n"
        "    assert adaptor_names == ['siglip']\n"
        "    return random_radio_model(ViTSpec(width=32, depth=2, num_heads=4, base_grid=4),"
        " adaptor_hidden=40, adaptor_dim=24)\n"
    )
    if with_checkpoint:
        (tmp_path / "checkpoints").mkdir()
        (tmp_path / "checkpoints" / "radio-v2.5-b_half.pth.tar").write_bytes(b"")
    return tmp_path


def test_naradio_loads_from_local_hub_cache_without_network(tmp_path: Path) -> None:
    hub = _fake_hub(tmp_path)
    before = torch.hub.get_dir()
    enc = NARadioEncoder(NARadioConfig(hub_dir=str(hub), device="cpu", required_modules=()))
    assert torch.hub.get_dir() == before
    fm = enc.encode_image(make_obs(64, 96))
    assert fm.features.shape == (4, 6, 24)


def test_naradio_missing_checkpoint_named(tmp_path: Path) -> None:
    hub = _fake_hub(tmp_path, with_checkpoint=False)
    with pytest.raises(WeightsUnavailableError) as ei:
        NARadioEncoder(NARadioConfig(hub_dir=str(hub), device="cpu", required_modules=()))
    msg = str(ei.value)
    assert "radio-v2.5-b_half.pth.tar" in msg and "hubconf.py" not in msg


def test_naradio_missing_package_named(tmp_path: Path) -> None:
    hub = _fake_hub(tmp_path)
    cfg = NARadioConfig(hub_dir=str(hub), device="cpu", required_modules=("r2f_no_such_package",))
    with pytest.raises(WeightsUnavailableError, match="r2f_no_such_package"):
        NARadioEncoder(cfg)
