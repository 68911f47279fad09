"""The ``mitsuba`` engine: a scene rendered by Mitsuba 3, giving physically based ground truth of the diffuse term.

With kd = ρ and physical (inverse-square) attenuation the project's ``diffuse`` layer is
π × the radiance Mitsuba computes for a ``diffuse`` BSDF of reflectance ρ under direct
illumination: point ``intensity`` = I, directional ``irradiance`` = I, and an ``area``
emitter of radiance L_e on a ``rectangle`` placed over the parallelogram with its normal
along edge1 × edge2. Mitsuba's ``diffuse`` is one-sided, so it is wrapped in ``twosided``.
Meshes go in as :class:`mitsuba.Mesh` filled through :func:`mitsuba.traverse` (no files);
flat objects get no vertex normals, so Mitsuba shades them flat.

Mitsuba has no ambient or specular term and its attenuation is always physical, and it
always traces shadows: results say so in their notes. Pixels whose camera ray can reach an
area light's rectangle (which Mitsuba has as geometry, the project does not) are reported by
:func:`emitter_pixels` so that comparisons leave them out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from shadecheck.scenes.conventions import CONVENTIONS
from shadecheck.scenes.geometry import TriangleGeometry, build_geometry
from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight, Scene
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.plan import make_plan
from shadecheck.shading.result import RenderResult

from shadecheck.shading.engine import EngineUnavailable

# π × Mitsuba's radiance is the project's diffuse layer (L = ρ/π · E, diffuse = kd · E).
DIFFUSE_SCALE = math.pi
# Mitsuba's own renders use at least this many samples per pixel (the scene's spp is meant
# for the ray tracer, where 1 means "exactly the pixel centre").
MIN_ENGINE_SPP = 64
QUADRATIC = (0.0, 0.0, 1.0)
EMITTER_SUBSAMPLES = 6  # per pixel side, when finding pixels that see an area light


def grid_spp(spp: int) -> int:
    """The smallest square of an even number ≥ ``spp`` (4, 16, 36, 64, 100, ...).

    Measured here (``sun``, 16 renders): multijitter on odd or non-square grids (35, 49
    samples) leaves 4–6× the noise of even square grids (36, 64 samples).
    """
    side = 2 * math.ceil(math.sqrt(max(1, spp)) / 2)
    return side * side


def _mi():
    """Mitsuba with this process's variant active (:func:`validation.groundtruth.mitsuba_variant.choose_variant`)."""
    try:
        import mitsuba as mi
    except ImportError as exc:  # pragma: no cover - mitsuba is a declared dependency
        raise EngineUnavailable(f"mitsuba is not installed: {exc}") from None
    from shadecheck.validation.groundtruth.mitsuba_variant import choose_variant

    try:
        choice = choose_variant()
    except ImportError as exc:
        raise EngineUnavailable(str(exc)) from None
    return mi, choice


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(v) for v in value]}


def _sensor(scene: Scene, spp: int) -> dict:
    import mitsuba as mi

    cam = scene.camera
    return {
        "type": "perspective",
        "fov": float(cam.fov),
        "fov_axis": "y",  # the project's fov is vertical; Mitsuba's default axis is x
        "to_world": mi.ScalarTransform4f().look_at(origin=list(cam.position), target=list(cam.look_at),
                                                   up=list(cam.up)),
        "sampler": {"type": "multijitter", "sample_count": int(spp)},
        "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height,
                 "rfilter": {"type": "box"}, "pixel_format": "rgba", "component_format": "float32"},
    }


def rectangle_to_world(light: AreaLight) -> list[list[float]]:
    """Affine 4×4 matrix taking Mitsuba's rectangle [−1, 1]² (normal +z) onto the parallelogram.

    Columns: edge1/2, edge2/2, the unit normal edge1 × edge2 (so the emitting side matches)
    and the centre. Mitsuba transforms the normal by the inverse transpose, which for these
    columns is perpendicular to both edges with a positive component along edge1 × edge2.
    """
    c, e1, e2 = (np.asarray(v, np.float64) for v in (light.corner, light.edge1, light.edge2))
    n = np.cross(e1, e2)
    n /= np.linalg.norm(n)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = e1 / 2, e2 / 2, n, c + (e1 + e2) / 2
    return m.tolist()


