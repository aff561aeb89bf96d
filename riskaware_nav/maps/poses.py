"""Camera poses matched to frames by stamp, with the poses that are not to be trusted marked.

A :class:`PoseBuffer` keeps the last poses of a stream (``geometry_msgs/PoseStamped`` of the
camera's optical frame, or odometry composed with a fixed mount). A pose is rejected, and
remembered with its reason, when it is not a pose (NaN, a non-unit quaternion) or jumps: it lies
farther from the last accepted pose than ``max_speed`` allows in the time between them (plus
:data:`JUMP_SLACK`). :meth:`PoseBuffer.match` gives a frame the pose nearest its stamp within
``tolerance``, or raises with the reason the frame cannot be placed.
"""

from __future__ import annotations

import bisect
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.maps.projection import CameraPose, PoseError

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = ['JUMP_SLACK', 'NoPoseError', 'PoseBuffer', 'PoseJumpError', 'PoseSample']

JUMP_SLACK = 1.0
"""Metres a pose may move beyond ``max_speed`` × the time since the last one (noise)."""


class NoPoseError(PoseError):
    """No pose near enough to a frame's stamp."""


class PoseJumpError(PoseError):
    """A pose farther from the last one than the UAV can fly in the time between them."""


class PoseSample(NamedTuple):
    """A pose at ``stamp_ns``, or why it was rejected (``pose`` None)."""

    stamp_ns: int
    pose: CameraPose | None
    error: PoseError | None


class PoseBuffer:
    """The last ``capacity`` poses, in stamp order, for matching frames to poses."""

    def __init__(self, tolerance: float, max_speed: float, capacity: int = 1000) -> None:
        """``tolerance``: seconds between a frame and its pose; ``max_speed``: m/s."""
        if not (tolerance >= 0 and math.isfinite(tolerance)):
            msg = f'pose tolerance must be finite and >= 0 s, got {tolerance}'
            raise ValueError(msg)
        if not max_speed > 0:
            msg = f'max_speed must be positive, got {max_speed} m/s'
            raise ValueError(msg)
        if capacity < 1:
            msg = f'pose buffer capacity must be at least 1, got {capacity}'
            raise ValueError(msg)
        self.tolerance, self.max_speed, self.capacity = tolerance, max_speed, capacity
        self._samples: list[PoseSample] = []
        self._last: PoseSample | None = None  # the last accepted pose

    def add(self, stamp_ns: int, make_pose: Callable[[], CameraPose]) -> PoseError | None:
        """Add the pose ``make_pose()`` builds (PoseError: rejected); return why it is rejected."""
        try:
            pose = make_pose()
        except PoseError as exc:
            return self._insert(PoseSample(stamp_ns, None, PoseError(f'bad pose: {exc}')))
        if self._last is not None:
            dt = abs(stamp_ns - self._last.stamp_ns) / 1e9
            assert self._last.pose is not None
            distance = float(np.linalg.norm(pose.position - self._last.pose.position))
            if distance > self.max_speed * dt + JUMP_SLACK:
                reason = (
                    f'pose jump: {distance:.1f} m in {dt:.2f} s from the last pose '
                    f'(max_speed {self.max_speed:g} m/s)'
                )
                return self._insert(PoseSample(stamp_ns, None, PoseJumpError(reason)))
        sample = PoseSample(stamp_ns, pose, None)
        if self._last is None or stamp_ns >= self._last.stamp_ns:
            self._last = sample
        return self._insert(sample)

    def _insert(self, sample: PoseSample) -> PoseError | None:
        stamps = [s.stamp_ns for s in self._samples]
        self._samples.insert(bisect.bisect_right(stamps, sample.stamp_ns), sample)
        del self._samples[: -self.capacity]
        return sample.error

    @property
    def newest_stamp(self) -> int | None:
        """Stamp of the newest pose received (accepted or not), None before the first."""
        return self._samples[-1].stamp_ns if self._samples else None

    def match(self, stamp_ns: int) -> CameraPose:
        """The pose nearest ``stamp_ns``.

        NoPoseError beyond the tolerance; the PoseError (or PoseJumpError) it was rejected with.
        """
        if not self._samples:
            msg = 'no pose received yet'
            raise NoPoseError(msg)
        nearest = min(self._samples, key=lambda s: abs(s.stamp_ns - stamp_ns))
        gap = abs(nearest.stamp_ns - stamp_ns) / 1e9
        if gap > self.tolerance:
            msg = (
                f'no pose within {self.tolerance * 1e3:g} ms of the frame '
                f'(nearest {gap * 1e3:.0f} ms away)'
            )
            raise NoPoseError(msg)
        if nearest.pose is None:
            assert nearest.error is not None
            raise nearest.error
        return nearest.pose
