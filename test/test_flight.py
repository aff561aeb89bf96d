"""Synthetic flights: the world, trajectories, rendered frames and the flight bag."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from riskaware_nav.io.bags import BagError, LabelledImage, read_frames, write_bag
from riskaware_nav.maps.projection import ProjectionError, rotation_of
from riskaware_nav.semantics.classes import IGNORE_LABEL
from riskaware_nav.synthesis.flight import (
    Waypoint,
    freeform,
    lawnmower,
    make_world,
    pinhole,
    read_flight,
    render_frame,
    write_flight_bag,
)


@pytest.fixture(scope='module')
def world():
    return make_world(1, (40.0, 30.0), 0.25)


def test_the_world_has_the_asked_size_and_the_scenery_classes(world) -> None:
    assert world.labels.shape == (120, 160) and world.image.shape == (120, 160, 3)
    assert world.geometry.resolution == 0.25
    assert len(np.unique(world.labels)) >= 3
    np.testing.assert_array_equal(make_world(1, (40.0, 30.0), 0.25).labels, world.labels)


def test_a_nadir_frame_shows_the_world_under_the_camera(world) -> None:
    # f = 40 px at 10 m: one camera pixel = one 0.25 m world pixel, centres on centres.
    camera = pinhole(20, 40, 2 * math.degrees(math.atan(20 / 40)))
    pose = Waypoint(20.0, 15.0, 10.0, math.pi / 2, 0.0).pose()
    _, labels = render_frame(world, camera, pose, np.random.default_rng(0))
    # Image column 0 is at x = 20 - 19.5 · 0.25 = 15.125 m: world column 60; row 0 at
    # y = 15 + 9.5 · 0.25 = 17.375 m: world row 120 - 1 - 69 = 50.
    np.testing.assert_array_equal(labels, world.labels[50:70, 60:100])


def test_a_frame_with_the_horizon_in_view_is_refused(world) -> None:
    pose = Waypoint(20.0, 15.0, 10.0, 0.0, math.radians(80)).pose()
    with pytest.raises(ProjectionError, match='horizon'):
        render_frame(world, pinhole(30, 40, 70.0), pose, np.random.default_rng(0))


def test_trajectories_stay_inside_the_margin_and_turn_and_tilt(world) -> None:
    mower = lawnmower(world, altitude=20.0, spacing=5.0, step=5.0, margin=5.0, pitch=10.0)
    assert {round(w.yaw, 6) for w in mower} == {0.0, round(math.pi, 6)}
    free = freeform(world, altitude=20.0, count=12, margin=5.0, seed=0, max_pitch=20.0)
    for w in (*mower, *free):
        assert 5.0 - 1e-9 <= w.x <= 35.0 + 1e-9 and 5.0 - 1e-9 <= w.y <= 25.0 + 1e-9
    assert max(w.pitch for w in free) > math.radians(15)
    assert len({round(w.yaw, 3) for w in free}) > 6


def test_a_flight_bag_holds_frames_poses_camera_and_world_truth(world, tmp_path: Path) -> None:
    camera = pinhole(24, 32, 70.0)
    waypoints = freeform(world, altitude=15.0, count=4, margin=10.0, seed=2)
    bag = tmp_path / 'flight'
    assert write_flight_bag(bag, world, camera, waypoints, seed=2) == 4
    flight = read_flight(bag)
    np.testing.assert_array_equal(flight.world_labels, world.labels)
    assert flight.world_geometry == world.geometry
    assert flight.camera == pytest.approx(camera)
    frames = list(read_frames(bag))
    assert [f.skip_reason for f in frames] == [None] * 4
    for frame, waypoint in zip(frames, waypoints, strict=True):
        position, quaternion = flight.poses[frame.stamp_ns]
        assert position == pytest.approx((waypoint.x, waypoint.y, waypoint.z))
        expected = waypoint.pose().rotation
        np.testing.assert_allclose(rotation_of(quaternion), expected, atol=1e-9)
        assert frame.image.shape == (24, 32, 3)
    assert (frames[0].labels != IGNORE_LABEL).all()  # off-world pixels (pitched) are 255


def test_a_plain_bag_is_not_a_flight_bag(tmp_path: Path) -> None:
    bag = tmp_path / 'plain'
    frame = LabelledImage(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.uint8))
    write_bag(bag, [frame])
    with pytest.raises(BagError, match='not a flight bag: it lacks'):
        read_flight(bag)
