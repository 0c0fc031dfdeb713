"""NA-RADIO: RADIO v2.5 with neighbourhood-aware last-block attention, in SigLIP space.

Pipeline (R2F Sec. III-B, RayFronts' encoder):

1. RADIO v2.5 (B by default; L selectable) is loaded from the local torch hub
   cache with its SigLIP adaptor, and the adaptor is taken out of
   ``radio.adaptors`` so RADIO's forward does not run it.
2. The last block of the timm ``VisionTransformer`` backbone
   (``radio.model.blocks[-1]``) gets neighbourhood attention through its own
   modules (:func:`~r2f.perception.attention.replace_last_attention`: its
   ``qkv``, ``proj``, norms and MLP are reused; sigma 7, residual and MLP kept,
   as RayFronts).
3. The RGB frame is resized, keeping its aspect ratio, to sides that are
   multiples of the patch size (16) — by default at the frame's own height, so
   the paper's 640x480 camera gives a 480x640 input and a 30x40 patch grid —
   scaled to [0, 1] and given to RADIO, which applies its own input
   normalisation (``input_conditioner``) — the wrapper never normalises, so it
   happens exactly once. (The paper does not state the encoder input size; the
   authors' released code squashes frames to 336x336, which changes the aspect
   ratio.)
4. Patch tokens (B, rows*cols, C) go through the adaptor's summary head
   (``head_mlp``) into the SigLIP embedding space and are L2-normalised.
5. Texts go through the adaptor's tokenizer and SigLIP text encoder (raw
   phrase, as the R2F code; no prompt templates).

fp16 autocast is used on CUDA. Real weights come from the local caches only
(:func:`radio_weight_files` lists them; ``r2f weights list`` prints them); when
something is missing :class:`~r2f.perception.base.WeightsUnavailableError` is
raised at once, before torch.hub is called, naming the fix. Tests and
benchmarks use :func:`r2f.testing.random_radio`: RADIO's interface around a
real timm ``VisionTransformer`` with random weights.
"""

from __future__ import annotations

import importlib.util
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from r2f.perception._torch_utils import ViTPatchEncoder, maybe_autocast, pick_device, rgb_to_tensor
from r2f.perception.attention import (
    NeighbourhoodAttention,
    NeighbourhoodAttentionConfig,
    replace_last_attention,
)
from r2f.perception.base import EncoderThresholds, WeightsUnavailableError
from r2f.perception.presets import NARADIO_THRESHOLDS
from r2f.perception.weights import WeightFile, missing_weights, torch_hub_dir
from r2f.types import FeatureMap, Observation

if TYPE_CHECKING:  # r2f.testing (and timm, open_clip) is imported only for random weights
    from r2f.testing.radio import RadioArchitecture

log = logging.getLogger(__name__)

RADIO_CHECKPOINT_FILES: dict[str, str] = {
    "radio_v2.5-b": "radio-v2.5-b_half.pth.tar",
    "radio_v2.5-l": "radio-v2.5-l_half.pth.tar",
}
"""File name under ``<torch hub dir>/checkpoints`` that RADIO's hubconf downloads per version
(the last path component of the URL in RADIO's ``radio/common.py``)."""

SIGLIP_OPEN_CLIP_MODEL = ("ViT-SO400M-14-SigLIP-384", "webli")
"""open_clip model and pretrained tag of RADIO v2.5's SigLIP teacher (RADIOv2.5 tech report);
the adaptor builds its text tower with ``open_clip.create_model_from_pretrained`` of these."""

SIGLIP_HF_REPO = "timm/ViT-SO400M-14-SigLIP-384"
"""Hugging Face repository open_clip downloads the SigLIP weights from (open_clip's pretrained
config of :data:`SIGLIP_OPEN_CLIP_MODEL`)."""

SIGLIP_TOKENIZER_HF_REPO = "timm/ViT-B-16-SigLIP"
"""Hugging Face repository of the SigLIP tokenizer (``hf_tokenizer_name`` in open_clip's model
config of ViT-SO400M-14-SigLIP-384)."""

