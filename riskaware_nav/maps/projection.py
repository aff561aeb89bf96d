"""Georeferencing: camera pixels ↔ the ground plane z = 0 of the map frame, as a homography.

Camera: a pinhole with the intrinsics of ``sensor_msgs/CameraInfo`` K (fx, fy, cx, cy; pixel
centres at integer coordinates), no distortion. Pose: that of the camera's *optical* frame
(REP 103: z forward, x right, y down) in the map frame (z up): a rotation R (optical → map) and
the camera's position t, so a nadir camera has its z axis along −z of the map.

A ground point X = (x, y, 0) is seen at pixel p ~ K Rᵀ (X − t): ground → pixel is the homography
G = K Rᵀ [e₁ e₂ −t]. A pixel whose ray points at or above the horizon has no ground point and is
dropped; so is a ground point farther than ``max_range`` from the point below the camera.
:func:`project_layers` resamples a frame's image-shaped layers into the window of an
axis-aligned map (:mod:`riskaware_nav.maps.grid`'s convention) that the frame covers, with one
``cv2.warpPerspective`` of all layers and a mask of the cells seen; :func:`view_ground` says
only where the frame lies in that window, for the fusion core to project each cell itself.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike, NDArray

    from riskaware_nav.maps.grid import MapGeometry

__all__ = [
    'CameraModel',
    'CameraPose',
    'GroundView',
    'OutsideAreaError',
    'PoseError',
    'Projection',
    'ProjectionError',
    'Window',
    'camera_model',
    'camera_pose',
    'ground_homography',
    'image_to_ground',
    'look_rotation',
    'mounted_pose',
    'project_layers',
    'quaternion_of',
    'rotation_of',
    'view_ground',
]

UNIT_TOLERANCE = 1e-3
"""How far a quaternion's norm may be from 1."""


class ProjectionError(ValueError):
    """A frame that cannot be projected onto the ground: bad intrinsics, no ground in view."""


class OutsideAreaError(ProjectionError):
    """A frame whose ground footprint does not overlap the map area."""


class PoseError(ValueError):
    """A camera pose that is not a pose: NaN, or a quaternion that is not a unit one."""


class CameraModel(NamedTuple):
    """Pinhole intrinsics (pixels) of a ``height`` × ``width`` image."""

    fx: float
    fy: float
    cx: float
    cy: float
    height: int
    width: int

    def matrix(self) -> NDArray[np.float64]:
        """The 3×3 intrinsic matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], float)

    def scaled(self, height: int, width: int) -> CameraModel:
        """The same camera seen at another image size (a resized image or per-frame map)."""
        sx, sy = width / self.width, height / self.height
        return CameraModel(
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
            height,
            width,
        )


class CameraPose(NamedTuple):
    """The optical frame in the map frame: rotation R (optical → map) and position t (m)."""

    rotation: NDArray[np.float64]
    position: NDArray[np.float64]


class Window(NamedTuple):
    """The rows × cols block of a map whose top-left pixel is (row0, col0)."""

    row0: int
    col0: int
    rows: int
    cols: int


class Projection(NamedTuple):
    """A frame resampled into a map window: its layers there, and which cells it sees.

    ``stack`` is rows × cols × (layers + 1) float32 (uint8 labels are exact in float32): the
    layers, then 1 in the cells the frame sees and 0 elsewhere.
    """

    window: Window
    stack: NDArray[np.float32]

    @property
    def valid(self) -> NDArray[np.bool_]:
        """The cells the frame sees."""
        seen: NDArray[np.bool_] = self.stack[..., -1] > 0
        return seen

    @property
    def layers(self) -> tuple[NDArray[np.float32], ...]:
        """The layers, as views of ``stack``."""
        return tuple(self.stack[..., k] for k in range(self.stack.shape[2] - 1))


class GroundView(NamedTuple):
    """Where a frame lies over a map window, for the fusion core to project each cell into it.

    ``geometry``: 23 float64, the layout of ``ra_fuse_view`` in ``_fusion.c``: the homography
    window cell (col, row, 1) → pixel, the ground offset of cell (0, 0) from the camera, the
    cell size, max_range², fx, fy, cx, cy, the map z of the optical axes, the camera's height,
    the cell size, the image's half-diagonal² (px²).
    """

    window: Window
    camera: CameraModel
    geometry: NDArray[np.float64]


def camera_model(k: ArrayLike, height: int, width: int) -> CameraModel:
    """Intrinsics from CameraInfo's row-major K; ProjectionError for a zero or bad focal length."""
    values = np.asarray(k, dtype=np.float64).ravel()
    if values.size != 9:
        msg = f'camera matrix K needs 9 values, got {values.size}'
        raise ProjectionError(msg)
    fx, fy, cx, cy = values[0], values[4], values[2], values[5]
    if not (fx > 0 and fy > 0 and math.isfinite(fx) and math.isfinite(fy)):
        msg = f'camera focal length must be positive, got fx={fx:g} px, fy={fy:g} px'
        raise ProjectionError(msg)
    if not (math.isfinite(cx) and math.isfinite(cy)):
        msg = f'camera principal point must be finite, got ({cx:g}, {cy:g}) px'
        raise ProjectionError(msg)
    if height < 1 or width < 1:
        msg = f'camera image size must be positive, got {width} × {height} px'
        raise ProjectionError(msg)
    return CameraModel(float(fx), float(fy), float(cx), float(cy), int(height), int(width))


