"""NA-RADIO: RADIO v2.5 with neighbourhood-aware last-block attention, in SigLIP space.

Pipeline (R2F Sec. III-B, RayFronts' encoder):

1. RADIO v2.5 (B by default; L selectable) is built from its published
   checkpoint in the torch hub cache by :mod:`r2f.perception.radio_model`
   (tensors only; no code from the cache runs), with the summary head of its
   SigLIP adaptor and the SigLIP text tower from the Hugging Face cache.
2. The last block of the backbone gets neighbourhood attention through its own
   modules (:func:`~r2f.perception.attention.replace_last_attention`: its
   ``qkv``, ``proj``, norms and MLP are reused; sigma 7, residual and MLP kept,
   as RayFronts and the authors' code).
3. The RGB frame is scaled to [0, 1], resized and normalised once with the
   checkpoint's mean/std. Two resizings (:meth:`NARadioConfig.preset`):
   ``paper`` / ``ours`` keep the aspect ratio at the frame's own height (a
   640x480 frame is used as is: 30x40 patches; the paper does not state the
   size), ``authors_code`` squashes the frame to 336x336 without antialiasing
   (21x21 patches), as the authors' released extractor does.
4. Patch tokens (B, rows*cols, C) go through the adaptor's summary head into
   the SigLIP embedding space and are L2-normalised.
5. Texts go through SigLIP's tokenizer and text tower (raw phrase, as the R2F
   code; no prompt templates).

fp16 autocast is used on CUDA. Weights come from the local caches only
(:func:`radio_weight_files` lists them; ``r2f weights list`` prints them); when
something is missing :class:`~r2f.perception.base.WeightsUnavailableError` is
raised at once, naming the fix. ``benchmarks/reference_encoders.py`` checks
this path against RADIO's hub code, the authors' extractor and RayFronts'
encoder on seeded random checkpoints.
"""

from __future__ import annotations

import importlib.util
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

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
from r2f.perception.radio_model import (
    RADIO_RELEASES,
    AdaptorMlp,
    RadioBackbone,
    build_backbone,
    build_conditioner,
    load_text_tower,
    read_checkpoint,
    text_tower_spec,
)
from r2f.perception.weights import WeightFile, missing_weights, torch_hub_dir
from r2f.types import FeatureMap, Observation

log = logging.getLogger(__name__)

SIGLIP_OPEN_CLIP_MODEL = ("ViT-SO400M-14-SigLIP-384", "webli")
"""open_clip model and pretrained tag of RADIO v2.5's SigLIP teacher (RADIO's README); the
checkpoint's ``args.teachers`` names them, and the text tower is built from them."""

SIGLIP_HF_REPO = "timm/ViT-SO400M-14-SigLIP-384"
"""Hugging Face repository open_clip downloads the SigLIP weights from (open_clip's pretrained
config of :data:`SIGLIP_OPEN_CLIP_MODEL`)."""

SIGLIP_TOKENIZER_HF_REPO = "timm/ViT-B-16-SigLIP"
"""Hugging Face repository of the SigLIP tokenizer (``hf_tokenizer_name`` in open_clip's model
config of ViT-SO400M-14-SigLIP-384)."""

OPEN_CLIP_WEIGHT_FILES = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")
"""File names open_clip looks for in a Hugging Face repository (either suffices)."""

REQUIRED_MODULES = ("timm", "open_clip")
"""Packages the backbone (timm blocks) and the text tower (open_clip) are built with."""

AUTHORS_INPUT_SIDE = 336
"""Side of the square the authors' released extractor resizes every frame to (``radio_input_size``)."""


