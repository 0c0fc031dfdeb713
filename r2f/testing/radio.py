"""Seeded random-weight checkpoints in RADIO's and open_clip's published file layouts.

The files are what the real downloads are, with random numbers inside:

* :func:`write_radio_checkpoint`: a ``.pth.tar`` (torch zip) holding ``args`` (an
  ``argparse.Namespace``: timm backbone name, ``cpe_max_size``, teachers, register
  count, MLP version) and ``state_dict`` with RADIO's key names
  (``base_model.patch_generator.*``, ``base_model.blocks.*``,
  ``input_conditioner.*``, ``_heads.<teacher index>.*``,
  ``_feature_projections.<teacher index>.*``), stored in fp16 as the ``_half``
  release files are. Which key names exist, and how RADIO reads ``args``, follows
  RADIO's ``hubconf.py``; the argument values (backbone ``vit_base_patch16_224``,
  4 teachers, 4 registers, adaptor hidden width) are assumptions, as the real
  file cannot be inspected here.
* :func:`write_open_clip_hf`: an open_clip model's ``open_clip_model.safetensors``
  in a Hugging Face hub cache (``models--org--name/blobs/<sha256>`` linked from
  ``snapshots/<revision>/``), as open_clip's download leaves it.
* :func:`write_siglip_tokenizer`: tokenizer files (``tokenizer.json``,
  ``tokenizer_config.json``) in the same cache layout, a word-level vocabulary
  instead of SigLIP's sentencepiece model.

Values are drawn per tensor, in key order, from one seeded generator, so a file
depends only on the seed and the shapes (not on timm's or open_clip's
initialisers).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

OPENAI_CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
OPENAI_CLIP_STD = (0.26862954, 0.26130258, 0.27577711)

V25_TEACHERS: tuple[dict[str, Any], ...] = (
    {"name": "clip", "type": "open_clip", "model": "ViT-H-14-378-quickgelu", "pretrained": "dfn5b"},
    {"name": "siglip", "type": "open_clip", "model": "ViT-SO400M-14-SigLIP-384", "pretrained": "webli"},
    {"name": "dino_v2", "type": "dino_v2", "model": "dinov2_vitg14_reg"},
    {"name": "sam", "type": "sam", "model": "vit-h"},
)
"""RADIO v2.5's teachers in training order (names: RADIO's README, adaptor list of v2.5;
SigLIP model: RADIO's README). The index of a teacher keys its adaptor heads."""

HEAD_OUTPUT_DIMS = {"clip": 1024, "siglip": 1152}
"""Output widths of the adaptor heads written (DFN CLIP ViT-H, SigLIP SO400M)."""


@dataclass(frozen=True)
class RadioLayout:
    """Sizes of a RADIO checkpoint to write."""

    timm_model: str = "vit_base_patch16_224"
    """``args.model``: the timm backbone."""
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    """``args.model_kwargs`` (overrides of timm's sizes, for small test models)."""
    embed_dim: int = 768
    patch_size: int = 16
    cpe_max_size: int = 2048
    """``args.cpe_max_size``: the positional grid covers this many pixels per side."""
    register_multiple: int = 8
    """``args.register_multiple``: class tokens + registers round up to this."""
    adaptor_hidden_dim: int = 1536
    """Hidden width of the adaptor MLPs (not published; an assumption)."""
    adaptor_num_inner: int = 1
    """Residual inner blocks of the adaptor MLPs (not published; an assumption)."""
    head_output_dims: dict[str, int] = field(default_factory=lambda: dict(HEAD_OUTPUT_DIMS))
    """Adaptor heads written, by teacher name, with their output widths."""
    teachers: tuple[dict[str, Any], ...] = V25_TEACHERS


RADIO_V25_B_LAYOUT = RadioLayout()
"""RADIO v2.5-B: ViT-B/16 (768 wide, 12 blocks)."""


