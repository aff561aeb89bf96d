"""Camera poses matched to frames by stamp, with the poses that are not to be trusted marked.

A :class:`PoseBuffer` keeps the last poses of a stream (``geometry_msgs/PoseStamped`` of the
camera's optical frame, or odometry composed with a fixed mount). A pose is rejected, and
remembered with its reason, when it is not a pose (NaN, a non-unit quaternion) or jumps: it lies
farther from the accepted pose nearest to it in time than ``max_speed`` allows in the time
between them (plus :data:`JUMP_SLACK`). :meth:`PoseBuffer.match` gives a frame the pose nearest
its stamp within ``tolerance``, or raises (a new error each time) with the reason the frame
cannot be placed.

:func:`check_stamp` is the rule for the stamps of poses and frames: not 0 (unset), nanosec below
10⁹, and at most :data:`MAX_STAMP_LEAD` seconds after the receiver's clock and after the newest
stamp of the other stream (a pose after the newest frame), so that one stamp from the far
future is refused instead of being taken for the newest.
"""

from __future__ import annotations

import bisect
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.maps.projection import CameraPose, PoseError

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = [
    'JUMP_SLACK',
    'MAX_STAMP_LEAD',
    'NoPoseError',
    'PoseBuffer',
    'PoseJumpError',
    'PoseSample',
    'StampError',
    'check_stamp',
]

JUMP_SLACK = 1.0
"""Metres a pose may move beyond ``max_speed`` × the time since the last one (noise)."""
MAX_STAMP_LEAD = 30.0
"""Seconds a stamp may lie after the receiver's clock, or after the other stream's newest."""


class NoPoseError(PoseError):
    """No pose near enough to a frame's stamp."""


class PoseJumpError(PoseError):
    """A pose farther from the last one than the UAV can fly in the time between them."""


class StampError(ValueError):
    """A message stamp that is unset, malformed or from the far future."""


def check_stamp(sec: int, nanosec: int, now_ns: int | None, other_ns: int | None = None) -> int:
    """The stamp in nanoseconds; StampError if it breaks the rule of the module docstring.

    ``now_ns``: the receiver's clock (None: no clock yet, e.g. simulated time before /clock);
    ``other_ns``: the other stream's newest stamp (None: none yet).
    """
    if not 0 <= nanosec < 10**9:
        msg = f'stamp nanosec must be in 0..999999999, got {nanosec}'
        raise StampError(msg)
    stamp = sec * 10**9 + nanosec
    if stamp == 0:
        msg = 'stamp is 0 (unset)'
        raise StampError(msg)
    lead = MAX_STAMP_LEAD * 1e9
    for name, reference in (('the clock', now_ns), ('the newest frame', other_ns)):
        if reference is not None and stamp - reference > lead:
            msg = (
                f'stamp {stamp / 1e9:.3f} s is {(stamp - reference) / 1e9:.1f} s after '
                f'{name} ({reference / 1e9:.3f} s), more than {MAX_STAMP_LEAD:g} s'
            )
            raise StampError(msg)
    return stamp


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

    def add(self, stamp_ns: int, make_pose: Callable[[], CameraPose]) -> PoseError | None:
        """Add the pose ``make_pose()`` builds (PoseError: rejected); return why it is rejected."""
        try:
            pose = make_pose()
        except PoseError as exc:
            return self._insert(PoseSample(stamp_ns, None, PoseError(f'bad pose: {exc}')))
        near = self._nearest_accepted(stamp_ns)
        if near is not None:
            assert near.pose is not None
            dt = abs(stamp_ns - near.stamp_ns) / 1e9
            distance = float(np.linalg.norm(pose.position - near.pose.position))
            if distance > self.max_speed * dt + JUMP_SLACK:
                reason = (
                    f'pose jump: {distance:.1f} m in {dt:.2f} s from the pose nearest in time '
                    f'(max_speed {self.max_speed:g} m/s)'
                )
                return self._insert(PoseSample(stamp_ns, None, PoseJumpError(reason)))
        return self._insert(PoseSample(stamp_ns, pose, None))

    def _nearest_accepted(self, stamp_ns: int) -> PoseSample | None:
        """The accepted pose nearest ``stamp_ns`` in time, None before the first."""
        index = bisect.bisect_left([s.stamp_ns for s in self._samples], stamp_ns)
        before = next((s for s in reversed(self._samples[:index]) if s.pose is not None), None)
        after = next((s for s in self._samples[index:] if s.pose is not None), None)
        candidates = [s for s in (before, after) if s is not None]
        return min(candidates, key=lambda s: abs(s.stamp_ns - stamp_ns), default=None)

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

        NoPoseError beyond the tolerance; a new PoseError (or PoseJumpError) with the reason
        it was rejected for (the stored one is never raised: a raised error keeps the frames
        of every raise, and with them the frames' arrays, in its traceback).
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
            raise type(nearest.error)(*nearest.error.args)
        return nearest.pose