@dataclass(frozen=True)
class NARadioConfig:
    """Settings of :class:`NARadioEncoder`."""

    version: str = "radio_v2.5-b"
    """RADIO version (a key of :data:`~r2f.perception.radio_model.RADIO_RELEASES`)."""
    adaptor: str = "siglip"
    """Name of the RADIO adaptor whose summary head maps patches to the text space."""
    hub_dir: str | None = None
    """torch hub cache directory holding ``checkpoints/<file>``; ``None`` = ``torch.hub.get_dir()``
    ($TORCH_HOME/hub)."""
    hf_cache_dir: str | None = None
    """Hugging Face hub cache holding the SigLIP text tower and tokenizer; ``None`` = the default
    ($HF_HUB_CACHE, else $HF_HOME/hub, else ~/.cache/huggingface/hub)."""
    attention: NeighbourhoodAttentionConfig = field(default_factory=NeighbourhoodAttentionConfig)
    """Last-block neighbourhood attention (RayFronts and the authors: sigma 7, residual and MLP kept)."""
    input_height: int | None = None
    """Network input height in pixels (rounded to the patch size); ``None`` = the frame's own
    height (480 for the paper's 640x480 camera). The width follows the frame's aspect ratio."""
    square_input: int | None = None
    """When set, every frame is squashed to this square side (rounded to the patch size),
    ignoring its aspect ratio and ``input_height``: the authors' code uses 336."""
    antialias: bool = True
    """Antialias when downscaling the frame (the authors' code resizes without)."""
    device: str | None = None
    """Torch device; ``None`` = CUDA when available, else CPU."""
    fp16: bool = True
    """fp16 autocast on CUDA (ignored on CPU)."""
    required_modules: tuple[str, ...] = REQUIRED_MODULES
    """Packages checked before anything is loaded."""

    @classmethod
    def preset(cls, name: str) -> NARadioConfig:
        """The input handling of an experiment preset: ``authors_code`` squashes frames to
        336x336 without antialiasing (the authors' extractor); every other preset keeps the
        frame's aspect ratio at its own height."""
        if name == "authors_code":
            return cls(square_input=AUTHORS_INPUT_SIDE, antialias=False)
        return cls()


def radio_checkpoint_path(config: NARadioConfig) -> Path:
    """Where torch hub keeps the RADIO checkpoint of ``config.version``."""
    if config.version not in RADIO_RELEASES:
        raise ValueError(f"unknown RADIO version {config.version!r}; known: {sorted(RADIO_RELEASES)}")
    hub = Path(config.hub_dir) if config.hub_dir else torch_hub_dir()
    return hub / "checkpoints" / RADIO_RELEASES[config.version].file_name


def siglip_text_file(config: NARadioConfig) -> WeightFile:
    """The SigLIP text tower's weights in the Hugging Face cache."""
    return WeightFile(
        "SigLIP text tower (open_clip ViT-SO400M-14-SigLIP-384)",
        "Hugging Face",
        repo_id=SIGLIP_HF_REPO,
        filenames=OPEN_CLIP_WEIGHT_FILES,
        hf_cache_dir=config.hf_cache_dir,
        kind="open_clip:" + SIGLIP_OPEN_CLIP_MODEL[0],
    )


def radio_weight_files(config: NARadioConfig) -> list[WeightFile]:
    """Every file NA-RADIO loads for ``config``, and where it is looked for."""
    return [
        WeightFile(
            f"RADIO {config.version} checkpoint",
            "torch hub",
            path=radio_checkpoint_path(config),
            kind=f"radio:{config.version}:{config.adaptor}",
        ),
        siglip_text_file(config),
        WeightFile(
            "SigLIP tokenizer",
            "Hugging Face",
            repo_id=SIGLIP_TOKENIZER_HF_REPO,
            filenames=("tokenizer_config.json",),
            hf_cache_dir=config.hf_cache_dir,
            kind="json",
        ),
    ]


