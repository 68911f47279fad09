"""The comparison core: metrics, two-stage tolerances, error attribution and ``compare``."""
