"""Synthetic UAV flights: a large ground world, a camera trajectory, frames rendered from both.

The world is a patchwork of scenes from :mod:`riskaware_nav.synthesis.recipes` (one per ``tile``
metres square, kinds drawn as the domain's style draws them) at a given resolution, object sizes
in metres as in the synthetic data set (a car is about 4 m long). A camera frame is the world
seen through the inverse of the ground homography
(:func:`riskaware_nav.maps.projection.ground_homography`, linear for the image, nearest for the
labels), then the domain's sensor effects. A flight bag holds, besides the images and their
ground-truth labels (:mod:`riskaware_nav.io.bags`' topics), the camera's pose on
:data:`POSE_TOPIC` (``geometry_msgs/PoseStamped``, optical frame in ``map``,
the image's stamp), CameraInfo, and the world's ground truth: class indices on
:data:`WORLD_LABEL_TOPIC` (mono8 ``sensor_msgs/Image``, image-shaped: row 0 is the world's
north edge) and its geometry on :data:`WORLD_INFO_TOPIC` (``nav_msgs/MapMetaData``).
"""

from __future__ import annotations

import math
import shutil
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np
from rosbags.rosbag2 import Writer, WriterError
from rosbags.typesys.stores import ros2_jazzy

from riskaware_nav.io.bags import (
    CAMERA_INFO_TOPIC,
    CAMERA_INFO_TYPE,
    DEFAULT_START_NS,
    IMAGE_TOPIC,
    IMAGE_TYPE,
    LABEL_TOPIC,
    STORAGES,
    TYPESTORE,
    BagError,
    CameraInfo,
    Header,
    Image,
    Time,
    camera_info_message,
    image_message,
    open_bag,
)
from riskaware_nav.io.images import decode_image
from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.maps.projection import (
    CameraModel,
    CameraPose,
    ProjectionError,
    camera_pose,
    ground_homography,
    look_rotation,
    quaternion_of,
)
from riskaware_nav.semantics.classes import IGNORE_LABEL
from riskaware_nav.synthesis.canvas import Canvas
from riskaware_nav.synthesis.recipes import SCENE_KINDS, compose
from riskaware_nav.synthesis.synth import DOMAINS, SynthError, domain_style, sensor_effects

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from numpy.typing import NDArray

__all__ = [
    'MAX_FLIGHT_FRAMES',
    'MAX_WORLD_PIXELS',
    'POSE_TOPIC',
    'TRAJECTORIES',
    'WORLD_INFO_TOPIC',
    'WORLD_LABEL_TOPIC',
    'FlightBag',
    'Waypoint',
    'World',
    'freeform',
    'lawnmower',
    'make_world',
    'pinhole',
    'read_flight',
    'render_frame',
    'world_geometry',
    'write_flight_bag',
]

POSE_TOPIC = '/uav/camera/pose'
WORLD_LABEL_TOPIC = '/world/labels'
WORLD_INFO_TOPIC = '/world/map_metadata'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
MAP_INFO_TYPE = 'nav_msgs/msg/MapMetaData'
TRAJECTORIES = ('lawnmower', 'freeform')

MAX_WORLD_PIXELS = 100_000_000
"""Most pixels of a world: 1.3 GB at 13 bytes a pixel (float RGB and a class index)."""
MAX_FLIGHT_FRAMES = 10_000
"""Most frames of a flight."""

METRES_PER_SCALE = 0.2
"""Ground metres of one pixel of a synthetic-data-set frame at object scale 1."""

PoseStamped = ros2_jazzy.geometry_msgs__msg__PoseStamped
Pose = ros2_jazzy.geometry_msgs__msg__Pose
Point = ros2_jazzy.geometry_msgs__msg__Point
Quaternion = ros2_jazzy.geometry_msgs__msg__Quaternion
MapMetaData = ros2_jazzy.nav_msgs__msg__MapMetaData