OPEN_CLIP_WEIGHT_FILES = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")
"""File names open_clip looks for in a Hugging Face repository (either suffices)."""

REQUIRED_MODULES = ("timm", "einops", "open_clip")
"""Packages RADIO's hubconf and SigLIP adaptor import."""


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
    hf_cache_dir: str | None = None
    """Hugging Face hub cache holding the SigLIP text tower, for the file checks; ``None`` = the
    default ($HF_HUB_CACHE, else $HF_HOME/hub, else ~/.cache/huggingface/hub). RADIO's adaptor
    loads through huggingface_hub, which reads its cache location from the environment when it is
    first imported: to load from another folder, set $HF_HUB_CACHE (or $HF_HOME) instead."""
    attention: NeighbourhoodAttentionConfig = field(default_factory=NeighbourhoodAttentionConfig)
    """Last-block neighbourhood attention (RayFronts: sigma 7, residual and MLP kept)."""
    input_height: int | None = None
    """Network input height in pixels (rounded to the patch size); ``None`` = the frame's own
    height (480 for the paper's 640x480 camera). The width follows the frame's aspect ratio."""
    device: str | None = None
    """Torch device; ``None`` = CUDA when available, else CPU."""
    fp16: bool = True
    """fp16 autocast on CUDA (ignored on CPU)."""
    required_modules: tuple[str, ...] = REQUIRED_MODULES
    """Packages checked before torch.hub is called."""


def radio_cache_paths(config: NARadioConfig) -> tuple[Path, Path]:
    """(hub repo directory, checkpoint file) where torch.hub keeps RADIO for ``config``."""
    hub = Path(config.hub_dir) if config.hub_dir else torch_hub_dir()
    owner, name = config.repo.split("/")
    if config.version not in RADIO_CHECKPOINT_FILES:
        raise ValueError(f"unknown RADIO version {config.version!r}; known: {sorted(RADIO_CHECKPOINT_FILES)}")
    return hub / f"{owner}_{name}_main", hub / "checkpoints" / RADIO_CHECKPOINT_FILES[config.version]


def radio_weight_files(config: NARadioConfig) -> list[WeightFile]:
    """Every file NA-RADIO loads for ``config``, and where it is looked for."""
    repo_dir, ckpt = radio_cache_paths(config)
    hf = config.hf_cache_dir
    return [
        WeightFile("RADIO hub code (hubconf.py)", "torch hub", path=repo_dir / "hubconf.py"),
        WeightFile(f"RADIO {config.version} checkpoint", "torch hub", path=ckpt, archive=True),
        WeightFile(
            "SigLIP text tower (open_clip ViT-SO400M-14-SigLIP-384)",
            "Hugging Face",
            repo_id=SIGLIP_HF_REPO,
            filenames=OPEN_CLIP_WEIGHT_FILES,
            hf_cache_dir=hf,
        ),
        WeightFile(
            "SigLIP tokenizer",
            "Hugging Face",
            repo_id=SIGLIP_TOKENIZER_HF_REPO,
            filenames=("tokenizer_config.json",),
            hf_cache_dir=hf,
        ),
    ]


def prefetch_hint(config: NARadioConfig) -> str:
    """How to get NA-RADIO's weights onto this machine."""
    hub = radio_cache_paths(config)[0].parent
    return (
        "Fix: on a machine with internet access run `r2f weights fetch naradio` (or\n"
        f"    python -c \"import torch; torch.hub.load('{config.repo}', 'radio_model', "
        f"version='{config.version}', adaptor_names=['{config.adaptor}'])\")\n"
        f"then copy the torch hub cache ({hub}) and the Hugging Face cache (the SigLIP text tower) "
        "to this machine, or point TORCH_HOME / HF_HOME (NARadioConfig.hub_dir / hf_cache_dir) at "
        "the copies; `r2f weights list` shows where each file is looked for. Without weights use "
        "the 'label' encoder."
    )


