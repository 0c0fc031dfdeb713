"""``r2f weights list | check | fetch``, the registry's readiness check and ``r2f eval`` without weights."""

from __future__ import annotations

import hashlib
import socket
import time
from pathlib import Path
from typing import Any

import pytest
import torch
from typer.testing import CliRunner

from r2f.cli import app
from r2f.config import experiment_config
from r2f.experiment import EpisodeRunnerFactory
from r2f.perception.base import WeightsUnavailableError
from r2f.perception.naradio import SIGLIP_HF_REPO, SIGLIP_TOKENIZER_HF_REPO, NARadioConfig
from r2f.perception.registry import check_encoder_ready
from r2f.perception.weights import FetchConfig, NetworkUnavailableError, WeightFile, check_file, probe_network


def _hf_file(cache: Path, repo_id: str, filename: str, data: bytes, blob_name: str | None = None) -> Path:
    """One file in a Hugging Face hub cache laid out as huggingface_hub does (blob + snapshot link)."""
    repo = cache / ("models--" + repo_id.replace("/", "--"))
    rev = "0" * 40
    (repo / "refs").mkdir(parents=True, exist_ok=True)
    (repo / "refs" / "main").write_text(rev)
    blob = repo / "blobs" / (blob_name or hashlib.sha256(data).hexdigest())
    blob.parent.mkdir(parents=True, exist_ok=True)
    blob.write_bytes(data)
    snap = repo / "snapshots" / rev / filename
    snap.parent.mkdir(parents=True, exist_ok=True)
    snap.symlink_to(blob)
    return snap


def _fake_caches(tmp_path: Path, checkpoint: Path | None) -> tuple[Path, Path]:
    """A torch hub cache holding ``checkpoint`` under RADIO-B's file name, and a Hugging Face
    cache with SigLIP files that are not real weights."""
    hub = tmp_path / "hub"
    (hub / "checkpoints").mkdir(parents=True)
    if checkpoint is not None:
        (hub / "checkpoints" / "radio-v2.5-b_half.pth.tar").symlink_to(checkpoint)
    hf = tmp_path / "hf"
    _hf_file(hf, SIGLIP_HF_REPO, "open_clip_model.safetensors", b"{}")
    _hf_file(hf, SIGLIP_TOKENIZER_HF_REPO, "tokenizer_config.json", b'{"model_max_length": 64}')
    return hub, hf


def _args(hub: Path, hf: Path) -> list[str]:
    return ["--hub-dir", str(hub), "--hf-cache", str(hf)]


def test_list_shows_each_file_and_where_it_is_looked_for(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["weights", "list", *_args(tmp_path / "hub", tmp_path / "hf")])
    assert res.exit_code == 0, res.output
    out = res.output
    assert "torch hub cache" in out and "Hugging Face hub cache" in out and "open_clip caches" in out
    assert str(tmp_path / "hub" / "checkpoints" / "radio-v2.5-b_half.pth.tar") in out
    assert "[missing] RADIO radio_v2.5-b checkpoint" in out and SIGLIP_HF_REPO in out and "hubconf" not in out
    assert "naclip:" in out and "timm/vit_base_patch16_clip_224.openai" in out


def test_check_reports_missing_files_without_traceback(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["weights", "check", "naradio", *_args(tmp_path / "hub", tmp_path / "hf")])
    assert res.exit_code == 1
    assert res.exception is None or isinstance(res.exception, SystemExit)
    assert (
        "[MISSING] RADIO radio_v2.5-b checkpoint" in res.output and "r2f weights fetch naradio" in res.output
    )
    assert "Traceback" not in res.output


def test_check_reads_the_checkpoint_and_reports_its_manifest(
    tmp_path: Path, radio_b_checkpoint: Path
) -> None:
    hub, hf = _fake_caches(tmp_path, radio_b_checkpoint)
    res = CliRunner().invoke(app, ["weights", "check", "naradio", *_args(hub, hf)])
    assert res.exit_code == 1, res.output
    line = next(x for x in res.output.splitlines() if "RADIO radio_v2.5-b checkpoint" in x)
    assert line.strip().startswith("[ok]") and "RADIO radio_v2.5-b manifest with 'siglip' head" in line
    # The 2-byte safetensors file is refused, not reported as fine.
    text = next(x for x in res.output.splitlines() if "SigLIP text tower" in x)
    assert text.strip().startswith("[BAD]") and "unreadable" in text
    assert "files ok" not in res.output


def test_two_byte_files_are_refused(tmp_path: Path) -> None:
    for kind, name in (
        ("radio:radio_v2.5-b:siglip", "c.pth.tar"),
        ("open_clip:ViT-B-16", "w.safetensors"),
        ("json", "t.json"),
    ):
        path = tmp_path / name
        path.write_bytes(b"{}")
        rep = check_file(WeightFile(name, "local", path=path, kind=kind))
        assert not rep.ok and rep.problems, (kind, rep)


