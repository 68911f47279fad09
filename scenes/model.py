"""The scene model: frozen dataclasses that every renderer reads.

A scene is plain data. The TOML loader (:mod:`scenes.loader`) validates a file once at the
boundary and builds these objects; nothing downstream re-checks types or ranges.
Vectors are tuples of Python floats so that scenes are hashable and immutable.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, make_dataclass, replace
from pathlib import Path
from typing import Mapping

from shadecheck.scenes.conventions import (CONVENTIONS, DEFAULT_PROFILE, EQUATION_CONVENTIONS, PROFILES,
                                           unknown_profile)
from shadecheck.scenes.forms import EquationForm, Forms, decode

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Camera:
    """Pinhole camera; ``fov`` is the vertical field of view in degrees."""

    position: Vec3
    look_at: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0
    width: int = 320
    height: int = 240


ATTENUATION_DISTANCES = ("light", "viewer")


@dataclass(frozen=True)
class Material:
    """Phong coefficients: ``ka``, ``kd``, ``ks`` per RGB channel and the exponent ``n``.

    ``specular_model`` is the highlight: ``"phong"`` ks·max(0, R·V)^n or ``"blinn-phong"``
    ks·max(0, N·H)^n with H = normalize(L + V); both zero where N·L ≤ 0.
    """

    name: str
    ka: Vec3 = (0.0, 0.0, 0.0)
    kd: Vec3 = (0.0, 0.0, 0.0)
    ks: Vec3 = (0.0, 0.0, 0.0)
    n: float = 1.0
    specular_model: str = "phong"


@dataclass(frozen=True)
class SceneObject:
    """One object of the scene; only the fields of its ``shape`` are meaningful.

    The transform is ``translate · rotate(z) · rotate(y) · rotate(x) · scale``.
    """

    shape: str  # "plane" | "box" | "sphere" | "mesh"
    material: str
    normals: str  # "smooth" | "flat"
    scale: Vec3 = (1.0, 1.0, 1.0)
    rotate: Vec3 = (0.0, 0.0, 0.0)
    translate: Vec3 = (0.0, 0.0, 0.0)
    radius: float = 1.0
    subdivisions: int = 3
    size: tuple[float, float] = (1.0, 1.0)
    extents: Vec3 = (1.0, 1.0, 1.0)
    path: Path | None = None


@dataclass(frozen=True)
class PointLight:
    """Isotropic point light; ``attenuation`` holds (c0, c1, c2) of 1/(c0 + c1·d + c2·d²).

    ``attenuation_distance``: d is the distance to the light (``"light"``) or, the lecture's
    atmospheric heuristic, to the viewer (``"viewer"``). ``range`` (None: unlimited) windows the
    falloff by saturate(1 − (d/range)⁴)² of the light distance, whatever the ``falloff``
    convention (glTF KHR_lights_punctual's ``range``, three.js's ``distance``).
    """

    position: Vec3
    intensity: Vec3
    attenuation: Vec3 = (1.0, 0.0, 0.0)
    shadows: bool = True
    attenuation_distance: str = "light"
    type: str = field(default="point", init=False)
    range: float | None = None


@dataclass(frozen=True)
class DirectionalLight:
    """Light from infinitely far away; ``direction`` is the unit vector the light travels along.

    Its light distance is infinite, so it has no attenuation unless ``attenuation_distance``
    is ``"viewer"``: then ``attenuation`` applies to the distance from the point to the viewer.
    """

    direction: Vec3
    intensity: Vec3
    shadows: bool = True
    attenuation: Vec3 = (1.0, 0.0, 0.0)
    attenuation_distance: str = "light"
    type: str = field(default="directional", init=False)


@dataclass(frozen=True)
class AreaLight:
    """One-sided Lambertian parallelogram ``corner + s·edge1 + t·edge2``, s, t in [0, 1].

    It emits radiance ``radiance`` on the side of ``edge1 × edge2`` and is sampled with
    ``samples`` stratified points per shaded point.
    """

    corner: Vec3
    edge1: Vec3
    edge2: Vec3
    radiance: Vec3
    samples: int = 16
    attenuation: Vec3 = (0.0, 0.0, 1.0)
    shadows: bool = True
    attenuation_distance: str = "light"  # "viewer": every sample attenuated by the viewer distance
    type: str = field(default="area", init=False)


Light = PointLight | DirectionalLight | AreaLight


DEPTH_CUE_MODES = ("linear", "exponential", "exponential2")


@dataclass(frozen=True)
class DepthCue:
    """Depth cueing (OpenGL's fog): beauty = f·(ambient + diffuse + specular) + (1 − f)·color.

    With d the distance from the eye to the shaded point, ``linear`` f = clamp((far − d) /
    (far − near), 0, 1), ``exponential`` f = e^(−density·d), ``exponential2`` f = e^(−(density·d)²).
    """

    mode: str
    color: Vec3 = (0.0, 0.0, 0.0)
    near: float = 0.0
    far: float = 1.0
    density: float = 1.0


# The values of each convention, as the registry (scenes.conventions) spells them.
INTERPOLATIONS = CONVENTIONS["interpolation"].choices
VERTEX_CLAMPS = CONVENTIONS["clamp"].choices
VIEWERS = CONVENTIONS["viewer"].choices
FLAT_RULES = CONVENTIONS["flat"].choices
AREA_SAMPLINGS = CONVENTIONS["area_sampling"].choices
HIGHLIGHTS = CONVENTIONS["highlight"].choices


class _ConventionSet:
    # The methods of RasterConventions; its fields are generated from the registry below.

    def __post_init__(self):
        if self.profile not in PROFILES:
            raise ValueError(f"raster.profile: {unknown_profile(self.profile)}")

    @classmethod
    def from_profile(cls, profile: str = DEFAULT_PROFILE, overrides: Mapping[str, str] | None = None):
        """The profile's values, then each convention of ``overrides`` over its profile's value.

        Raises
        ------
        ValueError
            ``profile`` is not a profile's name (the message lists them).
        """
        if profile not in PROFILES:
            raise ValueError(f"raster.profile: {unknown_profile(profile)}")
        return cls(**{**PROFILES[profile].values(), **dict(overrides or {})}, profile=profile)

    def with_overrides(self, overrides: Mapping[str, str] | tuple[tuple[str, str], ...] | None) -> "RasterConventions":
        """These conventions with ``overrides`` applied (``None`` values are ignored).

        A ``profile`` among them replaces the whole set: its values, then the other overrides over
        them (what this set said before no longer applies); a profile that names a saved profile file
        (``FILE.toml``, :mod:`scenes.profile_files`, relative to the working folder) gives its base
        profile's values and its conventions. Without one, the overrides replace
        single values and the profile's name stays.
        """
        given = {k: v for k, v in dict(overrides or {}).items() if v is not None}
        if "profile" in given:
            from shadecheck.scenes.profile_files import profile_raster

            # A saved profile file (``FILE.toml``) stands for its base profile and its conventions.
            saved = profile_raster(given.pop("profile"))
            return RasterConventions.from_profile(saved.pop("profile"), {**saved, **given})
        return replace(self, **given) if given else self

    def to_dict(self) -> dict:
        """The profile's name, then every convention's value, keyed by its ``[raster]`` name (the
        registry's order): what settings, exports and reports show."""
        return {"profile": self.profile, **self.values()}

    def values(self) -> dict:
        """Every convention's value (no profile name): what determines the pixels, a reference's key."""
        return {name: getattr(self, name) for name in CONVENTIONS}

    @property
    def overridden(self) -> dict:
        """The conventions whose value differs from their profile's."""
        base = PROFILES[self.profile].values()
        return {k: v for k, v in self.values().items() if v != base[k]}

    def equation(self) -> dict:
        """The values of :data:`scenes.conventions.EQUATION_CONVENTIONS`: what the truth computes."""
        return {name: getattr(self, name) for name in EQUATION_CONVENTIONS}

    @property
    def equation_is_textbook(self) -> bool:
        """Whether the illumination equation is the textbook's (its truth is the textbook truth)."""
        return all(v == CONVENTIONS[k].default for k, v in self.equation().items())

    def describe(self) -> str:
        """``threejs-phong`` or ``threejs-phong with clamp = vertex``: the profile and what overrides it."""
        extra = ", ".join(f"{k} = {v}" for k, v in self.overridden.items())
        return f"{self.profile} with {extra}" if extra else self.profile

    @property
    def is_default(self) -> bool:
        return self == RasterConventions()


    @functools.cached_property
    def forms(self) -> Forms:
        """These conventions decoded once (:func:`scenes.forms.decode`): what renderers and references take."""
        return decode(self.values())


# One field per convention of the registry (its default), then the profile's name: adding a
# convention to scenes.conventions adds its field here.
RasterConventions = make_dataclass(
    "RasterConventions",
    [(name, "int | None" if c.kind == "integer" else "str", field(default=c.default)) for name, c in CONVENTIONS.items()]
    + [("profile", "str", field(default=DEFAULT_PROFILE))],
    bases=(_ConventionSet,), frozen=True, namespace={"__module__": __name__, "__doc__": """The pipeline conventions a rasterizer follows (the ``[raster]`` table); real pipelines differ.

    ``interpolation``: ``perspective`` (what GPUs do) or ``screen`` (linear in the image plane,
    the lecture's scanline Gouraud and Phong). ``clamp``: ``none`` (HDR) or ``vertex`` (each
    vertex's colour clamped to [0, 1] before it is interpolated, as OpenGL's fixed-function
    pipeline does; the beauty only). ``viewer``: ``local`` (V toward the eye) or ``infinite``
    (V = −forward everywhere, OpenGL's default). ``flat``: ``centroid`` (the face normal at the
    triangle's centroid) or ``provoking`` (the colour of its last vertex, with that vertex's
    normal, OpenGL's provoking-vertex rule). ``area_sampling``: ``stratified`` (each shaded point its
    own shifted samples, from the project's streams) or ``fixed`` (the same unshifted lattice points
    for every shaded point: an area light as a fixed set of point lights, as a rasterizer that has
    only point lights draws it). ``highlight``: ``scene`` (each material's ``specular_model``) or one
    model the pipeline computes for every material (OpenGL's fixed function: ``blinn-phong``).

    ``profile`` names the :class:`scenes.conventions.Profile` the values started from (the
    ``[raster]`` table's ``profile`` key; ``textbook`` by default): build a set with
    :meth:`from_profile`; :attr:`overridden` holds the values that differ from that profile's.
    ``subpixel_bits``: None (exact arithmetic) or N, projected vertices snapped to 1/2^N pixel
    (a GPU's GL_SUBPIXEL_BITS); exact ties on that grid are the only pixels not judged.
    ``subpixel_weights``: ``snapped`` (the weights from the snapped triangle) or ``exact`` (only
    coverage snapped, the weights from the unsnapped triangle, as llvmpipe interpolates).
    ``facing``: ``normal`` (a hit is lit on the side its face normal shows the viewer) or ``winding``
    (the side of its triangle's winding in window coordinates, snapped under ``subpixel_bits``: a GPU's
    gl_FrontFacing); without a grid the two are the same.
    """})


@dataclass(frozen=True)
class RenderSettings:
    """How the reference is rendered: primary rays per pixel, the seed, the area-light estimator."""

    spp: int = 1
    seed: int = 0
    area_estimator: str = "sampled"  # "sampled" | "analytic"


@dataclass(frozen=True)
class Scene:
    """A whole scene, as loaded from one TOML file.

    ``source_hash`` is the SHA-256 of the scene file and of every mesh file it names, so a
    stored reference can tell when it is stale. ``validation`` is the raw ``[validation]``
    table; :mod:`validation.comparison.tolerances` interprets it.
    """

    name: str
    camera: Camera
    ambient: Vec3
    materials: Mapping[str, Material]
    objects: tuple[SceneObject, ...]
    lights: tuple[Light, ...]
    render: RenderSettings = RenderSettings()
    depth_cue: DepthCue | None = None
    raster: RasterConventions = RasterConventions()
    validation: Mapping[str, object] = field(default_factory=dict)
    approximation_budget: Mapping[str, object] = field(default_factory=dict)
    turntable: float = 0.0  # degrees every object is turned about the vertical axis through its centre
    path: Path | None = None
    source_hash: str = ""
    description: str = ""

    def with_overrides(
        self,
        *,
        width: int | None = None,
        height: int | None = None,
        spp: int | None = None,
        seed: int | None = None,
        area_samples: int | None = None,
        area_estimator: str | None = None,
        shadows: bool | None = None,
        raster: Mapping[str, str] | tuple[tuple[str, str], ...] | None = None,
        turntable: float | None = None,
    ) -> "Scene":
        """Return a copy with command-line overrides applied (``None`` keeps the scene's value).

        ``raster`` overrides fields of the pipeline conventions (``{"interpolation": "screen"}``);
        a ``"profile"`` among them replaces the scene's whole set (:meth:`RasterConventions.with_overrides`).
        Every value obeys the scene file's own limits (:func:`scenes.checks.check_overrides`): a
        :class:`SceneError` names the option otherwise.
        """
        from shadecheck.scenes.checks import check_overrides

        check_overrides(width=width, height=height, spp=spp, seed=seed, area_samples=area_samples,
                        area_estimator=area_estimator,
                        _resolution=(self.camera.width if width is None else width,
                                     self.camera.height if height is None else height))
        camera = replace(
            self.camera,
            width=self.camera.width if width is None else width,
            height=self.camera.height if height is None else height,
        )
        render = replace(
            self.render,
            spp=self.render.spp if spp is None else spp,
            seed=self.render.seed if seed is None else seed,
            area_estimator=self.render.area_estimator if area_estimator is None else area_estimator,
        )
        lights = []
        for light in self.lights:
            if shadows is not None:
                light = replace(light, shadows=shadows)
            if area_samples is not None and isinstance(light, AreaLight):
                light = replace(light, samples=area_samples)
            lights.append(light)
        if spp is not None or area_samples is not None:  # each within its cap, their product too
            from shadecheck.scenes.limits import check_samples_per_pixel

            named = [o for o, v in (("--spp", spp), ("--area-samples", area_samples)) if v is not None]
            check_samples_per_pixel("command line", " × ".join(named), render.spp, lights)
        conventions = self.raster.with_overrides(raster)
        problem = falloff_problem(tuple(lights), conventions.forms.equation)
        if problem is not None:  # e.g. --falloff inverse-power on a scene with 1/(1 + d²)
            from shadecheck.scenes.errors import SceneError

            raise SceneError(self.path or self.name, *problem)
        return replace(self, camera=camera, render=render, lights=tuple(lights), raster=conventions,
                       turntable=self.turntable if turntable is None else float(turntable))


def falloff_problem(lights: tuple, equation: EquationForm) -> tuple[str, str] | None:
    """(field, message) of the first light the ``falloff`` convention of ``equation`` cannot express, or None.

    ``inverse-power`` is 1/(c_k·max(d^k, 0.01)) of a one-term attenuation c_k·d^k (three.js's
    decay k): an attenuation with two or more non-zero terms has no such form.
    """
    if equation.linear_range:
        for i, light in enumerate(lights):
            if tuple(getattr(light, "attenuation", (1.0, 0.0, 0.0))) != (1.0, 0.0, 0.0):
                return (f"lights[{i}].attenuation",
                        "expected \"none\" (1, 0, 0) under [raster] falloff = 'linear-range' (Babylon.js's "
                        f"max(0, 1 − d/range) is the only falloff), got {list(light.attenuation)}")
        return None
    if not equation.inverse_power:
        return None
    for i, light in enumerate(lights):
        terms = sum(1 for c in getattr(light, "attenuation", (1.0, 0.0, 0.0)) if c != 0)
        if terms > 1:
            return (f"lights[{i}].attenuation",
                    "expected one non-zero term (c0, c1·d or c2·d²) under [raster] falloff = 'inverse-power' "
                    f"(1/(c_k·max(d^k, 0.01))), got {list(light.attenuation)}")
    return None
