"""RADIO v2.5 built from its published checkpoint, without running any code from a cache.

RADIO's torch hub entry point (``hubconf.py`` of NVlabs/RADIO) unpickles the
checkpoint, builds the timm ViT named by ``args.model``, replaces its patch
embedding by RADIO's patch generator and attaches adaptor heads. r2f reads the
same ``.pth.tar`` file with ``torch.load(weights_only=True)``, where unpickling
may only rebuild tensors, containers and ``argparse.Namespace`` (no code runs),
and builds the same network from it:

* input: ``(x - norm_mean) / norm_std`` of a [0, 1] image, with the
  ``input_conditioner.*`` buffers of the checkpoint;
* patches: each 16x16 patch flattened as (channel, row, col) and projected by
  ``base_model.patch_generator.embedder`` (a bias-free linear map), plus a
  positional embedding read from a learned square grid (128 x 128 cells for
  ``cpe_max_size`` 2048): resized bilinearly to a square of the input's longer
  side in patches, then its top-left ``rows x cols`` window;
* prefix tokens (``cls_token.token``: one summary token per distinct teacher
  name plus registers) in front of the patch tokens;
* the timm blocks of ``args.model`` (built by timm, weights from
  ``base_model.blocks.*``) and, when ``args.model_norm``, the final norm;
* adaptor heads: ``_heads.<teacher index or name>.*`` in RADIO's version-2 MLP
  layout (``fc1``, residual ``blocks``, ``final``).

The SigLIP text tower comes from open_clip (``args.teachers`` names the model
and pretrained tag) with weights read from the Hugging Face cache
(``weights_only`` or safetensors) and open_clip's tokenizer for the model.
Failures name the file and the fix (:class:`RadioCheckpointError`).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from r2f.perception.base import WeightsUnavailableError

RADIO_CODE_COMMIT = "c0f37017930e9dda53f93424cf4bf39fc51f287e"
"""Commit of NVlabs/RADIO whose ``radio/common.py`` (download URLs, patch size) and ``hubconf.py``
(checkpoint layout) this module follows. Its code is read, never run."""


@dataclass(frozen=True)
class RadioRelease:
    """One published RADIO checkpoint."""

    version: str
    """Version string of RADIO's hub entry point ("radio_v2.5-b")."""
    url: str
    """Download URL (``RESOURCE_MAP`` in RADIO's ``radio/common.py``)."""
    embed_dim: int
    """Token width C of the backbone."""
    depth: int
    """Transformer blocks."""
    patch_size: int = 16

    @property
    def file_name(self) -> str:
        """The name torch hub stores the download under (last path component of the URL)."""
        return self.url.split("?")[0].rsplit("/", 1)[-1]


RADIO_RELEASES: dict[str, RadioRelease] = {
    r.version: r
    for r in (
        RadioRelease(
            "radio_v2.5-b",
            "https://huggingface.co/nvidia/RADIO/resolve/main/radio-v2.5-b_half.pth.tar?download=true",
            embed_dim=768,
            depth=12,
        ),
        RadioRelease(
            "radio_v2.5-l",
            "https://huggingface.co/nvidia/RADIO/resolve/main/radio-v2.5-l_half.pth.tar?download=true",
            embed_dim=1024,
            depth=24,
        ),
    )
}
"""The RADIO versions r2f loads (ViT-B/16 and ViT-L/16 backbones)."""


class RadioCheckpointError(WeightsUnavailableError):
    """A RADIO checkpoint that cannot be used; the message names the file and the fix."""


def _refetch(release: RadioRelease) -> str:
    return f"fix: delete it and run `r2f weights fetch naradio` (downloads {release.url.split('?')[0]})"