class World(NamedTuple):
    """A ground world: float RGB (0–1) and class indices, image-shaped, and where it lies."""

    image: NDArray[np.float32]
    labels: NDArray[np.uint8]
    geometry: MapGeometry
    domain: str


class Waypoint(NamedTuple):
    """A camera pose along a trajectory: position (m), yaw of the image top, pitch (rad)."""

    x: float
    y: float
    z: float
    yaw: float
    pitch: float

    def pose(self) -> CameraPose:
        """The optical frame's pose."""
        return camera_pose(
            [self.x, self.y, self.z], quaternion_of(look_rotation(self.yaw, self.pitch))
        )


class FlightBag(NamedTuple):
    """What a flight bag holds besides its frames: the world truth, camera, poses by stamp."""

    world_labels: NDArray[np.uint8]
    world_geometry: MapGeometry
    camera: CameraModel
    poses: dict[int, tuple[tuple[float, float, float], tuple[float, float, float, float]]]


def make_world(
    seed: int,
    size: tuple[float, float] = (200.0, 200.0),
    resolution: float = 0.1,
    domain: str = 'aeroscapes',
    tile: float = 60.0,
) -> World:
    """A ``size`` = (width, height) metre world at ``resolution`` m/px, origin (0, 0)."""
    style = domain_style(domain)
    if not tile > 0:
        msg = f'tiles must be > 0 m, got {tile:g}'
        raise SynthError(msg)
    geometry = world_geometry(size, resolution)
    height, width = geometry.height, geometry.width
    tile_px = max(32, round(tile / resolution))
    image = np.zeros((height, width, 3), np.float32)
    labels = np.zeros((height, width), np.uint8)
    scale = METRES_PER_SCALE / resolution
    for k, (top, left) in enumerate(
        (r, c) for r in range(0, height, tile_px) for c in range(0, width, tile_px)
    ):
        rng = np.random.default_rng([seed, DOMAINS.index(domain), k, 17])
        rows, cols = min(tile_px, height - top), min(tile_px, width - left)
        canvas = Canvas(rng, style, (rows, cols), scale)
        compose(canvas, str(rng.choice(SCENE_KINDS, p=style.scenes)))
        image[top : top + rows, left : left + cols] = canvas.image
        labels[top : top + rows, left : left + cols] = canvas.label
    if style.labelled is not None:
        labels[~np.isin(labels, style.labelled)] = IGNORE_LABEL
    return World(image, labels, geometry, domain)


def world_geometry(size: tuple[float, float], resolution: float) -> MapGeometry:
    """Where a ``size`` = (width, height) metre world at ``resolution`` m/px lies (origin 0, 0).

    Raises:
        SynthError: not finite and > 0, or outside 32 × 32 to :data:`MAX_WORLD_PIXELS` pixels.
    """
    if not all(math.isfinite(v) and v > 0 for v in (*size, resolution)):
        msg = (
            f'world size and resolution must be finite and > 0, got {size[0]:g} × '
            f'{size[1]:g} m at {resolution:g} m/px'
        )
        raise SynthError(msg)
    width, height = (round(min(v / resolution, 1e18)) for v in size)
    if width < 32 or height < 32 or width * height > MAX_WORLD_PIXELS:
        msg = (
            f'world {size[0]:g} × {size[1]:g} m at {resolution:g} m/px is {width} × {height} px, '
            f'must be at least 32 × 32 and at most {MAX_WORLD_PIXELS} px (13 bytes a pixel)'
        )
        raise SynthError(msg)
    return MapGeometry(height, width, resolution, 0.0, 0.0)


def pinhole(height: int, width: int, horizontal_fov: float) -> CameraModel:
    """A camera of the given size and horizontal field of view (degrees), square pixels."""
    if not 0 < horizontal_fov < 180:
        msg = f'horizontal field of view must be in (0, 180) degrees, got {horizontal_fov}'
        raise SynthError(msg)
    if height < 1 or width < 1:
        msg = f'a camera needs at least 1 × 1 pixels, got {height} × {width}'
        raise SynthError(msg)
    focal = width / 2 / math.tan(math.radians(horizontal_fov) / 2)
    return CameraModel(focal, focal, (width - 1) / 2, (height - 1) / 2, height, width)


