"""Validation: the engine registry, and rooms by concern, each import arrow pointing down.

``cli`` and ``pytest_plugin`` (presentation) → ``api`` (the public functions) → ``report`` → ``performance`` (cost, bench) →
``parallel`` (executors, distributed jobs) → ``suite`` (reference store, suite runner, judge) →
``interop`` (export, external programs as engines) →
``groundtruth`` (Mitsuba, closed forms) → ``comparison`` (metrics, tolerances, attribution,
compare) → ``engines`` and ``progress``. The contract is stated in ``pyproject.toml``
(import-linter) and checked on the built wheel by ``tests/test_packaging.py``; cycles inside a
room, which a layer does not see, by ``tests/test_import_cycles.py``.
"""
