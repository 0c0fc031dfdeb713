"""Small ViTs with the attribute layout of timm, RADIO and open_clip, for random weights.

timm and open_clip cannot be installed beside torch 2.13.0 (they import
torchvision), so tests and benchmarks build the same architectures here with
random weights. The attribute names match the real libraries where the
encoders touch them:

* timm-style ViT (RADIO's backbone): ``patch_embed.proj`` (Conv2d),
  ``cls_token``, ``reg_token``, ``pos_embed``, ``blocks[i].norm1/attn/ls1/
  norm2/mlp/ls2`` with ``attn.qkv``, ``attn.proj``, ``attn.num_heads``,
  ``attn.scale``; ``num_prefix_tokens``; ``forward_features``.
* RADIO-style model: ``input_conditioner`` (mean/std normalisation of a
  [0, 1] image), ``model`` (the timm-style ViT), ``patch_size``,
  ``adaptors`` (a ModuleDict; the "siglip" adaptor has ``head_mlp``,
  ``feat_mlp``, ``tokenizer`` and ``encode_text``). Called on a [0, 1] image,
  it returns ``(summary (B, C), features (B, h*w, C))``, or a dict with a
  "backbone" entry and one entry per attached adaptor, as RADIO does.
* open_clip-style CLIP: ``visual.conv1``, ``visual.class_embedding``,
  ``visual.positional_embedding``, ``visual.ln_pre``,
  ``visual.transformer.resblocks[i]`` (``ln_1``, ``attn`` an
  ``nn.MultiheadAttention``, ``ls_1``, ``ln_2``, ``mlp``, ``ls_2``),
  ``visual.ln_post``, ``visual.proj``; ``encode_text(tokens)``.

Weights are seeded (``seed``) without touching the global RNG state.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn


@dataclass(frozen=True)
class ViTSpec:
    """Size of a random ViT. Defaults are tiny (fast tests); :meth:`vit_b16` is ViT-B/16."""

    width: int = 64
    """Token width C."""
    depth: int = 3
    """Number of transformer blocks."""
    num_heads: int = 4
    """Attention heads (width must be divisible by it)."""
    patch_size: int = 16
    """Square patch side in pixels."""
    mlp_ratio: float = 4.0
    """MLP hidden width / token width."""
    num_registers: int = 0
    """Register tokens after the class token (RADIO v2.5 uses registers)."""
    base_grid: int = 14
    """Side of the learned positional-embedding grid (interpolated to other grids)."""

    @classmethod
    def vit_b16(cls, num_registers: int = 0) -> ViTSpec:
        """ViT-B/16: 12 blocks, width 768, 12 heads, patch 16."""
        return cls(width=768, depth=12, num_heads=12, patch_size=16, num_registers=num_registers)


def interpolate_pos_embed(pos: Tensor, base_grid: int, rows: int, cols: int) -> Tensor:
    """Resize a (base_grid * base_grid, C) row-major positional grid to (rows * cols, C)."""
    if (rows, cols) == (base_grid, base_grid):
        return pos
    c = pos.shape[-1]
    grid = pos.reshape(1, base_grid, base_grid, c).permute(0, 3, 1, 2)
    grid = F.interpolate(grid.float(), size=(rows, cols), mode="bilinear", align_corners=False)
    return grid.permute(0, 2, 3, 1).reshape(rows * cols, c).to(pos.dtype)


# ----------------------------------------------------------------------------- timm style
class TimmStyleAttention(nn.Module):
    """Multi-head self-attention with timm's attribute names. (B, N, C) -> (B, N, C)."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"width {dim} not divisible by {num_heads} heads")
        self.num_heads = num_heads
        self.head_dim = dim // num_heads
        self.scale = self.head_dim**-0.5
        self.qkv = nn.Linear(dim, 3 * dim)
        self.q_norm = nn.Identity()
        self.k_norm = nn.Identity()
        self.proj = nn.Linear(dim, dim)
        self.proj_drop = nn.Identity()

    def forward(self, x: Tensor) -> Tensor:
        b, n, c = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, self.num_heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q, k, v = self.q_norm(qkv[0]), self.k_norm(qkv[1]), qkv[2]
        out = F.scaled_dot_product_attention(q, k, v, scale=self.scale)
        return self.proj_drop(self.proj(out.transpose(1, 2).reshape(b, n, c)))


class TimmStyleMlp(nn.Module):
    """fc1 -> GELU -> fc2. (..., C) -> (..., C)."""

    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(self.act(self.fc1(x)))