def _extent(world: World | MapGeometry, margin: float) -> tuple[float, float, float, float]:
    if not (math.isfinite(margin) and margin >= 0):
        msg = f'the margin must be finite and >= 0 m, got {margin:g}'
        raise SynthError(msg)
    g = world if isinstance(world, MapGeometry) else world.geometry
    x0, y0 = g.origin_x + margin, g.origin_y + margin
    x1, y1 = (
        g.origin_x + g.width * g.resolution - margin,
        g.origin_y + g.height * g.resolution - margin,
    )
    if x1 <= x0 or y1 <= y0:
        msg = f'a margin of {margin:g} m leaves no room to fly in the world'
        raise SynthError(msg)
    return x0, y0, x1, y1


def lawnmower(
    world: World | MapGeometry,
    *,
    altitude: float,
    spacing: float,
    step: float,
    margin: float,
    pitch: float = 0.0,
) -> list[Waypoint]:
    """Legs along x, ``spacing`` m apart, a frame every ``step`` m; yaw follows the leg.

    ``world`` may be just its geometry (to check a flight before the world is made).
    """
    if not all(math.isfinite(v) and v > 0 for v in (spacing, step, altitude)):
        msg = f'altitude, spacing and step must be finite and > 0 m, got {altitude:g}, '
        msg += f'{spacing:g} and {step:g} m'
        raise SynthError(msg)
    if not -90 < pitch < 90:
        msg = f'pitch must be in (-90, 90) degrees, got {pitch:g}'
        raise SynthError(msg)
    x0, y0, x1, y1 = _extent(world, margin)
    frames = (math.floor((y1 - y0) / spacing) + 1) * (math.floor((x1 - x0) / step) + 1)
    if frames > MAX_FLIGHT_FRAMES:
        msg = (
            f'legs {spacing:g} m apart with a frame every {step:g} m make {frames} frames, '
            f'at most {MAX_FLIGHT_FRAMES}'
        )
        raise SynthError(msg)
    out = []
    legs = np.arange(y0, y1 + 1e-9, spacing)
    for leg, y in enumerate(legs):
        xs = np.arange(x0, x1 + 1e-9, step)
        yaw = 0.0 if leg % 2 == 0 else math.pi
        for x in xs if leg % 2 == 0 else xs[::-1]:
            out.append(Waypoint(float(x), float(y), altitude, yaw, math.radians(pitch)))
    return out


def freeform(
    world: World | MapGeometry,
    *,
    altitude: float,
    count: int,
    margin: float,
    seed: int,
    max_pitch: float = 25.0,
) -> list[Waypoint]:
    """A smooth closed Lissajous-like curve; yaw along the heading with a wobble, pitch 0–max.

    ``world`` may be just its geometry (to check a flight before the world is made).
    """
    if not 2 <= count <= MAX_FLIGHT_FRAMES:
        msg = f'a free-form flight needs 2 to {MAX_FLIGHT_FRAMES} frames, got {count}'
        raise SynthError(msg)
    if not (math.isfinite(altitude) and altitude > 0 and 0 <= max_pitch < 90):
        msg = 'altitude must be finite and > 0 m and max pitch in [0, 90) degrees, got '
        msg += f'{altitude:g} m and {max_pitch:g} degrees'
        raise SynthError(msg)
    x0, y0, x1, y1 = _extent(world, margin)
    rng = np.random.default_rng([seed, 23])
    a, b, phase = int(rng.integers(1, 3)), int(rng.integers(2, 4)), rng.uniform(0, math.pi)
    t = np.linspace(0, 2 * math.pi, count, endpoint=False)
    xs = (x0 + x1) / 2 + (x1 - x0) / 2 * np.sin(a * t + phase)
    ys = (y0 + y1) / 2 + (y1 - y0) / 2 * np.sin(b * t)
    heading = np.arctan2(np.gradient(ys), np.gradient(xs))
    yaw = heading + 0.3 * np.sin(3 * t)
    pitch = np.radians(max_pitch) * 0.5 * (1 - np.cos(2 * t))
    z = altitude * (1 + 0.1 * np.sin(t))
    return [Waypoint(*map(float, v)) for v in zip(xs, ys, z, yaw, pitch, strict=True)]


