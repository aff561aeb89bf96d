"""Why a plan failed: each PlanFailure the planner raises, the time limit and the stop flag."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from riskaware_nav.planning import (
    NoPathError,
    PlanAbortedError,
    PlanFailure,
    PlanningError,
    StopFlag,
    plan,
)

INF = math.inf


def walled_off_goal(side: int) -> np.ndarray:
    """Open ground whose corner cell (side-1, side-1) is enclosed by a ring of +inf."""
    cost = np.ones((side, side), dtype=np.float32)
    cost[side - 3, side - 3 :] = INF
    cost[side - 3 :, side - 3] = INF
    return cost


@pytest.mark.parametrize(
    ('start', 'goal', 'failure'),
    [
        ((0, 9), (1, 1), PlanFailure.START_OUTSIDE_MAP),
        ((1, 1), (-1, 0), PlanFailure.GOAL_OUTSIDE_MAP),
        ((2, 2), (0, 0), PlanFailure.START_OCCUPIED),
        ((0, 0), (2, 2), PlanFailure.GOAL_OCCUPIED),
    ],
)
def test_each_bad_cell_has_its_failure(
    start: tuple[int, int], goal: tuple[int, int], failure: PlanFailure
) -> None:
    cost = np.ones((4, 4))
    cost[2, 2] = INF
    with pytest.raises(PlanningError) as raised:
        plan(cost, start, goal)
    assert raised.value.failure is failure


def test_no_path_is_no_valid_path_and_bad_options_unknown() -> None:
    with pytest.raises(NoPathError) as raised:
        plan(walled_off_goal(10), (0, 0), (9, 9))
    assert raised.value.failure is PlanFailure.NO_VALID_PATH
    with pytest.raises(PlanningError, match='connectivity') as bad:
        plan(np.ones((3, 3)), (0, 0), (2, 2), connectivity=6)  # type: ignore[arg-type]
    assert bad.value.failure is PlanFailure.UNKNOWN


@pytest.mark.parametrize('limit', [0.0, -1.0, math.nan])
def test_a_time_limit_must_be_positive(limit: float) -> None:
    with pytest.raises(PlanningError, match='time_limit must be a number > 0 s'):
        plan(np.ones((3, 3)), (0, 0), (2, 2), time_limit=limit)


def test_a_search_longer_than_its_time_limit_is_stopped() -> None:
    cost = walled_off_goal(1000)  # a search of the whole million cells before NO_VALID_PATH
    started = time.monotonic()
    with pytest.raises(PlanAbortedError) as raised:
        plan(cost, (0, 0), (999, 999), time_limit=1e-3)
    assert raised.value.failure is PlanFailure.TIMEOUT
    with pytest.raises(NoPathError):  # the same search, unlimited, ends
        plan(cost, (0, 0), (999, 999))
    assert time.monotonic() - started < 60


def test_a_set_stop_flag_stops_the_search_before_it_expands() -> None:
    stop = StopFlag()
    assert plan(np.ones((3, 3)), (0, 0), (2, 2), stop=stop).path.shape == (3, 2)
    stop.set()
    with pytest.raises(PlanAbortedError, match='cancelled') as raised:
        plan(np.ones((3, 3)), (0, 0), (0, 0), stop=stop)
    assert raised.value.failure is PlanFailure.CANCELLED and stop.is_set()


def test_a_stop_flag_set_by_another_thread_stops_a_running_search() -> None:
    stop = StopFlag()
    failures: list[PlanFailure] = []

    def search() -> None:
        try:
            plan(walled_off_goal(3000), (0, 0), (2999, 2999), stop=stop)
        except PlanningError as exc:
            failures.append(exc.failure)

    thread = threading.Thread(target=search)
    thread.start()
    stop.set()  # while the search runs (9 million cells: seconds), or before it begins
    thread.join(60)
    assert failures == [PlanFailure.CANCELLED]
