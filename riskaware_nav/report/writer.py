"""The evaluation report: ``report.json``, ``report.md``, ``paths.csv`` and matplotlib plots."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from riskaware_nav.report.json_report import flight_report_json, report_json
from riskaware_nav.report.markdown import flight_report_markdown, report_markdown
from riskaware_nav.report.paths_csv import CSV_FIELDS, FLIGHT_CSV_FIELDS, csv_row, write_csv
from riskaware_nav.report.plots import fused_maps, qualitative, sweep_plots

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Sequence
    from pathlib import Path

    from matplotlib.figure import Figure

    from riskaware_nav.evaluation import Evaluation, FlightEvaluation

__all__ = ['write_flight_report', 'write_report']


def _write_files(
    out_dir: Path,
    figures: dict[str, Figure],
    data: dict[str, Any],
    markdown: Callable[[Sequence[Path]], str],
    fields: Sequence[str],
    rows: Iterable[Sequence[object]],
) -> list[Path]:
    """Write the plots, report.json, report.md and paths.csv to ``out_dir``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plots: list[Path] = []
    for name, figure in figures.items():
        path = out_dir / f'{name}.png'
        figure.savefig(path, dpi=110)
        plots.append(path)
    json_path = out_dir / 'report.json'
    json_path.write_text(json.dumps(data, indent=2, allow_nan=False) + '\n')
    md_path = out_dir / 'report.md'
    md_path.write_text(markdown(plots))
    csv_path = out_dir / 'paths.csv'
    write_csv(csv_path, fields, rows)
    return [json_path, md_path, csv_path, *plots]


def write_report(evaluation: Evaluation, out_dir: Path) -> list[Path]:
    """Write report.json, report.md, paths.csv and the plots to ``out_dir``; return the paths."""
    figures = sweep_plots(evaluation)
    panel = qualitative(evaluation)
    if panel is not None:
        figures['qualitative'] = panel
    return _write_files(
        out_dir,
        figures,
        report_json(evaluation),
        lambda plots: report_markdown(evaluation, plots),
        CSV_FIELDS,
        (csv_row(r) for r in evaluation.records),
    )


def write_flight_report(evaluation: FlightEvaluation, out_dir: Path) -> list[Path]:
    """Write the fused-map report.json, report.md, paths.csv and plots; return the paths."""
    return _write_files(
        out_dir,
        {
            'fused_maps': fused_maps(evaluation, uncertainty=False),
            'fused_uncertainty': fused_maps(evaluation, uncertainty=True),
        },
        flight_report_json(evaluation),
        lambda plots: flight_report_markdown(evaluation, plots),
        FLIGHT_CSV_FIELDS,
        (
            [rule, *csv_row(record)]
            for rule, records in evaluation.records.items()
            for record in records
        ),
    )