def tiny_radio_layout(
    embed_dim: int = 32, depth: int = 2, num_heads: int = 4, siglip_dim: int = 24
) -> RadioLayout:
    """A RADIO-B-shaped layout small enough for plumbing tests (same token layout, tiny sizes)."""
    return RadioLayout(
        timm_model="vit_tiny_patch16_224",
        model_kwargs={"embed_dim": embed_dim, "depth": depth, "num_heads": num_heads},
        embed_dim=embed_dim,
        cpe_max_size=256,
        adaptor_hidden_dim=2 * embed_dim,
        head_output_dims={"siglip": siglip_dim},
    )


def _fill(shapes: dict[str, tuple[int, ...]], seed: int) -> dict[str, Tensor]:
    """Seeded values per key (sorted): 1-D weights (norms) ~1 +- 0.1, biases ~0.02, the rest
    scaled by 1/sqrt(last dimension) (fan in of a matrix, width of embeddings and tokens)."""
    gen = torch.Generator().manual_seed(seed)
    out = {}
    for key in sorted(shapes):
        shape = shapes[key]
        x = torch.randn(shape, generator=gen)
        if len(shape) == 0:
            x = 0.1 * x
        elif len(shape) == 1:
            x = 1.0 + 0.1 * x if key.endswith("weight") else 0.02 * x
        else:
            x = x * shape[-1] ** -0.5
        out[key] = x
    return out


def _mlp_shapes(
    prefix: str, in_dim: int, hidden: int, out_dim: int, num_inner: int
) -> dict[str, tuple[int, ...]]:
    s: dict[str, tuple[int, ...]] = {f"{prefix}fc1.weight": (hidden, in_dim), f"{prefix}fc1.bias": (hidden,)}
    for i in range(num_inner):
        s |= {
            f"{prefix}blocks.{i}.0.weight": (hidden,),
            f"{prefix}blocks.{i}.0.bias": (hidden,),
            f"{prefix}blocks.{i}.2.weight": (hidden, hidden),
            f"{prefix}blocks.{i}.2.bias": (hidden,),
        }
    s |= {
        f"{prefix}final.0.weight": (hidden,),
        f"{prefix}final.0.bias": (hidden,),
        f"{prefix}final.2.weight": (out_dim, hidden),
        f"{prefix}final.2.bias": (out_dim,),
    }
    return s


def radio_args(layout: RadioLayout) -> argparse.Namespace:
    """The ``args`` RADIO's hub code reads from a checkpoint, for ``layout``."""
    return argparse.Namespace(
        model=layout.timm_model,
        model_kwargs=dict(layout.model_kwargs),
        in_chans=None,
        input_size=None,
        pretrained=False,
        num_classes=0,
        drop=0.0,
        drop_path=None,
        drop_block=None,
        gp=None,
        bn_momentum=None,
        bn_eps=None,
        torchscript=False,
        initial_checkpoint=None,
        model_norm=False,
        cpe_max_size=layout.cpe_max_size,
        teachers=[dict(t) for t in layout.teachers],
        cls_token_per_teacher=True,
        register_multiple=layout.register_multiple,
        spectral_reparam=False,
        spectral_heads=False,
        damp=None,
        mlp_version="v2",
    )


def radio_shapes(layout: RadioLayout) -> dict[str, tuple[int, ...]]:
    """Key -> shape of every tensor of the checkpoint for ``layout`` (the blocks' from timm)."""
    import timm

    vit: Any
    with torch.device("meta"):
        vit = timm.create_model(layout.timm_model, pretrained=False, num_classes=0, **layout.model_kwargs)
    c, p = layout.embed_dim, layout.patch_size
    grid = layout.cpe_max_size // p
    num_cls = len({t["name"] for t in layout.teachers})
    num_tokens = num_cls + layout.register_multiple - num_cls % layout.register_multiple
    shapes: dict[str, tuple[int, ...]] = {
        f"base_model.blocks.{k}": tuple(v.shape) for k, v in vit.blocks.state_dict().items()
    }
    shapes |= {
        "base_model.patch_generator.embedder.weight": (c, 3 * p * p),
        "base_model.patch_generator.pos_embed": (1, grid * grid, c),
        "base_model.patch_generator.cls_token.token": (num_tokens, c),
    }
    index = {t["name"]: i for i, t in enumerate(layout.teachers)}
    for name, out_dim in layout.head_output_dims.items():
        for kind in ("_heads", "_feature_projections"):
            shapes |= _mlp_shapes(
                f"{kind}.{index[name]}.", c, layout.adaptor_hidden_dim, out_dim, layout.adaptor_num_inner
            )
    return shapes