@dataclass
class RadioCheckpoint:
    """The parts of a RADIO checkpoint r2f reads."""

    path: Path
    args: argparse.Namespace
    """Training arguments: ``model``, ``model_kwargs``, ``cpe_max_size``, ``teachers``, ..."""
    state: dict[str, Tensor]
    """``state_dict_ema`` when present (as RADIO's hub code prefers it), else ``state_dict``."""

    def teacher_index(self, name: str) -> int:
        """Index of teacher ``name`` in ``args.teachers`` (its adaptor head's key)."""
        for i, t in enumerate(self.args.teachers):
            if t.get("name") == name:
                return i
        names = [t.get("name") for t in self.args.teachers]
        raise RadioCheckpointError(
            f"RADIO checkpoint {self.path} has no '{name}' adaptor (its teachers: {names}); "
            "fix: use a RADIO v2.5 checkpoint trained with the SigLIP teacher (radio_v2.5-b or -l) "
            "or choose another adaptor."
        )

    def prefixed(self, prefix: str) -> dict[str, Tensor]:
        """Entries under ``prefix``, with the prefix removed."""
        return {k[len(prefix) :]: v for k, v in self.state.items() if k.startswith(prefix)}

    def head_state(self, name: str) -> dict[str, Tensor]:
        """The summary head of adaptor ``name`` (stored under its teacher index or its name)."""
        idx = self.teacher_index(name)
        state = self.prefixed(f"_heads.{idx}.") or self.prefixed(f"_heads.{name}.")
        if not state:
            raise RadioCheckpointError(
                f"RADIO checkpoint {self.path} lists the '{name}' teacher but holds no weights for "
                f"its adaptor head (_heads.{idx}.* or _heads.{name}.*); the file is incomplete: "
                + _refetch_any()
            )
        return state


def _refetch_any() -> str:
    return "fix: delete it and run `r2f weights fetch naradio`."


def _safe_load(path: Path) -> Any:
    """``torch.load`` that rebuilds tensors, containers and ``argparse.Namespace`` only."""
    with torch.serialization.safe_globals([argparse.Namespace]):
        return torch.load(path, map_location="cpu", weights_only=True, mmap=True)


def read_checkpoint(path: Path, release: RadioRelease) -> RadioCheckpoint:
    """Read and check a RADIO checkpoint of ``release`` (no code from the file runs).

    Raises:
        RadioCheckpointError: unreadable or truncated, not a RADIO checkpoint, or the
            backbone of another version; the message names the file and the fix.
    """
    path = Path(path)
    try:
        chk = _safe_load(path)
    except FileNotFoundError:
        raise RadioCheckpointError(f"RADIO checkpoint {path} does not exist; {_refetch(release)}") from None
    except Exception as e:  # zip, pickle and storage errors of a damaged file
        reason = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        if "Unsupported global" in str(e) or "weights_only" in str(e):
            raise RadioCheckpointError(
                f"RADIO checkpoint {path} pickles objects beyond tensors and argparse.Namespace, which "
                f"r2f does not unpickle (that could run code) ({reason}); {_refetch(release)}"
            ) from None
        raise RadioCheckpointError(
            f"RADIO checkpoint {path} is truncated or corrupt ({reason}); {_refetch(release)}"
        ) from None
    if not isinstance(chk, dict) or "args" not in chk or not ({"state_dict", "state_dict_ema"} & set(chk)):
        keys = sorted(chk)[:8] if isinstance(chk, dict) else type(chk).__name__
        raise RadioCheckpointError(
            f"{path} is not a RADIO checkpoint (expected 'args' and 'state_dict'; found {keys}); "
            f"{_refetch(release)}"
        )
    state = chk.get("state_dict_ema") or chk["state_dict"]
    state = {(k[7:] if k.startswith("module.") else k): v for k, v in state.items()}
    ckpt = RadioCheckpoint(path, chk["args"], state)
    embedder = state.get("base_model.patch_generator.embedder.weight")
    depth = len({k.split(".")[2] for k in state if k.startswith("base_model.blocks.")})
    if embedder is None:
        raise RadioCheckpointError(
            f"{path} holds no RADIO patch generator (base_model.patch_generator.embedder.weight): "
            f"not a RADIO v2.5 checkpoint; {_refetch(release)}"
        )
    width = int(embedder.shape[0])
    if (width, depth) != (release.embed_dim, release.depth):
        others = [r.version for r in RADIO_RELEASES.values() if (r.embed_dim, r.depth) == (width, depth)]
        what = f"{others[0]}'s" if others else "another version's"
        raise RadioCheckpointError(
            f"RADIO checkpoint {path} has {what} backbone ({width} wide, {depth} blocks), not "
            f"{release.version}'s ({release.embed_dim} wide, {release.depth} blocks); fix: set the "
            f"RADIO version to match the file, or delete it and run `r2f weights fetch naradio`."
        )
    if any(".parametrizations." in k for k in state):
        raise RadioCheckpointError(
            f"RADIO checkpoint {path} stores spectrally reparametrised weights, which r2f does not "
            f"rebuild; {_refetch(release)}"
        )
    return ckpt