def _emitters(scene: Scene) -> tuple[dict, list[str]]:
    out, notes = {}, []
    for i, light in enumerate(scene.lights):
        emission = light.radiance if isinstance(light, AreaLight) else light.intensity
        if max(emission) <= 0:
            continue
        if isinstance(light, PointLight):
            out[f"light{i}"] = {"type": "point", "position": list(light.position), "intensity": _rgb(light.intensity)}
        elif isinstance(light, DirectionalLight):
            out[f"light{i}"] = {"type": "directional", "direction": list(light.direction),
                                "irradiance": _rgb(light.intensity)}
        else:
            import mitsuba as mi

            out[f"light{i}"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f(rectangle_to_world(light)),
                                "emitter": {"type": "area", "radiance": _rgb(light.radiance)}}
        if light.attenuation_distance != "light":
            notes.append(f"lights[{i}]: attenuation by the viewer distance is a heuristic; Mitsuba attenuates "
                         "by the light distance" + ("" if isinstance(light, DirectionalLight) else " with 1/d²"))
        elif not isinstance(light, DirectionalLight) and tuple(light.attenuation) != QUADRATIC:
            notes.append(f"lights[{i}]: attenuation {list(light.attenuation)} is not physical; "
                         "Mitsuba always attenuates with 1/d²")
        if not light.shadows:
            notes.append(f"lights[{i}]: shadows = false, but Mitsuba always traces shadows")
    return out, notes


def _fill(params, key: str, values: np.ndarray, dtype) -> None:
    """Set a mesh buffer as a flat array of the parameter's own type (scalar and JIT variants differ)."""
    params[key] = type(params[key])(np.ascontiguousarray(values, dtype).reshape(-1))