def write_radio_checkpoint(
    path: Path, layout: RadioLayout = RADIO_V25_B_LAYOUT, seed: int = 0, drop_adaptor: str | None = None
) -> Path:
    """Write a seeded random RADIO checkpoint of ``layout`` to ``path`` (fp16, RADIO's layout).

    ``drop_adaptor`` leaves out that teacher's head weights (a damaged file, for error tests).
    """
    state = _fill(radio_shapes(layout), seed)
    state["input_conditioner.norm_mean"] = torch.tensor(OPENAI_CLIP_MEAN).view(3, 1, 1)
    state["input_conditioner.norm_std"] = torch.tensor(OPENAI_CLIP_STD).view(3, 1, 1)
    if drop_adaptor is not None:
        idx = [t["name"] for t in layout.teachers].index(drop_adaptor)
        state = {
            k: v
            for k, v in state.items()
            if not k.startswith((f"_heads.{idx}.", f"_feature_projections.{idx}."))
        }
    half = {k: v.half() for k, v in state.items()}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"args": radio_args(layout), "state_dict": half}, path)
    return path


def _hf_repo_dir(cache: Path, repo_id: str) -> Path:
    return Path(cache) / ("models--" + repo_id.replace("/", "--"))


def write_hf_file(cache: Path, repo_id: str, filename: str, data: bytes, revision: str | None = None) -> Path:
    """One file in a Hugging Face hub cache, laid out as huggingface_hub leaves a download: the
    content in ``blobs/<sha256>``, linked from ``snapshots/<revision>/<filename>``."""
    repo = _hf_repo_dir(cache, repo_id)
    rev = revision or hashlib.sha1(repo_id.encode()).hexdigest()
    (repo / "refs").mkdir(parents=True, exist_ok=True)
    (repo / "refs" / "main").write_text(rev)
    blob = repo / "blobs" / hashlib.sha256(data).hexdigest()
    blob.parent.mkdir(parents=True, exist_ok=True)
    blob.write_bytes(data)
    snap = repo / "snapshots" / rev / filename
    snap.parent.mkdir(parents=True, exist_ok=True)
    if snap.is_symlink() or snap.exists():
        snap.unlink()
    snap.symlink_to(os.path.relpath(blob, snap.parent))
    return snap


def open_clip_shapes(model_name: str) -> dict[str, tuple[int, ...]]:
    """Key -> shape of open_clip ``model_name``'s state dict (built on the meta device)."""
    import open_clip

    with torch.device("meta"):
        model = open_clip.create_model(model_name, pretrained=None, device="meta")
    return {k: tuple(v.shape) for k, v in model.state_dict().items()}


def write_open_clip_hf(
    cache: Path, model_name: str, pretrained: str, seed: int = 0, dtype: torch.dtype = torch.float32
) -> Path:
    """Seeded random weights of open_clip ``model_name`` where open_clip's download of
    ``pretrained`` puts them in the Hugging Face cache ``cache``; returns the snapshot path.

    ``dtype`` float16 for weights released in half precision (OpenAI's CLIP: its loader rounds
    every weight to fp16, so random fp32 values would not survive it)."""
    import open_clip
    from safetensors.torch import save

    cfg = open_clip.get_pretrained_cfg(model_name, pretrained) or {}
    repo_id = str(cfg.get("hf_hub", "")).rstrip("/")
    if not repo_id:
        raise ValueError(f"open_clip serves {model_name}/{pretrained} by URL, not from the Hugging Face hub")
    state = _fill(open_clip_shapes(model_name), seed)
    for key in ("logit_scale", "logit_bias"):
        if key in state:
            state[key] = torch.zeros_like(state[key])
    state = {k: v.to(dtype) for k, v in state.items()}
    return write_hf_file(cache, repo_id, "open_clip_model.safetensors", save(state))


