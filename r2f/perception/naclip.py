"""NACLIP: an open_clip CLIP ViT with neighbourhood-aware last-block attention.

A lighter alternative to NA-RADIO, following NACLIP (Hajimiri et al.): the
last residual block of ``visual.transformer`` is replaced by neighbourhood-aware
attention (key-key similarity + Gaussian grid bias, sigma 5) and, by default,
NACLIP's "reduced" block (no residual, no MLP). Patch tokens then go through
``ln_post`` and ``proj`` into the CLIP joint space and are L2-normalised. The
positional embedding is interpolated to the input's (rows, cols) grid, so any
input whose sides are multiples of the patch size works, keeping the frame's
aspect ratio. Images are normalised once, with the CLIP mean/std.

open_clip is imported lazily and only for real weights; weights must already
be in the local cache (``WeightsUnavailableError`` otherwise, before any
download). Tests inject :func:`r2f.perception.vit.random_open_clip`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from r2f.perception._torch_utils import maybe_autocast, pick_device, rgb_to_tensor
from r2f.perception.attention import (
    NeighbourhoodAttentionConfig,
    NeighbourhoodMultiheadAttention,
    OpenClipNeighbourhoodBlock,
    replace_last_attention_open_clip,
)
from r2f.perception.base import DenseEncoder, EncoderThresholds, WeightsUnavailableError
from r2f.perception.presets import NACLIP_THRESHOLDS
from r2f.perception.vit import ViTSpec, input_size_for, interpolate_pos_embed, random_open_clip
from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NAClipConfig:
    """Settings of :class:`NAClipEncoder`."""

    model_name: str = "ViT-B-16"
    """open_clip model name."""
    pretrained: str = "openai"
    """open_clip pretrained tag."""
    checkpoint_path: str | None = None
    """Local checkpoint file to load instead of the cached pretrained tag."""
    attention: NeighbourhoodAttentionConfig = field(
        default_factory=lambda: NeighbourhoodAttentionConfig(sigma=5.0, keep_residual=False, keep_mlp=False)
    )
    """Last-block attention; NACLIP's defaults: sigma 5, residual and MLP dropped."""
    input_height: int | None = 448
    """Network input height in pixels (rounded to the patch size); ``None`` = the frame's own
    height. The width follows the frame's aspect ratio (640x480 -> 448x592, a 28x37 grid)."""
    mean: tuple[float, float, float] = (0.48145466, 0.4578275, 0.40821073)
    """CLIP input normalisation mean (RGB, [0, 1] scale)."""
    std: tuple[float, float, float] = (0.26862954, 0.26130258, 0.27577711)
    """CLIP input normalisation std."""
    device: str | None = None
    """Torch device; ``None`` = CUDA when available, else CPU."""
    fp16: bool = True
    """fp16 autocast on CUDA (ignored on CPU)."""


def _prefetch_hint(config: NAClipConfig) -> str:
    return (
        "Pre-fetch on a machine with internet access (open-clip-torch needs torchvision; on x86_64 "
        "use torch==2.14.1 with torchvision==0.29.1):\n"
        f"    python -c \"import open_clip; open_clip.create_model_and_transforms('{config.model_name}', "
        f"pretrained='{config.pretrained}')\"\n"
        "then copy the Hugging Face cache (~/.cache/huggingface) and ~/.cache/clip to this machine, "
        "or pass NAClipConfig.checkpoint_path. Without weights use the 'label' encoder, or "
        "random_weights=True for plumbing tests."
    )


def _import_open_clip(config: NAClipConfig) -> Any:
    try:
        import open_clip
    except Exception as e:  # ImportError, or torchvision's operator error
        raise WeightsUnavailableError(
            f"NACLIP needs open_clip, which failed to import ({type(e).__name__}: {e}).\n"
            + _prefetch_hint(config)
        ) from e
    return open_clip


def check_open_clip_weights(config: NAClipConfig, open_clip: Any) -> str:
    """The local checkpoint or pretrained tag to load; raise at once if it is not cached."""
    if config.checkpoint_path is not None:
        if not Path(config.checkpoint_path).is_file():
            raise WeightsUnavailableError(
                f"NACLIP checkpoint not found: {config.checkpoint_path}.\n" + _prefetch_hint(config)
            )
        return config.checkpoint_path
    cfg = open_clip.get_pretrained_cfg(config.model_name, config.pretrained) or {}
    checked: list[str] = []
    hf = cfg.get("hf_hub")
    if hf:
        from huggingface_hub import try_to_load_from_cache

        repo_id = hf.rstrip("/")
        for fname in ("open_clip_model.safetensors", "open_clip_pytorch_model.bin"):
            hit = try_to_load_from_cache(repo_id, fname)
            if isinstance(hit, str):
                return config.pretrained
            checked.append(f"hf://{repo_id}/{fname}")
    url = cfg.get("url")
    if url:
        local = Path.home() / ".cache" / "clip" / Path(url.split("?")[0]).name
        if local.is_file():
            return config.pretrained
        checked.append(str(local))
    raise WeightsUnavailableError(
        f"NACLIP weights {config.model_name}/{config.pretrained} are not cached locally "
        f"(checked: {', '.join(checked) or 'no known source'}).\n" + _prefetch_hint(config)
    )


