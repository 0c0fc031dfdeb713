"""ROS 2 bags: export a live episode, run the bag open loop, compare with the live world model."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.ros.bag import (
    R2F_TO_ROS,
    BagError,
    BagRunConfig,
    BagTopics,
    _matrix_from_quat,
    _quat_from_matrix,
    base_in_map,
    camera_in_map,
    read_bag_frames,
    run_bag,
    run_bag_to_folder,
    write_bag,
)
from tests.ros.live_episode import live_episode


@pytest.fixture(scope="module")
def live() -> dict[str, Any]:
    return live_episode()


@pytest.fixture(scope="module")
def bag_run(live: dict[str, Any]) -> Any:
    """The exported bag run once, open loop, with every output (the live agent's encoder reused)."""
    out = live["tmp"] / "run_out"
    return run_bag_to_folder(live["bag"], out, rerun=out / "bag.rrd", encoder=live["fn"].agent.encoder)


def test_frame_conventions_round_trip() -> None:
    """REP 103: r2f's heading 0 (-Z) is map +x, r2f +Y is map +z; quaternions round-trip."""
    assert np.allclose(R2F_TO_ROS @ [0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    assert np.allclose(R2F_TO_ROS @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    assert math.isclose(np.linalg.det(R2F_TO_ROS), 1.0)
    m = base_in_map(np.array([1.0, 0.0, 2.0]), math.pi / 2)  # facing r2f -X: map +y (left)
    assert np.allclose(m[:3, 0], [0.0, 1.0, 0.0]) and np.allclose(m[:3, 3], [-2.0, -1.0, 0.0])
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q2 = _quat_from_matrix(_matrix_from_quat(q))
        assert np.allclose(q2, q) or np.allclose(q2, -q)
    from r2f.geometry import camera_pose

    cam = camera_in_map(camera_pose(np.zeros(3), 0.0, 0.9))  # optical z (forward) along map +x
    assert np.allclose(cam[:3, 2], [1.0, 0.0, 0.0]) and np.allclose(cam[:3, 1], [0.0, 0.0, -1.0])


def test_export_then_run_matches_the_live_episode(live: dict[str, Any], bag_run: Any) -> None:
    bag = read_bag_frames(live["bag"], need_semantic=True)
    steps = int(live["record"]["steps"])
    assert len(bag.frames) == steps and bag.query == live["episode"].query
    assert bag.labels and all(isinstance(v, str) for v in bag.labels.values())
    result = bag_run
    live_occ = live["fn"].agent.world.occupancy
    bag_occ = result.world.occupancy
    li, ll = live_occ.observed_voxels()
    bi, bl = bag_occ.observed_voxels()
    lo, bo = np.lexsort(li.T[::-1]), np.lexsort(bi.T[::-1])
    assert len(li) > 1000 and np.array_equal(li[lo], bi[bo])
    assert np.allclose(ll[lo], bl[bo], atol=1e-5)
    assert len(result.detections) == len(live["dets"]) == steps
    for got, (score, consecutive, fired, point) in zip(result.detections, live["dets"], strict=True):
        assert math.isclose(got.score, score, abs_tol=1e-5)
        assert (got.consecutive, got.fired) == (consecutive, fired)
        assert (got.point is None) == (point is None)
        if point is not None:
            assert np.allclose(got.point, point, atol=1e-4)
    s = result.summary
    assert s["map"]["observed_voxels"] == len(li) and s["frames"] == steps
    assert s["goal"] is not None and len(s["goal"]["ros_map_pose"]["orientation_xyzw"]) == 4


def test_bag_run_writes_json_picture_and_rerun(live: dict[str, Any], bag_run: Any) -> None:
    out = live["tmp"] / "run_out"
    summary = json.loads((out / "bag_run.json").read_text())
    assert summary == json.loads(json.dumps(bag_run.summary))
    assert summary["query"] == live["episode"].query and summary["map"]["occupied_voxels"] > 0
    assert {"frontier_regions", "detections", "goal"} <= set(summary)
    assert (out / "topdown.png").stat().st_size > 5000 and (out / "bag.rrd").stat().st_size > 10000


def test_missing_topic_and_inconsistent_stamps_are_clear_errors(live: dict[str, Any], tmp_path: Path) -> None:
    frames = read_bag_frames(live["bag"]).frames[:3]
    other = BagRunConfig(topics=BagTopics(camera_info="/elsewhere/camera_info"))
    write_bag(tmp_path / "b1", frames, "bed", config=other)
    with pytest.raises(BagError, match=r"lacks topic\(s\) camera_info \(/camera/color/camera_info\)"):
        read_bag_frames(tmp_path / "b1")
    with pytest.raises(BagError, match=r"lacks topic\(s\) semantic"):
        run_bag(tmp_path / "b1", config=BagRunConfig(topics=other.topics), encoder=live["fn"].agent.encoder)
    # Depth stamped 10 ms after everything else.
    _write_shifted_depth(tmp_path / "b2", frames, shift_ns=10_000_000)
    with pytest.raises(BagError, match=r"inconsistent stamps: no rgb message within 5\.0 ms"):
        read_bag_frames(tmp_path / "b2")
    with pytest.raises(BagError, match="no bag at"):
        read_bag_frames(tmp_path / "nothing")


def _write_shifted_depth(path: Path, frames: list[Any], shift_ns: int) -> None:
    """A bag like :func:`write_bag`'s whose depth topic is stamped ``shift_ns`` late."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    write_bag(path.with_name(path.name + "_src"), frames, "bed")
    with (
        Reader(path.with_name(path.name + "_src")) as r,
        Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w,
    ):
        conns = {
            c.id: w.add_connection(c.topic, c.msgtype, typestore=None, msgdef=c.msgdef.data, rihs01=c.digest)
            for c in r.connections
        }
        for c, t, raw in r.messages():
            if c.topic == BagTopics().depth:
                from r2f.ros.bag import _typestore

                ts = _typestore()
                msg = ts.deserialize_cdr(raw, c.msgtype)
                ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec + shift_ns
                msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
                raw = ts.serialize_cdr(msg, c.msgtype)
            w.write(conns[c.id], t, raw)


def test_bag_cli_export_sqlite3_and_run(live: dict[str, Any], tmp_path: Path) -> None:
    runner = CliRunner()
    bag = tmp_path / "sq_bag"
    args = [
        "bag",
        "export",
        "--episodes",
        str(live["episodes"]),
        "--episode-id",
        live["episode"].episode_id,
        "--out",
        str(bag),
        "--preset",
        "ours",
        "--set",
        "run.max_steps=3",
        "--storage",
        "sqlite3",
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert list(bag.glob("*.db3")) and len(read_bag_frames(bag).frames) == 3
    res = runner.invoke(app, ["bag", "run", str(bag), "--out", str(tmp_path / "o"), "--query", "sofa"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "o" / "bag_run.json").read_text())["frames"] == 3
    res = runner.invoke(app, ["bag", "run", str(bag), "--topics", "depth=/nope"])
    assert res.exit_code == 2 and "lacks topic(s) depth (/nope)" in res.output
    res = runner.invoke(app, ["bag", "run", str(bag), "--topics", "colour=/x"])
    assert res.exit_code == 2 and "unknown topic/frame key(s) colour" in res.output


def test_image_decoding_of_robot_encodings() -> None:
    """16UC1 millimetres (0 = no return), bgr8, and a row step with padding."""
    from types import SimpleNamespace

    from r2f.ros.bag import _decode_image

    depth_mm = np.array([[0, 1000], [2500, 65535]], dtype=np.uint16)
    padded = np.zeros((2, 6), dtype=np.uint8)
    padded[:, :4] = depth_mm.view(np.uint8).reshape(2, 4)
    msg = SimpleNamespace(
        encoding="16UC1", height=2, width=2, step=6, is_bigendian=0, data=padded.reshape(-1)
    )
    d = _decode_image(msg, BagRunConfig(), "depth")
    assert np.isnan(d[0, 0]) and np.allclose(d.ravel()[1:], [1.0, 2.5, 65.535])
    d_inf = _decode_image(msg, BagRunConfig(zero_depth_is_out_of_range=True), "depth")
    assert np.isposinf(d_inf[0, 0])
    bgr = np.array([[[1, 2, 3]]], dtype=np.uint8)
    msg = SimpleNamespace(encoding="bgr8", height=1, width=1, step=3, is_bigendian=0, data=bgr.reshape(-1))
    assert _decode_image(msg, BagRunConfig(), "rgb").tolist() == [[[3, 2, 1]]]
    msg = SimpleNamespace(
        encoding="yuv422", height=1, width=1, step=2, is_bigendian=0, data=np.zeros(2, np.uint8)
    )
    with pytest.raises(BagError, match="encoding 'yuv422' is not supported"):
        _decode_image(msg, BagRunConfig(), "rgb")


def test_zstd_compression_shrinks_a_bag_and_reads_back_the_same(live: dict[str, Any], tmp_path: Path) -> None:
    read = read_bag_frames(live["bag"])
    labels = read.labels or {}
    sizes = {}
    for storage in ("mcap", "sqlite3"):
        for compression in ("zstd", "none"):
            bag = tmp_path / f"{storage}_{compression}"
            cfg = BagRunConfig(storage=storage, compression=compression, rgb_format="raw")
            write_bag(bag, read.frames, read.query or "", labels.get, cfg)
            sizes[storage, compression] = sum(f.stat().st_size for f in bag.iterdir())
            again = read_bag_frames(bag)
            assert len(again.frames) == len(read.frames)
            for a, b in zip(again.frames, read.frames, strict=True):
                np.testing.assert_array_equal(a.depth, b.depth)  # lossless: the same bytes
                np.testing.assert_array_equal(a.rgb, b.rgb)
        assert sizes[storage, "zstd"] * 2 < sizes[storage, "none"], sizes
    with pytest.raises(ValueError, match="compression must be zstd or none"):
        write_bag(tmp_path / "x", read.frames, "q", None, BagRunConfig(compression="lz4"))


def test_rgb_as_compressed_png_reads_back_the_same(live: dict[str, Any], tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    read = read_bag_frames(live["bag"])  # exported with the defaults: PNG on .../compressed
    with Reader(live["bag"]) as r:
        types = {c.topic: c.msgtype for c in r.connections}
    rgb_topic = BagTopics().rgb + "/compressed"
    assert types[rgb_topic] == "sensor_msgs/msg/CompressedImage" and BagTopics().rgb not in types
    raw = tmp_path / "raw"
    write_bag(raw, read.frames, read.query or "", None, BagRunConfig(rgb_format="raw"))
    for a, b in zip(read_bag_frames(raw).frames, read.frames, strict=True):
        np.testing.assert_array_equal(a.rgb, b.rgb)  # PNG is lossless
    # A robot's bag names the compressed topic itself: --topics rgb=... reads it too.
    named = read_bag_frames(live["bag"], BagRunConfig(topics=BagTopics(rgb=rgb_topic)))
    np.testing.assert_array_equal(named.frames[0].rgb, read.frames[0].rgb)
    assert named.frames[0].rgb.shape == (*read.frames[0].depth.shape, 3)
