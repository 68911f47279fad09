"""shadecheck: a ray-traced reference renderer that validates rasterized Phong shading.

The public API (everything else is internal)::

    import shadecheck

    scene = shadecheck.load_scene("spheres")                       # a .toml path or a built-in name
    result = shadecheck.render(scene, engine="raster", shading="gouraud")
    verdict = shadecheck.compare(result, scene)                    # against the model-matched reference
    run = shadecheck.validate(["spheres", "cornell"], engines=["raster"], report="report")
    # the same run as one frozen request, checked once (what the CLI builds):
    run = shadecheck.run_validation(shadecheck.ValidateRequest(scenes=("spheres",), engines=("raster",)))

Names are imported on first use, so ``import shadecheck`` (and the CLI's start-up) costs
nothing until something is asked for.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# Public name → the module that defines it.
_API = {
    "load_scene": "shadecheck.validation.api",
    "render": "shadecheck.validation.api",
    "compare": "shadecheck.validation.api",
    "validate": "shadecheck.validation.api",
    "ValidationRun": "shadecheck.validation.api",
    "ValidateRequest": "shadecheck.validation.api",
    "JudgeRequest": "shadecheck.validation.api",
    "run_validation": "shadecheck.validation.api",
    "engine_names": "shadecheck.validation.engines",
    "Scene": "shadecheck.scenes.model",
    "SceneError": "shadecheck.scenes.errors",
    "RenderResult": "shadecheck.shading.result",
    "RenderImage": "shadecheck.shading.image_io",
    "EngineUnavailable": "shadecheck.shading.engine",
    "RenderFailed": "shadecheck.shading.engine",
    "ComparisonResult": "shadecheck.validation.comparison.compare",
    "ComparisonError": "shadecheck.validation.engines",
    "Tolerances": "shadecheck.validation.comparison.tolerances",
    "TaskResult": "shadecheck.validation.suite.runner",
    "profiles": "shadecheck.validation.api",
    "compare_image": "shadecheck.validation.tools",
    "identify": "shadecheck.validation.tools",
    "export": "shadecheck.validation.tools",
    "crosscheck": "shadecheck.validation.tools",
    "cost": "shadecheck.validation.tools",
    "bench": "shadecheck.validation.tools",
    "references": "shadecheck.validation.tools",
    "doctor": "shadecheck.validation.tools",
    "list_scenes": "shadecheck.validation.tools",
    "engine": "shadecheck.validation.engines",
    "Engine": "shadecheck.validation.engines",
    "InvalidArgument": "shadecheck.validation.engines",
}

__all__ = sorted(_API)


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module 'shadecheck' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
