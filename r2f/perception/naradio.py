"""NA-RADIO: RADIO v2.5 with neighbourhood-aware last-block attention, in SigLIP space.

Pipeline (R2F Sec. III-B, RayFronts' encoder):

1. RADIO is loaded with its SigLIP adaptor, and the adaptor is taken out of
   ``radio.adaptors`` so RADIO's forward does not run it.
2. The last block's attention of the ViT backbone (``radio.model.blocks[-1]``)
   is replaced by :class:`~r2f.perception.attention.NeighbourhoodAttention`
   (sigma 7, residual and MLP kept, as RayFronts).
3. The RGB frame is resized, keeping its aspect ratio, to sides that are
   multiples of the patch size (16), scaled to [0, 1] and given to RADIO,
   which applies its own input normalisation (``input_conditioner``) — the
   wrapper never normalises, so it happens exactly once.
4. Patch tokens (B, rows*cols, C) go through the adaptor's summary head
   (``head_mlp``) into the SigLIP embedding space and are L2-normalised.
5. Texts go through the adaptor's tokenizer and SigLIP text encoder (raw
   phrase, as the R2F code; no prompt templates).

fp16 autocast is used on CUDA. Real weights come from the torch hub cache
only; when they are missing :class:`~r2f.perception.base.WeightsUnavailableError`
is raised at once, before torch.hub is called. Tests and benchmarks inject a
random RADIO-like model (:func:`r2f.perception.vit.random_radio_model`).
"""

from __future__ import annotations

import logging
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
    NeighbourhoodAttention,
    NeighbourhoodAttentionConfig,
    replace_last_attention,
)
from r2f.perception.base import DenseEncoder, EncoderThresholds, WeightsUnavailableError
from r2f.perception.presets import NARADIO_THRESHOLDS
from r2f.perception.vit import ViTSpec, input_size_for, random_radio_model
from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)

RADIO_CHECKPOINT_FILES: dict[str, str] = {
    "radio_v2.5-b": "radio-v2.5-b_half.pth.tar",
    "radio_v2.5-l": "radio-v2.5-l_half.pth.tar",
    "radio_v2.5-h": "radio_v2.5-h.pth.tar",
}
"""File name under ``<torch hub dir>/checkpoints`` that RADIO's hubconf downloads per version."""


@dataclass(frozen=True)
class NARadioConfig:
    """Settings of :class:`NARadioEncoder`."""

    version: str = "radio_v2.5-b"
    """RADIO version passed to the hub entry point (a key of ``RADIO_CHECKPOINT_FILES``)."""
    adaptor: str = "siglip"
    """Name of the RADIO adaptor whose summary head maps patches to the text space."""
    repo: str = "NVlabs/RADIO"
    """GitHub repo of the hub entry point; cached as ``<hub_dir>/<owner>_<name>_main``."""
    hub_dir: str | None = None
    """torch hub cache directory; ``None`` = ``torch.hub.get_dir()`` ($TORCH_HOME/hub)."""
    attention: NeighbourhoodAttentionConfig = field(default_factory=NeighbourhoodAttentionConfig)
    """Last-block neighbourhood attention (RayFronts: sigma 7, residual and MLP kept)."""
    input_height: int | None = None
    """Network input height in pixels (rounded to the patch size); ``None`` = the frame's own
    height. The width follows the frame's aspect ratio."""
    device: str | None = None
    """Torch device; ``None`` = CUDA when available, else CPU."""
    fp16: bool = True
    """fp16 autocast on CUDA (ignored on CPU)."""
    required_modules: tuple[str, ...] = ("timm", "einops", "open_clip")
    """Packages RADIO's hubconf and SigLIP adaptor import; checked before torch.hub is called."""


def radio_cache_paths(config: NARadioConfig) -> tuple[Path, Path]:
    """(hub repo directory, checkpoint file) where torch.hub keeps RADIO for ``config``."""
    hub = Path(config.hub_dir) if config.hub_dir else Path(torch.hub.get_dir())
    owner, name = config.repo.split("/")
    if config.version not in RADIO_CHECKPOINT_FILES:
        raise ValueError(f"unknown RADIO version {config.version!r}; known: {sorted(RADIO_CHECKPOINT_FILES)}")
    return hub / f"{owner}_{name}_main", hub / "checkpoints" / RADIO_CHECKPOINT_FILES[config.version]


def _prefetch_hint(config: NARadioConfig, hub: Path) -> str:
    return (
        "Pre-fetch on a machine with internet access (needs timm, einops and open-clip-torch; "
        "on x86_64 use torch==2.14.1 with torchvision==0.29.1):\n"
        f"    python -c \"import torch; torch.hub.load('{config.repo}', 'radio_model', "
        f"version='{config.version}', adaptor_names=['{config.adaptor}'])\"\n"
        f"then copy {hub} (and the Hugging Face cache, ~/.cache/huggingface, which holds the SigLIP "
        "text tower) to this machine, or point TORCH_HOME / NARadioConfig.hub_dir at the copy. "
        "Without weights use the 'label' encoder, or random_weights=True for plumbing tests."
    )


def check_radio_weights(config: NARadioConfig) -> tuple[Path, Path]:
    """Raise :class:`WeightsUnavailableError` at once unless the hub repo and checkpoint are cached.

    Returns:
        (repo directory, checkpoint file), both present.
    """
    repo_dir, ckpt = radio_cache_paths(config)
    missing = [str(p) for p in (repo_dir / "hubconf.py", ckpt) if not p.is_file()]
    if missing:
        raise WeightsUnavailableError(
            f"NA-RADIO ({config.version}) weights are not in the torch hub cache; missing: "
            f"{', '.join(missing)}.\n" + _prefetch_hint(config, repo_dir.parent)
        )
    return repo_dir, ckpt


