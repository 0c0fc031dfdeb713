"""Neighbourhood-aware attention on the real timm and open_clip blocks vs a naive per-pair reference."""

from __future__ import annotations

import math
from typing import Any

import pytest
import torch
import torch.nn.functional as F

from r2f.perception.attention import (
    NeighbourhoodAttentionConfig,
    NeighbourhoodBlock,
    OpenClipNeighbourhoodBlock,
    gaussian_grid_bias,
    neighbourhood_attention,
    replace_last_attention,
    replace_last_attention_open_clip,
)
from r2f.testing.clip import tiny_open_clip


def naive_bias(rows: int, cols: int, sigma: float, prefix: int) -> torch.Tensor:
    n = prefix + rows * cols
    g = torch.zeros(n, n, dtype=torch.float64)
    for i in range(prefix, n):
        ri, ci = divmod(i - prefix, cols)
        for j in range(prefix, n):
            rj, cj = divmod(j - prefix, cols)
            g[i, j] = math.exp(-((ri - rj) ** 2 + (ci - cj) ** 2) / (2 * sigma**2))
    return g


def naive_na(k: torch.Tensor, v: torch.Tensor, g: torch.Tensor, scale: float) -> torch.Tensor:
    """Per-pair loop: out_i = sum_j softmax_j(scale k_i.k_j + g_ij) v_j, per batch and head."""
    b, h, n, _ = k.shape
    out = torch.zeros_like(v, dtype=torch.float64)
    for bi in range(b):
        for hi in range(h):
            for i in range(n):
                logits = torch.tensor(
                    [scale * float(k[bi, hi, i] @ k[bi, hi, j]) + float(g[i, j]) for j in range(n)],
                    dtype=torch.float64,
                )
                w = torch.softmax(logits, 0)
                for j in range(n):
                    out[bi, hi, i] += w[j] * v[bi, hi, j].double()
    return out


def test_bias_matches_naive_loop() -> None:
    got = gaussian_grid_bias(3, 5, sigma=2.0, num_prefix=2)
    assert got.shape == (17, 17)
    torch.testing.assert_close(got.double(), naive_bias(3, 5, 2.0, 2), atol=1e-6, rtol=0)