def test_check_never_runs_code_from_the_cache(tmp_path: Path, radio_b_checkpoint: Path) -> None:
    hub, hf = _fake_caches(tmp_path, radio_b_checkpoint)
    marker = tmp_path / "ran"
    repo = hub / "NVlabs_RADIO_main"
    repo.mkdir()
    (repo / "hubconf.py").write_text(f"open({str(marker)!r}, 'w').write('x')\n")
    CliRunner().invoke(app, ["weights", "check", "naradio", *_args(hub, hf)])
    with pytest.raises(WeightsUnavailableError, match=r"SigLIP text tower .* is damaged"):  # the 2-byte file
        check_encoder_ready("naradio", NARadioConfig(hub_dir=str(hub), hf_cache_dir=str(hf)))
    assert not marker.exists()


def test_damaged_checkpoints_fail_the_readiness_check_naming_file_and_fix(
    tmp_path: Path, radio_b_checkpoint: Path
) -> None:
    from r2f.testing.radio import tiny_radio_layout, write_radio_checkpoint

    hub, hf = _fake_caches(tmp_path, None)
    path = hub / "checkpoints" / "radio-v2.5-b_half.pth.tar"
    cfg = NARadioConfig(hub_dir=str(hub), hf_cache_dir=str(hf))
    data = radio_b_checkpoint.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(WeightsUnavailableError, match="truncated or corrupt") as ei:
        check_encoder_ready("naradio", cfg)
    assert str(path) in str(ei.value) and "r2f weights fetch naradio" in str(ei.value)
    write_radio_checkpoint(path, tiny_radio_layout())
    with pytest.raises(
        WeightsUnavailableError, match=r"another version's backbone \(32 wide, 2 blocks\)"
    ) as ei:
        check_encoder_ready("naradio", cfg)
    assert str(path) in str(ei.value) and "fix:" in str(ei.value)
    state = torch.load(radio_b_checkpoint, weights_only=False)
    state["state_dict"] = {k: v for k, v in state["state_dict"].items() if not k.startswith("_heads.1.")}
    torch.save(state, path)
    with pytest.raises(WeightsUnavailableError, match="no weights for its adaptor head") as ei:
        check_encoder_ready("naradio", cfg)
    assert str(path) in str(ei.value) and "fix:" in str(ei.value)


def test_fetch_without_network_fails_fast_and_clearly(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    t0 = time.perf_counter()
    res = CliRunner().invoke(app, ["weights", "fetch", "naradio"])
    assert res.exit_code == 1 and time.perf_counter() - t0 < 5.0
    assert "no network" in res.output and "r2f weights list" in res.output and "Traceback" not in res.output


def test_network_probe_failure_stops_before_any_download(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    tried: list[Any] = []

    def refuse(address: Any, timeout: float = 0.0) -> Any:  # no socket is ever opened in tests
        tried.append((address, timeout))
        raise OSError("network is unreachable")

    monkeypatch.setattr(socket, "create_connection", refuse)
    with pytest.raises(NetworkUnavailableError, match=r"huggingface\.co"):
        probe_network(FetchConfig())
    assert tried == [(("huggingface.co", 443), 3.0)]
    res = CliRunner().invoke(app, ["weights", "fetch", "naclip"])
    assert res.exit_code == 1 and "cannot reach huggingface.co:443" in res.output


def test_registry_check_names_the_fix(tmp_path: Path) -> None:
    check_encoder_ready("label")  # needs nothing
    with pytest.raises(WeightsUnavailableError) as ei:
        check_encoder_ready("naradio", NARadioConfig(hub_dir=str(tmp_path), hf_cache_dir=str(tmp_path)))
    assert isinstance(ei.value, ValueError) and "r2f weights fetch naradio" in str(ei.value)
    with pytest.raises(ValueError, match="unknown encoder"):
        check_encoder_ready("dino")


def test_eval_with_naradio_and_no_weights_fails_before_any_episode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from r2f.eval.generate import make_objectnav_episodes
    from r2f.housegen.house import write_houses

    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    houses = write_houses(tmp_path / "houses.jsonl.gz", [3], n_rooms=3)
    episodes = tmp_path / "episodes.json.gz"
    make_objectnav_episodes(houses, episodes, 1, 1)
    with pytest.raises(WeightsUnavailableError):
        EpisodeRunnerFactory(experiment_config(episodes=episodes, encoder="naradio")).check()
    out = tmp_path / "out"
    t0 = time.perf_counter()
    res = CliRunner().invoke(
        app, ["eval", "--episodes", str(episodes), "--out", str(out), "--encoder", "naradio"]
    )
    assert res.exit_code == 2 and time.perf_counter() - t0 < 10.0
    assert "r2f weights fetch naradio" in res.output and "radio-v2.5-b_half.pth.tar" in res.output
    assert not (out / "episodes.jsonl").exists()
    assert not (out / "summary.json").exists()
