"""Projection of camera pixels onto the ground plane, against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.maps.projection import (
    CameraModel,
    OutsideAreaError,
    PoseError,
    ProjectionError,
    camera_model,
    camera_pose,
    image_to_ground,
    look_rotation,
    mounted_pose,
    project_layers,
    quaternion_of,
    rotation_of,
)

# An 8 × 6 camera with f = 100 px: at 10 m one pixel covers 0.1 m of ground.
CAMERA = camera_model([100, 0, 3.5, 0, 100, 2.5, 0, 0, 1], height=6, width=8)
NORTH_UP = (1.0, 0.0, 0.0, 0.0)  # nadir, image top towards map +y (x right = map +x)


def pose(x: float, y: float, z: float, yaw: float = math.pi / 2, pitch: float = 0.0):
    return camera_pose([x, y, z], quaternion_of(look_rotation(yaw, pitch)))


def test_a_nadir_camera_sees_the_ground_below_it_scaled_by_height_over_focal_length() -> None:
    nadir = camera_pose([10.0, 20.0, 50.0], NORTH_UP)
    assert image_to_ground(CAMERA, nadir, 3.5, 2.5) == pytest.approx((10.0, 20.0))
    # 10 px right = 10 · 50 / 100 = 5 m east; 10 px down = 5 m south.
    assert image_to_ground(CAMERA, nadir, 13.5, 12.5) == pytest.approx((15.0, 15.0))
    np.testing.assert_allclose(rotation_of(NORTH_UP), look_rotation(math.pi / 2, 0.0), atol=1e-12)


def test_a_yawed_nadir_camera_turns_its_footprint() -> None:
    east = pose(10.0, 20.0, 50.0, yaw=0.0)  # image top towards +x: image right is −y
    assert image_to_ground(CAMERA, east, 13.5, 2.5) == pytest.approx((10.0, 15.0))
    assert image_to_ground(CAMERA, east, 3.5, 12.5) == pytest.approx((5.0, 20.0))


def test_a_camera_pitched_30_degrees_sees_ahead_at_height_times_tangent() -> None:
    tilted = pose(10.0, 20.0, 50.0, pitch=math.radians(30))
    # The optical axis meets the ground 50 · tan 30° ahead; f · tan 30° px above the centre
    # looks 60° from straight down, f · tan 30° px below it straight down.
    up, down = 2.5 - 100 * math.tan(math.radians(30)), 2.5 + 100 * math.tan(math.radians(30))
    assert image_to_ground(CAMERA, tilted, 3.5, 2.5) == pytest.approx(
        (10.0, 20.0 + 28.8675), abs=1e-3
    )
    assert image_to_ground(CAMERA, tilted, 3.5, up) == pytest.approx(
        (10.0, 20.0 + 86.6025), abs=1e-3
    )
    assert image_to_ground(CAMERA, tilted, 3.5, down) == pytest.approx((10.0, 20.0), abs=1e-9)


def test_a_camera_looking_at_the_sky_is_refused() -> None:
    sky = pose(0.0, 0.0, 50.0, pitch=math.radians(100))
    area = MapGeometry(100, 100, 1.0, -50.0, -50.0)
    with pytest.raises(ProjectionError, match=r'horizon .*100\.0° from straight down'):
        project_layers(CAMERA, sky, area, [np.zeros((6, 8), np.uint8)], max_range=100.0)
    with pytest.raises(ProjectionError, match='horizon'):
        image_to_ground(CAMERA, sky, 3.5, 2.5)


def test_a_nadir_frame_lands_on_the_cells_under_its_pixels() -> None:
    area = MapGeometry(20, 20, 0.1, 0.0, 0.0)
    layer = np.arange(48, dtype=np.float32).reshape(6, 8)
    # Pixel (0, 0) lies at (0.65, 1.25): column 6, grid row 12 = image row 20 - 1 - 12 = 7.
    projection = project_layers(
        CAMERA, camera_pose([1.0, 1.0, 10.0], NORTH_UP), area, [layer], max_range=50.0
    )
    full = np.full((20, 20), np.nan, np.float32)
    r0, c0, rows, cols = projection.window
    full[r0 : r0 + rows, c0 : c0 + cols][projection.valid] = projection.layers[0][projection.valid]
    np.testing.assert_array_equal(full[7:13, 6:14], layer)
    assert np.count_nonzero(~np.isnan(full)) == 48


def test_cells_beyond_the_range_are_dropped() -> None:
    area = MapGeometry(400, 400, 0.5, -100.0, -100.0)
    tilted = pose(0.0, 0.0, 50.0, pitch=math.radians(30))
    camera = CameraModel(100.0, 100.0, 79.5, 59.5, 120, 160)
    near = project_layers(camera, tilted, area, [np.ones((120, 160), np.uint8)], max_range=40.0)
    far = project_layers(camera, tilted, area, [np.ones((120, 160), np.uint8)], max_range=500.0)
    assert 0 < np.count_nonzero(near.valid) < np.count_nonzero(far.valid)
    r0, c0, _, _ = near.window
    rows, cols = np.nonzero(near.valid)
    x = -100.0 + (cols + c0 + 0.5) * 0.5
    y = -100.0 + (400 - 1 - (rows + r0) + 0.5) * 0.5
    assert np.hypot(x, y).max() <= 40.0


def test_a_frame_outside_the_area_is_refused_with_both_extents() -> None:
    area = MapGeometry(20, 20, 0.1, 0.0, 0.0)
    with pytest.raises(OutsideAreaError, match=r'outside the area x 0\.\.2 m'):
        project_layers(
            CAMERA,
            camera_pose([100.0, 100.0, 10.0], NORTH_UP),
            area,
            [np.zeros((6, 8), np.uint8)],
            max_range=50.0,
        )


@pytest.mark.parametrize(
    ('quaternion', 'message'),
    [((math.nan, 0, 0, 1), 'finite'), ((0, 0, 0, 2), 'norm 2.0000'), ((0, 0, 0, 0), 'norm')],
)
def test_a_nan_or_non_unit_quaternion_is_not_a_pose(quaternion, message: str) -> None:
    with pytest.raises(PoseError, match=message):
        camera_pose([0.0, 0.0, 10.0], quaternion)


def test_zero_focal_length_is_refused() -> None:
    with pytest.raises(ProjectionError, match='fx=0 px'):
        camera_model([0, 0, 3.5, 0, 0, 2.5, 0, 0, 1], height=6, width=8)


def test_quaternions_round_trip_through_rotation_matrices() -> None:
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(20, 4)):
        q /= np.linalg.norm(q)
        back = quaternion_of(rotation_of(q))
        assert np.allclose(back, q) or np.allclose(back, -q)


def test_a_scaled_camera_keeps_the_footprint() -> None:
    nadir = camera_pose([10.0, 20.0, 50.0], NORTH_UP)
    half = CAMERA.scaled(3, 4)
    assert image_to_ground(half, nadir, -0.5, -0.5) == pytest.approx(
        image_to_ground(CAMERA, nadir, -0.5, -0.5)
    )


def test_the_default_mount_on_a_level_body_is_a_nadir_camera_facing_the_nose() -> None:
    yaw = math.radians(30)
    body = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))  # FLU body, nose at 30°
    mount = (0.70710678, -0.70710678, 0.0, 0.0)  # mapping_node's default
    camera = mounted_pose([5.0, 6.0, 40.0], body, [0.1, 0.0, -0.2], mount)
    np.testing.assert_allclose(camera.rotation, look_rotation(yaw, 0.0), atol=1e-7)
    nose = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    np.testing.assert_allclose(camera.position, [5.0, 6.0, 39.8] + 0.1 * nose, atol=1e-9)
