"""The ``shadecheck`` command line: one module per subcommand under ``validation/commands``.

Bad input exits with status 2 and one line ``FILE: FIELD: MESSAGE`` on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from scenes.errors import SceneError

from .engines import EngineUnavailable

# Subcommand modules, each with ``register(subparsers)`` setting ``func(args) -> int``.
COMMANDS = ["render", "scenes", "doctor", "crosscheck", "references", "cost", "validate", "bench"]


class UsageError(Exception):
    """A bad command-line value; printed as one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="shadecheck", description="Ray-traced reference images that validate rasterized Phong shading.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"validation.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SceneError as exc:
        print(f"shadecheck: {exc}", file=sys.stderr)
        return 2
    except (UsageError, EngineUnavailable) as exc:
        print(f"shadecheck: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("shadecheck: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