class InputConditioner(nn.Module):
    """``(x - mean) / std`` per channel; (B, 3, H, W) [0, 1] images -> network input."""

    def __init__(self, mean: Tensor, std: Tensor) -> None:
        super().__init__()
        self.mean: Tensor
        self.std: Tensor
        self.register_buffer("mean", mean.float().reshape(1, 3, 1, 1).clone())
        self.register_buffer("std", std.float().reshape(1, 3, 1, 1).clone())

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std


class RadioBackbone(nn.Module):
    """RADIO's ViT: patch embedding, cropped positional grid, prefix tokens, timm blocks.

    Input (B, 3, H, W) normalised images, sides multiples of ``patch_size``; output
    (B, num_prefix_tokens + rows * cols, C) tokens, prefix first, patches row-major.
    """

    def __init__(
        self,
        blocks: nn.Sequential | nn.ModuleList,
        norm: nn.Module,
        embed_dim: int,
        patch_size: int,
        pos_grid: int,
        num_prefix_tokens: int,
        interpolate_grid: bool,
        patch_bias: bool = False,
        normalize_patches: bool = False,
    ) -> None:
        super().__init__()
        self.patch_size = patch_size
        self.embed_dim = embed_dim
        self.pos_grid = pos_grid
        self.num_prefix_tokens = num_prefix_tokens
        self.interpolate_grid = interpolate_grid
        """RADIO's "CPE" mode: the grid is resized to the input's longer side before cropping."""
        self.embedder = nn.Linear(3 * patch_size * patch_size, embed_dim, bias=patch_bias)
        self.pos_embed = nn.Parameter(torch.zeros(1, pos_grid * pos_grid, embed_dim))
        self.prefix = nn.Parameter(torch.zeros(num_prefix_tokens, embed_dim))
        self.patch_norm: nn.Module = nn.LayerNorm(embed_dim) if normalize_patches else nn.Identity()
        self.blocks = blocks
        self.norm = norm

    def positions(self, rows: int, cols: int) -> Tensor:
        """Positional embeddings (1, rows * cols, C) of a rows x cols patch grid."""
        g = self.pos_grid
        if (rows, cols) == (g, g):
            return self.pos_embed
        pos = self.pos_embed.reshape(1, g, g, -1).permute(0, 3, 1, 2)
        if self.interpolate_grid:
            side = max(rows, cols)
            pos = F.interpolate(pos.float(), size=(side, side), mode="bilinear", align_corners=False)
        pos = pos[..., :rows, :cols]
        if tuple(pos.shape[-2:]) != (rows, cols):
            pos = F.interpolate(pos.float(), size=(rows, cols), mode="bilinear", align_corners=False)
        return pos.to(self.pos_embed.dtype).flatten(2).transpose(1, 2)

    def forward(self, x: Tensor) -> Tensor:
        p = self.patch_size
        rows, cols = x.shape[-2] // p, x.shape[-1] // p
        patches = F.unfold(x, kernel_size=p, stride=p).transpose(1, 2)  # (B, rows*cols, 3*p*p)
        tokens = self.embedder(patches) + self.positions(rows, cols)
        prefix = self.prefix.unsqueeze(0).expand(x.shape[0], -1, -1)
        tokens = self.patch_norm(torch.cat([prefix, tokens], dim=1))
        for block in self.blocks:
            tokens = block(tokens)
        return self.norm(tokens)


