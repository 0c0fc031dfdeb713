"""NA-RADIO against stored outputs of the reference code, without the reference repositories.

The fixtures in ``fixtures/`` were written by ``python -m benchmarks.reference_encoders
--radio-repo ... --r2f-authors-repo ... --rayfronts-repo ... --write-fixtures
tests/perception/fixtures`` (seed 0): RADIO's own hub code loading the seeded RADIO v2.5-B
checkpoint, on one downscaled 64x96 frame, plain and with the R2F authors' NACLIP attention on
its last block, and the checkpoint's key and shape manifest. Here the same checkpoint is
regenerated (``radio_b_checkpoint``) and read through r2f's loader.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from r2f.perception.naradio import NARadioConfig, NARadioEncoder
from r2f.perception.radio_model import RADIO_RELEASES, manifest, read_checkpoint
from r2f.testing.radio import naradio_parts

from .helpers import make_obs

FIXTURES = Path(__file__).parent / "fixtures"
RELEASE = RADIO_RELEASES["radio_v2.5-b"]
TOLERANCE = 1e-4
"""fp32 on any x86-64 CPU: the reference and r2f sum in different orders."""


def test_checkpoint_keys_and_shapes_match_the_stored_manifest(radio_b_checkpoint: Path) -> None:
    want = json.loads((FIXTURES / "radio_v2.5-b_seed0_manifest.json").read_text())
    got = manifest(read_checkpoint(radio_b_checkpoint, RELEASE).state)
    assert got == want


def test_naradio_b_matches_radio_hub_code_with_the_authors_attention(radio_b_checkpoint: Path) -> None:
    ref = np.load(FIXTURES / "radio_v2.5-b_seed0_reference.npz")
    rgb = ref["rgb"]
    model = naradio_parts(radio_b_checkpoint, RELEASE)
    x = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255
    with torch.inference_mode():
        tokens = model.backbone(model.conditioner(x))[:, model.backbone.num_prefix_tokens :]
        plain = F.normalize(model.head(tokens), dim=-1)[0].reshape(ref["plain"].shape).numpy()
    np.testing.assert_allclose(plain, ref["plain"], atol=TOLERANCE, rtol=0)

    enc = NARadioEncoder(NARadioConfig(device="cpu"), model=model)
    obs = dataclasses.replace(make_obs(*rgb.shape[:2]), rgb=rgb)
    got = enc.encode_image(obs).features  # the frame's own size: no resampling
    np.testing.assert_allclose(got, ref["naradio"], atol=TOLERANCE, rtol=0)
    assert np.abs(ref["naradio"] - ref["plain"]).max() > 10 * TOLERANCE  # the attention matters here


def test_naclip_matches_the_naclip_reference_on_a_resampled_grid() -> None:
    """NACLIP's own code (``reduced`` block, sigma 5) on a 5x7 grid of a 4x4-grid CLIP: the
    positional grid is resampled as NACLIP does, the activation is QuickGELU, and the texts use
    the same tower."""
    import open_clip

    from r2f.perception.naclip import NAClipConfig, NAClipEncoder
    from r2f.testing.clip import naclip_fixture_model

    ref = np.load(FIXTURES / "naclip_tiny_seed0_reference.npz")
    enc = NAClipEncoder(
        NAClipConfig(device="cpu", input_height=None),
        model=naclip_fixture_model(seed=0),
        tokenizer=open_clip.get_tokenizer("ViT-B-16"),
    )
    obs = dataclasses.replace(make_obs(*ref["rgb"].shape[:2]), rgb=ref["rgb"])
    np.testing.assert_allclose(enc.encode_image(obs).features, ref["features"], atol=TOLERANCE, rtol=0)
    texts = ["chair", "a wooden bed", "toilet", "the tv in the living room"]
    np.testing.assert_allclose(enc.encode_text(texts), ref["text"], atol=TOLERANCE, rtol=0)
