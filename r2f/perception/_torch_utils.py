"""Small torch helpers shared by the ViT encoders."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor


def pick_device(device: str | None) -> torch.device:
    """``device`` as a torch device; ``None`` = CUDA when available, else CPU."""
    if device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def rgb_to_tensor(rgb: NDArray[np.uint8], size: tuple[int, int], device: torch.device) -> Tensor:
    """(H, W, 3) uint8 image -> (1, 3, size[0], size[1]) float32 in [0, 1] (bilinear, antialiased)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got {rgb.shape}")
    x = torch.from_numpy(np.ascontiguousarray(rgb)).to(device).permute(2, 0, 1).unsqueeze(0)
    x = x.float().div_(255.0)
    if tuple(x.shape[-2:]) != tuple(size):
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=True).clamp_(0.0, 1.0)
    return x


@contextlib.contextmanager
def maybe_autocast(device: torch.device, fp16: bool) -> Iterator[None]:
    """fp16 autocast on CUDA when ``fp16``; a no-op elsewhere."""
    if fp16 and device.type == "cuda":
        with torch.autocast("cuda", dtype=torch.float16):
            yield
    else:
        yield
