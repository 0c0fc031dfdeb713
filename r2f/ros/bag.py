"""ROS 2 bags in and out, with ``rosbags`` (pure Python; no ROS installation needed).

**Export** (:func:`export_episode`) runs an episode live and records the frames the agent
integrated, one message of each topic per frame, all with the frame's stamp:

=========================  ==========================  =====================================
topic (``BagTopics``)      type                        content
=========================  ==========================  =====================================
``rgb``                    sensor_msgs/Image           ``rgb8`` (``rgb_format="raw"``); by default
                                                       sensor_msgs/CompressedImage, lossless
                                                       PNG, on ``rgb`` + ``/compressed``
``depth``                  sensor_msgs/Image           ``32FC1``, metres; ``+inf`` = no return
                                                       within range, ``nan`` = invalid (REP 118)
``camera_info``            sensor_msgs/CameraInfo      pinhole ``K``/``P``, no distortion
``tf``                     tf2_msgs/TFMessage          ``map -> base_link`` and
                                                       ``base_link -> camera optical frame``
``query``                  std_msgs/String             the episode's query (first frame)
``semantic``               sensor_msgs/Image           ``32SC1`` instance ids (-1 = nothing)
``semantic_labels``        std_msgs/String             JSON ``{"id": "category"}`` (first frame)
=========================  ==========================  =====================================

Frames follow REP 103/105: ``map`` is x forward, y left, z up (r2f's world is Y up: see
:data:`R2F_TO_ROS`), ``base_link`` is the robot's base on the floor (x forward), the camera frame is
the optical frame (x right, y down, z forward), which is r2f's camera convention already.

Messages are compressed (``compression="zstd"``: mcap chunks, sqlite3 messages) unless
``compression="none"``.

**Run** (:func:`run_bag`) feeds a bag through :class:`r2f.world.WorldModel`, open loop: each depth
frame with the RGB image and transforms of the same stamp (within ``stamp_tolerance_s``). The RGB
topic may carry raw or compressed (PNG, JPEG) images; without the ``rgb`` topic, ``rgb`` +
``/compressed`` (image_transport's name) is read.

Which encoders can run on a bag: a robot's bag carries RGB, depth, camera info and TF, which is
what ``naradio`` and ``naclip`` read. The ``label`` encoder reads per-pixel semantic instance ids
and their category names, which no robot camera delivers; an exported bag carries them on the
``semantic`` and ``semantic_labels`` topics, so a bag run with ``label`` needs both (a clear error
otherwise), and the other encoders ignore them.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from r2f.types import Action, CameraIntrinsics, Episode, Observation

if TYPE_CHECKING:
    from r2f.experiment import EpisodeRunner, EpisodeRunnerFactory, StepCallback
    from r2f.perception.base import DenseEncoder
    from r2f.world import WorldModel

log = logging.getLogger(__name__)

__all__ = [
    "R2F_TO_ROS",
    "BagError",
    "BagRunConfig",
    "BagRunResult",
    "BagTopics",
    "export_episode",
    "read_bag_frames",
    "run_bag",
    "write_bag",
]

R2F_TO_ROS = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Rotation from r2f's world (Y up, heading 0 along -Z, X right) to a REP 103 ``map``
(x forward = r2f -Z, y left = r2f -X, z up = r2f +Y). A proper rotation (det +1)."""


class BagError(ValueError):
    """A bag that cannot be read as the configuration says (missing topic, stamps, encodings)."""


@dataclass(frozen=True)
class BagTopics:
    """Topic and frame names; the defaults are common ROS 2 camera driver names."""

    rgb: str = "/camera/color/image_raw"
    depth: str = "/camera/depth/image_raw"
    camera_info: str = "/camera/color/camera_info"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    query: str = "/r2f/query"
    semantic: str = "/r2f/semantic/image_raw"
    semantic_labels: str = "/r2f/semantic/labels"
    map_frame: str = "map"
    base_frame: str = "base_link"
    camera_frame: str = "camera_optical_frame"

    def with_overrides(self, overrides: dict[str, str]) -> BagTopics:
        """A copy with ``{field: value}`` replaced; unknown fields raise ``ValueError``."""
        names = {f.name for f in dataclasses.fields(self)}
        bad = sorted(set(overrides) - names)
        if bad:
            raise ValueError(
                f"unknown topic/frame key(s) {', '.join(bad)}; known: {', '.join(sorted(names))}"
            )
        return dataclasses.replace(self, **overrides)