def render_frame(
    world: World, camera: CameraModel, pose: CameraPose, rng: np.random.Generator
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """The camera's RGB image and ground-truth labels of the world (IGNORE_LABEL off-world)."""
    corners = np.array(
        [[0, 0], [camera.width, 0], [camera.width, camera.height], [0, camera.height]]
    )
    rays = pose.rotation @ np.linalg.solve(camera.matrix(), np.vstack([corners.T, np.ones(4)]))
    if not rays[2].max() < 0:
        msg = 'the horizon is in view: a synthetic frame must see only the ground'
        raise ProjectionError(msg)
    g = world.geometry
    to_ground = np.array(
        [
            [g.resolution, 0.0, g.origin_x + 0.5 * g.resolution],
            [0.0, -g.resolution, g.origin_y + (g.height - 0.5) * g.resolution],
            [0.0, 0.0, 1.0],
        ]
    )
    to_pixel = ground_homography(camera, pose) @ to_ground  # world pixel → camera pixel
    size = (camera.width, camera.height)
    image = np.asarray(
        cv2.warpPerspective(world.image, to_pixel, size, flags=cv2.INTER_LINEAR), np.float32
    )
    labels = np.asarray(
        cv2.warpPerspective(
            world.labels, to_pixel, size, flags=cv2.INTER_NEAREST, borderValue=IGNORE_LABEL
        ),
        np.uint8,
    )
    scale = min(camera.height / 360, camera.width / 480)
    rgb = sensor_effects(rng, domain_style(world.domain), image, scale)
    return rgb, labels


def write_flight_bag(
    path: Path,
    world: World,
    camera: CameraModel,
    waypoints: Sequence[Waypoint],
    *,
    seed: int = 0,
    storage: str = 'mcap',
    period_ns: int = 500_000_000,
    start_ns: int = DEFAULT_START_NS,
) -> int:
    """Render every waypoint's frame and write the flight bag at ``path``; return the count."""
    if storage not in STORAGES:
        msg = f'unknown storage {storage!r} (choose from {", ".join(STORAGES)})'
        raise BagError(msg)
    if abs(camera.fx - camera.fy) > 1e-6 * camera.fx:
        msg = 'a flight bag camera needs square pixels (fx = fy)'
        raise BagError(msg)
    try:
        writer = Writer(path, version=9, storage_plugin=STORAGES[storage])
    except WriterError as exc:
        msg = f'cannot write bag {path}: {exc}'
        raise BagError(msg) from None
    try:
        with writer:
            topics = {
                name: writer.add_connection(name, kind, typestore=TYPESTORE)
                for name, kind in (
                    (IMAGE_TOPIC, IMAGE_TYPE),
                    (LABEL_TOPIC, IMAGE_TYPE),
                    (CAMERA_INFO_TOPIC, CAMERA_INFO_TYPE),
                    (POSE_TOPIC, POSE_TYPE),
                    (WORLD_LABEL_TOPIC, IMAGE_TYPE),
                    (WORLD_INFO_TOPIC, MAP_INFO_TYPE),
                )
            }
            stamp = Time(sec=start_ns // 10**9, nanosec=start_ns % 10**9)
            world_header = Header(stamp=stamp, frame_id='map')
            g = world.geometry
            info = MapMetaData(
                map_load_time=stamp,
                resolution=g.resolution,
                width=g.width,
                height=g.height,
                origin=Pose(
                    position=Point(x=g.origin_x, y=g.origin_y, z=0.0),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            writer.write(
                topics[WORLD_LABEL_TOPIC],
                start_ns,
                TYPESTORE.serialize_cdr(image_message(world_header, world.labels), IMAGE_TYPE),
            )
            writer.write(
                topics[WORLD_INFO_TOPIC], start_ns, TYPESTORE.serialize_cdr(info, MAP_INFO_TYPE)
            )
            for k, waypoint in enumerate(waypoints):
                t_ns = start_ns + k * period_ns
                time = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
                header = Header(stamp=time, frame_id='camera_optical')
                pose = waypoint.pose()
                image, labels = render_frame(
                    world, camera, pose, np.random.default_rng([seed, k, 5])
                )
                for topic, pixels in ((IMAGE_TOPIC, image), (LABEL_TOPIC, labels)):
                    raw = TYPESTORE.serialize_cdr(image_message(header, pixels), IMAGE_TYPE)
                    writer.write(topics[topic], t_ns, raw)
                camera_info = camera_info_message(header, camera.height, camera.width, camera.fx)
                writer.write(
                    topics[CAMERA_INFO_TOPIC],
                    t_ns,
                    TYPESTORE.serialize_cdr(camera_info, CAMERA_INFO_TYPE),
                )
                x, y, z, w = quaternion_of(pose.rotation)
                stamped = PoseStamped(
                    header=Header(stamp=time, frame_id='map'),
                    pose=Pose(
                        position=Point(x=waypoint.x, y=waypoint.y, z=waypoint.z),
                        orientation=Quaternion(x=x, y=y, z=z, w=w),
                    ),
                )
                writer.write(topics[POSE_TOPIC], t_ns, TYPESTORE.serialize_cdr(stamped, POSE_TYPE))
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)
        raise
    return len(waypoints)


def read_flight(path: Path) -> FlightBag:
    """The world truth, camera and poses of a flight bag; BagError when one is missing."""
    reader = open_bag(path)
    try:
        wanted = (WORLD_LABEL_TOPIC, WORLD_INFO_TOPIC, CAMERA_INFO_TOPIC, POSE_TOPIC)
        connections = [c for c in reader.connections if c.topic in wanted]
        missing = sorted(set(wanted) - {c.topic for c in connections})
        if missing:
            msg = f'bag {path} is not a flight bag: it lacks {", ".join(missing)}'
            raise BagError(msg)
        world_labels: NDArray[np.uint8] | None = None
        info: MapMetaData | None = None
        camera: CameraModel | None = None
        poses: dict[int, tuple[tuple[float, float, float], tuple[float, float, float, float]]] = {}
        for connection, _, raw in reader.messages(connections=connections):
            message = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            if isinstance(message, Image) and connection.topic == WORLD_LABEL_TOPIC:
                world_labels = decode_image(
                    message.encoding, message.height, message.width, message.step, message.data
                )
            elif isinstance(message, MapMetaData):
                info = message
            elif isinstance(message, CameraInfo) and camera is None:
                k = np.asarray(message.k, np.float64)
                camera = CameraModel(
                    float(k[0]),
                    float(k[4]),
                    float(k[2]),
                    float(k[5]),
                    int(message.height),
                    int(message.width),
                )
            elif isinstance(message, PoseStamped):
                stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
                p, q = message.pose.position, message.pose.orientation
                poses[stamp] = ((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
    finally:
        reader.close()
    if world_labels is None or info is None or camera is None:
        msg = f'bag {path}: the world truth or CameraInfo is empty'
        raise BagError(msg)
    geometry = MapGeometry(
        int(info.height),
        int(info.width),
        float(info.resolution),
        float(info.origin.position.x),
        float(info.origin.position.y),
    )
    if world_labels.shape != (geometry.height, geometry.width):
        msg = f'bag {path}: world labels {world_labels.shape} do not fit {geometry}'
        raise BagError(msg)
    return FlightBag(world_labels, geometry, camera, poses)