def load_radio(config: NARadioConfig) -> nn.Module:
    """Load real RADIO with its adaptor from the local torch hub cache (never the network)."""
    repo_dir, _ = check_radio_weights(config)
    for mod in config.required_modules:
        try:
            __import__(mod)
        except Exception as e:  # ImportError, or torchvision's operator error via timm
            raise WeightsUnavailableError(
                f"NA-RADIO needs the '{mod}' package, which failed to import ({type(e).__name__}: {e}). "
                "timm and open-clip-torch import torchvision; on x86_64 install the working pair "
                "torch==2.14.1 torchvision==0.29.1, then timm, einops and open-clip-torch."
            ) from e
    old_dir = torch.hub.get_dir()
    torch.hub.set_dir(str(repo_dir.parent))
    try:
        log.info("loading RADIO %s from %s", config.version, repo_dir)
        model = torch.hub.load(
            str(repo_dir),
            "radio_model",
            source="local",
            version=config.version,
            adaptor_names=[config.adaptor],
            progress=False,
        )
    finally:
        torch.hub.set_dir(old_dir)
    return model


def _num_prefix_tokens(radio: Any) -> int:
    """Summary (class) + register tokens in front of the patch tokens of RADIO's backbone."""
    vit: Any = radio.model
    pg = getattr(vit, "patch_generator", None)
    if pg is not None and hasattr(pg, "num_skip"):
        return int(pg.num_skip)
    if hasattr(vit, "num_prefix_tokens"):
        return int(vit.num_prefix_tokens)
    return int(getattr(radio, "num_summary_tokens", 1))


class NARadioEncoder(DenseEncoder):
    """NA-RADIO dense encoder (SigLIP space).

    Args:
        config: encoder settings.
        model: an already built RADIO-like model (real RADIO, or
            :func:`~r2f.perception.vit.random_radio_model`) with the adaptor
            named by ``config.adaptor`` attached; when ``None`` the real one is
            loaded from the torch hub cache (or a random one, see below). The
            model is modified in place (adaptor detached, last block replaced).
        random_weights: build a seeded random RADIO-like model of ``random_spec``
            instead of loading weights (for tests and benchmarks).
        random_spec: ViT size for ``random_weights`` (tiny by default).
        thresholds: override of the SigLIP thresholds (paper values).
    """

    def __init__(
        self,
        config: NARadioConfig | None = None,
        model: Any = None,
        random_weights: bool = False,
        random_spec: ViTSpec | None = None,
        thresholds: EncoderThresholds | None = None,
    ) -> None:
        super().__init__()
        self.config = config or NARadioConfig()
        self.device = pick_device(self.config.device)
        if model is None:
            model = random_radio_model(random_spec) if random_weights else load_radio(self.config)
        adaptors = getattr(model, "adaptors", None)
        if adaptors is None or self.config.adaptor not in adaptors:
            raise ValueError(f"RADIO model has no '{self.config.adaptor}' adaptor attached")
        # Take the adaptor out so RADIO's forward does not run it.
        self.adaptor: Any = adaptors[self.config.adaptor]
        del adaptors[self.config.adaptor]
        self.radio: Any = model
        self.patch_size = int(getattr(model, "patch_size", 16))
        self.na_attention: NeighbourhoodAttention = replace_last_attention(
            model.model, self.config.attention, num_prefix_tokens=_num_prefix_tokens(model)
        )
        self.radio.to(self.device).eval()
        self.adaptor.to(self.device).eval()
        width = int(getattr(model.model, "embed_dim", 0)) or int(model.model.blocks[-1].norm1.weight.shape[0])
        with torch.inference_mode():
            p = next(self.adaptor.head_mlp.parameters())
            self._dim = int(
                self.adaptor.head_mlp(torch.zeros(1, width, device=self.device, dtype=p.dtype)).shape[-1]
            )
        self._thresholds = thresholds or NARADIO_THRESHOLDS

    @property
    def name(self) -> str:
        return "naradio"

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
        """Unit-norm SigLIP patch features (B, rows, cols, D) float32 of [0, 1] images (B, 3, H', W')."""
        rows, cols = x.shape[-2] // self.patch_size, x.shape[-1] // self.patch_size
        self.na_attention.grid_shape = (rows, cols)
        with maybe_autocast(self.device, self.config.fp16):
            out: Any = self.radio(x)
            if isinstance(out, dict):
                out = out["backbone"]
            feats = out[1] if isinstance(out, tuple | list) else out.features
            if feats.ndim == 4:  # NCHW layout
                feats = feats.flatten(2).transpose(1, 2)
            p = next(self.adaptor.head_mlp.parameters())
            proj = self.adaptor.head_mlp(feats.to(p.dtype))
        proj = F.normalize(proj.float(), dim=-1)
        return proj.reshape(x.shape[0], rows, cols, -1)

    def _encode_image(self, obs: Observation) -> FeatureMap:
        h, w = obs.rgb.shape[:2]
        x = rgb_to_tensor(obs.rgb, self.input_size(h, w), self.device)
        feats = self.encode_tensor(x)[0].cpu().numpy().astype(np.float32, copy=False)
        return FeatureMap(feats, h, w)

    @torch.inference_mode()
    def _encode_texts(self, texts: list[str]) -> NDArray[np.float32]:
        tokens = self.adaptor.tokenizer(texts)
        if isinstance(tokens, Tensor):
            tokens = tokens.to(self.device)
        with maybe_autocast(self.device, self.config.fp16):
            emb = self.adaptor.encode_text(tokens)
        return F.normalize(emb.float(), dim=-1).cpu().numpy()
