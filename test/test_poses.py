"""Matching frames to camera poses by stamp, and rejecting bad poses and jumps."""

from __future__ import annotations

import functools
import re
import traceback

import pytest

from riskaware_nav.maps.poses import (
    NoPoseError,
    PoseBuffer,
    PoseJumpError,
    StampError,
    check_stamp,
)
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


def test_a_rejected_pose_raises_a_new_error_each_time_that_holds_no_earlier_frames() -> None:
    poses = PoseBuffer(tolerance=0.05, max_speed=30.0)
    poses.add(0, at(0.0))
    stored = poses.add(S // 10, at(500.0))  # a jump
    assert isinstance(stored, PoseJumpError)
    raised, depths = [], []
    for _ in range(50):
        with pytest.raises(PoseJumpError) as info:
            poses.match(S // 10)
        raised.append(info.value)
        depths.append(len(traceback.extract_tb(info.value.__traceback__)))
    # Re-raising one stored instance chained every raise's frames (and the per-frame arrays
    # they held) onto its traceback: mapping_node grew by 18 MB/s.
    assert depths == depths[:1] * 50
    assert all(error is not stored for error in raised) and stored.__traceback__ is None
    assert str(raised[0]) == str(stored)


def test_the_jump_check_uses_the_accepted_pose_nearest_in_time() -> None:
    poses = PoseBuffer(tolerance=0.05, max_speed=30.0)
    assert poses.add(S, at(0.0)) is None
    assert poses.add((2**31 - 1) * S, at(0.0)) is None  # far in the future, but no jump
    jump = poses.add(S + S // 10, at(80.0))  # 80 m in 0.1 s from the pose at 1 s
    assert isinstance(jump, PoseJumpError), jump
    assert 'pose jump: 80.0 m in 0.10 s from the pose nearest in time' in str(jump)
    assert poses.add(S + S // 10, at(1.0)) is None


NOW = 1_700_000_000 * S


@pytest.mark.parametrize(
    ('sec', 'nanosec', 'other', 'message'),
    [
        (0, 0, None, 'stamp is 0 (unset)'),
        (5, 10**9, None, 'stamp nanosec must be in 0..999999999, got 1000000000'),
        (2**31 - 1, 0, None, 'is 447483647.0 s after the clock (1700000000.000 s), more than 30'),
        (1000, 0, 900 * S, 'is 100.0 s after the newest frame (900.000 s), more than 30 s'),
    ],
)
def test_unset_malformed_and_far_future_stamps_are_refused(
    sec: int, nanosec: int, other: int | None, message: str
) -> None:
    with pytest.raises(StampError, match=re.escape(message)):
        check_stamp(sec, nanosec, NOW, other)


def test_past_stamps_and_those_within_the_lead_are_taken() -> None:
    assert check_stamp(1, 5, NOW) == S + 5  # a replayed bag: long before the clock
    assert check_stamp(1_700_000_029, 0, NOW, NOW) == NOW + 29 * S
    assert check_stamp(2**31 - 1, 0, None) == (2**31 - 1) * S  # no clock yet (sim time)
