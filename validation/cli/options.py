"""Command-line options that several subcommands share, and the one-line usage error.

Kept free of heavy imports: every subcommand's parser is built from it at start-up.
"""

from __future__ import annotations

import argparse


class UsageError(Exception):
    """A bad command-line value; printed as one line, exit status 2."""


def positive_int(text: str) -> int:
    """argparse type: an integer ≥ 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def add_scene_overrides(p) -> None:
    """The options that override a scene's render settings (shared by several commands)."""
    p.add_argument("--spp", type=positive_int, help="primary rays per pixel (1 = exactly the pixel centre)")
    p.add_argument("--area-samples", type=positive_int, help="samples per shaded point for every area light")
    p.add_argument("--area-estimator", choices=("sampled", "analytic"), help="area-light diffuse estimator")
    p.add_argument("--seed", type=int, help="random seed")
    p.add_argument("--width", type=positive_int, help="image width in pixels")
    p.add_argument("--height", type=positive_int, help="image height in pixels")
    p.add_argument("--no-shadows", action="store_true", help="cast no shadow rays (local illumination)")
    add_convention_options(p)


def add_convention_options(p) -> None:
    """The pipeline conventions of the rasterizer under test, over the scene's ``[raster]`` table."""
    from shadecheck.scenes.conventions import CONVENTIONS

    g = p.add_argument_group("pipeline conventions (over the scene's [raster] table)")
    for c in CONVENTIONS.values():
        if c.kind == "integer":
            g.add_argument(c.option, dest=c.name, type=_convention_value(c), metavar="N", help=c.help)
        else:
            g.add_argument(c.option, dest=c.name, choices=c.choices, help=c.help)


def _convention_value(convention):
    """argparse type of an integer convention: :meth:`Convention.parse_text`, its error as argparse's one line."""
    def parse(text: str):
        try:
            return convention.parse_text(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.__name__ = convention.name
    return parse


def convention_overrides(args) -> dict:
    """The pipeline-convention options that were given: ``{"interpolation": "screen", ...}``."""
    from shadecheck.scenes.conventions import CONVENTIONS

    return {k: getattr(args, k) for k in CONVENTIONS if getattr(args, k, None) is not None}


def scene_overrides(args) -> dict:
    """The override options that were given, as keyword arguments of :meth:`Scene.with_overrides`."""
    values = {
        "width": args.width, "height": args.height, "spp": args.spp, "seed": args.seed,
        "area_samples": args.area_samples, "area_estimator": args.area_estimator,
        "shadows": False if args.no_shadows else None,
        "raster": convention_overrides(args) or None,
    }
    return {k: v for k, v in values.items() if v is not None}


def load_overridden(arg: str, overrides: dict):
    """Load the scene ``arg`` with ``overrides`` applied and its resolution checked."""
    from shadecheck.scenes.loader import check_resolution, load_scene

    scene = load_scene(arg).with_overrides(**overrides)
    check_resolution("command line", "--width/--height", scene.camera.width, scene.camera.height)
    return scene


def scene_from_args(args):
    """Load ``args.scene`` and apply the override options."""
    return load_overridden(args.scene, scene_overrides(args))


def add_parallel_options(parser: argparse.ArgumentParser) -> None:
    """``--workers N`` / ``--scheduler ADDRESS`` (mutually exclusive) for any command that runs a suite."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--workers", type=positive_int, metavar="N",
                       help="local worker processes (default: the number of cores)")
    group.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")


def add_flip_option(parser: argparse.ArgumentParser) -> None:
    """``--flip auto|all|none``: which comparisons compute FLIP (checked by the API, one line if wrong)."""
    parser.add_argument("--flip", default="auto", metavar="WHICH",
                        help="which comparisons compute FLIP: auto (default: the approximation's beauty and any "
                             "failing verdict), all (also passing verdicts and every term), none")


def executor_from_args(args):
    """The executor ``--workers`` / ``--scheduler`` ask for; a bad scheduler is a usage error."""
    from shadecheck.validation.parallel.executors import ExecutorError, make_executor

    try:
        return make_executor(getattr(args, "workers", None), getattr(args, "scheduler", None))
    except ExecutorError as exc:
        raise UsageError(f"--scheduler: {exc}") from None
