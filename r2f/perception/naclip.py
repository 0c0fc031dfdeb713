"""NACLIP: an open_clip CLIP ViT with neighbourhood-aware last-block attention.

A lighter alternative to NA-RADIO, following NACLIP (Hajimiri et al.): the
last residual block of open_clip's ``visual.transformer`` gets
neighbourhood-aware attention through its own modules (its packed
``in_proj_weight``, ``out_proj``, norms; key-key similarity + Gaussian grid
bias, sigma 5) and, by default, NACLIP's "reduced" block (no residual, no
MLP). Patch tokens then go through ``ln_post`` and ``proj`` into the CLIP joint
space and are L2-normalised. The positional embedding is interpolated to the
input's (rows, cols) grid, so any input whose sides are multiples of the patch
size works, keeping the frame's aspect ratio. Images are normalised once, with
the CLIP mean/std. Texts go through the same model's text tower
(``encode_text``) with open_clip's tokenizer for the model (CLIP models: the
BPE tokenizer bundled with open_clip, which works offline).

Weights must already be in the local cache (``WeightsUnavailableError``
otherwise, before any download; ``r2f weights list`` shows where).
``random_weights=True`` builds the real open_clip model with random weights
(``open_clip.create_model(name, pretrained=None)``).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from r2f.perception._torch_utils import (
    ViTPatchEncoder,
    interpolate_pos_embed,
    maybe_autocast,
    pick_device,
    rgb_to_tensor,
)
from r2f.perception.attention import (
    NeighbourhoodAttentionConfig,
    NeighbourhoodMultiheadAttention,
    OpenClipNeighbourhoodBlock,
    replace_last_attention_open_clip,
)
from r2f.perception.base import EncoderThresholds, WeightsUnavailableError
from r2f.perception.presets import NACLIP_THRESHOLDS
from r2f.perception.weights import WeightFile, missing_weights, open_clip_url_cache
from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)

OPEN_CLIP_WEIGHT_FILES = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")
"""File names open_clip looks for in a Hugging Face repository (either suffices)."""


@dataclass(frozen=True)
class NAClipConfig:
    """Settings of :class:`NAClipEncoder`."""

    model_name: str = "ViT-B-16"
    """open_clip model name."""
    pretrained: str = "openai"
    """open_clip pretrained tag; it also says whether the weights need QuickGELU (``openai`` does)."""
    checkpoint_path: str | None = None
    """Local checkpoint file to load instead of the cached pretrained tag."""
    hf_cache_dir: str | None = None
    """Hugging Face hub cache open_clip reads; ``None`` = the default ($HF_HUB_CACHE, ...)."""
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


def prefetch_hint_open_clip(config: NAClipConfig) -> str:
    """How to get NACLIP's weights onto this machine."""
    return (
        "Fix: on a machine with internet access run `r2f weights fetch naclip` (or\n"
        f"    python -c \"import open_clip; open_clip.create_model_and_transforms('{config.model_name}', "
        f"pretrained='{config.pretrained}')\")\n"
        "then copy the Hugging Face cache (and ~/.cache/clip for URL-served tags) to this machine, "
        "or pass NAClipConfig.checkpoint_path; `r2f weights list` shows where each file is looked "
        "for. Without weights use the 'label' encoder."
    )


def _import_open_clip() -> Any:
    try:
        import open_clip
    except Exception as e:  # ImportError, or torchvision's operator error
        raise WeightsUnavailableError(
            f"NACLIP needs open_clip, which failed to import ({type(e).__name__}: {e}); "
            "reinstall the pinned torch/torchvision pair with ./scripts/setup.sh."
        ) from e
    return open_clip


def open_clip_weight_files(config: NAClipConfig) -> list[WeightFile]:
    """Every file NACLIP loads for ``config`` (weights, and the tokenizer when it is a download)."""
    if config.checkpoint_path is not None:
        return [
            WeightFile(
                f"{config.model_name} checkpoint",
                "local",
                path=Path(config.checkpoint_path),
                kind="open_clip:" + config.model_name,
            )
        ]
    open_clip = _import_open_clip()
    files: list[WeightFile] = []
    cfg = open_clip.get_pretrained_cfg(config.model_name, config.pretrained) or {}
    what = f"open_clip {config.model_name} / {config.pretrained} weights"
    if cfg.get("hf_hub"):
        files.append(
            WeightFile(
                what,
                "Hugging Face",
                repo_id=cfg["hf_hub"].rstrip("/"),
                filenames=OPEN_CLIP_WEIGHT_FILES,
                hf_cache_dir=config.hf_cache_dir,
                kind="open_clip:" + config.model_name,
            )
        )
    elif cfg.get("url"):
        name = Path(cfg["url"].split("?")[0]).name
        files.append(
            WeightFile(
                what, "open_clip", path=open_clip_url_cache() / name, kind="open_clip:" + config.model_name
            )
        )
    else:
        raise ValueError(f"open_clip knows no pretrained tag {config.pretrained!r} for {config.model_name!r}")
    text_cfg = (open_clip.get_model_config(config.model_name) or {}).get("text_cfg", {})
    if text_cfg.get("hf_tokenizer_name"):
        files.append(
            WeightFile(
                f"{config.model_name} tokenizer",
                "Hugging Face",
                repo_id=text_cfg["hf_tokenizer_name"],
                filenames=("tokenizer_config.json",),
                hf_cache_dir=config.hf_cache_dir,
                kind="json",
            )
        )
    return files