def prefetch_hint(config: NARadioConfig) -> str:
    """How to get NA-RADIO's weights onto this machine."""
    hub = radio_checkpoint_path(config).parent.parent
    return (
        "Fix: on a machine with internet access run `r2f weights fetch naradio`, then copy the "
        f"torch hub cache ({hub}) and the Hugging Face cache (SigLIP text tower and tokenizer) to "
        "this machine, or point TORCH_HOME / HF_HUB_CACHE (NARadioConfig.hub_dir / hf_cache_dir) "
        "at the copies, and run `r2f weights check naradio` there; `r2f weights list` shows where "
        "each file is looked for. Without weights use the 'label' encoder."
    )


def check_radio_weights(config: NARadioConfig) -> Path:
    """Raise :class:`WeightsUnavailableError` at once unless every file and package is present.

    Checks only that files exist and that the packages can be found (not
    imported); ``r2f weights check`` reads and verifies the files.

    Returns:
        The checkpoint file.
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
                "(it installs timm and open-clip-torch beside the pinned torch/torchvision)."
            )
    return radio_checkpoint_path(config)


def verify_radio_checkpoint(config: NARadioConfig) -> None:
    """Raise unless the checkpoint is present, readable, of ``config.version`` and holds the
    adaptor's head, and the text tower's file holds the model's tensors (tensors-only reads,
    memory-mapped, no hashing: a few seconds, no network)."""
    from r2f.perception.weights import verify_contents

    path = check_radio_weights(config)
    read_checkpoint(path, RADIO_RELEASES[config.version]).head_state(config.adaptor)
    text = siglip_text_file(config)
    found = text.locate()
    if found is not None:
        _, problems = verify_contents(text, found)
        if problems:
            raise WeightsUnavailableError(
                f"{text.description} {found} is damaged ({'; '.join(problems)}); fix: delete it and run "
                "`r2f weights fetch naradio`."
            )


@dataclass
class NARadioModel:
    """RADIO's parts NA-RADIO runs: input normalisation, backbone, the adaptor's summary head
    and the text tower with its tokenizer."""

    conditioner: nn.Module
    """(B, 3, H, W) [0, 1] images -> normalised images."""
    backbone: RadioBackbone
    """Normalised images -> (B, prefix + rows*cols, C) tokens."""
    head: nn.Module
    """(..., C) -> (..., D) SigLIP embeddings (the adaptor's summary head)."""
    text: Any
    """Has ``encode_text(tokens (n, L)) -> (n, D)``."""
    tokenizer: Callable[[list[str]], Tensor]
    """Texts (n,) -> tokens (n, L)."""


def load_naradio(config: NARadioConfig) -> NARadioModel:
    """NA-RADIO's model from the local caches (never the network; no code from the caches runs)."""
    ckpt_path = check_radio_weights(config)
    for mod in config.required_modules:
        try:
            __import__(mod)
        except Exception as e:  # ImportError, or torchvision's operator error via timm
            raise WeightsUnavailableError(
                f"NA-RADIO needs the '{mod}' package, which failed to import ({type(e).__name__}: {e}). "
                "Reinstall the pinned torch/torchvision pair with ./scripts/setup.sh."
            ) from e
    release = RADIO_RELEASES[config.version]
    log.info("loading RADIO %s from %s", config.version, ckpt_path)
    ckpt = read_checkpoint(ckpt_path, release)
    head = AdaptorMlp.from_state(
        ckpt.head_state(config.adaptor), f"the '{config.adaptor}' head in {ckpt_path}"
    )
    model_name, pretrained = text_tower_spec(ckpt, config.adaptor)
    # The tokenizer reads the Hugging Face cache; offline mode keeps it from asking the hub.
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    import open_clip

    hf_repo = str((open_clip.get_pretrained_cfg(model_name, pretrained) or {}).get("hf_hub", "")).rstrip("/")
    text_file = (
        replace(siglip_text_file(config), repo_id=hf_repo, kind="open_clip:" + model_name).locate()
        if hf_repo
        else None
    )
    if text_file is None:
        raise WeightsUnavailableError(
            f"the text tower of the '{config.adaptor}' adaptor ({model_name}/{pretrained}) is not cached; "
            + prefetch_hint(config)
        )
    return NARadioModel(
        conditioner=build_conditioner(ckpt),
        backbone=build_backbone(ckpt, release),
        head=head,
        text=load_text_tower(model_name, text_file),
        # local_files_only: transformers never asks the hub (HF_HUB_OFFLINE is read only once,
        # when huggingface_hub is first imported, so setting it here may come too late).
        tokenizer=open_clip.get_tokenizer(model_name, cache_dir=config.hf_cache_dir, local_files_only=True),
    )


class NARadioEncoder(ViTPatchEncoder):
    """NA-RADIO dense encoder (SigLIP space).

    Args:
        config: encoder settings.
        model: RADIO's parts (:class:`NARadioModel`); ``None`` loads them from the
            local caches (:func:`load_naradio`). The backbone is modified in place
            (last block replaced).
        thresholds: override of the SigLIP thresholds (paper values).
    """

    def __init__(
        self,
        config: NARadioConfig | None = None,
        model: NARadioModel | None = None,
        thresholds: EncoderThresholds | None = None,
    ) -> None:
        super().__init__()
        self.config = config or NARadioConfig()
        self.device = pick_device(self.config.device)
        self.model = model if model is not None else load_naradio(self.config)
        backbone = self.model.backbone
        self.patch_size = backbone.patch_size
        self.na_attention: NeighbourhoodAttention = replace_last_attention(
            backbone, self.config.attention, num_prefix_tokens=backbone.num_prefix_tokens
        )
        for part in (self.model.conditioner, backbone, self.model.head, self.model.text):
            part.to(self.device).eval()
        with torch.inference_mode():
            self._dim = int(self.model.head(torch.zeros(1, backbone.embed_dim, device=self.device)).shape[-1])
        self._thresholds = thresholds or NARADIO_THRESHOLDS

    @property
    def name(self) -> str:
        return "naradio"

    def input_size(self, height: int, width: int) -> tuple[int, int]:
        """Network input (H', W'): the configured square, else the frame's aspect at patch multiples."""
        side = self.config.square_input
        if side is not None:
            s = max(1, round(side / self.patch_size)) * self.patch_size
            return s, s
        return super().input_size(height, width)

    @torch.inference_mode()
    def encode_tensor(self, x: Tensor) -> Tensor:
        """Unit-norm SigLIP patch features (B, rows, cols, D) float32 of [0, 1] images (B, 3, H', W')."""
        p = self.patch_size
        if x.shape[-2] % p or x.shape[-1] % p:
            raise ValueError(f"input {tuple(x.shape[-2:])} is not a multiple of the patch size {p}")
        rows, cols = x.shape[-2] // p, x.shape[-1] // p
        self.na_attention.grid_shape = (rows, cols)
        backbone = self.model.backbone
        with maybe_autocast(self.device, self.config.fp16):
            tokens = backbone(self.model.conditioner(x))
            proj = self.model.head(tokens[:, backbone.num_prefix_tokens :])
        proj = F.normalize(proj.float(), dim=-1)
        return proj.reshape(x.shape[0], rows, cols, -1)

    def _encode_image(self, obs: Observation) -> FeatureMap:
        h, w = obs.rgb.shape[:2]
        x = rgb_to_tensor(obs.rgb, self.input_size(h, w), self.device, antialias=self.config.antialias)
        feats = self.encode_tensor(x)[0].cpu().numpy().astype(np.float32, copy=False)
        return FeatureMap(feats, h, w)

    @torch.inference_mode()
    def _encode_texts(self, texts: list[str]) -> NDArray[np.float32]:
        tokens = self.model.tokenizer(texts).to(self.device)
        with maybe_autocast(self.device, self.config.fp16):
            emb = self.model.text.encode_text(tokens)
        return F.normalize(emb.float(), dim=-1).cpu().numpy()
