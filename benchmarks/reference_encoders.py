"""NA-RADIO and NACLIP checked against the reference implementations, output for output.

    python -m benchmarks.reference_encoders --radio-repo DIR --r2f-authors-repo DIR \\
        --rayfronts-repo DIR [--naclip-repo DIR] [--json] [--work DIR] [--write-fixtures DIR]

For one seed it writes random-weight files in the published layouts into
temporary caches (:mod:`r2f.testing.radio`): RADIO v2.5-B's
``checkpoints/radio-v2.5-b_half.pth.tar`` in a torch hub cache, open_clip's
ViT-SO400M-14-SigLIP-384 weights and tokenizer files and ViT-B-16's ``openai`` weights (fp16,
as OpenAI released them) in a Hugging Face cache.
It points ``TORCH_HOME`` / ``HF_HUB_CACHE`` at them and loads the same files
through r2f's path (``make_encoder("naradio")``) and through each reference,
run from its checkout: RADIO's hub code (a copy of ``--radio-repo`` as the hub
cache's ``NVlabs_RADIO_main``), the R2F authors' ``FeatureExtractor`` and
RayFronts' ``NARadioEncoder`` (both on that hub code), and with ``--naclip-repo``
NACLIP's ``clip`` package (``reduced`` block, ``naclip`` attention, sigma 5) on the
same ViT-B-16 tensors. It compares dense
features, text embeddings and cosine maps on seeded 640x480 frames and a few
texts, fp32 on the CPU.

Which reference each preset follows, and why the others differ:

* ``authors_code`` follows the authors' extractor: frames squashed to 336x336
  (bilinear, no antialiasing), normalised once by RADIO's conditioner, sigma 7.
  Target: max abs difference <= 1e-4.
* RayFronts at its settings (frames used at their own size, RADIO normalising
  its [0, 1] input, the behaviour since RayFronts' normalisation fix 5efcfb7;
  before it the input reached RADIO unnormalised) is matched by ``paper`` on
  square frames. On 640x480 frames RayFronts builds its Gaussian window over a
  (W/16, H/16) grid while the tokens lie on an (H/16, W/16) grid, so its
  neighbourhoods are scrambled there; r2f uses the token grid, and the
  difference is reported, not matched.
* ``paper`` and ``ours`` keep the frame's aspect ratio at its own height
  (480x640, 30x40 patches) instead of the authors' 21x21 squash: their cosine
  maps, resampled to the frame, differ from the authors' through the input
  size alone (text embeddings agree).

* NACLIP is compared on the same network input (r2f's 448-row, aspect-kept
  resize) and raw texts; NACLIP's segmentation pipeline around the model (its
  own resize, 224-pixel sliding windows, 80 prompt templates per class) is not
  part of r2f.

It also checks the failure paths (a truncated checkpoint, one of another
version, one without the SigLIP adaptor): each must stop the run before any
episode with one error naming the file and the fix; and that r2f's download
URLs and repositories are those of RADIO's ``radio/common.py`` and open_clip.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import gc
import json
import os
import shutil
import sys
import tempfile
import time
import types
from pathlib import Path
from typing import Any

import numpy as np

TEXTS = ["chair", "a wooden bed", "toilet", "the tv in the living room"]
"""Texts compared (every word is in the stand-in tokenizer's vocabulary)."""

TARGET = 1e-4
"""Largest max abs difference accepted where a reference is followed."""


def frames(n: int, height: int, width: int, seed: int) -> list[np.ndarray]:
    """``n`` seeded (height, width, 3) uint8 frames: smooth colour fields with edges and noise."""
    import torch
    import torch.nn.functional as F

    gen = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(n):
        low = torch.rand(1, 3, 6, 8, generator=gen)
        img = F.interpolate(low, size=(height, width), mode="bicubic", align_corners=False)[0]
        img = img + 0.08 * torch.randn(3, height, width, generator=gen)
        r0, c0 = (int(v) for v in torch.randint(0, min(height, width) // 2, (2,), generator=gen))
        img[:, r0 : r0 + height // 3, c0 : c0 + width // 4] *= 0.4
        out.append((img.clamp(0, 1).permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))
    return out


def write_caches(root: Path, seed: int) -> tuple[Path, Path]:
    """(torch hub dir, Hugging Face cache) with the seeded RADIO-B, SigLIP and tokenizer files."""
    import torch

    from r2f.perception.naradio import SIGLIP_OPEN_CLIP_MODEL
    from r2f.perception.radio_model import RADIO_RELEASES
    from r2f.testing.radio import write_open_clip_hf, write_radio_checkpoint, write_siglip_tokenizer

    hub, hf = root / "torch" / "hub", root / "hf"
    done = root / f"written-seed-{seed}"  # a kept --work folder is reused (the SigLIP file takes minutes)
    if done.exists():
        return hub, hf
    write_radio_checkpoint(hub / "checkpoints" / RADIO_RELEASES["radio_v2.5-b"].file_name, seed=seed)
    write_open_clip_hf(hf, *SIGLIP_OPEN_CLIP_MODEL, seed=seed + 1)
    write_open_clip_hf(hf, "ViT-B-16", "openai", seed=seed + 2, dtype=torch.float16)  # OpenAI's are fp16
    write_siglip_tokenizer(hf)
    done.touch()
    return hub, hf


def _obs(rgb: np.ndarray) -> Any:
    from r2f.types import CameraIntrinsics, Observation

    h, w = rgb.shape[:2]
    return Observation(
        rgb=rgb,
        depth=np.full((h, w), 2.0, np.float32),
        pose=np.eye(4),
        intrinsics=CameraIntrinsics.from_hfov(w, h, 79.0),
        agent_position=np.zeros(3),
        agent_yaw=0.0,
    )


def r2f_outputs(frame_sets: dict[str, list[np.ndarray]]) -> dict[str, Any]:
    """r2f's features (per preset and frame set), text embeddings and plain backbone tokens."""
    import torch

    from r2f.perception.naradio import NARadioConfig, NARadioEncoder, load_naradio
    from r2f.perception.registry import make_encoder

    out: dict[str, Any] = {}
    base = load_naradio(NARadioConfig(device="cpu"))
    pristine = copy.deepcopy(base.backbone)
    x = torch.from_numpy(frame_sets["640x480"][0]).permute(2, 0, 1)[None].float() / 255
    with torch.inference_mode():
        out["backbone"] = pristine(base.conditioner(x)).numpy()
    for preset in ("authors_code", "paper", "ours"):
        cfg = NARadioConfig.preset(preset)
        cfg = NARadioConfig(**{**cfg.__dict__, "device": "cpu"})
        if preset == "authors_code":
            enc = make_encoder("naradio", config=cfg)  # the real path: files read from the caches
        else:
            parts = copy.copy(base)
            parts.backbone = copy.deepcopy(pristine)
            enc = NARadioEncoder(cfg, model=parts)
        for name, fs in frame_sets.items():
            out[f"{preset}/{name}"] = np.stack([enc.encode_image(_obs(f)).features for f in fs])
        out[f"{preset}/text"] = enc.encode_text(TEXTS)
        del enc
    return out


def _hub_repo(hub: Path, radio_repo: Path) -> None:
    """RADIO's checkout as the hub cache's ``NVlabs_RADIO_main`` (what torch.hub would download)."""
    dest = hub / "NVlabs_RADIO_main"
    if not dest.exists():
        shutil.copytree(radio_repo, dest, ignore=shutil.ignore_patterns(".git", "assets", "*.ipynb"))


def radio_hub_backbone(hub: Path, rgb: np.ndarray) -> np.ndarray:
    """RADIO's own (B, tokens, C) output of one frame, through ``hubconf.radio_model``."""
    import torch

    model = torch.hub.load(
        str(hub / "NVlabs_RADIO_main"), "radio_model", source="local", version="radio_v2.5-b"
    )
    model.eval()
    x = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255
    with torch.inference_mode():
        y = model.model.forward_features(model.input_conditioner(x))
    return y.numpy()


def authors_outputs(authors_repo: Path, hub: Path, rgbs: list[np.ndarray]) -> dict[str, np.ndarray]:
    """The R2F authors' ``FeatureExtractor``: (n, 21, 21, D) features and (texts, D) embeddings."""
    sys.path.insert(0, str(authors_repo))
    try:
        from src.features.configs import FeatureExtractorConfig
        from src.features.extractor import FeatureExtractor

        with contextlib.redirect_stdout(sys.stderr):  # its progress prints stay out of --json
            ext = FeatureExtractor(FeatureExtractorConfig(device="cpu", cache_dir=str(hub)))
        feats = np.stack([ext.extract_dense(f)[0] for f in rgbs])
        text = np.stack([ext.encode_text(t) for t in TEXTS])
    finally:
        sys.path.remove(str(authors_repo))
        for m in [m for m in sys.modules if m == "src" or m.startswith("src.")]:
            del sys.modules[m]
    return {"features": feats, "text": text}


def _import_rayfronts_naradio(rayfronts_repo: Path) -> Any:
    """RayFronts' ``image_encoders/naradio.py`` without the package's heavy ``__init__`` chain."""
    import importlib

    pkg = rayfronts_repo / "rayfronts"
    for name, path in (("rayfronts", pkg), ("rayfronts.image_encoders", pkg / "image_encoders")):
        mod = types.ModuleType(name)
        mod.__path__ = [str(path)]
        sys.modules[name] = mod
    return importlib.import_module("rayfronts.image_encoders.naradio")


def rayfronts_outputs(rayfronts_repo: Path, frame_sets: dict[str, list[np.ndarray]]) -> dict[str, np.ndarray]:
    """RayFronts' ``NARadioEncoder`` at its settings (frames at their own size): unit-norm
    (n, rows, cols, D) features per frame set, the same without input normalisation (before
    its fix), and (texts, D) embeddings."""
    import torch
    import torch.nn.functional as F

    mod = _import_rayfronts_naradio(rayfronts_repo)
    out: dict[str, np.ndarray] = {}
    enc = None
    for name, fs in frame_sets.items():
        h, w = fs[0].shape[:2]
        enc = mod.NARadioEncoder(
            device="cpu",
            model_version="radio_v2.5-b",
            lang_model="siglip",
            input_resolution=[h, w],
            gauss_std=7.0,
            return_radio_features=False,
            compile=False,
            amp=False,
        )
        x = torch.from_numpy(np.stack(fs)).permute(0, 3, 1, 2).float() / 255
        with torch.inference_mode():
            f = enc.encode_image_to_feat_map(x)
            out[name] = F.normalize(f, dim=1).permute(0, 2, 3, 1).numpy()
            if name == "512x512":
                enc.model.make_preprocessor_external()  # what RayFronts did before its fix
                f = enc.encode_image_to_feat_map(x)
                out["prefix/512x512"] = F.normalize(f, dim=1).permute(0, 2, 3, 1).numpy()
    assert enc is not None
    with torch.inference_mode():
        out["text"] = enc.encode_prompts(TEXTS).numpy()
    return out


def _import_naclip_clip(naclip_repo: Path) -> Any:
    """The NACLIP repository's ``clip`` package (OpenAI CLIP with NACLIP's attention)."""
    import importlib

    import packaging.version

    # Its clip.py imports setuptools' removed pkg_resources, for packaging.version only.
    sys.modules.setdefault("pkg_resources", types.SimpleNamespace(packaging=packaging))  # type: ignore[arg-type]
    sys.path.insert(0, str(naclip_repo))
    try:
        return importlib.import_module("clip")
    finally:
        sys.path.remove(str(naclip_repo))


def naclip_reference(naclip_repo: Path, state_file: Path, x: Any) -> dict[str, np.ndarray]:
    """NACLIP's model (``reduced`` block, ``naclip`` attention, sigma 5) on normalised images
    x (B, 3, H, W): unit-norm (B, rows, cols, D) patch features and (texts, D) embeddings."""
    import torch
    import torch.nn.functional as F

    clip = _import_naclip_clip(naclip_repo)
    with contextlib.redirect_stdout(sys.stderr), warnings_ignored():
        model, _ = clip.load(str(state_file), device="cpu", jit=False)
    model.eval()
    model.visual.set_params("reduced", "naclip", 5.0)
    b, _, h, w = x.shape
    p = model.visual.patch_size
    with torch.inference_mode():
        feats = model.encode_image(x, return_all=True)[:, 1:]
        text = model.encode_text(clip.tokenize(TEXTS))
    return {
        "features": F.normalize(feats.float(), dim=-1).reshape(b, h // p, w // p, -1).numpy(),
        "text": F.normalize(text.float(), dim=-1).numpy(),
    }


@contextlib.contextmanager
def warnings_ignored() -> Any:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def naclip_comparisons(naclip_repo: Path, root: Path, rgbs: list[np.ndarray]) -> list[tuple[str, float]]:
    """r2f's NACLIP (``make_encoder("naclip")``: open_clip ViT-B-16 from the Hugging Face cache)
    against NACLIP's reference on the same weights and the same network input (r2f's 448-row,
    aspect-kept resize of each frame): (name, max abs diff) of features and text embeddings."""
    import torch

    from r2f.perception._torch_utils import rgb_to_tensor
    from r2f.perception.naclip import NAClipConfig
    from r2f.perception.registry import make_encoder

    enc: Any = make_encoder("naclip", config=NAClipConfig(device="cpu"))
    state_file = root / "naclip-vit-b-16.pt"  # the same tensors as an OpenAI-layout state dict
    torch.save({k: v for k, v in enc.model.state_dict().items()}, state_file)
    xs = [rgb_to_tensor(f, enc.input_size(*f.shape[:2]), torch.device("cpu")) for f in rgbs]
    with torch.inference_mode():
        ours = np.concatenate([enc.encode_tensor(x).numpy() for x in xs])
    ours_text = enc.encode_text(TEXTS)
    mean, std = enc.register_norm
    del enc
    gc.collect()
    ref = naclip_reference(naclip_repo, state_file, torch.cat([(x - mean) / std for x in xs]))
    return [
        ("naclip.dense_features", _maxdiff(ours, ref["features"])),
        ("naclip.text_embeddings", _maxdiff(ours_text, ref["text"])),
        (
            "naclip.cosine_maps",
            _maxdiff(cosine_maps(ours, ours_text), cosine_maps(ref["features"], ref["text"])),
        ),
    ]


def _maxdiff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))


def cosine_maps(feats: np.ndarray, text: np.ndarray) -> np.ndarray:
    """(n, rows, cols, texts) cosine similarities of unit-norm features and embeddings."""
    return np.einsum("nhwd,td->nhwt", feats, text)


def resample(maps: np.ndarray, height: int, width: int) -> np.ndarray:
    """(n, rows, cols, t) maps resized bilinearly to (n, height, width, t)."""
    import torch
    import torch.nn.functional as F

    t = torch.from_numpy(np.ascontiguousarray(maps)).permute(0, 3, 1, 2)
    return (
        F.interpolate(t, size=(height, width), mode="bilinear", align_corners=False)
        .permute(0, 2, 3, 1)
        .numpy()
    )


def download_names(radio_repo: Path) -> list[dict[str, Any]]:
    """r2f's download URLs and file names against those in RADIO's ``radio/common.py`` and
    open_clip's pretrained configs (what ``r2f weights fetch`` and ``list`` use)."""
    import importlib

    import open_clip

    from r2f.perception.naradio import SIGLIP_HF_REPO, SIGLIP_OPEN_CLIP_MODEL, SIGLIP_TOKENIZER_HF_REPO
    from r2f.perception.radio_model import RADIO_RELEASES

    sys.path.insert(0, str(radio_repo))
    try:
        common = importlib.import_module("radio.common")
    finally:
        sys.path.remove(str(radio_repo))
    out = [
        {"what": f"{v} url", "ours": r.url, "reference": common.RESOURCE_MAP[v].url}
        for v, r in RADIO_RELEASES.items()
    ]
    out += [
        {"what": f"{v} patch size", "ours": r.patch_size, "reference": common.RESOURCE_MAP[v].patch_size}
        for v, r in RADIO_RELEASES.items()
    ]
    siglip = open_clip.get_pretrained_cfg(*SIGLIP_OPEN_CLIP_MODEL) or {}
    text_cfg = (open_clip.get_model_config(SIGLIP_OPEN_CLIP_MODEL[0]) or {}).get("text_cfg", {})
    out.append(
        {
            "what": "SigLIP weights repo",
            "ours": SIGLIP_HF_REPO,
            "reference": siglip.get("hf_hub", "").rstrip("/"),
        }
    )
    out.append(
        {
            "what": "SigLIP tokenizer repo",
            "ours": SIGLIP_TOKENIZER_HF_REPO,
            "reference": text_cfg.get("hf_tokenizer_name"),
        }
    )
    for row in out:
        row["ok"] = row["ours"] == row["reference"]
    return out


def failure_paths(root: Path, hub: Path, hf: Path) -> list[dict[str, Any]]:
    """Each damaged checkpoint must fail the readiness check with one error naming the file and the fix."""
    from r2f.perception.base import WeightsUnavailableError
    from r2f.perception.naradio import NARadioConfig
    from r2f.perception.radio_model import RADIO_RELEASES
    from r2f.perception.registry import check_encoder_ready
    from r2f.testing.radio import RadioLayout, write_radio_checkpoint

    name = RADIO_RELEASES["radio_v2.5-b"].file_name
    good = hub / "checkpoints" / name
    cases = []
    for case in ("truncated", "other_version", "missing_adaptor"):
        bad_hub = root / f"bad_{case}" / "hub"
        path = bad_hub / "checkpoints" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if case == "truncated":
            data = good.read_bytes()
            path.write_bytes(data[: len(data) // 2])
        elif case == "other_version":
            write_radio_checkpoint(path, RadioLayout(timm_model="vit_large_patch16_224", embed_dim=1024))
        else:
            write_radio_checkpoint(path, drop_adaptor="siglip")
        try:
            check_encoder_ready(
                "naradio", NARadioConfig(hub_dir=str(bad_hub), hf_cache_dir=str(hf), device="cpu")
            )
            message, ok = "no error", False
        except WeightsUnavailableError as e:
            message = str(e)
            ok = str(path) in message and "fix:" in message.lower() and "Traceback" not in message
        cases.append({"case": case, "ok": ok, "message": message.splitlines()[0][:400]})
        shutil.rmtree(bad_hub.parent, ignore_errors=True)
    return cases


def run(args: argparse.Namespace) -> dict[str, Any]:
    root = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="r2f-reference-"))
    root.mkdir(parents=True, exist_ok=True)
    # Set before anything imports huggingface_hub (it reads the cache location once).
    os.environ["TORCH_HOME"] = str(root / "torch")
    os.environ["HF_HUB_CACHE"] = str(root / "hf")
    os.environ["HF_HUB_OFFLINE"] = "1"
    import torch

    torch.manual_seed(args.seed)
    torch.set_num_threads(max(1, os.cpu_count() or 1))
    t0 = time.perf_counter()
    hub, hf = write_caches(root, args.seed)
    _hub_repo(hub, Path(args.radio_repo))
    frame_sets = {
        "640x480": frames(args.frames, 480, 640, args.seed),
        "512x512": frames(args.frames, 512, 512, args.seed + 1),
    }
    ours = r2f_outputs(frame_sets)
    gc.collect()
    hub_tokens = radio_hub_backbone(hub, frame_sets["640x480"][0])
    authors = authors_outputs(Path(args.r2f_authors_repo), hub, frame_sets["640x480"])
    gc.collect()
    rayfronts = rayfronts_outputs(Path(args.rayfronts_repo), frame_sets)
    gc.collect()

    diff = _maxdiff
    cmp: list[dict[str, Any]] = []

    def add(name: str, preset: str, value: float, target: float | None) -> None:
        cmp.append(
            {
                "name": name,
                "preset": preset,
                "max_abs_diff": value,
                "target": target,
                "met": None if target is None else value <= target,
            }
        )

    add("radio_hub.backbone_tokens", "-", diff(ours["backbone"], hub_tokens), TARGET)
    a_feat, a_text = authors["features"], authors["text"]
    add("authors.dense_features", "authors_code", diff(ours["authors_code/640x480"], a_feat), TARGET)
    add("authors.text_embeddings", "authors_code", diff(ours["authors_code/text"], a_text), TARGET)
    add(
        "authors.cosine_maps",
        "authors_code",
        diff(
            cosine_maps(ours["authors_code/640x480"], ours["authors_code/text"]), cosine_maps(a_feat, a_text)
        ),
        TARGET,
    )
    ref_maps = resample(cosine_maps(a_feat, a_text), 480, 640)
    for preset in ("paper", "ours"):
        m = resample(cosine_maps(ours[f"{preset}/640x480"], ours[f"{preset}/text"]), 480, 640)
        add("authors.cosine_maps_at_frame", preset, diff(m, ref_maps), None)
        add("authors.text_embeddings", preset, diff(ours[f"{preset}/text"], a_text), TARGET)
    r_text = rayfronts["text"]
    add(
        "rayfronts.dense_features_512x512", "paper", diff(ours["paper/512x512"], rayfronts["512x512"]), TARGET
    )
    add("rayfronts.text_embeddings", "paper", diff(ours["paper/text"], r_text), TARGET)
    add(
        "rayfronts.cosine_maps_512x512",
        "paper",
        diff(
            cosine_maps(ours["paper/512x512"], ours["paper/text"]), cosine_maps(rayfronts["512x512"], r_text)
        ),
        TARGET,
    )
    add("rayfronts.dense_features_640x480", "paper", diff(ours["paper/640x480"], rayfronts["640x480"]), None)
    add(
        "rayfronts_before_fix.dense_features_512x512",
        "paper",
        diff(ours["paper/512x512"], rayfronts["prefix/512x512"]),
        None,
    )
    if args.naclip_repo:
        for name, value in naclip_comparisons(Path(args.naclip_repo), root, frame_sets["640x480"]):
            add(name, "-", value, TARGET)
    result: dict[str, Any] = {
        "seed": args.seed,
        "frames": args.frames,
        "texts": TEXTS,
        "comparisons": cmp,
        "failure_paths": failure_paths(root, hub, hf),
        "download_names": download_names(Path(args.radio_repo)),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if args.write_fixtures:
        write_fixtures(Path(args.write_fixtures), root, Path(args.r2f_authors_repo), args.seed)
        if args.naclip_repo:
            write_naclip_fixture(Path(args.write_fixtures), root, Path(args.naclip_repo), args.seed)
    if not args.work:
        shutil.rmtree(root, ignore_errors=True)
    return result


FIXTURE_FRAME = (64, 96)
"""Height and width of the suite's downscaled fixture frame (4 x 6 patches)."""


def write_fixtures(dest: Path, root: Path, authors_repo: Path, seed: int) -> None:
    """The suite's fixtures (tests/perception/test_reference_fixtures.py): for the seeded RADIO-B
    checkpoint, RADIO's hub model on one downscaled frame, plain (its patch tokens through the
    SigLIP head) and with the authors' NACLIP attention on the last block (``RadioNaclipAttn``
    over the frame's 4 x 6 grid), unit-norm; and the checkpoint's key and shape manifest."""
    import torch
    import torch.nn.functional as F

    from r2f.perception.radio_model import RADIO_RELEASES, manifest, read_checkpoint

    hub = root / "torch" / "hub"
    model = torch.hub.load(
        str(hub / "NVlabs_RADIO_main"),
        "radio_model",
        source="local",
        version="radio_v2.5-b",
        adaptor_names=["siglip"],
    )
    model.eval()
    head = model.adaptors["siglip"].head_mlp
    model.adaptors = None
    h, w = FIXTURE_FRAME
    rows, cols = h // 16, w // 16
    rgb = frames(1, h, w, seed + 7)[0]
    x = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255
    sys.path.insert(0, str(authors_repo))
    try:
        from src.models.naradio import RadioNaclipAttn, build_bias

        with torch.inference_mode():
            plain = F.normalize(head(model(x).features), dim=-1)[0].reshape(rows, cols, -1)
            last = model.model.blocks[-1]
            bias = build_bias(rows, cols, 7.0, model.num_summary_tokens, "cpu")
            last.attn = RadioNaclipAttn(last.attn, bias)
            na = F.normalize(head(model(x).features), dim=-1)[0].reshape(rows, cols, -1)
    finally:
        sys.path.remove(str(authors_repo))
    release = RADIO_RELEASES["radio_v2.5-b"]
    ckpt = read_checkpoint(hub / "checkpoints" / release.file_name, release)
    dest.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        dest / "radio_v2.5-b_seed0_reference.npz",
        rgb=rgb,
        plain=plain.numpy().astype(np.float32),
        naradio=na.numpy().astype(np.float32),
    )
    (dest / "radio_v2.5-b_seed0_manifest.json").write_text(json.dumps(manifest(ckpt.state), indent=0) + "\n")


NACLIP_FIXTURE_FRAME = (80, 112)
"""Frame of the NACLIP fixture: 5 x 7 patches on a 4 x 4 positional grid (resampled)."""


def write_naclip_fixture(dest: Path, root: Path, naclip_repo: Path, seed: int) -> None:
    """NACLIP's reference on :func:`r2f.testing.clip.naclip_fixture_model` (seed ``seed``): unit-norm
    patch features of one 80x112 frame and the texts' embeddings, for the suite."""
    import torch

    from r2f.testing.clip import naclip_fixture_model

    model = naclip_fixture_model(seed)
    state_file = root / "naclip-fixture.pt"
    torch.save(model.state_dict(), state_file)
    rgb = frames(1, *NACLIP_FIXTURE_FRAME, seed + 11)[0]
    mean = torch.tensor((0.48145466, 0.4578275, 0.40821073)).view(1, 3, 1, 1)
    std = torch.tensor((0.26862954, 0.26130258, 0.27577711)).view(1, 3, 1, 1)
    x = (torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255 - mean) / std
    ref = naclip_reference(naclip_repo, state_file, x)
    dest.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        dest / f"naclip_tiny_seed{seed}_reference.npz", rgb=rgb, features=ref["features"][0], text=ref["text"]
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--radio-repo", required=True, help="checkout of NVlabs/RADIO (its torch hub code)")
    p.add_argument("--r2f-authors-repo", required=True, help="checkout of Lab-RoCoCo-Sapienza/r2f")
    p.add_argument("--rayfronts-repo", required=True, help="checkout of RayFronts/RayFronts")
    p.add_argument("--naclip-repo", help="checkout of sinahmr/NACLIP (its clip package)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, default=3, help="frames per input size")
    p.add_argument("--work", help="keep the temporary caches in this folder")
    p.add_argument("--write-fixtures", help="also write the suite's reference fixtures to this folder")
    args = p.parse_args(argv)
    for opt in ("radio_repo", "r2f_authors_repo", "rayfronts_repo"):
        if not Path(getattr(args, opt)).is_dir():
            print(f"error: --{opt.replace('_', '-')} {getattr(args, opt)} is not a folder", file=sys.stderr)
            return 2
    result = run(args)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for c in result["comparisons"]:
            verdict = "" if c["met"] is None else ("  ok" if c["met"] else "  ABOVE TARGET")
            print(f"{c['name']:45s} {c['preset']:13s} {c['max_abs_diff']:.3g}{verdict}")
        for f in result["failure_paths"]:
            print(f"failure path {f['case']:16s} {'ok' if f['ok'] else 'NOT OK'}: {f['message']}")
        for d in result["download_names"]:
            print(f"download name {d['what']:24s} {'ok' if d['ok'] else 'DIFFERS'}: {d['ours']}")
    met = all(c["met"] is not False for c in result["comparisons"]) and all(
        f["ok"] for f in result["failure_paths"]
    )
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