def check_open_clip_weights(config: NAClipConfig) -> None:
    """Raise :class:`WeightsUnavailableError` at once unless every file is cached."""
    missing = missing_weights(open_clip_weight_files(config))
    if missing:
        raise WeightsUnavailableError(
            f"NACLIP weights {config.model_name}/{config.pretrained} are not cached on this machine; "
            "missing:\n  " + "\n  ".join(missing) + "\n" + prefetch_hint_open_clip(config)
        )


def load_open_clip(config: NAClipConfig) -> tuple[nn.Module, Callable[[list[str]], Tensor]]:
    """(model, tokenizer) of real open_clip weights from the local cache (never the network)."""
    check_open_clip_weights(config)
    open_clip = _import_open_clip()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # read the cache checked above, never the hub
    # The cached file itself, so that open_clip never asks the hub for it.
    weights = open_clip_weight_files(config)[0].locate()
    model, _, _ = open_clip.create_model_and_transforms(
        config.model_name,
        pretrained=str(weights),
        force_quick_gelu=_quick_gelu(open_clip, config),
    )
    text_cfg = (open_clip.get_model_config(config.model_name) or {}).get("text_cfg", {})
    # A Hugging Face tokenizer is read from the cache only (CLIP's own BPE ships with open_clip).
    hf_only = {"cache_dir": config.hf_cache_dir, "local_files_only": True}
    return model, open_clip.get_tokenizer(
        config.model_name, **(hf_only if text_cfg.get("hf_tokenizer_name") else {})
    )


def _quick_gelu(open_clip: Any, config: NAClipConfig) -> bool:
    """Whether the weights were trained with QuickGELU (OpenAI's CLIP weights were; open_clip's
    model configs such as ViT-B-16 default to GELU, and its pretrained tag says otherwise)."""
    return bool((open_clip.get_pretrained_cfg(config.model_name, config.pretrained) or {}).get("quick_gelu"))


def random_open_clip(config: NAClipConfig, seed: int = 0) -> tuple[nn.Module, Callable[[list[str]], Tensor]]:
    """(model, tokenizer): open_clip's real ``config.model_name`` with seeded random weights."""
    open_clip = _import_open_clip()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = open_clip.create_model(
            config.model_name, pretrained=None, force_quick_gelu=_quick_gelu(open_clip, config)
        )
    return model.eval(), open_clip.get_tokenizer(config.model_name)


def _batch_first(block: nn.Module) -> bool:
    if isinstance(block, OpenClipNeighbourhoodBlock):
        return block.batch_first
    attn = getattr(block, "attn", None)
    return bool(getattr(attn, "batch_first", True))


class NAClipEncoder(ViTPatchEncoder):
    """NACLIP dense encoder in the CLIP joint space.

    Args:
        config: encoder settings.
        model: an open_clip ``CLIP`` (``visual`` + ``encode_text``); ``None`` loads
            real weights (or a random model with ``random_weights``). Modified in
            place (last visual block replaced).
        tokenizer: texts (n,) -> tokens (n, L); defaults to open_clip's tokenizer
            of ``config.model_name``.
        random_weights: build ``config.model_name`` with seeded random weights.
        thresholds: override of the preset thresholds.
    """

    def __init__(
        self,
        config: NAClipConfig | None = None,
        model: nn.Module | None = None,
        tokenizer: Callable[[list[str]], Tensor] | None = None,
        random_weights: bool = False,
        thresholds: EncoderThresholds | None = None,
    ) -> None:
        super().__init__()
        self.config = config or NAClipConfig()
        self.device = pick_device(self.config.device)
        if model is None:
            model, default_tokenizer = (
                random_open_clip(self.config) if random_weights else load_open_clip(self.config)
            )
            tokenizer = tokenizer or default_tokenizer
        if tokenizer is None:
            tokenizer = _import_open_clip().get_tokenizer(self.config.model_name)
        self.tokenizer: Callable[[list[str]], Tensor] = tokenizer
        self.model: Any = model.to(self.device).eval()
        visual: Any = model.visual
        ps = visual.patch_size
        self.patch_size = int(ps[0] if isinstance(ps, tuple | list) else ps)
        self.na_attention: NeighbourhoodMultiheadAttention = replace_last_attention_open_clip(
            visual, self.config.attention, num_prefix_tokens=1
        )
        grid = getattr(visual, "grid_size", None)
        if grid is None:
            side = round((visual.positional_embedding.shape[0] - 1) ** 0.5)
            grid = (side, side)
        self.base_grid: tuple[int, int] = (int(grid[0]), int(grid[1]))
        self._dim = int(visual.proj.shape[1])
        self._thresholds = thresholds or NACLIP_THRESHOLDS
        self.register_norm = (
            torch.tensor(self.config.mean, device=self.device).view(1, 3, 1, 1),
            torch.tensor(self.config.std, device=self.device).view(1, 3, 1, 1),
        )

    @property
    def name(self) -> str:
        return "naclip"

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
            base_rows, base_cols = self.base_grid
            patch_pos = interpolate_pos_embed(pos[1:], base_rows, base_cols, rows, cols)
            pos = torch.cat([pos[:1], patch_pos], dim=0)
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