@dataclass(frozen=True)
class BagRunConfig:
    """How a bag is read and run."""

    topics: BagTopics = field(default_factory=BagTopics)
    depth_scale_16u: float = 0.001
    """Metres per unit of a ``16UC1`` / ``mono16`` depth image (ROS drivers: millimetres)."""
    zero_depth_is_out_of_range: bool = False
    """Integer depth 0 means "no return": ``False`` reads it as invalid (``nan``, the safe choice),
    ``True`` as beyond range (``inf``, what ray frontiers look for)."""
    stamp_tolerance_s: float = 0.005
    """RGB, semantic and TF are matched to a depth frame when their stamps are this close."""
    sim_preset: str = "paper"
    """Simulator preset whose sensor settings (depth range ``r_max``) configure the world model."""
    r_max: float | None = None
    """Depth range (m) of the sensor; None takes the preset's."""
    encoder: str = "label"
    """``label`` (needs the semantic topics), ``naradio`` or ``naclip``."""
    frame_period_s: float = 0.1
    """Export: stamp spacing of consecutive frames."""
    start_time_ns: int = 1_700_000_000_000_000_000
    """Export: stamp of the first frame."""
    storage: str = "mcap"
    """Export: ``mcap`` (default) or ``sqlite3``."""
    rgb_format: str = "png"
    """Export: ``png`` writes RGB as lossless sensor_msgs/CompressedImage on ``rgb`` +
    ``/compressed`` (image_transport's name), ``raw`` as sensor_msgs/Image ``rgb8``."""
    compression: str = "zstd"
    """Export: ``zstd`` compresses mcap chunks (sqlite3: each message), which ROS 2's readers and
    ``rosbags`` decompress on their own; ``none`` writes raw messages (a rendered episode's depth
    and colour images shrink several times)."""


# --------------------------------------------------------------------------- frames


