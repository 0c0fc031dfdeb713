"""Dense-encoder benchmark: ms per 640x480 frame, label encoder beside the ViT encoders.

Timed (median of ``--repeats`` frames after ``--warmup``), the ViT encoders on
the real library classes with random weights (no weights are downloaded), the
label encoder with the real all-MiniLM-L6-v2 text model (its per-frame cost is
the id -> embedding lookup and patch pooling; the text model only runs for ids
not seen before):

* ``label``: a synthetic 640x480 semantic frame with ~40 instance ids
  (walls, floor, furniture blocks), 16 px patches -> (30, 40, 384).
* ``naradio-b``: NA-RADIO on a seeded RADIO v2.5-B checkpoint in the published
  layout (:func:`r2f.testing.radio.write_radio_checkpoint`, read by r2f's
  loader: timm ViT-B/16 blocks, 8 prefix tokens, last block with neighbourhood
  attention, the 768 -> 1152 SigLIP head on every patch) at the frame's own
  480x640 (30x40 patches, aspect kept: the paper's input).
* ``naclip-b16``: NACLIP on open_clip's ``ViT-B-16`` (``create_model(...,
  pretrained=None)``) at each height of ``--clip-heights`` (aspect kept:
  448 -> 448x592, 480 -> 480x640).

Device: CPU unless ``--device cuda`` (then fp16 autocast, batch 1). The GPU
command (RADIO-B fp16, batch 1, 640x480; the paper's robot runs at 25 Hz on a
laptop RTX 4070)::

    python -m benchmarks.encoders --device cuda --repeats 50 --warmup 10 --clip-heights --json

Run: ``python -m benchmarks.encoders [--repeats 3] [--json]``; with ``--json``
the last line is a JSON object of the results.
"""

from __future__ import annotations

import argparse
import json
import logging
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from r2f.perception._torch_utils import parameter_count
from r2f.perception.label import LabelEncoder
from r2f.perception.naclip import NAClipConfig, NAClipEncoder, random_open_clip
from r2f.perception.naradio import NARadioConfig, NARadioEncoder
from r2f.perception.radio_model import RADIO_RELEASES
from r2f.testing.radio import naradio_parts, write_radio_checkpoint
from r2f.types import CameraIntrinsics, Observation

log = logging.getLogger(__name__)

H, W = 480, 640


