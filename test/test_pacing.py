"""The link pacer holds the newest frame's maps until the last ones are acknowledged."""

from __future__ import annotations

import pytest

from riskaware_nav.maps.pacing import LinkPacer, PacingError


def test_the_first_frame_goes_at_once() -> None:
    pacer: LinkPacer[str] = LinkPacer()
    pacer.offer('frame 0')
    assert pacer.release(acknowledged=False, now=0.0) == 'frame 0'
    assert not pacer.holding and pacer.dropped == 0


def test_maps_in_flight_hold_the_newest_frame_and_drop_the_ones_it_replaced() -> None:
    pacer: LinkPacer[str] = LinkPacer(patience=5.0)
    pacer.offer('frame 0')
    pacer.release(acknowledged=True, now=0.0)
    pacer.offer('frame 1')
    assert pacer.release(acknowledged=False, now=0.25) is None
    pacer.offer('frame 2')
    assert pacer.holding and pacer.dropped == 1
    assert pacer.release(acknowledged=True, now=0.4) == 'frame 2'
    assert pacer.release(acknowledged=True, now=0.5) is None  # nothing held
    assert pacer.dropped == 1


def test_a_reader_that_stopped_acknowledging_holds_the_maps_for_the_patience_only() -> None:
    pacer: LinkPacer[str] = LinkPacer(patience=2.0)
    pacer.offer('frame 0')
    pacer.release(acknowledged=True, now=10.0)
    pacer.offer('frame 1')
    assert pacer.release(acknowledged=False, now=11.9) is None
    assert pacer.release(acknowledged=False, now=12.0) == 'frame 1'
    pacer.offer('frame 2')
    assert pacer.release(acknowledged=False, now=13.0) is None  # the patience counts anew


@pytest.mark.parametrize('patience', [0.0, -1.0, float('nan')])
def test_a_patience_that_is_not_a_positive_time_is_refused(patience: float) -> None:
    with pytest.raises(PacingError, match='patience must be > 0 s'):
        LinkPacer(patience=patience)
