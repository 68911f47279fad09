"""The one error type for bad input: it names the file, the field and what was expected."""

from __future__ import annotations

from pathlib import Path


class SceneError(ValueError):
    """Bad scene input, reported to the user as one line ``FILE: FIELD: MESSAGE``.

    Parameters
    ----------
    source : str or Path
        The file (or built-in scene name) the bad value came from.
    field : str
        The field path, e.g. ``lights[1].intensity``; empty for whole-file problems.
    message : str
        What was expected and what was found.
    """

    def __init__(self, source: str | Path, field: str, message: str):
        self.source = str(source)
        self.field = field
        self.message = message
        super().__init__(str(self))

    def __reduce__(self):  # picklable, so a worker process can send it back as it is
        return (type(self), (self.source, self.field, self.message))

    def __str__(self) -> str:
        parts = [self.source, self.field, self.message] if self.field else [self.source, self.message]
        return _one_line(": ".join(parts))


def _one_line(text: str) -> str:
    """Escape line breaks and other unprintable characters (a TOML key may hold any of them),
    so that the error stays the one line the CLI promises."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)