def load_open_clip(config: NAClipConfig) -> tuple[nn.Module, Callable[[list[str]], Tensor]]:
    """(model, tokenizer) of real open_clip weights from the local cache (never the network)."""
    if config.checkpoint_path is not None and not Path(config.checkpoint_path).is_file():
        raise WeightsUnavailableError(
            f"NACLIP checkpoint not found: {config.checkpoint_path}.\n" + _prefetch_hint(config)
        )
    open_clip = _import_open_clip(config)
    pretrained = check_open_clip_weights(config, open_clip)
    model, _, _ = open_clip.create_model_and_transforms(config.model_name, pretrained=pretrained)
    return model, open_clip.get_tokenizer(config.model_name)


def _batch_first(block: nn.Module) -> bool:
    if isinstance(block, OpenClipNeighbourhoodBlock):
        return block.batch_first
    attn = getattr(block, "attn", None)
    return bool(getattr(attn, "batch_first", True))


class NAClipEncoder(DenseEncoder):
    """NACLIP dense encoder in the CLIP joint space.

    Args:
        config: encoder settings.
        model: an open_clip-style CLIP (``visual`` + ``encode_text``); ``None`` loads
            real weights (or a random model with ``random_weights``). Modified in
            place (last visual block replaced).
        tokenizer: texts (n,) -> tokens (n, L); defaults to ``model.tokenizer`` or open_clip's.
        random_weights: use a seeded random open_clip-style CLIP of ``random_spec``.
        random_spec: ViT size for ``random_weights`` (tiny by default).
        thresholds: override of the preset thresholds.
    """

    def __init__(
        self,
        config: NAClipConfig | None = None,
        model: nn.Module | None = None,
        tokenizer: Callable[[list[str]], Tensor] | None = None,
        random_weights: bool = False,
        random_spec: ViTSpec | None = None,
        random_embed_dim: int = 32,
        thresholds: EncoderThresholds | None = None,
    ) -> None:
        super().__init__()
        self.config = config or NAClipConfig()
        self.device = pick_device(self.config.device)
        if model is None:
            if random_weights:
                model = random_open_clip(random_spec, embed_dim=random_embed_dim)
            else:
                model, tokenizer = load_open_clip(self.config)
        tok = tokenizer or getattr(model, "tokenizer", None)
        if tok is None:
            raise ValueError("no tokenizer given and the model has none")
        self.tokenizer: Callable[[list[str]], Tensor] = tok
        self.model: Any = model.to(self.device).eval()
        visual: Any = model.visual
        ps = visual.patch_size
        self.patch_size = int(ps[0] if isinstance(ps, tuple | list) else ps)
        self.na_attention: NeighbourhoodMultiheadAttention = replace_last_attention_open_clip(
            visual, self.config.attention, num_prefix_tokens=1
        )
        self._dim = int(visual.proj.shape[1])
        self._thresholds = thresholds or NACLIP_THRESHOLDS
        self.register_norm = (
            torch.tensor(self.config.mean, device=self.device).view(1, 3, 1, 1),
            torch.tensor(self.config.std, device=self.device).view(1, 3, 1, 1),
        )

    @property
    def name(self) -> str:
        return "naclip"

    @property
    def dim(self) -> int:
        return self._dim

    @property
    def thresholds(self) -> EncoderThresholds:
        return self._thresholds

    def input_size(self, height: int, width: int) -> tuple[int, int]:
        """Network input (H', W') for an H x W frame: multiples of the patch size, same aspect."""
        return input_size_for(height, width, self.patch_size, self.config.input_height)

    @torch.inference_mode()
    def encode_tensor(self, x: Tensor) -> Tensor:
        """Unit-norm patch features (B, rows, cols, D) float32 of [0, 1] images (B, 3, H', W')."""
        visual: Any = self.model.visual
        mean, std = self.register_norm
        x = (x - mean) / std  # the only normalisation
        with maybe_autocast(self.device, self.config.fp16):
            t = visual.conv1(x.to(visual.conv1.weight.dtype))  # (B, C, rows, cols)
            b, c, rows, cols = t.shape
            t = t.flatten(2).transpose(1, 2)
            pos = visual.positional_embedding
            base = round((pos.shape[0] - 1) ** 0.5)
            pos = torch.cat([pos[:1], interpolate_pos_embed(pos[1:], base, rows, cols)], dim=0)
            cls = visual.class_embedding.to(t.dtype).expand(b, 1, c)
            t = visual.ln_pre(torch.cat([cls, t], dim=1) + pos.to(t.dtype))
            self.na_attention.grid_shape = (rows, cols)
            for blk in visual.transformer.resblocks:
                if _batch_first(blk):
                    t = blk(t)
                else:
                    t = blk(t.transpose(0, 1)).transpose(0, 1)
            t = visual.ln_post(t[:, 1:]) @ visual.proj
        return F.normalize(t.float(), dim=-1).reshape(b, rows, cols, -1)

    def _encode_image(self, obs: Observation) -> FeatureMap:
        h, w = obs.rgb.shape[:2]
        x = rgb_to_tensor(obs.rgb, self.input_size(h, w), self.device)
        feats = self.encode_tensor(x)[0].cpu().numpy().astype(np.float32, copy=False)
        return FeatureMap(feats, h, w)

    @torch.inference_mode()
    def _encode_texts(self, texts: list[str]) -> NDArray[np.float32]:
        tokens = self.tokenizer(texts).to(self.device)
        with maybe_autocast(self.device, self.config.fp16):
            emb = self.model.encode_text(tokens)
        return F.normalize(emb.float(), dim=-1).cpu().numpy()
