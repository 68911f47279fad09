"""The ``shadecheck`` command line: one module per subcommand beside this one.

Each subcommand parses its options, calls one function of the public API (``shadecheck.*``) and
prints what it returns; nothing else (an import-linter contract keeps the CLI off everything but
the public API and the registry). Bad input exits with status 2 and one line ``FILE: FIELD:
MESSAGE`` on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import importlib
import os
import signal
import sys
import threading

from shadecheck import ComparisonError, EngineUnavailable, InvalidArgument, RenderFailed, SceneError
from shadecheck.validation.cli.commands import COMMANDS
from shadecheck.validation.cli.options import UsageError, option_name
# Process set-up, before numpy loads (nothing above imports it): see validation.parallel.blas.
from shadecheck.validation.parallel.blas import single_threaded_blas


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C: every atomic
    write in progress removes its temporary file and no partial output is left."""


def _terminate(signum, frame):
    raise Terminated()


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a bad option is one line on stderr (exit 2), like every other bad input."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def shortened(path: str, keep: int = 160) -> str:
    """``path`` as a line can show it: a path thousands of bytes long (ENAMETOOLONG) as its start and end."""
    return path if len(path) <= keep else f"{path[:keep // 2]}…{path[-keep // 2:]}"


def command_of(argv: list[str]) -> str | None:
    """The subcommand ``argv`` names: its first argument that is not an option (the top level has no
    options that take values)."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in COMMANDS else None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only``, just that subcommand's module is imported and registered, the others
    are listed by name and help (each module costs imports; start-up is what every exit pays).

    Each subcommand module has ``register(subparsers)``, which sets ``func(args) -> int``.
    """
    parser = OneLineParser(
        prog="shadecheck", description="Ray-traced reference images that validate rasterized Phong shading.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, help_line in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(f"shadecheck.validation.cli.{name}").register(sub)
        else:
            sub.add_parser(name, help=help_line, add_help=False)
    return parser


# Ctrl-C as the program (not a caller of main()) sees it: a SIGINT at any moment before the process ends gives
# exit status 130, also one that lands after the command has finished, while the process winds down (joining
# worker pools and threads at exit, where Python would print "Exception ignored" and exit 0).
_SIGINT = {"seen": False, "exiting": False, "code": None}


def _interrupt(signum, frame):
    _SIGINT["seen"] = True
    if not _SIGINT["exiting"]:
        raise KeyboardInterrupt


def _last_word() -> None:
    """The last ``atexit`` handler (registered first): a SIGINT that arrived during the exit is status 130."""
    if _SIGINT["seen"] and _SIGINT["code"] != 130:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            print("shadecheck: interrupted", file=sys.stderr, flush=True)
        os._exit(130)


def main(argv: list[str] | None = None) -> int:
    program = argv is None and threading.current_thread() is threading.main_thread()
    if program:  # the command itself (console script, python -m): Ctrl-C is never lost, even at exit
        _SIGINT.update(seen=False, exiting=False, code=None)
        atexit.register(_last_word)
        signal.signal(signal.SIGINT, _interrupt)
    try:
        code = _main(argv)
    except KeyboardInterrupt:  # before _main's own handler was reached (building the parser)
        if not program:
            raise
        print("shadecheck: interrupted", file=sys.stderr)
        code = 130
    if program:
        _SIGINT["exiting"] = True  # from here a SIGINT is only recorded: nothing may raise past main
        if _SIGINT["seen"] and code != 130:  # one that something below swallowed
            print("shadecheck: interrupted", file=sys.stderr)
            code = 130
        _SIGINT["code"] = code
    return code


def _main(argv: list[str] | None) -> int:
    single_threaded_blas()
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=command_of(argv) or "")
    args = parser.parse_args(argv)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if in_main_thread else None
    try:
        return int(args.func(args) or 0)
    except SceneError as exc:
        print(f"shadecheck: {exc}", file=sys.stderr)
        return 2
    except InvalidArgument as exc:  # the API's check of an argument, shown as the option that gave it
        print(f"shadecheck: {option_name(exc.argument)}: {exc.message}", file=sys.stderr)
        return 2
    except (UsageError, EngineUnavailable, ComparisonError) as exc:  # an unreadable image, the wrong size
        print(f"shadecheck: {exc}", file=sys.stderr)
        return 2
    except RenderFailed as exc:  # the engine ran and failed (a page that timed out): not bad input, still one line
        print(f"shadecheck: render failed: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # an unwritable output folder, a full disk: the user's to fix, not a crash
        where = f"{shortened(str(exc.filename))}: " if exc.filename else ""
        print(f"shadecheck: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("shadecheck: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("shadecheck: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)