def synthetic_frame(seed: int = 0) -> Observation:
    """A 640x480 frame: wall/floor/ceiling ids plus ~36 rectangular furniture instances."""
    rng = np.random.default_rng(seed)
    sem = np.zeros((H, W), np.int32)  # wall
    sem[: H // 6] = 2  # ceiling
    sem[H // 2 :] = 1  # floor
    for i in range(36):
        y, x = rng.integers(0, H - 40), rng.integers(0, W - 40)
        hh, ww = rng.integers(20, 160), rng.integers(20, 200)
        sem[y : y + hh, x : x + ww] = 3 + i
    sem[:30, :50] = -1
    return Observation(
        rgb=rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
        depth=np.full((H, W), 2.0, np.float32),
        pose=np.eye(4),
        intrinsics=CameraIntrinsics.from_hfov(W, H, 79.0),
        agent_position=np.zeros(3),
        agent_yaw=0.0,
        semantic=sem,
    )


CATEGORIES = ["Wall", "Floor", "Ceiling"] + [
    t
    for t in (
        "Chair",
        "ArmChair",
        "Sofa",
        "Bed",
        "Toilet",
        "HousePlant",
        "Television",
        "DiningTable",
        "SideTable",
        "Dresser",
        "Painting",
        "FloorLamp",
    )
    for _ in range(3)
]


def _time(f: Callable[[], object], repeats: int, warmup: int, cuda: bool) -> dict[str, Any]:
    """Wall-clock median/min/max ms per call, and process CPU ms per call (all threads).

    On a shared machine the wall clock includes waiting for other processes;
    ``cpu_ms`` (``time.process_time``) is the work this process did.
    """
    for _ in range(warmup):
        f()
    ts = []
    c0 = time.process_time()
    for _ in range(repeats):
        if cuda:
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        f()
        if cuda:
            torch.cuda.synchronize()
        ts.append((time.perf_counter() - t0) * 1e3)
    cpu = (time.process_time() - c0) * 1e3 / repeats
    return {
        "median_ms": float(np.median(ts)),
        "min_ms": float(np.min(ts)),
        "max_ms": float(np.max(ts)),
        "cpu_ms": float(cpu),
    }


def _loadavg() -> float | None:
    try:
        import os

        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def run(args: argparse.Namespace) -> dict[str, Any]:
    obs = synthetic_frame()
    cuda = args.device == "cuda"
    out: dict[str, Any] = {
        "frame": f"{W}x{H}",
        "device": args.device if not cuda else torch.cuda.get_device_name(),
        "cpu": platform.processor() or platform.machine(),
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "load_avg_1min": _loadavg(),
        "results": {},
    }
    res = out["results"]

    if not args.skip_label:
        cats = {i: CATEGORIES[i % len(CATEGORIES)] for i in range(64)}
        enc = LabelEncoder(category_of=cats)
        r = _time(lambda: enc.encode_image(obs), args.repeats * 20, 3, False)
        r["grid"] = list(enc.encode_image(obs).features.shape)
        res["label"] = r
        log.info("label       %7.2f ms/frame (cpu %.2f)  grid %s", r["median_ms"], r["cpu_ms"], r["grid"])

    if not args.skip_radio:
        with tempfile.TemporaryDirectory() as tmp:
            ckpt = write_radio_checkpoint(Path(tmp) / "radio-v2.5-b_half.pth.tar", seed=0)
            model_r = naradio_parts(ckpt, RADIO_RELEASES["radio_v2.5-b"])
        enc_r = NARadioEncoder(NARadioConfig(device=args.device, fp16=True), model=model_r)
        r = _time(lambda: enc_r.encode_image(obs), args.repeats, args.warmup, cuda)
        r.update(
            input=f"{W}x{H}",
            grid=list(enc_r.encode_image(obs).features.shape),
            params_m=round((parameter_count(model_r.backbone) + parameter_count(model_r.head)) / 1e6, 1),
            model="RADIO v2.5-B checkpoint layout, random weights",
        )
        res["naradio-b"] = r
        log.info("naradio-b   %7.1f ms/frame (cpu %.1f)  input %s", r["median_ms"], r["cpu_ms"], r["input"])
        del enc_r, model_r

    for h in args.clip_heights:
        cfg = NAClipConfig(device=args.device, input_height=h, fp16=True)
        model, tokenizer = random_open_clip(cfg)
        enc_c = NAClipEncoder(cfg, model=model, tokenizer=tokenizer)
        size = enc_c.input_size(H, W)
        r = _time(partial(enc_c.encode_image, obs), args.repeats, args.warmup, cuda)
        r.update(
            input=f"{size[1]}x{size[0]}",
            params_m=round(parameter_count(model.visual) / 1e6, 1),
            model="open_clip ViT-B-16, random weights",
        )
        res[f"naclip-b16@{size[0]}"] = r
        log.info("naclip-b16  %7.1f ms/frame (cpu %.1f)  input %s", r["median_ms"], r["cpu_ms"], r["input"])
        del enc_c, model
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="timed frames per ViT (label: 20x)")
    ap.add_argument("--warmup", type=int, default=1, help="untimed frames first")
    ap.add_argument("--clip-heights", type=int, nargs="*", default=[448], help="NACLIP input heights")
    ap.add_argument("--skip-radio", action="store_true", help="skip NA-RADIO-B")
    ap.add_argument("--skip-label", action="store_true", help="skip the label encoder")
    ap.add_argument("--device", default="cpu", help="cpu or cuda")
    ap.add_argument("--json", action="store_true", help="print the results as JSON on the last line")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    out = run(args)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