def rotation_of(quaternion: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion (x, y, z, w); PoseError for NaN or non-unit ones."""
    q = np.asarray(quaternion, dtype=np.float64)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        msg = f'orientation must be 4 finite numbers (x, y, z, w), got {q.tolist()}'
        raise PoseError(msg)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        msg = f'orientation quaternion has norm {norm:.4f}, expected a unit quaternion'
        raise PoseError(msg)
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_of(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (x, y, z, w), w ≥ 0, of a rotation matrix."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    out: NDArray[np.float64] = np.array(q) / np.linalg.norm(q)
    return out if out[3] >= 0 else -out


def camera_pose(position: ArrayLike, quaternion: ArrayLike) -> CameraPose:
    """A validated pose from a position (m) and an orientation quaternion (x, y, z, w)."""
    t = np.asarray(position, dtype=np.float64)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        msg = f'position must be 3 finite numbers (m), got {t.tolist()}'
        raise PoseError(msg)
    return CameraPose(rotation_of(quaternion), t)


def look_rotation(yaw: float, pitch: float) -> NDArray[np.float64]:
    """Optical-frame rotation of a camera whose image top faces ``yaw`` (rad from map +x).

    ``pitch`` (rad) tilts the optical axis from straight down (0) towards the yaw direction.
    """
    forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    z = math.cos(pitch) * np.array([0.0, 0.0, -1.0]) + math.sin(pitch) * forward
    return np.stack([right, np.cross(z, right), z], axis=1)


def ground_homography(camera: CameraModel, pose: CameraPose) -> NDArray[np.float64]:
    """The 3×3 homography G that maps ground points (x, y, 1) to homogeneous pixels."""
    extrinsic = pose.rotation.T @ np.column_stack(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], -pose.position]
    )
    homography: NDArray[np.float64] = camera.matrix() @ extrinsic
    return homography


def _rays(
    camera: CameraModel, pose: CameraPose, u: ArrayLike, v: ArrayLike
) -> NDArray[np.float64]:
    """Map-frame ray directions (N×3) of pixels (u, v)."""
    uu, vv = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
    pixels = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])
    return (pose.rotation @ np.linalg.solve(camera.matrix(), pixels)).T


def image_to_ground(
    camera: CameraModel, pose: CameraPose, u: float, v: float
) -> tuple[float, float]:
    """Ground point (x, y) of pixel (u, v); ProjectionError at or above the horizon."""
    ray = _rays(camera, pose, u, v)[0]
    if not ray[2] < 0:
        msg = f'pixel ({u:g}, {v:g}) looks at or above the horizon'
        raise ProjectionError(msg)
    x, y, _ = pose.position + ray * (pose.position[2] / -ray[2])
    return float(x), float(y)


def _check_view(camera: CameraModel, pose: CameraPose) -> NDArray[np.float64]:
    """The ray directions of the image corners; ProjectionError when no ground is in view."""
    height = float(pose.position[2])
    if not height > 0:
        msg = f'camera at z = {height:g} m is not above the ground plane z = 0'
        raise ProjectionError(msg)
    corners = _rays(
        camera,
        pose,
        [-0.5, camera.width - 0.5, camera.width - 0.5, -0.5],
        [-0.5, -0.5, camera.height - 0.5, camera.height - 0.5],
    )
    if not corners[:, 2].min() < -1e-9:  # the lowest ray is linear in (u, v): a corner
        tilt = math.degrees(math.acos(float(np.clip(-pose.rotation[2, 2], -1.0, 1.0))))
        msg = (
            f'camera looks at or above the horizon (optical axis {tilt:.1f}° from straight '
            'down): no pixel sees the ground'
        )
        raise ProjectionError(msg)
    return corners


def _window(camera: CameraModel, pose: CameraPose, area: MapGeometry, max_range: float) -> Window:
    """The window of ``area`` that can hold the frame's ground points (within range)."""
    if not max_range > 0:
        msg = f'max_range must be positive, got {max_range}'
        raise ProjectionError(msg)
    corners = _check_view(camera, pose)
    tx, ty, tz = pose.position
    x0, x1, y0, y1 = tx - max_range, tx + max_range, ty - max_range, ty + max_range
    if corners[:, 2].max() < 0:  # every corner sees the ground: the footprint is their hull
        hits = pose.position + corners * (tz / -corners[:, 2:3])
        x0, x1 = max(x0, hits[:, 0].min()), min(x1, hits[:, 0].max())
        y0, y1 = max(y0, hits[:, 1].min()), min(y1, hits[:, 1].max())
    res = area.resolution
    col0 = max(math.floor((x0 - area.origin_x) / res), 0)
    col1 = min(math.ceil((x1 - area.origin_x) / res), area.width)
    j0 = max(math.floor((y0 - area.origin_y) / res), 0)
    j1 = min(math.ceil((y1 - area.origin_y) / res), area.height)
    if col1 <= col0 or j1 <= j0:
        msg = (
            f'frame footprint x {x0:.1f}..{x1:.1f} m, y {y0:.1f}..{y1:.1f} m lies outside the '
            f'area x {area.origin_x:g}..{area.origin_x + area.width * res:g} m, '
            f'y {area.origin_y:g}..{area.origin_y + area.height * res:g} m'
        )
        raise OutsideAreaError(msg)
    return Window(area.height - j1, col0, j1 - j0, col1 - col0)


def project_layers(
    camera: CameraModel,
    pose: CameraPose,
    area: MapGeometry,
    layers: Sequence[NDArray[np.generic]],
    *,
    max_range: float,
) -> Projection:
    """Resample image-shaped layers (camera.height × camera.width) into the map ``area``.

    Nearest-neighbour, so labels and the costs of one pixel stay together; all layers are
    warped at once, as the channels of one float32 image. A cell is valid
    when its centre is seen by the camera, in front of it and within ``max_range`` metres
    (horizontally) of the point below it. ProjectionError when no pixel sees the ground,
    OutsideAreaError when the footprint misses the area.
    """
    for layer in layers:
        if layer.shape[:2] != (camera.height, camera.width):
            msg = (
                f'layer of shape {layer.shape} does not fit the '
                f'{camera.height}×{camera.width} camera'
            )
            raise ProjectionError(msg)
    window = _window(camera, pose, area, max_range)
    res = area.resolution
    to_ground, to_pixel = _window_homography(camera, pose, area, window)
    size = (window.cols, window.rows)
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    # One warp of every layer at once (float32 channels hold uint8 labels exactly), plus a
    # channel of ones that tells the pixels inside the image from the border: it becomes the
    # projection's mask of the cells seen.
    ones = np.ones((camera.height, camera.width), np.float32)
    stack = cv2.merge([np.asarray(layer, np.float32) for layer in layers] + [ones])
    warped = np.asarray(cv2.warpPerspective(stack, to_pixel, size, flags=flags), np.float32)
    warped = warped.reshape(window.rows, window.cols, len(layers) + 1)
    # Depth and squared range are affine and convex in (c', r'): where they hold at the four
    # window corners they hold everywhere, and the per-cell test is skipped.
    cols = np.arange(window.cols, dtype=np.float64)[None, :]
    rows = np.arange(window.rows, dtype=np.float64)[:, None]
    corner_c = np.array([0.0, window.cols - 1.0, 0.0, window.cols - 1.0])
    corner_r = np.array([0.0, 0.0, window.rows - 1.0, window.rows - 1.0])
    seen = warped[..., -1]
    if not np.all(to_pixel[2, 0] * corner_c + to_pixel[2, 1] * corner_r + to_pixel[2, 2] > 0):
        seen[~(to_pixel[2, 0] * cols + to_pixel[2, 1] * rows + to_pixel[2, 2] > 0)] = 0.0
    x0 = to_ground[0, 2] - pose.position[0]
    y0 = to_ground[1, 2] - pose.position[1]
    reach = max_range * max_range
    if not np.all((x0 + res * corner_c) ** 2 + (y0 - res * corner_r) ** 2 <= reach):
        dx, dy = x0 + res * cols, y0 - res * rows
        seen[~(dx * dx + dy * dy <= reach)] = 0.0
    return Projection(window, warped)


def _window_homography(
    camera: CameraModel, pose: CameraPose, area: MapGeometry, window: Window
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Window pixel (c', r') → ground (x, y) and → image pixel (homogeneous), as two 3×3.

    Window pixel (c', r') is the centre of map pixel (row0 + r', col0 + c').
    """
    res = area.resolution
    to_ground = np.array(
        [
            [res, 0.0, area.origin_x + (window.col0 + 0.5) * res],
            [0.0, -res, area.origin_y + (area.height - window.row0 - 0.5) * res],
            [0.0, 0.0, 1.0],
        ]
    )
    return to_ground, ground_homography(camera, pose) @ to_ground


def view_ground(
    camera: CameraModel, pose: CameraPose, area: MapGeometry, *, max_range: float
) -> GroundView:
    """Where the frame lies over the window of ``area`` it covers, for ``log_probability``.

    A cell is seen as in :func:`project_layers`: in front of the camera, within
    ``max_range``, its centre inside the image (the core projects it). ProjectionError
    when no pixel sees the ground, OutsideAreaError when the footprint misses the area.
    """
    window = _window(camera, pose, area, max_range)
    to_ground, to_pixel = _window_homography(camera, pose, area, window)
    x, y, height = pose.position
    geometry = np.concatenate(
        [
            to_pixel.ravel(),
            [to_ground[0, 2] - x, to_ground[1, 2] - y, area.resolution, max_range * max_range],
            [camera.fx, camera.fy, camera.cx, camera.cy],
            pose.rotation[2],
            [height, area.resolution, (camera.width / 2) ** 2 + (camera.height / 2) ** 2],
        ]
    )
    return GroundView(window, camera, geometry)


def mounted_pose(
    body_position: ArrayLike,
    body_quaternion: ArrayLike,
    mount_translation: ArrayLike,
    mount_quaternion: ArrayLike,
) -> CameraPose:
    """The optical frame's pose from a body pose (e.g. nav_msgs/Odometry) and a fixed mount.

    The mount is the optical frame in the body frame (``base_link`` → ``camera_optical``).
    """
    body = camera_pose(body_position, body_quaternion)
    mount = camera_pose(mount_translation, mount_quaternion)
    return CameraPose(
        body.rotation @ mount.rotation, body.position + body.rotation @ mount.position
    )