def check_radio_weights(config: NARadioConfig) -> tuple[Path, Path]:
    """Raise :class:`WeightsUnavailableError` at once unless every file and package is present.

    Checks only that files exist (no hashing, no loading: ``r2f weights check``
    does that) and that the packages can be found (not imported).

    Returns:
        (repo directory, checkpoint file), both present.
    """
    missing = missing_weights(radio_weight_files(config))
    if missing:
        raise WeightsUnavailableError(
            f"NA-RADIO ({config.version}) weights are not cached on this machine; missing:\n  "
            + "\n  ".join(missing)
            + "\n"
            + prefetch_hint(config)
        )
    for mod in config.required_modules:
        if importlib.util.find_spec(mod) is None:
            raise WeightsUnavailableError(
                f"NA-RADIO needs the '{mod}' package, which is not installed; run ./scripts/setup.sh "
                "(it installs timm, einops and open-clip-torch beside the pinned torch/torchvision)."
            )
    return radio_cache_paths(config)


def load_radio(config: NARadioConfig) -> nn.Module:
    """Load real RADIO with its adaptor from the local caches (never the network)."""
    repo_dir, _ = check_radio_weights(config)
    for mod in config.required_modules:
        try:
            __import__(mod)
        except Exception as e:  # ImportError, or torchvision's operator error via timm
            raise WeightsUnavailableError(
                f"NA-RADIO needs the '{mod}' package, which failed to import ({type(e).__name__}: {e}). "
                "Reinstall the pinned torch/torchvision pair with ./scripts/setup.sh."
            ) from e
    # The SigLIP adaptor builds its text tower through open_clip / huggingface_hub: offline
    # mode makes them read the cache checked above instead of asking the hub.
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    # RADIO's hubconf finds its checkpoint under torch.hub.get_dir(); point it at this cache for
    # the call and restore the previous setting exactly (unset stays unset, so $TORCH_HOME keeps
    # working afterwards).
    old_dir = getattr(torch.hub, "_hub_dir", None)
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
        torch.hub._hub_dir = old_dir
    return model


def random_architecture(config: NARadioConfig) -> RadioArchitecture:
    """The published architecture of ``config.version`` (for random weights)."""
    from r2f.testing.radio import RADIO_V25_B, RADIO_V25_L

    archs = {a.name: a for a in (RADIO_V25_B, RADIO_V25_L)}
    if config.version not in archs:
        raise ValueError(f"no architecture for {config.version!r}; known: {sorted(archs)}")
    return archs[config.version]


def _num_prefix_tokens(radio: Any) -> int:
    """Summary (class) + register tokens in front of the patch tokens of RADIO's backbone."""
    vit: Any = radio.model
    pg = getattr(vit, "patch_generator", None)
    if pg is not None and hasattr(pg, "num_skip"):
        return int(pg.num_skip)
    if hasattr(vit, "num_prefix_tokens"):
        return int(vit.num_prefix_tokens)
    return int(getattr(radio, "num_summary_tokens", 1))


class NARadioEncoder(ViTPatchEncoder):
    """NA-RADIO dense encoder (SigLIP space).

    Args:
        config: encoder settings.
        model: an already built RADIO model (real RADIO, or
            :func:`r2f.testing.random_radio`) with the adaptor named by
            ``config.adaptor`` attached; when ``None`` the real one is loaded
            from the local caches (or a random one, see below). The model is
            modified in place (adaptor detached, last block replaced).
        random_weights: build a seeded random RADIO (:func:`r2f.testing.random_radio`)
            instead of loading weights (for tests and benchmarks).
        random_arch: its architecture; ``None`` = the published one of ``config.version``.
        thresholds: override of the SigLIP thresholds (paper values).
    """

    def __init__(
        self,
        config: NARadioConfig | None = None,
        model: Any = None,
        random_weights: bool = False,
        random_arch: RadioArchitecture | None = None,
        thresholds: EncoderThresholds | None = None,
    ) -> None:
        super().__init__()
        self.config = config or NARadioConfig()
        self.device = pick_device(self.config.device)
        if model is None:
            if random_weights:
                from r2f.testing.radio import random_radio

                model = random_radio(random_arch or random_architecture(self.config))
            else:
                model = load_radio(self.config)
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
