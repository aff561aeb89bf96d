"""Reports of an evaluation: JSON, markdown tables, CSV and plots (no torch)."""

from __future__ import annotations

from riskaware_nav.report.json_report import flight_report_json, report_json
from riskaware_nav.report.markdown import (
    SURPRISE_TEXT,
    controls_table,
    flight_report_markdown,
    perception_table,
    report_markdown,
    summary_table,
)
from riskaware_nav.report.paths_csv import CSV_FIELDS, FLIGHT_CSV_FIELDS
from riskaware_nav.report.plots import COLOURS, reliability_figure
from riskaware_nav.report.titles import TITLES, headline, title
from riskaware_nav.report.writer import write_flight_report, write_report

__all__ = [
    'COLOURS',
    'CSV_FIELDS',
    'FLIGHT_CSV_FIELDS',
    'SURPRISE_TEXT',
    'TITLES',
    'controls_table',
    'flight_report_json',
    'flight_report_markdown',
    'headline',
    'perception_table',
    'reliability_figure',
    'report_json',
    'report_markdown',
    'summary_table',
    'title',
    'write_flight_report',
    'write_report',
]