def _quat_from_matrix(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(r, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    qa = np.array(q)
    return qa / np.linalg.norm(qa)


def _matrix_from_quat(q: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rt(r: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m


def base_in_map(position: NDArray[np.float64], yaw: float) -> NDArray[np.float64]:
    """``map -> base_link`` (4x4) of an agent at r2f ``position`` (3,) with heading ``yaw``
    (r2f yaw turns left about +Y, which is a ROS yaw about +z)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return _rt(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), R2F_TO_ROS @ np.asarray(position))


def camera_in_map(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """``map -> camera optical frame`` (4x4) of an r2f camera-to-world ``pose``."""
    m = _rt(R2F_TO_ROS, np.zeros(3))
    return m @ np.asarray(pose, dtype=np.float64)


# --------------------------------------------------------------------------- writing


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _stamp(ts: Any, t_ns: int) -> Any:
    return ts.types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _png_msg(ts: Any, t_ns: int, frame: str, rgb: NDArray[np.uint8]) -> Any:
    """sensor_msgs/CompressedImage of an (H, W, 3) RGB image, lossless PNG."""
    import imageio.v3 as iio

    header = ts.types["std_msgs/msg/Header"](stamp=_stamp(ts, t_ns), frame_id=frame)
    data = np.frombuffer(iio.imwrite("<bytes>", rgb, extension=".png"), dtype=np.uint8)
    return ts.types["sensor_msgs/msg/CompressedImage"](
        header=header, format="rgb8; png compressed rgb8", data=data
    )


def _decode_compressed(msg: Any, kind: str) -> NDArray[np.uint8]:
    """(H, W, 3) RGB of a sensor_msgs/CompressedImage (PNG or JPEG)."""
    import imageio.v3 as iio

    try:
        img = np.asarray(iio.imread(bytes(np.asarray(msg.data, dtype=np.uint8))))
    except Exception as e:  # imageio raises several kinds for undecodable bytes
        raise BagError(f"{kind} compressed image ({msg.format!r}) cannot be decoded: {e}") from None
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return np.ascontiguousarray(img[..., :3].astype(np.uint8))


def _image_msg(ts: Any, t_ns: int, frame: str, img: NDArray[Any], encoding: str) -> Any:
    header = ts.types["std_msgs/msg/Header"](stamp=_stamp(ts, t_ns), frame_id=frame)
    a = np.ascontiguousarray(img)
    h, w = a.shape[:2]
    return ts.types["sensor_msgs/msg/Image"](
        header=header,
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=a.strides[0],
        data=a.view(np.uint8).reshape(-1),
    )


def _transform_msg(ts: Any, t_ns: int, parent: str, child: str, m: NDArray[np.float64]) -> Any:
    T = ts.types
    q = _quat_from_matrix(m[:3, :3])
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=_stamp(ts, t_ns), frame_id=parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(m[0, 3]), y=float(m[1, 3]), z=float(m[2, 3])),
            rotation=T["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        ),
    )


def write_bag(
    path: Path,
    frames: list[Observation],
    query: str,
    category_of: Callable[[int], str | None] | None = None,
    config: BagRunConfig = BagRunConfig(),
) -> Path:
    """Write ``frames`` to a new rosbag2 folder ``path`` (see the module docstring for the topics).

    ``category_of`` (instance id -> category) fills the ``semantic_labels`` topic for the ids that
    appear in the frames; without it, or without semantic images, no semantic topics are written.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    if config.storage not in ("mcap", "sqlite3"):
        raise ValueError(f"storage must be mcap or sqlite3, got {config.storage!r}")
    if config.compression not in ("zstd", "none"):
        raise ValueError(f"compression must be zstd or none, got {config.compression!r}")
    if config.rgb_format not in ("png", "raw"):
        raise ValueError(f"rgb_format must be png or raw, got {config.rgb_format!r}")
    if not frames:
        raise ValueError("no frames to write")
    path = Path(path)
    if path.exists():
        raise ValueError(f"{path} exists; a bag is written to a new folder")
    ts = _typestore()
    T = ts.types
    tp = config.topics
    plugin = StoragePlugin.MCAP if config.storage == "mcap" else StoragePlugin.SQLITE3
    with_semantic = category_of is not None and all(f.semantic is not None for f in frames)
    writer = Writer(path, version=9, storage_plugin=plugin)
    if config.compression == "zstd":  # mcap: compressed chunks; sqlite3: compressed messages
        mode = CompressionMode.STORAGE if plugin == StoragePlugin.MCAP else CompressionMode.MESSAGE
        writer.set_compression(mode, CompressionFormat.ZSTD)
    with writer as w:

        def conn(topic: str, msgtype: str) -> Any:
            return w.add_connection(topic, msgtype, typestore=ts)

        png = config.rgb_format == "png"
        c_rgb = (
            conn(tp.rgb + "/compressed", "sensor_msgs/msg/CompressedImage")
            if png
            else conn(tp.rgb, "sensor_msgs/msg/Image")
        )
        c_depth = conn(tp.depth, "sensor_msgs/msg/Image")
        c_info, c_tf = (
            conn(tp.camera_info, "sensor_msgs/msg/CameraInfo"),
            conn(tp.tf, "tf2_msgs/msg/TFMessage"),
        )
        c_query = conn(tp.query, "std_msgs/msg/String")
        c_sem = conn(tp.semantic, "sensor_msgs/msg/Image") if with_semantic else None
        c_lab = conn(tp.semantic_labels, "std_msgs/msg/String") if with_semantic else None

        def put(c: Any, t_ns: int, msg: Any) -> None:
            w.write(c, t_ns, ts.serialize_cdr(msg, msg.__msgtype__))

        t0 = config.start_time_ns
        put(c_query, t0, T["std_msgs/msg/String"](data=query))
        if with_semantic:
            assert category_of is not None and c_lab is not None
            ids = np.unique(np.concatenate([np.unique(f.semantic) for f in frames if f.semantic is not None]))
            labels = {int(i): category_of(int(i)) for i in ids.tolist() if i >= 0}
            put(
                c_lab,
                t0,
                T["std_msgs/msg/String"](
                    data=json.dumps({str(k): v for k, v in labels.items() if v is not None}, sort_keys=True)
                ),
            )
        for k, obs in enumerate(frames):
            t_ns = t0 + round(k * config.frame_period_s * 1e9)
            intr = obs.intrinsics
            rgb = obs.rgb.astype(np.uint8)
            put(
                c_rgb,
                t_ns,
                _png_msg(ts, t_ns, tp.camera_frame, rgb)
                if png
                else _image_msg(ts, t_ns, tp.camera_frame, rgb, "rgb8"),
            )
            put(c_depth, t_ns, _image_msg(ts, t_ns, tp.camera_frame, obs.depth.astype(np.float32), "32FC1"))
            if c_sem is not None and obs.semantic is not None:
                put(
                    c_sem, t_ns, _image_msg(ts, t_ns, tp.camera_frame, obs.semantic.astype(np.int32), "32SC1")
                )
            k_mat = intr.matrix()
            p_mat = np.hstack([k_mat, np.zeros((3, 1))])
            put(
                c_info,
                t_ns,
                T["sensor_msgs/msg/CameraInfo"](
                    header=T["std_msgs/msg/Header"](stamp=_stamp(ts, t_ns), frame_id=tp.camera_frame),
                    height=intr.height,
                    width=intr.width,
                    distortion_model="plumb_bob",
                    d=np.zeros(5),
                    k=k_mat.reshape(-1),
                    r=np.eye(3).reshape(-1),
                    p=p_mat.reshape(-1),
                    binning_x=0,
                    binning_y=0,
                    roi=T["sensor_msgs/msg/RegionOfInterest"](
                        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
                    ),
                ),
            )
            m_base = base_in_map(obs.agent_position, obs.agent_yaw)
            base_cam = np.linalg.inv(m_base) @ camera_in_map(obs.pose)
            put(
                c_tf,
                t_ns,
                T["tf2_msgs/msg/TFMessage"](
                    transforms=[
                        _transform_msg(ts, t_ns, tp.map_frame, tp.base_frame, m_base),
                        _transform_msg(ts, t_ns, tp.base_frame, tp.camera_frame, base_cam),
                    ]
                ),
            )
    return path


class _RecordingSimulator:
    """The simulator, keeping a copy of every observation it returns (reset included)."""

    def __init__(self, sim: Any) -> None:
        self._sim = sim
        self.frames: list[Observation] = []

    @staticmethod
    def _copy(obs: Observation) -> Observation:
        return dataclasses.replace(
            obs,
            rgb=obs.rgb.copy(),
            depth=obs.depth.copy(),
            pose=obs.pose.copy(),
            agent_position=np.asarray(obs.agent_position).copy(),
            semantic=None if obs.semantic is None else obs.semantic.copy(),
        )

    def reset(self, episode: Episode) -> Observation:
        obs = self._sim.reset(episode)
        self.frames = [self._copy(obs)]
        return obs

    def step(self, action: Action) -> Observation:
        obs = self._sim.step(action)
        self.frames.append(self._copy(obs))
        return obs

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sim, name)


def export_episode(
    factory: EpisodeRunnerFactory,
    episode: Episode,
    out: Path,
    config: BagRunConfig = BagRunConfig(),
    on_step: StepCallback | None = None,
) -> tuple[dict[str, Any], EpisodeRunner]:
    """Run ``episode`` live and write the frames its agent integrated to the bag ``out``.

    Those are the reset frame and the frame after every action but the last (the world model
    never sees the frame after the final action). Returns the episode record and the episode
    function (its ``agent.world`` is the live world model at the end).
    """
    from r2f.experiment import run_episode

    if Path(out).exists():
        raise ValueError(f"{out} exists; a bag is written to a new folder")
    fn = factory()
    sim = _RecordingSimulator(fn.sim)
    record = run_episode(sim, fn.agent, episode, fn.metrics, on_step=on_step)
    frames = sim.frames[: int(record["steps"])]
    write_bag(Path(out), frames, episode.query, fn.sim.scene.category_of, config)
    return record, fn


# --------------------------------------------------------------------------- reading


@dataclass
class BagFrames:
    """What a bag run reads: observations in stamp order, the query and the semantic labels."""

    frames: list[Observation]
    stamps_ns: list[int]
    query: str | None
    labels: dict[int, str] | None


def _decode_image(msg: Any, config: BagRunConfig, kind: str) -> NDArray[Any]:
    enc = str(msg.encoding).lower()
    h, w = int(msg.height), int(msg.width)
    raw = np.asarray(msg.data, dtype=np.uint8)
    dtypes = {
        "rgb8": (np.uint8, 3),
        "bgr8": (np.uint8, 3),
        "32fc1": (np.float32, 1),
        "16uc1": (np.uint16, 1),
        "mono16": (np.uint16, 1),
        "32sc1": (np.int32, 1),
        "mono8": (np.uint8, 1),
    }
    if enc not in dtypes:
        raise BagError(f"{kind} image encoding {msg.encoding!r} is not supported ({', '.join(dtypes)})")
    dt, ch = dtypes[enc]
    item = np.dtype(dt).itemsize * ch
    if int(msg.step) < w * item or raw.size < h * int(msg.step):
        raise BagError(f"{kind} image: step {msg.step} / {raw.size} bytes do not fit {w}x{h} {msg.encoding}")
    rows = raw[: h * int(msg.step)].reshape(h, int(msg.step))[:, : w * item]
    dtype = np.dtype(dt).newbyteorder(">" if msg.is_bigendian else "<")
    a = np.ascontiguousarray(rows).view(dtype).reshape((h, w, ch) if ch > 1 else (h, w)).astype(dt)
    if enc == "bgr8":
        a = a[..., ::-1].copy()
    if kind == "depth":
        if enc in ("16uc1", "mono16"):
            d = a.astype(np.float32) * np.float32(config.depth_scale_16u)
            d[a == 0] = np.inf if config.zero_depth_is_out_of_range else np.nan
            return d
        if enc != "32fc1":
            raise BagError(f"depth image encoding {msg.encoding!r}: expected 32FC1 (metres) or 16UC1")
        return np.where(np.isneginf(a), np.nan, a).astype(np.float32)  # REP 118: -inf = too close
    if kind == "rgb" and enc not in ("rgb8", "bgr8"):
        raise BagError(f"rgb image encoding {msg.encoding!r}: expected rgb8 or bgr8")
    if kind == "semantic":
        return a.astype(np.int32)
    return a


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _nearest(stamps: NDArray[np.int64], t: int) -> int:
    i = int(np.searchsorted(stamps, t))
    cands = [j for j in (i - 1, i) if 0 <= j < len(stamps)]
    return min(cands, key=lambda j: abs(int(stamps[j]) - t))


def read_bag_frames(
    path: Path, config: BagRunConfig = BagRunConfig(), need_semantic: bool = False
) -> BagFrames:
    """Observations of a bag: one per depth image, with the RGB image, camera info and transforms of
    its stamp.

    Raises:
        BagError: a missing bag or topic, inconsistent stamps, an unsupported encoding, a TF chain
            that does not connect map, base and camera frames.
    """
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise BagError(f"no bag at {path}")
    tp = config.topics
    ts = _typestore()
    required = {"rgb": tp.rgb, "depth": tp.depth, "camera_info": tp.camera_info, "tf": tp.tf}
    if need_semantic:
        required.update(semantic=tp.semantic, semantic_labels=tp.semantic_labels)
    msgs: dict[str, list[Any]] = {k: [] for k in (*required, "tf_static", "query")}
    with Reader(path) as reader:
        topics = {c.topic for c in reader.connections}
        if tp.rgb not in topics and tp.rgb + "/compressed" in topics:  # image_transport's name
            required["rgb"] = tp.rgb + "/compressed"
        missing = [f"{k} ({t})" for k, t in required.items() if t not in topics]
        if missing:
            raise BagError(
                f"bag {path} lacks topic(s) {', '.join(missing)}; "
                f"it has {', '.join(sorted(topics)) or 'none'} (set other names with --topics key=/topic)"
            )
        by_topic = {t: k for k, t in {**required, "tf_static": tp.tf_static, "query": tp.query}.items()}
        conns = [c for c in reader.connections if c.topic in by_topic]
        for c, _t, raw in reader.messages(connections=conns):
            msgs[by_topic[c.topic]].append(ts.deserialize_cdr(raw, c.msgtype))
    if not msgs["depth"]:
        raise BagError(f"bag {path}: topic {tp.depth} has no messages")

    tol = round(config.stamp_tolerance_s * 1e9)

    def indexed(kind: str) -> tuple[NDArray[np.int64], list[Any]]:
        items = sorted(msgs[kind], key=_stamp_ns)
        return np.array([_stamp_ns(m) for m in items], dtype=np.int64), items

    def match(kind: str, stamps: NDArray[np.int64], items: list[Any], t: int) -> Any:
        if len(items) == 0:
            raise BagError(f"bag {path}: topic {required.get(kind, kind)} has no messages")
        j = _nearest(stamps, t)
        if abs(int(stamps[j]) - t) > tol:
            raise BagError(
                f"bag {path}: inconsistent stamps: no {kind} message within "
                f"{config.stamp_tolerance_s * 1e3:.1f} ms of the depth frame at {t / 1e9:.3f} s "
                f"(nearest {int(stamps[j]) / 1e9:.3f} s)"
            )
        return items[j]

    # Transforms: (parent, child) -> sorted stamps and matrices; static ones hold at every stamp.
    tf_dyn: dict[tuple[str, str], list[tuple[int, NDArray[np.float64]]]] = {}
    tf_static: dict[tuple[str, str], NDArray[np.float64]] = {}
    for kind in ("tf", "tf_static"):
        for m in msgs[kind]:
            for tr in m.transforms:
                q = tr.transform.rotation
                v = tr.transform.translation
                mat = _rt(_matrix_from_quat(np.array([q.x, q.y, q.z, q.w])), np.array([v.x, v.y, v.z]))
                key = (tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"))
                if kind == "tf_static":
                    tf_static[key] = mat
                else:
                    tf_dyn.setdefault(key, []).append((_stamp_ns(tr), mat))

    def lookup(parent: str, child: str, t: int) -> NDArray[np.float64]:
        key = (parent, child)
        if key in tf_static:
            return tf_static[key]
        if key not in tf_dyn:
            raise BagError(f"bag {path}: no transform {parent} -> {child} on {tp.tf} or {tp.tf_static}")
        entries = sorted(tf_dyn[key], key=lambda e: e[0])
        stamps = np.array([e[0] for e in entries], dtype=np.int64)
        j = _nearest(stamps, t)
        if abs(int(stamps[j]) - t) > tol:
            raise BagError(
                f"bag {path}: inconsistent stamps: no {parent} -> {child} transform within "
                f"{config.stamp_tolerance_s * 1e3:.1f} ms of the depth frame at {t / 1e9:.3f} s"
            )
        return entries[j][1]

    d_stamps, d_items = indexed("depth")
    if np.any(np.diff(d_stamps) <= 0):
        raise BagError(f"bag {path}: depth stamps on {tp.depth} are not strictly increasing")
    rgb_idx = indexed("rgb")
    info_idx = indexed("camera_info")
    sem_idx = indexed("semantic") if need_semantic else None
    ros_to_r2f = _rt(R2F_TO_ROS.T, np.zeros(3))
    frames: list[Observation] = []
    for k, (t, dmsg) in enumerate(zip(d_stamps.tolist(), d_items, strict=True)):
        depth = _decode_image(dmsg, config, "depth")
        rgb_msg = match("rgb", *rgb_idx, t)
        rgb = (
            _decode_compressed(rgb_msg, "rgb")
            if hasattr(rgb_msg, "format")
            else _decode_image(rgb_msg, config, "rgb")
        )
        info = match("camera_info", *info_idx, t)
        kk = np.asarray(info.k, dtype=np.float64).reshape(3, 3)
        intr = CameraIntrinsics(int(info.width), int(info.height), kk[0, 0], kk[1, 1], kk[0, 2], kk[1, 2])
        if depth.shape != (intr.height, intr.width) or rgb.shape[:2] != depth.shape:
            raise BagError(
                f"bag {path}: frame at {t / 1e9:.3f} s: depth {depth.shape}, rgb {rgb.shape[:2]} and camera "
                f"info {intr.height}x{intr.width} disagree (r2f needs RGB registered to depth)"
            )
        m_base = lookup(tp.map_frame, tp.base_frame, t)
        m_cam = m_base @ lookup(tp.base_frame, tp.camera_frame, t)
        pose = ros_to_r2f @ m_cam
        position = R2F_TO_ROS.T @ m_base[:3, 3]
        yaw = math.atan2(m_base[1, 0], m_base[0, 0])
        semantic = None
        if sem_idx is not None:
            semantic = _decode_image(match("semantic", *sem_idx, t), config, "semantic")
        frames.append(
            Observation(
                rgb=rgb,
                depth=depth,
                pose=pose,
                intrinsics=intr,
                agent_position=position,
                agent_yaw=yaw,
                semantic=semantic,
                step=k,
            )
        )
    query = str(msgs["query"][0].data) if msgs["query"] else None
    labels = None
    if need_semantic:
        if not msgs["semantic_labels"]:
            raise BagError(f"bag {path}: topic {tp.semantic_labels} has no messages")
        try:
            labels = {int(k): str(v) for k, v in json.loads(msgs["semantic_labels"][0].data).items()}
        except (ValueError, AttributeError) as e:
            raise BagError(
                f"bag {path}: {tp.semantic_labels} is not a JSON object of id -> category ({e})"
            ) from e
    return BagFrames(frames, d_stamps.tolist(), query, labels)


# --------------------------------------------------------------------------- open-loop run


@dataclass
class FrameDetection:
    """The detector's state after one frame."""

    frame: int
    score: float
    consecutive: int
    fired: bool
    point: list[float] | None
    """The estimated goal point (r2f world) when this frame is a hit (``consecutive > 0``)."""


@dataclass
class BagRunResult:
    """Outcome of :func:`run_bag`: the world model after the last frame and what it found."""

    world: WorldModel
    frames: BagFrames
    query: str
    detections: list[FrameDetection]
    summary: dict[str, Any]


MAX_QUERY_CHARS = 200
"""Longest category query a bag run takes (``"arm chair"``, ``"the bed"``)."""


def _target_forms(query: str) -> list[str]:
    """The forms an R2F agent searches for a category query (:func:`r2f.language.query.understand_query`)."""
    from r2f.language.query import understand_query

    return list(understand_query(query, instruction=False).forms)


def _world_for(config: BagRunConfig, encoder: DenseEncoder | None = None) -> WorldModel:
    from r2f.config import preset
    from r2f.perception.registry import make_encoder
    from r2f.world import WorldModel

    experiment = preset(config.sim_preset)
    if config.r_max is not None:
        experiment.sim.render.r_max = config.r_max
        experiment = experiment.resolved()  # the range reaches the map, the rays and the detector
    world_cfg = experiment.agent.world
    if encoder is not None and encoder.name != config.encoder:
        raise ValueError(f"encoder {encoder.name!r} given, but the configuration names {config.encoder!r}")
    return WorldModel(world_cfg, encoder if encoder is not None else make_encoder(config.encoder))


def _ros_pose(position: NDArray[np.float64], yaw: float) -> dict[str, Any]:
    m = base_in_map(position, yaw)
    q = _quat_from_matrix(m[:3, :3])
    return {"position": m[:3, 3].tolist(), "orientation_xyzw": q.tolist()}


def run_bag(
    path: Path,
    query: str | None = None,
    config: BagRunConfig = BagRunConfig(),
    on_frame: Callable[[int, Observation, WorldModel], None] | None = None,
    encoder: DenseEncoder | None = None,
) -> BagRunResult:
    """Feed a bag through a fresh world model, open loop (no policy acts; nothing is invalidated).

    ``query`` overrides the bag's query topic; ``encoder`` reuses a loaded encoder (its name must be
    ``config.encoder``). The summary (JSON-ready) holds the map, the scored
    frontier regions, the detections and the goal pose the agent would head for: the last fired
    detection's point, else the best-scoring frontier region's centroid, else none.
    """
    need_semantic = (encoder.name if encoder is not None else config.encoder) == "label"
    bag = read_bag_frames(path, config, need_semantic=need_semantic)  # bag errors before model loading
    world = _world_for(config, encoder)
    q = query or bag.query
    if not q:
        raise BagError(f"bag {path} has no query on {config.topics.query}; pass --query")
    if len(q) > MAX_QUERY_CHARS:  # a category name, not a document: refused before any model runs
        n = len(q)
        raise BagError(f"bag {path}: the query has {n} characters, at most {MAX_QUERY_CHARS}; pass --query")
    if need_semantic:
        assert bag.labels is not None
        world.encoder.reset(category_of=bag.labels)
    world.reset(_target_forms(q), bag.frames[0])
    detections = []
    for k, obs in enumerate(bag.frames):
        world.update(obs)
        det = world.detection
        if det is not None:
            point = det.estimated_point().tolist() if det.consecutive > 0 else None
            detections.append(
                FrameDetection(k, float(det.score), int(det.consecutive), bool(det.fired), point)
            )
        if on_frame is not None:
            on_frame(k, obs, world)
    world.recompute_frontiers()  # regions of the final map (they are otherwise refreshed every N_map frames)
    return BagRunResult(world, bag, q, detections, _summary(world, bag, q, detections))


def _summary(
    world: WorldModel, bag: BagFrames, query: str, detections: list[FrameDetection]
) -> dict[str, Any]:
    from r2f.mapping.occupancy import VoxelClass

    occ = world.occupancy
    idx, lo = occ.observed_voxels()
    classes = occ.classify_log_odds(lo)
    occupied = idx[classes == VoxelClass.OCCUPIED]
    centres = occ.index_to_world(occupied) if len(occupied) else np.zeros((0, 3))
    scores = world.region_scores()
    by_id = {int(i): k for k, i in enumerate(scores.ids.tolist())}
    regions = []
    for rid, c in zip(world.region_ids().tolist(), world.region_centroids(), strict=True):
        k = by_id.get(int(rid))
        has = k is not None and bool(scores.has_evidence[k])
        regions.append(
            {
                "id": int(rid),
                "centroid": c.tolist(),
                "score": float(scores.score[k]) if has and k is not None else None,
                "direction": scores.direction[k].tolist() if has and k is not None else None,
            }
        )
    ranked = sorted((r for r in regions if r["score"] is not None), key=lambda r: -float(r["score"]))
    last = bag.frames[-1]
    fired = [d for d in detections if d.fired and d.point is not None]
    goal: dict[str, Any] | None = None
    if fired:
        goal = {"source": "detection", "frame": fired[-1].frame, "point": fired[-1].point}
    elif ranked:
        goal = {"source": "frontier", "region_id": ranked[0]["id"], "point": ranked[0]["centroid"]}
    elif regions:
        goal = {
            "source": "frontier (no semantic evidence)",
            "region_id": regions[0]["id"],
            "point": regions[0]["centroid"],
        }
    if goal is not None:
        p = np.asarray(goal["point"], dtype=np.float64)
        d = p - last.agent_position
        yaw = math.atan2(-d[0], -d[2])  # face the goal from the last position (r2f yaw convention)
        floor = np.array([p[0], last.agent_position[1], p[2]])
        goal.update(yaw=yaw, ros_map_pose=_ros_pose(floor, yaw))
    return {
        "query": query,
        "frames": len(bag.frames),
        "encoder": world.encoder.name,
        "map": {
            "voxel_size": occ.voxel_size,
            "observed_voxels": len(idx),
            "occupied_voxels": len(occupied),
            "free_voxels": int(np.count_nonzero(classes == VoxelClass.FREE)),
            "occupied_bounds": [centres.min(axis=0).tolist(), centres.max(axis=0).tolist()]
            if len(centres)
            else None,
            "floor_y": world.floor_y,
        },
        "frontier_regions": regions,
        "detections": [dataclasses.asdict(d) for d in detections if d.consecutive > 0],
        "goal": goal,
        "frame": "r2f world (Y up); goal.ros_map_pose is in the REP 103 map frame",
    }


def draw_topdown(result: BagRunResult, out: Path) -> Path:
    """Top-down picture: the map's navigability grid, frontier regions by score, the camera
    trajectory, detections and the goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world = result.world
    classes, origin, res, _ = world.navigability_grid()
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    extent = (origin[0], origin[0] + classes.shape[0] * res, origin[1], origin[1] + classes.shape[1] * res)
    palette = np.array([[235, 235, 235], [255, 255, 255], [60, 60, 60], [200, 200, 200]], dtype=np.uint8)
    ax.imshow(palette[np.clip(classes.T, 0, 3)], origin="lower", extent=extent, interpolation="nearest")
    traj = np.array([f.agent_position for f in result.frames.frames])
    ax.plot(traj[:, 0], traj[:, 2], "-", color="tab:blue", lw=2, label="trajectory")
    regs = result.summary["frontier_regions"]
    if regs:
        c = np.array([r["centroid"] for r in regs])
        s = np.array([np.nan if r["score"] is None else r["score"] for r in regs], dtype=float)
        ax.scatter(
            c[:, 0],
            c[:, 2],
            c=np.nan_to_num(s, nan=np.nanmin(s) if np.isfinite(s).any() else 0.0),
            cmap="viridis",
            s=40,
            edgecolors="k",
            label="frontier regions",
        )
    dets = [d.point for d in result.detections if d.point is not None]
    if dets:
        d = np.array(dets)
        ax.scatter(d[:, 0], d[:, 2], marker="x", color="magenta", label="detections")
    goal = result.summary["goal"]
    if goal is not None:
        ax.scatter([goal["point"][0]], [goal["point"][2]], marker="*", s=250, color="tab:green", label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"bag run: {result.query!r}, {len(result.frames.frames)} frames")
    ax.legend(loc="upper right", fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


def run_bag_to_folder(
    path: Path,
    out: Path,
    query: str | None = None,
    config: BagRunConfig = BagRunConfig(),
    rerun: Path | None = None,
    encoder: DenseEncoder | None = None,
) -> BagRunResult:
    """:func:`run_bag`, writing ``out/bag_run.json``, ``out/topdown.png`` and (``rerun``) a recording."""
    logger = None
    on_frame = None
    if rerun is not None:
        from r2f.viz.rerun_log import RerunLogger

        logger = RerunLogger(rerun, name=f"bag-{Path(path).name}")

        def on_frame(k: int, obs: Observation, world: WorldModel) -> None:
            assert logger is not None
            logger.log_step(k, obs, world)

    try:
        result = run_bag(path, query, config, on_frame=on_frame, encoder=encoder)
    finally:
        if logger is not None:
            logger.close()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bag_run.json").write_text(json.dumps(result.summary, indent=2, allow_nan=False) + "\n")
    draw_topdown(result, out / "topdown.png")
    return result


def iter_topic_overrides(items: list[str]) -> Iterator[tuple[str, str]]:
    """``key=value`` pairs of the ``--topics`` option (comma-separated or repeated)."""
    for item in items:
        for part in item.split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise ValueError(f"--topics takes key=/topic pairs, got {part!r}")
            k, v = part.split("=", 1)
            yield k.strip(), v.strip()
