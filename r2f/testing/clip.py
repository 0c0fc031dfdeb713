"""Small open_clip ``CLIP`` models (the real class, random weights) for fast tests."""

from __future__ import annotations

from typing import Any

import torch


def tiny_open_clip(
    embed_dim: int = 16,
    width: int = 32,
    layers: int = 2,
    heads: int = 4,
    patch_size: int = 16,
    image_size: int = 64,
    text_width: int = 32,
    text_layers: int = 1,
    text_heads: int = 2,
    quick_gelu: bool = False,
    seed: int = 0,
) -> Any:
    """A seeded random ``open_clip.CLIP`` with a ViT image tower of the given size, in eval mode.

    The layout is ViT-B-16's (class token, learned positional grid of
    ``image_size / patch_size`` per side, pre/post LayerNorms, projection),
    only narrower and shallower; its text tower uses open_clip's CLIP tokenizer
    (``open_clip.get_tokenizer("ViT-B-16")``, bundled with the package). ``quick_gelu``: OpenAI
    CLIP's activation (NACLIP's reference code always uses it).
    """
    import open_clip
    from open_clip.model import CLIPTextCfg, CLIPVisionCfg

    vision = CLIPVisionCfg(
        layers=layers, width=width, head_width=width // heads, patch_size=patch_size, image_size=image_size
    )
    text = CLIPTextCfg(
        context_length=77, vocab_size=49408, width=text_width, heads=text_heads, layers=text_layers
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return open_clip.CLIP(
            embed_dim=embed_dim, vision_cfg=vision, text_cfg=text, quick_gelu=quick_gelu
        ).eval()


def naclip_fixture_model(seed: int = 0) -> Any:
    """The tiny CLIP of the NACLIP fixture: 64 wide (one 64-wide head per block, as OpenAI's
    loader infers from the widths), 3 visual blocks, a 4x4 positional grid, QuickGELU, weights
    rounded to fp16 (OpenAI's loader rounds them so)."""
    model = tiny_open_clip(
        embed_dim=32, width=64, layers=3, heads=1, text_width=64, text_heads=1, quick_gelu=True, seed=seed
    )
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(p.half().float())
    return model
