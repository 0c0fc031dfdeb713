"""Data types shared by every seam of r2f.

Conventions (one for the whole code base):

* World frame: Y up, floor plane XZ (as in Habitat and ProcTHOR).
* Camera pose: 4x4 camera-to-world matrix with camera axes in the OpenCV
  optical convention (x right, y down, z forward).
* Agent heading ("yaw"): radians about +Y; yaw 0 faces -Z, positive yaw turns
  left (towards -X), matching Habitat's quaternion convention.
* Depth: metres, float32, ``inf`` for "no return within range", ``nan`` for
  invalid pixels.
* Features: float32, L2-normalised along the last axis.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.floating[Any]]
IntArray = NDArray[np.integer[Any]]


class Action(enum.IntEnum):
    """Discrete agent actions (Habitat's ObjectNav action space)."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a ``width`` x ``height`` image (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
        """Square-pixel intrinsics from a horizontal field of view in degrees."""
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov must be in (0, 180) degrees, got {hfov_deg}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width / 2.0) / self.fx))

    def matrix(self) -> NDArray[np.float64]:
        """The 3x3 calibration matrix K."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
        )


@dataclass
class Observation:
    """One posed RGB-D frame as a robot or simulator delivers it.

    Attributes:
        rgb: (H, W, 3) uint8 colour image.
        depth: (H, W) float32 metres; ``inf`` beyond the sensor range, ``nan`` invalid.
        pose: (4, 4) float64 camera-to-world transform (OpenCV camera axes).
        intrinsics: camera intrinsics matching ``rgb`` and ``depth``.
        agent_position: (3,) float64 position of the agent's base on the floor.
        agent_yaw: heading in radians (see module docstring).
        semantic: optional (H, W) int32 instance ids (``-1`` = nothing); only the
            ``label`` encoder may read it.
        step: index of this frame within the episode.
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    pose: NDArray[np.float64]
    intrinsics: CameraIntrinsics
    agent_position: NDArray[np.float64]
    agent_yaw: float
    semantic: NDArray[np.int32] | None = None
    step: int = 0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the problem if the frame is malformed."""
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.depth.ndim != 2 or self.depth.size == 0:
            raise ValueError(f"depth must be a non-empty (H, W) image, got shape {self.depth.shape}")
        if self.depth.shape != (h, w):
            raise ValueError(f"depth shape {self.depth.shape} does not match intrinsics {(h, w)}")
        if self.rgb.shape != (h, w, 3):
            raise ValueError(f"rgb shape {self.rgb.shape} does not match intrinsics {(h, w, 3)}")
        if self.pose.shape != (4, 4) or not np.all(np.isfinite(self.pose)):
            raise ValueError("pose must be a finite 4x4 camera-to-world matrix")
        if self.semantic is not None and self.semantic.shape != (h, w):
            raise ValueError(f"semantic shape {self.semantic.shape} does not match {(h, w)}")
        # One comparison pass: -inf and negative values are < 0, nan and +inf are not.
        if np.any(self.depth < 0):
            raise ValueError("depth has negative values")


@dataclass
class Goal:
    """One goal object instance of an episode (Habitat objectnav schema)."""

    object_id: str
    object_name: str
    object_category: str
    position: NDArray[np.float64]


@dataclass
class Episode:
    """An ObjectNav (or VLN, when ``instruction_text`` is set) episode.

    Attributes:
        episode_id: unique id within its file.
        scene_id: ``<houses file>#<zero-based line index>`` (or a plain json path).
        start_position: (3,) agent base position on the floor.
        start_rotation: (4,) quaternion x, y, z, w (yaw about +Y).
        object_category: target category (ObjectNav) or the target's category (VLN).
        goals: all goal instances (ObjectNav) or the single target instance (VLN).
        instruction_text: free-form instruction for VLN episodes.
        info: extra fields (geodesic_distance, euclidean_distance, ...).
    """

    episode_id: str
    scene_id: str
    start_position: NDArray[np.float64]
    start_rotation: NDArray[np.float64]
    object_category: str
    goals: list[Goal] = field(default_factory=list)
    instruction_text: str | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def query(self) -> str:
        """The text the agent is given: the instruction for VLN, else the category."""
        return self.instruction_text if self.instruction_text else self.object_category


@dataclass
class FeatureMap:
    """A dense, language-aligned feature map of one image.

    Attributes:
        features: (h, w, D) float32, unit L2 norm along the last axis.
        image_height: H of the image the map was computed from (pixels).
        image_width: W of the image the map was computed from (pixels).
        room_ids: optional room-type channel, (h, w) int16: the index into ``room_types`` of the
            room each cell shows (its floor, walls or ceiling), -1 where it shows no room (an
            object, the outside, nothing); None when the encoder has no such channel.
        room_types: the room-type names ``room_ids`` indexes (ProcTHOR ``roomType``).

    Pixel (u, v) (column, row) of the H x W image falls into cell
    ``(floor(v * h / H), floor(u * w / W))``: cells tile the image uniformly.
    """

    features: NDArray[np.float32]
    image_height: int
    image_width: int
    room_ids: NDArray[np.int16] | None = None
    room_types: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.room_ids is not None and self.room_ids.shape != self.features.shape[:2]:
            raise ValueError(
                f"FeatureMap.room_ids must be (h, w) = {self.features.shape[:2]}, got {self.room_ids.shape}"
            )

    @property
    def grid_shape(self) -> tuple[int, int]:
        return int(self.features.shape[0]), int(self.features.shape[1])

    def cells_of_pixels(
        self, u: NDArray[np.integer[Any]], v: NDArray[np.integer[Any]]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Cell (rows, cols), each (N,), of pixel columns ``u`` (N,) and rows ``v`` (N,)."""
        h, w = self.grid_shape
        rows = np.clip((np.asarray(v, dtype=np.int64) * h) // self.image_height, 0, h - 1)
        cols = np.clip((np.asarray(u, dtype=np.int64) * w) // self.image_width, 0, w - 1)
        return rows, cols

    def at_pixels(self, u: NDArray[np.integer[Any]], v: NDArray[np.integer[Any]]) -> NDArray[np.float32]:
        """Features (N, D) at pixel columns ``u`` (N,) and rows ``v`` (N,)."""
        rows, cols = self.cells_of_pixels(u, v)
        return self.features[rows, cols]

    def rooms_at_pixels(self, u: NDArray[np.integer[Any]], v: NDArray[np.integer[Any]]) -> NDArray[np.int16]:
        """Room-type indices (N,) at pixel columns ``u`` (N,) and rows ``v`` (N,) (-1: no room);
        requires the room channel (``room_ids``)."""
        if self.room_ids is None:
            raise ValueError("this feature map has no room-type channel (room_ids)")
        rows, cols = self.cells_of_pixels(u, v)
        return self.room_ids[rows, cols]

    def cell_center_pixel(self, row: int, col: int) -> tuple[float, float]:
        """Pixel (u, v) at the centre of cell (row, col)."""
        h, w = self.grid_shape
        return (col + 0.5) * self.image_width / w - 0.5, (row + 0.5) * self.image_height / h - 0.5