class AdaptorMlp(nn.Module):
    """RADIO's version-2 adaptor MLP: ``fc1``, residual ``blocks`` [LayerNorm, GELU, Linear] and
    ``final`` [LayerNorm, GELU, Linear]; (..., in_dim) -> (..., out_dim)."""

    def __init__(self, in_dim: int, hidden_dim: int, out_dim: int, num_inner: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(in_dim, hidden_dim)
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.LayerNorm(hidden_dim), nn.GELU(), nn.Linear(hidden_dim, hidden_dim))
            for _ in range(num_inner)
        )
        self.final = nn.Sequential(nn.LayerNorm(hidden_dim), nn.GELU(), nn.Linear(hidden_dim, out_dim))

    def forward(self, x: Tensor) -> Tensor:
        x = self.fc1(x)
        for block in self.blocks:
            x = x + block(x)
        return self.final(x)

    @classmethod
    def from_state(cls, state: dict[str, Tensor], where: str) -> AdaptorMlp:
        """The MLP whose sizes and weights ``state`` holds (``fc1.weight`` ... ``final.2.bias``)."""
        try:
            hidden, in_dim = state["fc1.weight"].shape
            out_dim = state["final.2.weight"].shape[0]
        except KeyError as e:
            raise RadioCheckpointError(
                f"{where} is not in RADIO's version-2 MLP layout (no {e.args[0]}); {_refetch_any()}"
            ) from None
        num_inner = len({k.split(".")[1] for k in state if k.startswith("blocks.")})
        mlp = cls(int(in_dim), int(hidden), int(out_dim), num_inner)
        _load_exactly(mlp, state, where)
        return mlp.float()


def _load_exactly(module: nn.Module, state: dict[str, Tensor], where: str) -> None:
    """Copy ``state`` into ``module``, refusing missing, extra or misshapen entries."""
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    bad = sorted(k for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape))
    if missing or bad:
        detail = "; ".join(
            x
            for x in (
                f"missing {missing[:4]}{' ...' if len(missing) > 4 else ''}" if missing else "",
                f"shape of {bad[:4]}" if bad else "",
            )
            if x
        )
        raise RadioCheckpointError(
            f"{where} does not match the network it should fill ({detail}); {_refetch_any()}"
        )
    module.load_state_dict({k: state[k] for k in own}, strict=True)


def _timm_vit(args: argparse.Namespace) -> Any:
    """The timm ViT named by ``args.model`` with ``args.model_kwargs``, weights not initialised."""
    import timm

    kwargs = dict(getattr(args, "model_kwargs", None) or {})
    kwargs.pop("weight_init", None)
    try:
        vit = timm.create_model(args.model, pretrained=False, num_classes=0, weight_init="skip", **kwargs)
    except Exception as e:  # an unknown model name or argument
        raise RadioCheckpointError(
            f"timm cannot build the RADIO backbone {args.model!r} ({type(e).__name__}: {e}); "
            "fix: reinstall the pinned timm with ./scripts/setup.sh."
        ) from None
    return vit


def build_backbone(ckpt: RadioCheckpoint, release: RadioRelease) -> RadioBackbone:
    """The RADIO backbone of ``ckpt``, weights loaded, in eval mode (float32)."""
    args = ckpt.args
    gen = ckpt.prefixed("base_model.patch_generator.")
    vit = _timm_vit(args)
    p = release.patch_size
    tokens = gen.get("cls_token.token")  # one per distinct teacher, then the registers
    if tokens is None:
        raise RadioCheckpointError(f"{ckpt.path} has no prefix tokens (cls_token.token); {_refetch_any()}")
    pos = gen["pos_embed"]
    grid = math.isqrt(pos.shape[1])
    max_size = getattr(args, "cpe_max_size", None)
    timm_size = tuple(getattr(vit.patch_embed, "img_size", (grid * p, grid * p)))
    interpolate_grid = max_size is not None and (grid * p, grid * p) != timm_size
    backbone = RadioBackbone(
        blocks=vit.blocks,
        norm=vit.norm if getattr(args, "model_norm", False) else nn.Identity(),
        embed_dim=release.embed_dim,
        patch_size=p,
        pos_grid=grid,
        num_prefix_tokens=int(tokens.shape[0]),
        interpolate_grid=interpolate_grid,
        patch_bias="embedder.bias" in gen,
        normalize_patches="patch_normalizer.weight" in gen,
    )
    state = {
        "embedder.weight": gen["embedder.weight"],
        "pos_embed": pos,
        "prefix": tokens,
        **{f"blocks.{k}": v for k, v in ckpt.prefixed("base_model.blocks.").items()},
    }
    if "embedder.bias" in gen:
        state["embedder.bias"] = gen["embedder.bias"]
    for k in ("weight", "bias"):
        if f"patch_normalizer.{k}" in gen:
            state[f"patch_norm.{k}"] = gen[f"patch_normalizer.{k}"]
        if getattr(args, "model_norm", False):
            state[f"norm.{k}"] = ckpt.state[f"base_model.norm.{k}"]
    _load_exactly(backbone, state, f"the backbone in {ckpt.path}")
    return backbone.float().eval()


