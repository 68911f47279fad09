"""Command-line options that several subcommands share, and the one-line usage error.

Kept free of heavy imports: every subcommand's parser is built from it at start-up. Choices come
from the registry (:mod:`shadecheck.scenes.conventions`, :mod:`shadecheck.validation.engines`);
everything else is the public API's (``shadecheck.*``).
"""

from __future__ import annotations

import argparse


class UsageError(Exception):
    """A bad command-line value; printed as one line, exit status 2."""


# The API's argument names that the command line spells differently.
_OPTIONS = {"output": "-o/--output", "edge_tolerance_px": "--edge-tolerance", "knobs": "--knob",
            "shadings": "--shading"}


def option_name(argument: str) -> str:
    """How the command line spells the API's argument ``argument`` (``report`` → ``--report``); a
    value the user gave positionally (an image's path, which the API names itself) is shown as it is."""
    if not argument.isidentifier() or argument.isupper():  # an image's path; an environment variable
        return argument
    return _OPTIONS.get(argument, "--" + argument.replace("_", "-"))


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
    from shadecheck.scenes.conventions import AREA_ESTIMATORS

    p.add_argument("--spp", type=positive_int, help="primary rays per pixel (1 = exactly the pixel centre)")
    p.add_argument("--area-samples", type=positive_int, help="samples per shaded point for every area light")
    p.add_argument("--area-estimator", choices=AREA_ESTIMATORS, help="area-light diffuse estimator")
    p.add_argument("--seed", type=int, help="random seed")
    p.add_argument("--width", type=positive_int, help="image width in pixels")
    p.add_argument("--height", type=positive_int, help="image height in pixels")
    p.add_argument("--no-shadows", action="store_true", help="cast no shadow rays (local illumination)")
    add_convention_options(p)


def add_convention_options(p) -> None:
    """The pipeline conventions of the rasterizer under test, over the scene's ``[raster]`` table."""
    from shadecheck.scenes.conventions import CONVENTIONS, PROFILES

    g = p.add_argument_group("pipeline conventions (over the scene's [raster] table)")
    g.add_argument("--profile", type=profile_argument, metavar="NAME",
                   help="the conventions of a real pipeline (shadecheck profiles): " + ", ".join(PROFILES)
                        + ", or a saved profile FILE.toml (compare --save-profile); replaces the scene's [raster] "
                          "table, the single options below override it")
    for c in CONVENTIONS.values():
        if c.kind == "integer":
            g.add_argument(c.option, dest=c.name, type=_convention_value(c), metavar="N", help=c.help)
        else:
            g.add_argument(c.option, dest=c.name, choices=c.choices, help=c.help)


def profile_argument(text: str) -> str:
    """argparse type of ``--profile``: a built-in profile's name or a saved profile file (``FILE.toml``, read
    when the scene is loaded: a damaged one is one line naming the file and the field)."""
    from shadecheck.scenes.conventions import PROFILES, unknown_profile

    if text in PROFILES or text.lower().endswith(".toml"):
        return text
    raise argparse.ArgumentTypeError(unknown_profile(text) + " or a saved profile file (FILE.toml)")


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
    """The pipeline-convention options that were given: ``{"profile": "threejs-phong", "interpolation": "screen"}``."""
    from shadecheck.scenes.conventions import CONVENTIONS

    return {k: getattr(args, k) for k in ("profile", *CONVENTIONS) if getattr(args, k, None) is not None}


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
    import shadecheck
    from shadecheck.scenes.conventions import CONVENTIONS

    loaded = shadecheck.load_scene(arg)
    scene = shadecheck.load_scene(loaded, **overrides)  # the file's limits hold for overrides too
    dropped = profile_replaces(loaded.raster, dict(overrides.get("raster") or {}))
    if dropped:
        import sys

        keep = " ".join(f"{CONVENTIONS[k].option} {v}" for k, v in dropped.items())
        said = ", ".join(f"{k} = {v!r}" for k, v in dropped.items())
        print(f"shadecheck: note: {loaded.name}: --profile {scene.raster.profile} replaces the scene's [raster] "
              f"table, whose {said} no longer applies (add {keep} to keep it)", file=sys.stderr)
    return scene


def profile_replaces(file_conventions, given: dict) -> dict:
    """The conventions the scene file set over its profile that a ``--profile`` given here discards
    (empty without one, or when each of them is given again)."""
    if "profile" not in given:
        return {}
    return {k: v for k, v in file_conventions.overridden.items() if k not in given}


def scene_from_args(args):
    """Load ``args.scene`` and apply the override options."""
    return load_overridden(args.scene, scene_overrides(args))


from shadecheck.validation.engines import MAX_WORKERS  # noqa: E402 - the registry is import-free


def worker_count(text: str) -> int:
    """argparse type of ``--workers``: an integer from 1 to :data:`MAX_WORKERS`."""
    value = positive_int(text)
    if value > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"expected at most {MAX_WORKERS} worker processes, got {text!r}")
    return value


def add_parallel_options(parser: argparse.ArgumentParser) -> None:
    """``--workers N`` / ``--scheduler ADDRESS`` (mutually exclusive) for any command that runs a suite."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--workers", type=worker_count, metavar="N",
                       help=f"local worker processes (default: the number of cores; at most {MAX_WORKERS}, "
                            "and never more than there are tasks)")
    group.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")


def add_flip_option(parser: argparse.ArgumentParser) -> None:
    """``--flip auto|all|none``: which comparisons compute FLIP (checked by the API, one line if wrong)."""
    from shadecheck.validation.engines import FLIP_POLICIES

    parser.add_argument("--flip", default="auto", choices=FLIP_POLICIES,
                        help="which comparisons compute FLIP: auto (default: the approximation's beauty and any "
                             "failing verdict), all (also passing verdicts and every term), none")


def add_identify_option(parser: argparse.ArgumentParser) -> None:
    """``--identify`` / ``--no-identify``: how a failing verdict searches the other model references the image
    matches (:mod:`validation.suite.identify`); ``args.identify`` is ``auto``, ``all`` or ``none``."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--identify", dest="identify", action="store_const", const="all", default="auto",
                       help="on a failing verdict, judge every candidate model reference (other modes, each value of "
                            "each convention, each profile, the other encoding), not only until an exact match")
    group.add_argument("--no-identify", dest="identify", action="store_const", const="none",
                       help="do not search which other model reference a failing image matches")
