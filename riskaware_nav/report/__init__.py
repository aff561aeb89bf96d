"""Reports of an evaluation: JSON, markdown tables, CSV and plots (no torch)."""
