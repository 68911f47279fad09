"""One row of the ``shadecheck bench`` table, shared by the rows of :mod:`.bench` and :mod:`.bench_usage`."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Row:
    """One line of the table: ``value`` in ``unit`` against its target.

    ``met`` is None when the row could not be measured (``detail`` says why).
    """

    name: str
    value: float | None
    unit: str
    target: str
    met: bool | None
    detail: str
    data: dict = field(default_factory=dict)