class TimmStyleBlock(nn.Module):
    """Pre-norm transformer block: x + ls1(attn(norm1 x)); x + ls2(mlp(norm2 x))."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = TimmStyleAttention(dim, num_heads)
        self.ls1 = nn.Identity()
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = TimmStyleMlp(dim, int(dim * mlp_ratio))
        self.ls2 = nn.Identity()

    def forward(self, x: Tensor) -> Tensor:
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class PatchEmbed(nn.Module):
    """Non-overlapping patch projection. (B, 3, H, W) -> (B, rows * cols, C), row-major."""

    def __init__(self, patch_size: int, dim: int) -> None:
        super().__init__()
        self.patch_size = patch_size
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: Tensor) -> Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)


class TimmStyleViT(nn.Module):
    """A timm-style ViT that accepts any input whose sides are multiples of the patch size."""

    def __init__(self, spec: ViTSpec) -> None:
        super().__init__()
        self.spec = spec
        c = spec.width
        self.patch_size = spec.patch_size
        self.embed_dim = c
        self.patch_embed = PatchEmbed(spec.patch_size, c)
        self.cls_token = nn.Parameter(torch.randn(1, 1, c) * 0.02)
        self.reg_token = (
            nn.Parameter(torch.randn(1, spec.num_registers, c) * 0.02) if spec.num_registers else None
        )
        self.num_prefix_tokens = 1 + spec.num_registers
        self.pos_embed = nn.Parameter(torch.randn(1, spec.base_grid * spec.base_grid, c) * 0.02)
        self.blocks = nn.Sequential(
            *[TimmStyleBlock(c, spec.num_heads, spec.mlp_ratio) for _ in range(spec.depth)]
        )
        self.norm = nn.LayerNorm(c, eps=1e-6)

    def forward_features(self, x: Tensor) -> Tensor:
        """Tokens (B, num_prefix_tokens + rows * cols, C) of images (B, 3, H, W) (normalised)."""
        b, _, h, w = x.shape
        p = self.patch_size
        if h % p or w % p:
            raise ValueError(f"input {h}x{w} is not a multiple of the patch size {p}")
        tokens = self.patch_embed(x)
        tokens = tokens + interpolate_pos_embed(self.pos_embed[0], self.spec.base_grid, h // p, w // p)
        prefix = [self.cls_token.expand(b, -1, -1)]
        if self.reg_token is not None:
            prefix.append(self.reg_token.expand(b, -1, -1))
        x = torch.cat([*prefix, tokens], dim=1)
        x = self.blocks(x)
        return self.norm(x)

    def forward(self, x: Tensor) -> Tensor:
        return self.forward_features(x)


# ----------------------------------------------------------------------------- RADIO style
class InputConditioner(nn.Module):
    """(x - mean) / std per channel, for [0, 1] images (B, 3, H, W)."""

    def __init__(self, mean: tuple[float, float, float], std: tuple[float, float, float]) -> None:
        super().__init__()
        self.norm_mean: Tensor
        self.norm_std: Tensor
        self.register_buffer("norm_mean", torch.tensor(mean).view(1, 3, 1, 1))
        self.register_buffer("norm_std", torch.tensor(std).view(1, 3, 1, 1))

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.norm_mean) / self.norm_std


class HashTokenizer:
    """Deterministic word-hash tokenizer: texts (n,) -> LongTensor (n, context_length).

    Token 0 pads, 1 starts, 2 ends; words map to ``3 + crc32(word) % (vocab - 3)``.
    """

    def __init__(self, vocab_size: int = 4096, context_length: int = 16) -> None:
        self.vocab_size = vocab_size
        self.context_length = context_length

    def __call__(self, texts: list[str]) -> Tensor:
        out = torch.zeros((len(texts), self.context_length), dtype=torch.long)
        for i, t in enumerate(texts):
            ids = [1] + [3 + zlib.crc32(w.encode()) % (self.vocab_size - 3) for w in t.lower().split()] + [2]
            ids = ids[: self.context_length]
            out[i, : len(ids)] = torch.tensor(ids)
        return out


class TinyTextTower(nn.Module):
    """Token embedding + one transformer layer + masked mean pool + projection. (n, L) -> (n, D)."""

    def __init__(self, vocab_size: int, width: int, out_dim: int, context_length: int) -> None:
        super().__init__()
        self.token_embedding = nn.Embedding(vocab_size, width)
        self.positional_embedding = nn.Parameter(torch.randn(context_length, width) * 0.02)
        self.layer = nn.TransformerEncoderLayer(width, nhead=2, dim_feedforward=2 * width, batch_first=True)
        self.text_projection = nn.Linear(width, out_dim, bias=False)

    def forward(self, tokens: Tensor) -> Tensor:
        mask = tokens != 0
        x = self.token_embedding(tokens) + self.positional_embedding[: tokens.shape[1]]
        x = self.layer(x, src_key_padding_mask=~mask)
        m = mask.unsqueeze(-1).to(x.dtype)
        return self.text_projection((x * m).sum(1) / m.sum(1).clamp_min(1.0))


class AdaptorMlp(nn.Module):
    """fc_in -> [LayerNorm, GELU, Linear] x num_inner -> LayerNorm, GELU -> fc_out. (..., C) -> (..., D)."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int, num_inner: int = 1) -> None:
        super().__init__()
        self.fc_in = nn.Linear(in_dim, hidden)
        inner: list[nn.Module] = []
        for _ in range(num_inner):
            inner += [nn.LayerNorm(hidden), nn.GELU(), nn.Linear(hidden, hidden)]
        self.inner = nn.Sequential(*inner)
        self.final = nn.Sequential(nn.LayerNorm(hidden), nn.GELU())
        self.fc_out = nn.Linear(hidden, out_dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc_out(self.final(self.inner(self.fc_in(x))))


class RandomSigLIPAdaptor(nn.Module):
    """Stand-in for RADIO's SigLIP adaptor: ``head_mlp``, ``feat_mlp``, ``tokenizer``, ``encode_text``."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int, text_width: int = 64) -> None:
        super().__init__()
        self.head_mlp = AdaptorMlp(in_dim, hidden, out_dim)
        self.feat_mlp = AdaptorMlp(in_dim, hidden, out_dim)
        self.tokenizer = HashTokenizer()
        self.text_tower = TinyTextTower(
            self.tokenizer.vocab_size, text_width, out_dim, self.tokenizer.context_length
        )

    def encode_text(self, tokens: Tensor, normalize: bool = False) -> Tensor:
        """Text embeddings (n, D) of tokens (n, L)."""
        e = self.text_tower(tokens)
        return F.normalize(e, dim=-1) if normalize else e


class RandomRadioModel(nn.Module):
    """RADIO-like model: input conditioner + timm-style ViT + optional adaptors.

    ``forward(x)`` takes (B, 3, H, W) images in [0, 1], normalises them once
    with ``input_conditioner`` and returns ``(summary (B, C), features (B, h*w, C))``;
    with adaptors attached it returns ``{"backbone": (summary, features), name: (summary', features')}``.
    """

    def __init__(self, spec: ViTSpec, adaptor_hidden: int, adaptor_dim: int) -> None:
        super().__init__()
        self.input_conditioner = InputConditioner((0.485, 0.456, 0.406), (0.229, 0.224, 0.225))
        self.model = TimmStyleViT(spec)
        self.patch_size = spec.patch_size
        self.num_summary_tokens = 1
        self.adaptors = nn.ModuleDict(
            {"siglip": RandomSigLIPAdaptor(spec.width, adaptor_hidden, adaptor_dim)}
        )

    def forward(self, x: Tensor) -> Any:
        y = self.model.forward_features(self.input_conditioner(x))
        summary = y[:, 0]
        features = y[:, self.model.num_prefix_tokens :]
        if not len(self.adaptors):
            return summary, features
        out: dict[str, tuple[Tensor, Tensor]] = {"backbone": (summary, features)}
        ad: Any
        for name, ad in self.adaptors.items():
            out[name] = (ad.head_mlp(summary), ad.feat_mlp(features))
        return out


def random_radio_model(
    spec: ViTSpec | None = None, adaptor_hidden: int = 96, adaptor_dim: int = 48, seed: int = 0
) -> RandomRadioModel:
    """A seeded random RADIO-like model (tiny by default).

    RADIO v2.5-b sized: ``random_radio_model(ViTSpec.vit_b16(), adaptor_hidden=1536, adaptor_dim=1152)``
    (1152 = SigLIP SO400M embedding width).
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return RandomRadioModel(spec or ViTSpec(), adaptor_hidden, adaptor_dim).eval()


# ----------------------------------------------------------------------------- open_clip style
class OpenClipResidualBlock(nn.Module):
    """open_clip ``ResidualAttentionBlock`` layout; batch-first (B, N, C) tokens."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.ln_1 = nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, num_heads, batch_first=True)
        self.ls_1 = nn.Identity()
        self.ln_2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(
            OrderedDict(
                [("c_fc", nn.Linear(dim, hidden)), ("gelu", nn.GELU()), ("c_proj", nn.Linear(hidden, dim))]
            )
        )
        self.ls_2 = nn.Identity()

    def forward(self, x: Tensor, attn_mask: Tensor | None = None, **_: Any) -> Tensor:
        h = self.ln_1(x)
        x = x + self.ls_1(self.attn(h, h, h, need_weights=False, attn_mask=attn_mask)[0])
        return x + self.ls_2(self.mlp(self.ln_2(x)))


class OpenClipTransformer(nn.Module):
    """Stack of residual attention blocks (``resblocks``), batch first."""

    def __init__(self, dim: int, depth: int, num_heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.width = dim
        self.batch_first = True
        self.resblocks = nn.ModuleList(
            [OpenClipResidualBlock(dim, num_heads, mlp_ratio) for _ in range(depth)]
        )

    def forward(self, x: Tensor, attn_mask: Tensor | None = None) -> Tensor:
        for r in self.resblocks:
            x = r(x, attn_mask=attn_mask)
        return x


class OpenClipVisual(nn.Module):
    """open_clip ``VisionTransformer`` layout (no patch dropout, no attentional pooler)."""

    def __init__(self, spec: ViTSpec, embed_dim: int) -> None:
        super().__init__()
        c = spec.width
        self.patch_size = (spec.patch_size, spec.patch_size)
        self.grid_size = (spec.base_grid, spec.base_grid)
        self.conv1 = nn.Conv2d(3, c, kernel_size=spec.patch_size, stride=spec.patch_size, bias=False)
        scale = c**-0.5
        self.class_embedding = nn.Parameter(scale * torch.randn(c))
        self.positional_embedding = nn.Parameter(scale * torch.randn(spec.base_grid * spec.base_grid + 1, c))
        self.ln_pre = nn.LayerNorm(c)
        self.transformer = OpenClipTransformer(c, spec.depth, spec.num_heads, spec.mlp_ratio)
        self.ln_post = nn.LayerNorm(c)
        self.proj = nn.Parameter(scale * torch.randn(c, embed_dim))

    def forward(self, x: Tensor) -> Tensor:
        """Pooled image embedding (B, embed_dim) of (B, 3, H, W) images at the base grid."""
        t = self.conv1(x).flatten(2).transpose(1, 2)
        cls = self.class_embedding.to(t.dtype).expand(t.shape[0], 1, -1)
        t = torch.cat([cls, t], dim=1) + self.positional_embedding
        t = self.transformer(self.ln_pre(t))
        return self.ln_post(t[:, 0]) @ self.proj


class OpenClipStyleCLIP(nn.Module):
    """open_clip ``CLIP`` layout: ``visual`` plus a tiny text tower behind ``encode_text``."""

    def __init__(self, spec: ViTSpec, embed_dim: int, text_width: int = 64) -> None:
        super().__init__()
        self.visual = OpenClipVisual(spec, embed_dim)
        self.tokenizer = HashTokenizer()
        self.text = TinyTextTower(
            self.tokenizer.vocab_size, text_width, embed_dim, self.tokenizer.context_length
        )

    def encode_text(self, tokens: Tensor, normalize: bool = False) -> Tensor:
        """Text embeddings (n, embed_dim) of tokens (n, L)."""
        e = self.text(tokens)
        return F.normalize(e, dim=-1) if normalize else e


def random_open_clip(spec: ViTSpec | None = None, embed_dim: int = 32, seed: int = 0) -> OpenClipStyleCLIP:
    """A seeded random open_clip-style CLIP (tiny by default; ViT-B/16: ``ViTSpec.vit_b16(), 512``)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return OpenClipStyleCLIP(spec or ViTSpec(), embed_dim).eval()


def parameter_count(module: nn.Module) -> int:
    """Number of parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


def patch_grid(height: int, width: int, patch_size: int) -> tuple[int, int]:
    """(rows, cols) of an input whose sides are multiples of ``patch_size``."""
    if height % patch_size or width % patch_size:
        raise ValueError(f"{height}x{width} is not a multiple of {patch_size}")
    return height // patch_size, width // patch_size


def input_size_for(height: int, width: int, patch_size: int, target_height: int | None) -> tuple[int, int]:
    """Network input (H', W'), multiples of ``patch_size``, keeping the aspect ratio of H x W.

    ``target_height`` None keeps the image's own height (rounded to the patch
    size); the width follows the aspect ratio, rounded to the patch size.
    """
    th = height if target_height is None else target_height
    rows = max(1, round(th / patch_size))
    cols = max(1, round(width * (rows * patch_size) / height / patch_size))
    return rows * patch_size, cols * patch_size


__all__ = [
    "HashTokenizer",
    "OpenClipStyleCLIP",
    "RandomRadioModel",
    "TimmStyleViT",
    "ViTSpec",
    "input_size_for",
    "interpolate_pos_embed",
    "parameter_count",
    "patch_grid",
    "random_open_clip",
    "random_radio_model",
]
