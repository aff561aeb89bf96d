"""``paths.csv``: one row per planned path, its setting, start, goal and costs."""

from __future__ import annotations

import csv
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence
    from pathlib import Path

    from riskaware_nav.evaluation import PathRecord

__all__ = ['CSV_FIELDS', 'FLIGHT_CSV_FIELDS', 'csv_row', 'write_csv']

CSV_FIELDS = (
    'frame',
    'stamp_ns',
    'method',
    'base',
    'measure',
    'risk_weight',
    'cvar_alpha',
    'num_samples',
    'num_bootstraps',
    'pair',
    'start_row',
    'start_col',
    'goal_row',
    'goal_col',
    'expected_cost',
    'actual_cost',
    'surprise',
    'path_cells',
    'error',
)
FLIGHT_CSV_FIELDS = ('rule', *CSV_FIELDS)


def write_csv(path: Path, fields: Sequence[str], rows: Iterable[Sequence[object]]) -> None:
    """Write the header ``fields`` and ``rows`` to ``path``."""
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(fields)
        writer.writerows(rows)


def csv_row(record: PathRecord) -> list[object]:
    """One path of :data:`CSV_FIELDS`; a failed path has empty costs and its error."""
    r, s = record.result, record.setting
    return [
        record.frame_index,
        record.stamp_ns,
        s.method,
        s.base,
        s.measure,
        s.risk_weight,
        s.cvar_alpha or '',
        s.num_samples,
        s.num_bootstraps,
        r.pair,
        *r.start,
        *r.goal,
        '' if r.error else repr(r.expected_cost),
        '' if r.error else repr(r.actual_cost),
        '' if r.error else repr(r.surprise),
        r.cells,
        r.error or '',
    ]
