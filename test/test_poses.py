"""Matching frames to camera poses by stamp, and rejecting bad poses and jumps."""

from __future__ import annotations

import functools

import pytest

from riskaware_nav.maps.poses import NoPoseError, PoseBuffer, PoseJumpError
from riskaware_nav.maps.projection import PoseError, camera_pose

UP = (1.0, 0.0, 0.0, 0.0)
S = 10**9


def at(x: float, q: tuple[float, ...] = UP):
    return functools.partial(camera_pose, [x, 0.0, 30.0], q)


def test_a_frame_gets_the_pose_nearest_its_stamp_within_the_tolerance() -> None:
    poses = PoseBuffer(tolerance=0.05, max_speed=30.0)
    for k in range(5):
        assert poses.add(k * S // 10, at(k)) is None  # 10 Hz, 10 m/s
    assert poses.match(S // 10 + 20_000_000).position[0] == 1.0
    with pytest.raises(NoPoseError, match=r'no pose within 50 ms of the frame \(nearest 200 ms'):
        poses.match(S // 2 + S // 10)


def test_a_bad_or_jumping_pose_is_kept_with_its_reason() -> None:
    poses = PoseBuffer(tolerance=0.05, max_speed=30.0)
    poses.add(0, at(0.0))
    assert isinstance(poses.add(S, at(0.0, (0.0, 0.0, 0.0, 2.0))), PoseError)
    jump = poses.add(2 * S, at(100.0))
    assert isinstance(jump, PoseJumpError) and 'pose jump: 100.0 m in 2.00 s' in str(jump)
    with pytest.raises(PoseError, match=r'bad pose: orientation quaternion has norm 2\.0000'):
        poses.match(S)
    with pytest.raises(PoseJumpError):
        poses.match(2 * S)
    assert poses.add(5 * S, at(100.0)) is None  # 100 m in 5 s from the last good pose: fine


def test_the_buffer_keeps_only_its_capacity() -> None:
    poses = PoseBuffer(tolerance=1.0, max_speed=30.0, capacity=3)
    for k in range(10):
        poses.add(k * S, at(k))
    with pytest.raises(NoPoseError):
        poses.match(5 * S)
    assert poses.match(9 * S).position[0] == 9.0
