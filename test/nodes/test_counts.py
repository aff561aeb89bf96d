"""Counts: counters shared by threads, problems counted by kind and logged at a bounded rate, and
the problems of a recent window."""

from __future__ import annotations

import sys
import threading

from riskaware_nav.nodes.counts import Counts, RecentWindow, unexpected


def test_counts_from_several_threads_add_up() -> None:
    counts = Counts(('received',))
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as possible
    try:
        workers = [
            threading.Thread(target=lambda: [counts.add('received') for _ in range(20000)])
            for _ in range(4)
        ]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
    finally:
        sys.setswitchinterval(interval)
    assert counts.snapshot() == {'received': 80000}


def test_each_reason_is_logged_at_a_bounded_rate_with_what_was_not_logged() -> None:
    counts = Counts(('bad_input',), log_every=3600.0)
    assert counts.problem('image', 'truncated', 'frame 1: truncated') == 'frame 1: truncated'
    assert counts.problem('image', 'truncated', 'frame 2: truncated') is None
    assert counts.problem('image', 'huge', 'frame 3: huge') == 'frame 3: huge'  # its own reason
    assert counts.problem('camera_info', 'fx', 'fx 0') == 'fx 0'
    assert counts.snapshot() == {'bad_input': 4, 'bad_input_image': 3, 'bad_input_camera_info': 1}
    assert counts.last_problem == 'fx 0'
    now = [0.0]
    timed = Counts((), log_every=2.0, clock=lambda: now[0])
    assert timed.problem('image', 'x', 'a') == 'a'
    now[0] = 1.9
    assert timed.problem('image', 'x', 'b') is None
    now[0] = 2.0
    assert timed.problem('image', 'x', 'c') == 'c (1 more like it not logged)'
    assert timed.problem('image', 'x', 'd') is None


def test_an_unexpected_exception_is_one_entry_with_its_traceback() -> None:
    try:
        {}['key']
    except KeyError as exc:
        line = unexpected('frame 3 skipped', exc)
    assert line.startswith("frame 3 skipped: unexpected KeyError: 'key'\n")
    assert 'Traceback (most recent call last)' in line and 'test_counts.py' in line


def test_a_failure_counts_in_errors_and_is_logged_with_its_traceback_at_a_bounded_rate() -> None:
    counts = Counts((), log_every=3600.0)
    lines = []
    for _ in range(3):
        try:
            raise RuntimeError('a bug')
        except RuntimeError as exc:
            lines.append(counts.failure('inference', 'frame 4 skipped', exc))
    first, *rest = lines
    assert first is not None and rest == [None, None]
    assert first.startswith('frame 4 skipped: unexpected RuntimeError: a bug\n')
    assert 'Traceback (most recent call last)' in first
    assert counts.snapshot() == {'errors': 3, 'errors_inference': 3}


def test_an_event_counts_for_the_window_after_it_and_not_later() -> None:
    now = [100.0]
    recent = RecentWindow(10.0, clock=lambda: now[0])
    assert recent.count() == 0
    recent.add()
    now[0] = 105.0
    recent.add()
    assert recent.count() == 2
    now[0] = 110.0  # the first is 10 s old: still in the window
    assert recent.count() == 2
    now[0] = 110.5
    assert recent.count() == 1
    now[0] = 115.5
    assert recent.count() == 0
    recent.add()
    assert recent.count() == 1


def test_a_shorter_window_forgets_at_once() -> None:
    now = [0.0]
    recent = RecentWindow(60.0, clock=lambda: now[0])
    recent.add()
    now[0] = 5.0
    assert recent.count() == 1
    recent.window = 2.0
    assert recent.count() == 0


def test_problems_and_failures_count_in_the_recent_window_and_the_totals_stay() -> None:
    now = [0.0]
    counts = Counts(('bad_input', 'errors'), window=2.0, clock=lambda: now[0])
    counts.problem('image', 'truncated', 'frame 1: truncated')
    counts.failure('inference', 'frame 2 skipped', RuntimeError('a bug'))
    assert counts.recent.count() == 2
    now[0] = 2.5
    assert counts.recent.count() == 0
    assert counts.snapshot()['bad_input'] == 1 and counts.snapshot()['errors'] == 1


def test_events_from_several_threads_all_count() -> None:
    recent = RecentWindow(3600.0)
    workers = [
        threading.Thread(target=lambda: [recent.add() for _ in range(5000)]) for _ in range(4)
    ]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join()
    assert recent.count() == 20000
