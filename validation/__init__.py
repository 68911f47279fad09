"""Validation: the engine registry, and rooms by concern, each import arrow pointing down.

``cli`` and ``pytest_plugin`` (presentation) → ``api`` (the public functions) → ``report`` → ``performance`` (cost, bench) →
``parallel`` (executors, distributed jobs) → ``suite`` (reference store, suite runner, judge) →
``interop`` (export, external programs as engines) →
``groundtruth`` (Mitsuba, closed forms) → ``comparison`` (metrics, tolerances, attribution,
compare) → ``engines`` and ``progress``. The contract is stated in ``pyproject.toml``
(import-linter) and checked by ``tests/test_import_layers.py``.
"""