def _meshes(geometry: TriangleGeometry, reflectance_scale: float) -> dict:
    """One Mitsuba mesh per (material, smooth) group of the triangle soup, two-sided diffuse BSDFs."""
    import mitsuba as mi

    out = {}
    verts = geometry.vertices.astype(np.float64)
    faces = geometry.faces
    # Wind every face along its (vertex-normal-agreeing) face normal, so Mitsuba's geometric
    # normal and its interpolated shading normal agree in orientation as the project's do.
    winding = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    flip = np.einsum("ij,ij->i", winding, geometry.face_normals) < 0
    faces = np.where(flip[:, None], faces[:, [0, 2, 1]], faces)
    groups = np.unique(np.stack([geometry.face_material, geometry.face_smooth.astype(np.int32)], 1), axis=0)
    for mat, smooth in groups:
        sel = (geometry.face_material == mat) & (geometry.face_smooth == bool(smooth))
        used, inverse = np.unique(faces[sel], return_inverse=True)
        local_faces = inverse.reshape(-1, 3).astype(np.uint32)
        kd = geometry.materials.kd[mat].astype(np.float64) / reflectance_scale
        props = mi.Properties()
        props["bsdf"] = mi.load_dict({"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb(kd)}})
        name = f"{geometry.materials.names[mat]}_{'smooth' if smooth else 'flat'}"
        mesh = mi.Mesh(name, len(used), len(local_faces), props, has_vertex_normals=bool(smooth))
        params = mi.traverse(mesh)
        _fill(params, "vertex_positions", geometry.vertices[used], np.float32)
        _fill(params, "faces", local_faces, np.uint32)
        if smooth:
            _fill(params, "vertex_normals", geometry.vertex_normals[used], np.float32)
        params.update()
        out[f"mesh_{name}"] = mesh
    return out


@dataclass
class MitsubaScene:
    """A loaded Mitsuba scene and what is needed to turn its pixels into the project's diffuse layer."""

    scene: object  # mitsuba.Scene
    variant: str
    output_scale: float  # DIFFUSE_SCALE × the reflectance scale
    notes: list[str]
    load_seconds: float
    spp: int  # samples per pixel the sampler really takes (multijitter rounds to a grid)


def load(scene: Scene, spp: int, geometry: TriangleGeometry | None = None) -> MitsubaScene:
    """Build the Mitsuba scene of ``scene`` (direct illumination, emitter sampling only).

    Parameters
    ----------
    spp : int
        Samples per pixel of the ``multijitter`` sampler (per render), rounded up by :func:`grid_spp`.
    """
    mi, choice = _mi()
    t0 = time.perf_counter()
    geometry = geometry if geometry is not None else build_geometry(scene)
    notes = list(choice.notes)
    asked, spp = spp, grid_spp(spp)
    used = np.unique(geometry.face_material)
    kd_max = float(geometry.materials.kd[used].max()) if used.size else 0.0
    # Mitsuba's reflectance is an albedo (≤ 1); the diffuse term is linear in kd, so scale it back out.
    reflectance_scale = kd_max if kd_max > 1 else 1.0
    if reflectance_scale > 1:
        notes.append(f"kd up to {kd_max:g} > 1: Mitsuba renders kd/{kd_max:g} and the result is scaled back")
    emitters, light_notes = _emitters(scene)
    notes += light_notes
    doc = {
        "type": "scene",
        # Direct illumination only (the local model with shadows); emitter sampling alone is
        # unbiased for diffuse surfaces, and camera rays that hit an emitter show black.
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0, "hide_emitters": True},
        "sensor": _sensor(scene, spp),
        **_meshes(geometry, reflectance_scale),
        **emitters,
    }
    loaded = mi.load_dict(doc)
    actual = int(loaded.sensors()[0].sampler().sample_count())
    if actual != asked:
        notes.append(f"Mitsuba took {actual} samples per pixel (asked for {asked}): an even square grid "
                     "for the multijitter sampler")
    return MitsubaScene(loaded, choice.variant, DIFFUSE_SCALE * reflectance_scale, notes,
                        time.perf_counter() - t0, actual)


def render_diffuse(loaded: MitsubaScene, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """One independent render with ``loaded.spp`` samples per pixel.

    Returns
    -------
    diffuse : (H, W, 3) float32, π × Mitsuba's radiance
    alpha : (H, W) float32, coverage
    """
    import mitsuba as mi

    image = np.asarray(mi.render(loaded.scene, seed=int(seed), spp=loaded.spp), dtype=np.float32)
    return (image[..., :3] * np.float32(loaded.output_scale)).astype(np.float32), image[..., 3].copy()


def _subpixel_rays(scene: Scene, subsamples: int) -> tuple[PinholeCamera, np.ndarray]:
    """Unit directions (H·W·s², 3) float64 through a ``subsamples``² grid in each pixel, pixel-major."""
    cam = scene.camera
    camera = PinholeCamera.from_scene(cam)
    offsets = (np.arange(subsamples) + 0.5) / subsamples
    ox, oy = (a.reshape(-1) for a in np.meshgrid(offsets, offsets))
    i, j = np.divmod(np.arange(cam.width * cam.height), cam.width)
    px = (j[:, None] + ox[None]).reshape(-1)
    py = (i[:, None] + oy[None]).reshape(-1)
    return camera, camera.directions(px, py).astype(np.float64)


def _dilate(mask: np.ndarray) -> np.ndarray:
    """Grow an (H, W) bool mask by one pixel in the 8-neighbourhood."""
    h, w = mask.shape
    padded = np.pad(mask, 1)
    return np.logical_or.reduce([padded[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
                                 for dy in (-1, 0, 1) for dx in (-1, 0, 1)])


def emitter_pixels(scene: Scene, geometry: TriangleGeometry | None = None,
                   subsamples: int = EMITTER_SUBSAMPLES) -> np.ndarray:
    """Pixels where some camera ray reaches an area light's rectangle before any surface: (H, W) bool.

    Mitsuba has the rectangle as geometry (it shows L_e there, or black from behind), the
    project has none, and Mitsuba's box filter mixes whatever the pixel covers: such pixels
    cannot be compared. Rays go through a ``subsamples``² grid in each pixel and the mask is
    grown by one pixel, so that slivers between the grid's rays are caught too.
    """
    from shadecheck.raytrace.caster import RayCaster

    cam = scene.camera
    areas = [l for l in scene.lights if isinstance(l, AreaLight)]
    if not areas:
        return np.zeros((cam.height, cam.width), bool)
    geometry = geometry if geometry is not None else build_geometry(scene)
    camera, dirs = _subpixel_rays(scene, subsamples)
    origin = camera.position
    hits = RayCaster(geometry).intersect(np.broadcast_to(origin.astype(np.float32), dirs.shape),
                                         dirs.astype(np.float32))
    surface_t = np.where(hits.face >= 0, hits.t, np.inf)
    seen = np.zeros(len(dirs), bool)
    for light in areas:
        c, e1, e2 = (np.asarray(v, np.float64) for v in (light.corner, light.edge1, light.edge2))
        n = np.cross(e1, e2)
        denom = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((c - origin) @ n) / denom
            p = origin + t[:, None] * dirs - c
        # Coordinates of p in the (e1, e2) basis: solve the 2×2 Gram system.
        g = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
        s, u = np.linalg.solve(g, np.stack([p @ e1, p @ e2]))
        with np.errstate(invalid="ignore"):
            inside = (s >= 0) & (s <= 1) & (u >= 0) & (u <= 1) & (t > 0) & (t < surface_t * (1 + 1e-6))
        seen |= np.where(np.isfinite(t), inside, False)
    return _dilate(seen.reshape(cam.height * cam.width, -1).any(axis=1).reshape(cam.height, cam.width))


def backfacing_normal_pixels(scene: Scene, geometry: TriangleGeometry | None = None,
                             subsamples: int = EMITTER_SUBSAMPLES) -> np.ndarray:
    """Pixels where a smooth surface's interpolated normal faces away from the camera: (H, W) bool.

    There the two two-sided conventions disagree by definition: the project turns the
    shading normal with the triangle's geometric normal toward the viewer
    (:func:`raytrace.renderer.surface_points`), Mitsuba's ``twosided`` turns it by the
    shading normal itself, so the two light opposite hemispheres. It happens at the
    silhouettes of coarse smooth meshes; comparisons leave these pixels out.
    """
    from shadecheck.raytrace.caster import RayCaster
    from shadecheck.raytrace.offset import face_offsets
    from shadecheck.raytrace.renderer import surface_points

    cam = scene.camera
    geometry = geometry if geometry is not None else build_geometry(scene)
    mask = np.zeros(cam.height * cam.width * subsamples**2, bool)
    if not geometry.face_smooth.any():
        return mask.reshape(cam.height, cam.width, -1).any(axis=-1)
    camera, dirs = _subpixel_rays(scene, subsamples)
    d32 = dirs.astype(np.float32)
    hits = RayCaster(geometry).intersect(np.broadcast_to(camera.position.astype(np.float32), d32.shape), d32)
    idx = np.nonzero(hits.face >= 0)[0]
    if idx.size:
        pts = surface_points(geometry, face_offsets(geometry), hits.face[idx], hits.u[idx], hits.v[idx], d32[idx])
        mask[idx] = np.einsum("ij,ij->i", pts.normal, pts.to_viewer) < 0
    return mask.reshape(cam.height, cam.width, -1).any(axis=-1)


def render(scene: Scene, *, shading=None, local_only=False, threads=None, progress=None) -> RenderResult:
    """Engine ``mitsuba``: the diffuse layer (beauty = diffuse; ambient and specular are 0).

    Uses ``max(scene.render.spp, MIN_ENGINE_SPP)`` samples per pixel and the scene's seed.

    Raises
    ------
    EngineUnavailable
        For ``local_only`` (Mitsuba always traces shadows) or when Mitsuba cannot run.
    """
    if local_only:
        raise EngineUnavailable("the mitsuba engine always traces shadows; it cannot render local illumination only")
    t0 = time.perf_counter()
    geometry = build_geometry(scene)
    spp = max(scene.render.spp, MIN_ENGINE_SPP)
    loaded = load(scene, spp, geometry)
    t1 = time.perf_counter()
    diffuse, alpha = render_diffuse(loaded, scene.render.seed)
    spp = loaded.spp
    t2 = time.perf_counter()
    if progress is not None:
        progress(scene.camera.width * scene.camera.height)
    zero = np.zeros_like(diffuse)
    notes = list(geometry.notes) + loaded.notes + ["mitsuba renders the diffuse term only (ambient and specular are 0)"]
    if scene.depth_cue is not None:
        notes.append("mitsuba renders no depth cue (the scene's [depth_cue] is not applied)")
    for name in ("diffuse", "falloff"):
        if getattr(scene.raster, name) != CONVENTIONS[name].default:
            notes.append(f"mitsuba computes the textbook diffuse term: [raster] {name} = "
                         f"{getattr(scene.raster, name)} is not applied")
    if any(getattr(l, "range", None) is not None for l in scene.lights):
        notes.append("mitsuba's point lights have no range window (the lights' range is not applied)")
    if scene.render.spp < MIN_ENGINE_SPP:
        notes.append(f"mitsuba used {spp} samples per pixel (the scene asks for {scene.render.spp}; "
                     f"Mitsuba renders at least {MIN_ENGINE_SPP})")
    settings = {"width": scene.camera.width, "height": scene.camera.height, "spp": spp,
                "seed": scene.render.seed, "variant": loaded.variant}
    stats = {"spp": spp, "variant": loaded.variant, "triangles": geometry.triangle_count,
             "seconds": {"load": t1 - t0, "render": t2 - t1}}
    return RenderResult(
        scene=scene.name, scene_hash=scene.source_hash, engine="mitsuba",
        image=RenderImage(beauty=diffuse, ambient=zero, diffuse=diffuse, specular=zero.copy(), alpha=alpha),
        plan=make_plan(scene, geometry, "mitsuba").to_dict(), stats=stats, settings=settings,
        seconds=t2 - t0, notes=notes,
    )


mitsuba = render  # the name the engine registry imports
