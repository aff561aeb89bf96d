"""LatestSlot: one worker thread, the newest item, the replaced ones counted."""

from __future__ import annotations

import threading
import time

import pytest

from riskaware_nav.nodes.latest_slot import LatestSlot


class Recorder:
    """A handler that records its items and their threads, and can be held on an item."""

    def __init__(self, hold: int | None = None) -> None:
        self.items: list[int] = []
        self.threads: set[int] = set()
        self.errors: list[tuple[int, str]] = []
        self.started = threading.Event()
        self.release = threading.Event()
        self.done = threading.Event()
        self._hold = hold

    def handle(self, item: int) -> None:
        self.threads.add(threading.get_ident())
        if item == self._hold:
            self.started.set()
            assert self.release.wait(10)
        if item < 0:
            raise ValueError(f'bad item {item}')
        self.items.append(item)
        self.done.set()

    def on_error(self, item: int, exc: Exception) -> None:
        self.errors.append((item, str(exc)))
        self.done.set()


def test_setup_and_every_item_run_on_the_slot_s_one_thread() -> None:
    recorder = Recorder()
    setup_threads = []
    slot = LatestSlot(
        'worker',
        recorder.handle,
        recorder.on_error,
        setup=lambda: setup_threads.append(threading.get_ident()),
    )
    slot.wait_ready(lambda: False)
    for item in range(3):
        recorder.done.clear()
        slot.put(item)
        assert recorder.done.wait(10)
    slot.stop(timeout=5)
    assert recorder.items == [0, 1, 2]
    assert recorder.threads == set(setup_threads)
    assert threading.get_ident() not in recorder.threads
    assert slot.superseded == 0


def test_wait_ready_raises_what_setup_raised() -> None:
    def setup() -> None:
        raise FileNotFoundError('no checkpoint')

    slot: LatestSlot[int] = LatestSlot('worker', print, print, setup=setup)
    with pytest.raises(FileNotFoundError, match='no checkpoint'):
        slot.wait_ready(lambda: False)


def test_a_newer_item_replaces_a_waiting_one_and_is_counted() -> None:
    recorder = Recorder(hold=1)
    slot = LatestSlot('worker', recorder.handle, recorder.on_error)
    slot.put(1)
    assert recorder.started.wait(10)
    assert slot.busy_since is not None and slot.busy_since <= time.monotonic()
    for item in (2, 3, 4):
        slot.put(item)
    assert slot.superseded == 2  # 2 and 3 replaced before the thread was free
    recorder.done.clear()
    recorder.release.set()
    deadline = time.monotonic() + 10
    while recorder.items != [1, 4] and time.monotonic() < deadline:
        time.sleep(0.01)
    slot.stop(timeout=5)
    assert recorder.items == [1, 4]
    assert slot.busy_since is None


def test_a_failed_item_goes_to_on_error_and_the_thread_goes_on() -> None:
    recorder = Recorder()
    slot = LatestSlot('worker', recorder.handle, recorder.on_error)
    slot.put(-1)
    assert recorder.done.wait(10)
    recorder.done.clear()
    slot.put(5)
    assert recorder.done.wait(10)
    slot.stop(timeout=5)
    assert recorder.errors == [(-1, 'bad item -1')]
    assert recorder.items == [5]


def test_stop_ends_after_the_running_item_and_counts_the_dropped_ones() -> None:
    recorder = Recorder(hold=1)
    slot = LatestSlot('worker', recorder.handle, recorder.on_error)
    slot.put(1)
    assert recorder.started.wait(10)
    slot.put(2)
    assert not slot.stop(timeout=0.05)  # item 1 is still running: the thread did not end
    assert slot.dropped == 1  # item 2, waiting
    recorder.release.set()
    assert slot.stop(timeout=10)
    assert recorder.items == [1]
    slot.put(3)  # after stop: never run, counted
    assert recorder.items == [1]
    assert slot.dropped == 2


def test_a_base_exception_is_reported_and_ends_the_thread() -> None:
    errors: list[tuple[int, BaseException]] = []
    reported = threading.Event()

    def handle(item: int) -> None:
        raise SystemExit(item)

    def on_error(item: int, exc: BaseException) -> None:
        errors.append((item, exc))
        reported.set()

    slot = LatestSlot('worker', handle, on_error)
    slot.put(7)
    assert reported.wait(10)
    assert slot.stop(timeout=10)
    assert [(item, type(exc)) for item, exc in errors] == [(7, SystemExit)]
    slot.put(8)
    assert slot.dropped == 1


def test_wait_ready_ends_when_cancelled_while_setup_runs() -> None:
    release = threading.Event()
    slot: LatestSlot[int] = LatestSlot('worker', print, print, setup=lambda: release.wait(10))
    cancel = threading.Timer(0.2, lambda: None)
    cancel.start()
    assert not slot.wait_ready(lambda: not cancel.is_alive(), poll=0.01)
    release.set()
    assert slot.wait_ready(lambda: False)
    assert slot.stop(timeout=10)
