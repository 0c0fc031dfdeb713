"""Small torch helpers shared by the ViT encoders: devices, input sizes, positional grids, and
the base class of the patch encoders."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor

from r2f.perception.base import DenseEncoder, EncoderThresholds


def pick_device(device: str | None) -> torch.device:
    """``device`` as a torch device; ``None`` = CUDA when available, else CPU."""
    if device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def rgb_to_tensor(
    rgb: NDArray[np.uint8], size: tuple[int, int], device: torch.device, antialias: bool = True
) -> Tensor:
    """(H, W, 3) uint8 image -> (1, 3, size[0], size[1]) float32 in [0, 1] (bilinear)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got {rgb.shape}")
    x = torch.from_numpy(np.ascontiguousarray(rgb)).to(device).permute(2, 0, 1).unsqueeze(0)
    x = x.float().div_(255.0)
    if tuple(x.shape[-2:]) != tuple(size):
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=antialias).clamp_(
            0.0, 1.0
        )
    return x


@contextlib.contextmanager
def maybe_autocast(device: torch.device, fp16: bool) -> Iterator[None]:
    """fp16 autocast on CUDA when ``fp16``; a no-op elsewhere."""
    if fp16 and device.type == "cuda":
        with torch.autocast("cuda", dtype=torch.float16):
            yield
    else:
        yield


def input_size_for(height: int, width: int, patch_size: int, target_height: int | None) -> tuple[int, int]:
    """Network input (H', W'), multiples of ``patch_size``, keeping the aspect ratio of H x W.

    ``target_height`` None keeps the image's own height (rounded to the patch
    size); the width follows the aspect ratio, rounded to the patch size.
    """
    if height <= 0 or width <= 0:
        raise ValueError(f"image size must be positive, got {height}x{width}")
    th = height if target_height is None else target_height
    rows = max(1, round(th / patch_size))
    cols = max(1, round(width * (rows * patch_size) / height / patch_size))
    return rows * patch_size, cols * patch_size


def interpolate_pos_embed(pos: Tensor, base_rows: int, base_cols: int, rows: int, cols: int) -> Tensor:
    """Resize a (base_rows * base_cols, C) row-major positional grid to (rows * cols, C).

    Bicubic, with the scale factors ``(rows + 0.1) / base_rows`` and ``(cols + 0.1) / base_cols``
    used as given (not recomputed from the sizes), as NACLIP's reference code resamples CLIP's
    grid; the 0.1 makes the output sizes come out as ``rows`` and ``cols``.
    """
    if (rows, cols) == (base_rows, base_cols):
        return pos
    c = pos.shape[-1]
    grid = pos.reshape(1, base_rows, base_cols, c).permute(0, 3, 1, 2)
    scale = ((rows + 0.1) / base_rows, (cols + 0.1) / base_cols)
    grid = F.interpolate(
        grid.float(), scale_factor=scale, mode="bicubic", align_corners=False, recompute_scale_factor=False
    )
    return grid.permute(0, 2, 3, 1).reshape(rows * cols, c).to(pos.dtype)


def parameter_count(module: torch.nn.Module) -> int:
    """Number of parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


class ViTPatchEncoder(DenseEncoder):
    """What the ViT patch encoders (NACLIP, NA-RADIO) share: a feature dimension, thresholds
    and a patch size set by the subclass's constructor, and inputs sized to the patch grid
    (``config.input_height`` rows, or the image's own height, keeping the aspect ratio)."""

    patch_size: int
    _dim: int
    _thresholds: EncoderThresholds
    config: Any

    @property
    def dim(self) -> int:
        return self._dim

    @property
    def thresholds(self) -> EncoderThresholds:
        return self._thresholds

    def input_size(self, height: int, width: int) -> tuple[int, int]:
        """Network input (H', W') for an H x W frame: multiples of the patch size, same aspect."""
        return input_size_for(height, width, self.patch_size, self.config.input_height)