def test_attention_equals_naive_per_pair_reference() -> None:
    g = torch.Generator().manual_seed(0)
    rows, cols, prefix = 2, 3, 1
    n = prefix + rows * cols
    k = torch.randn(2, 2, n, 4, generator=g)
    v = torch.randn(2, 2, n, 4, generator=g)
    bias = gaussian_grid_bias(rows, cols, sigma=1.5, num_prefix=prefix)
    got = neighbourhood_attention(k, v, bias, scale=0.5)
    want = naive_na(k, v, naive_bias(rows, cols, 1.5, prefix), 0.5)
    torch.testing.assert_close(got.double(), want, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize(("rows", "cols"), [(3, 7), (7, 3)])
def test_bias_peaks_at_own_cell_on_non_square_grid(rows: int, cols: int) -> None:
    prefix = 2
    bias = gaussian_grid_bias(rows, cols, sigma=1.0, num_prefix=prefix)
    # Prefix rows and columns carry no spatial bias.
    assert torch.all(bias[:prefix] == 0) and torch.all(bias[:, :prefix] == 0)
    for r in range(rows):
        for c in range(cols):
            row = bias[prefix + r * cols + c, prefix:].reshape(rows, cols)
            peak = divmod(int(row.argmax()), cols)
            assert peak == (r, c)
            assert row[r, c] == pytest.approx(1.0)
            # Horizontal and vertical neighbours are one patch away, in (rows, cols) order.
            if c + 1 < cols:
                assert row[r, c + 1] == pytest.approx(math.exp(-0.5))
            if r + 1 < rows:
                assert row[r + 1, c] == pytest.approx(math.exp(-0.5))


def _tiny_vit(seed: int = 0) -> Any:
    """A real timm VisionTransformer (RADIO's token layout: 8 prefix tokens), random weights."""
    from timm.models.vision_transformer import VisionTransformer

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return VisionTransformer(
            img_size=64,
            patch_size=16,
            embed_dim=32,
            depth=3,
            num_heads=4,
            class_token=True,
            reg_tokens=7,
            no_embed_class=True,
            dynamic_img_size=True,
            num_classes=0,
            global_pool="",
        ).eval()


def _tokens_before_last_block(vit: Any, x: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        t = vit._pos_embed(vit.patch_embed(x))
        return vit.blocks[:-1](vit.norm_pre(t))


def test_timm_replacement_changes_only_last_block_and_matches_naive() -> None:
    from timm.models.vision_transformer import Block, VisionTransformer

    vit = _tiny_vit()
    assert isinstance(vit, VisionTransformer) and isinstance(vit.blocks[-1], Block)
    before = list(vit.blocks)
    last: Any = before[-1]
    x = torch.randn(1, 3, 32, 48, generator=torch.Generator().manual_seed(0))
    tokens_in = _tokens_before_last_block(vit, x)  # (1, 8 + 2*3, 32)
    with torch.no_grad():
        plain = last(tokens_in)
    na = replace_last_attention(vit, NeighbourhoodAttentionConfig(sigma=3.0))
    assert na.num_prefix_tokens == 8
    assert all(a is b for a, b in zip(list(vit.blocks)[:-1], before[:-1], strict=True))
    new = vit.blocks[-1]
    assert isinstance(new, NeighbourhoodBlock)
    # The block's own modules, shared, not copied.
    assert new.attn.qkv is last.attn.qkv and new.attn.proj is last.attn.proj
    assert new.mlp is last.mlp and new.norm1 is last.norm1 and new.norm2 is last.norm2
    na.grid_shape = (2, 3)
    n = tokens_in.shape[1]
    with torch.no_grad():
        got = new(tokens_in)
        # Naive: residual + NA attention + residual MLP, from the original block's weights.
        h = last.norm1(tokens_in)
        qkv = last.attn.qkv(h).reshape(1, n, 3, 4, 8).permute(2, 0, 3, 1, 4)
        att = naive_na(qkv[1], qkv[2], naive_bias(2, 3, 3.0, 8), last.attn.scale).float()
        y = tokens_in + last.attn.proj(att.transpose(1, 2).reshape(1, n, 32))
        want = y + last.mlp(last.norm2(y))
    torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)
    assert not torch.allclose(got, plain, atol=1e-3)  # the attention did change
    with pytest.raises(ValueError):
        replace_last_attention(vit)


def test_timm_vit_forward_runs_through_replaced_block() -> None:
    vit = _tiny_vit(seed=1)
    x = torch.randn(1, 3, 48, 32, generator=torch.Generator().manual_seed(1))
    tokens_in = _tokens_before_last_block(vit, x)
    na = replace_last_attention(vit)
    na.grid_shape = (3, 2)
    with torch.no_grad():
        full = vit.forward_features(x)
        torch.testing.assert_close(full, vit.norm(vit.blocks[-1](tokens_in)))


def test_dropping_residual_and_mlp() -> None:
    vit = _tiny_vit(seed=2)
    last: Any = vit.blocks[-1]
    na = replace_last_attention(vit, NeighbourhoodAttentionConfig(keep_residual=False, keep_mlp=False))
    na.grid_shape = (2, 2)
    x = torch.randn(2, 8 + 4, 32, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        assert torch.allclose(vit.blocks[-1](x), na(last.norm1(x)))


def test_grid_shape_must_be_set_and_consistent() -> None:
    vit = _tiny_vit()
    na = replace_last_attention(vit)
    x = torch.randn(1, 8 + 6, 32)
    with pytest.raises(RuntimeError, match="grid"):
        na(x)
    na.grid_shape = (2, 2)
    with pytest.raises(RuntimeError, match="tokens"):
        na(x)


def test_open_clip_replacement_matches_naive() -> None:
    from open_clip.transformer import ResidualAttentionBlock

    clip = tiny_open_clip(width=32, layers=2, heads=4)
    blocks: Any = clip.visual.transformer.resblocks
    first, last = blocks[0], blocks[-1]
    assert isinstance(last, ResidualAttentionBlock)
    na = replace_last_attention_open_clip(clip.visual)
    assert blocks[0] is first
    new = blocks[-1]
    assert isinstance(new, OpenClipNeighbourhoodBlock)
    assert new.attn.in_proj_weight is last.attn.in_proj_weight and new.attn.out_proj is last.attn.out_proj
    na.grid_shape = (2, 3)
    x = torch.randn(1, 7, 32, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        got = new(x)
        h = last.ln_1(x)
        qkv = F.linear(h, last.attn.in_proj_weight, last.attn.in_proj_bias)
        qkv = qkv.reshape(1, 7, 3, 4, 8).permute(2, 0, 3, 1, 4)
        att = naive_na(qkv[1], qkv[2], naive_bias(2, 3, 5.0, 1), 8**-0.5).float()
        want = last.attn.out_proj(att.transpose(1, 2).reshape(1, 7, 32))  # NACLIP: no residual, no MLP
    torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)