SIGLIP_TOKENIZER_WORDS = (
    "a",
    "an",
    "the",
    "of",
    "in",
    "on",
    "photo",
    "picture",
    "chair",
    "bed",
    "sofa",
    "couch",
    "toilet",
    "tv",
    "television",
    "plant",
    "table",
    "door",
    "kitchen",
    "bathroom",
    "bedroom",
    "living",
    "room",
    "lamp",
    "sink",
    "window",
    "wall",
    "floor",
    "red",
    "wooden",
    "small",
    "big",
)
"""Vocabulary of the word-level stand-in for SigLIP's tokenizer (with ``<pad>``, ``</s>``, ``<unk>``)."""


def write_siglip_tokenizer(cache: Path, repo_id: str = "timm/ViT-B-16-SigLIP") -> Path:
    """Tokenizer files of ``repo_id`` in the Hugging Face cache: a word-level ``tokenizer.json``
    (lower-cased, split on spaces and punctuation, ``</s>`` appended) and its config."""
    from tokenizers import Tokenizer, normalizers, pre_tokenizers, processors
    from tokenizers.models import WordLevel

    vocab = {w: i for i, w in enumerate(("<pad>", "</s>", "<unk>", *SIGLIP_TOKENIZER_WORDS))}
    tok = Tokenizer(WordLevel(vocab, unk_token="<unk>"))
    tok.normalizer = normalizers.Lowercase()
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    tok.post_processor = processors.TemplateProcessing(single="$A </s>", special_tokens=[("</s>", 1)])
    config = {
        "tokenizer_class": "PreTrainedTokenizerFast",
        "pad_token": "<pad>",
        "eos_token": "</s>",
        "unk_token": "<unk>",
        "model_max_length": 64,
    }
    write_hf_file(cache, repo_id, "tokenizer.json", tok.to_str().encode())
    # timm's model config, which transformers reads before the tokenizer config.
    write_hf_file(
        cache, repo_id, "config.json", json.dumps({"architecture": "vit_base_patch16_siglip_224"}).encode()
    )
    write_hf_file(
        cache,
        repo_id,
        "special_tokens_map.json",
        json.dumps({"pad_token": "<pad>", "eos_token": "</s>", "unk_token": "<unk>"}).encode(),
    )
    return write_hf_file(cache, repo_id, "tokenizer_config.json", json.dumps(config).encode())


def naradio_parts(path: Path, release: Any, seed: int = 0) -> Any:
    """NA-RADIO's parts from the RADIO checkpoint ``path`` (read through r2f's loader, checked
    against ``release``), with a tiny seeded open_clip text tower of the head's output width and
    open_clip's bundled CLIP tokenizer in place of SigLIP's (a multi-GB download)."""
    import open_clip

    from r2f.perception.naradio import NARadioModel
    from r2f.perception.radio_model import AdaptorMlp, build_backbone, build_conditioner, read_checkpoint
    from r2f.testing.clip import tiny_open_clip

    ckpt = read_checkpoint(path, release)
    head = AdaptorMlp.from_state(ckpt.head_state("siglip"), str(path))
    return NARadioModel(
        conditioner=build_conditioner(ckpt),
        backbone=build_backbone(ckpt, release),
        head=head,
        text=tiny_open_clip(embed_dim=int(head(torch.zeros(1, release.embed_dim)).shape[-1]), seed=seed),
        tokenizer=open_clip.get_tokenizer("ViT-B-16"),
    )


def tiny_naradio_model(folder: Path, seed: int = 0) -> Any:
    """:func:`naradio_parts` of a tiny checkpoint written to ``folder`` (:func:`tiny_radio_layout`:
    32 wide, 2 blocks, SigLIP head to 24)."""
    path = write_radio_checkpoint(Path(folder) / "tiny-radio.pth.tar", tiny_radio_layout(), seed=seed)
    return naradio_parts(path, TINY_RELEASE, seed)


def _tiny_release() -> Any:
    from r2f.perception.radio_model import RadioRelease

    layout = tiny_radio_layout()
    return RadioRelease("tiny", "https://example.invalid/tiny-radio.pth.tar", layout.embed_dim, 2)


TINY_RELEASE = _tiny_release()
"""The release :func:`read_checkpoint` checks a :func:`tiny_radio_layout` file against."""