def build_conditioner(ckpt: RadioCheckpoint) -> InputConditioner:
    """The input normalisation stored with the checkpoint."""
    cond = ckpt.prefixed("input_conditioner.")
    if {"norm_mean", "norm_std"} - set(cond):
        raise RadioCheckpointError(
            f"{ckpt.path} holds no input normalisation (input_conditioner.norm_mean / norm_std); "
            + _refetch_any()
        )
    return InputConditioner(cond["norm_mean"], cond["norm_std"])


def text_tower_spec(ckpt: RadioCheckpoint, adaptor: str) -> tuple[str, str]:
    """(open_clip model name, pretrained tag) of adaptor ``adaptor``'s teacher."""
    t = ckpt.args.teachers[ckpt.teacher_index(adaptor)]
    if t.get("type") != "open_clip" or "model" not in t:
        raise RadioCheckpointError(
            f"the '{adaptor}' teacher of {ckpt.path} is not an open_clip model ({t.get('type')!r}); "
            "it has no text tower. Fix: use the 'siglip' adaptor of RADIO v2.5."
        )
    return str(t["model"]), str(t.get("pretrained", ""))


def load_text_tower(model_name: str, weight_file: Path) -> nn.Module:
    """open_clip's ``model_name`` with weights from ``weight_file`` (safetensors, or a torch file
    read ``weights_only``), its image tower dropped; eval mode."""
    import open_clip

    try:
        model = open_clip.create_model(model_name, pretrained=str(weight_file), weights_only=True)
    except Exception as e:  # damaged or foreign weight files
        raise WeightsUnavailableError(
            f"the {model_name} text tower in {weight_file} does not load ({type(e).__name__}: "
            f"{str(e).splitlines()[0] if str(e) else ''}); fix: delete it and run "
            "`r2f weights fetch naradio`."
        ) from None
    model.visual = None  # only texts are encoded with it
    return model.eval()


def manifest(state: dict[str, Tensor]) -> dict[str, list[int]]:
    """Key -> shape of every tensor in a state dict (what ``r2f weights check`` compares)."""
    return {k: list(v.shape) for k, v in sorted(state.items())}


def expected_backbone_manifest(ckpt: RadioCheckpoint, release: RadioRelease) -> dict[str, list[int]]:
    """Key -> shape the checkpoint must hold for ``release``: the timm blocks of ``args.model``
    (read from timm on the meta device, no weights made), the patch generator, the input
    normalisation and the SigLIP head's input and output widths."""
    with torch.device("meta"):
        vit = _timm_vit(ckpt.args)
    c, p = release.embed_dim, release.patch_size
    out = {f"base_model.blocks.{k}": list(v.shape) for k, v in vit.blocks.state_dict().items()}
    out["base_model.patch_generator.embedder.weight"] = [c, 3 * p * p]
    out["input_conditioner.norm_mean"] = [3, 1, 1]
    out["input_conditioner.norm_std"] = [3, 1, 1]
    return out


def check_manifest(ckpt: RadioCheckpoint, release: RadioRelease, adaptor: str) -> list[str]:
    """Problems of ``ckpt``'s keys and shapes against :func:`expected_backbone_manifest` and the
    ``adaptor`` head (input width C, output width 1152 for SigLIP); empty when it matches."""
    got = manifest(ckpt.state)
    problems = []
    for key, shape in expected_backbone_manifest(ckpt, release).items():
        if key not in got:
            problems.append(f"missing {key}")
        elif got[key] != shape:
            problems.append(f"{key} has shape {got[key]}, expected {shape}")
    try:
        head = ckpt.head_state(adaptor)
        if list(head["fc1.weight"].shape[1:]) != [release.embed_dim]:
            problems.append(
                f"{adaptor} head input width {list(head['fc1.weight'].shape)[1:]} != {release.embed_dim}"
            )
        if adaptor == "siglip" and head["final.2.weight"].shape[0] != SIGLIP_DIM:
            problems.append(f"{adaptor} head output width {head['final.2.weight'].shape[0]} != {SIGLIP_DIM}")
    except (RadioCheckpointError, KeyError) as e:
        problems.append(str(e).split(";")[0])
    return problems


SIGLIP_DIM = 1152
"""Embedding width of open_clip's ViT-SO400M-14-SigLIP-384, RADIO v2.5's SigLIP teacher."""
