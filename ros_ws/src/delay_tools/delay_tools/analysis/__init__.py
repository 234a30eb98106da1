"""Recorded runs analysed offline: alignment, metrics, verdicts, reports, plots, summaries."""
