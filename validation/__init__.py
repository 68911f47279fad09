"""Validation: engines registry, metrics, comparisons, reports, the CLI and the pytest plugin."""
