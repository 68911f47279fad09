"""The ``opengl`` engine: OpenGL's classic fixed-function pipeline, the first engine this project did not write.

The scene is drawn with ``glLight`` / ``glMaterial`` / ``glShadeModel`` through PyOpenGL on an EGL
context with the compatibility profile (the GPU's driver where there is one, Mesa's llvmpipe
otherwise), into a ``GL_RGBA32F`` framebuffer. The pipeline fixes some conventions itself, and the
result states them (``settings["raster"]``) so that it is judged against the model reference that
follows them: per-vertex lighting with **Blinn-Phong** highlights (``highlight = "blinn-phong"``),
vertex colours **clamped** to [0, 1] (``clamp = "vertex"``), flat shading by the **provoking**
(last) vertex, perspective-correct interpolation, the local or infinite viewer of the scene
(``GL_LIGHT_MODEL_LOCAL_VIEWER``), two-sided lighting. An area light is drawn as its fixed sample
points (``area_sampling = "fixed"``), each a spot light with exponent 1 and cut-off 90° — exactly a
one-sided Lambertian emitter's cos θ — when they fit in ``GL_MAX_LIGHTS``.

What the pipeline cannot do makes the engine unavailable for that scene, with the reason: Phong
(per-pixel) shading, screen-space interpolation, more lights than ``GL_MAX_LIGHTS``, a specular
exponent above 128, attenuation by the viewer distance, depth cueing (GL fog is per fragment, on
the eye-space depth). Only the beauty exists (no term layers); the comparison judges the beauty.
"""

from __future__ import annotations

import ctypes
import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from shadecheck.scenes.conventions import PROFILES, SHADING_MODES
from shadecheck.scenes.forms import ClampTerms
from shadecheck.scenes.geometry import TriangleGeometry, build_geometry
from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight, Scene
from shadecheck.shading.camera import NEAR_FRACTION, PinholeCamera
from shadecheck.shading.engine import EngineUnavailable
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.lights import fixed_area_samples
from shadecheck.shading.plan import make_plan
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import rasterizer_settings

from shadecheck.raster.gl_context import ContextError, PerProcess, subpixel_weights

MODES = tuple(m for m in SHADING_MODES if m != "phong")  # it lights vertices: no per-pixel mode
MAX_SHININESS = 128.0  # GL_MAX_SHININESS in the fixed-function pipeline


@dataclass
class FixedFunctionContext:
    """The process's EGL context with the compatibility profile."""

    display: object
    context: object
    renderer: str
    version: str
    max_lights: int
    subpixel_bits: int
    max_size: int
    lock: threading.Lock




def _gl():
    """PyOpenGL's GL and EGL modules on the EGL platform (set before PyOpenGL's first import)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    try:
        from OpenGL import EGL, GL
    except ImportError as exc:
        raise ContextError(f"PyOpenGL is not installed ({exc})") from None
    except Exception as exc:  # no libEGL, no libGL: PyOpenGL raises its own kinds
        raise ContextError(f"PyOpenGL cannot load EGL: {type(exc).__name__}: {exc}") from None
    return GL, EGL


def _create() -> FixedFunctionContext:
    GL, EGL = _gl()
    try:
        display = EGL.eglGetDisplay(EGL.EGL_DEFAULT_DISPLAY)
        major, minor = EGL.EGLint(), EGL.EGLint()
        if not EGL.eglInitialize(display, ctypes.pointer(major), ctypes.pointer(minor)):
            raise ContextError("eglInitialize failed")
        if not EGL.eglBindAPI(EGL.EGL_OPENGL_API):
            raise ContextError("eglBindAPI(EGL_OPENGL_API) failed: no desktop OpenGL through EGL")
        # Surface type pbuffer: the default (window) has no configs on a surfaceless display.
        attrs = (EGL.EGLint * 5)(EGL.EGL_RENDERABLE_TYPE, EGL.EGL_OPENGL_BIT, EGL.EGL_SURFACE_TYPE,
                                 EGL.EGL_PBUFFER_BIT, EGL.EGL_NONE)
        config, count = EGL.EGLConfig(), EGL.EGLint()
        if not EGL.eglChooseConfig(display, attrs, ctypes.pointer(config), 1, ctypes.pointer(count)) or not count.value:
            raise ContextError("no EGL config renders desktop OpenGL")
        context = EGL.eglCreateContext(display, config, EGL.EGL_NO_CONTEXT, None)  # default: compatibility
        if not context:
            raise ContextError("eglCreateContext failed")
        if not EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, context):
            raise ContextError("eglMakeCurrent without a surface failed (EGL_KHR_surfaceless_context)")
        try:
            raw_version = GL.glGetString(GL.GL_VERSION)
            if not raw_version:  # PyOpenGL resolved GL through another window system than EGL
                raise ContextError("no OpenGL through EGL (PyOpenGL was loaded before PYOPENGL_PLATFORM=egl was set?)")
            version = raw_version.decode()
            renderer = GL.glGetString(GL.GL_RENDERER).decode()
            if "Compatibility" not in version and not version.startswith(("1.", "2.", "3.0")):
                raise ContextError(f"OpenGL {version} has no fixed-function pipeline (no compatibility profile)")
            out = FixedFunctionContext(display, context, renderer, version, int(GL.glGetIntegerv(GL.GL_MAX_LIGHTS)),
                                       int(GL.glGetIntegerv(GL.GL_SUBPIXEL_BITS)),
                                       int(GL.glGetIntegerv(GL.GL_MAX_RENDERBUFFER_SIZE)), threading.Lock())
        finally:
            EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
        return out
    except ContextError:
        raise
    except Exception as exc:  # PyOpenGL's GLError and friends
        raise ContextError(f"{type(exc).__name__}: {exc}") from None


def get_context() -> FixedFunctionContext:
    """The process's context, made on first use (a forked child makes its own); failures are remembered."""
    return _context.get()


_context = PerProcess(_create)


def probe() -> tuple[bool, str]:
    """For ``shadecheck doctor``: ``(True, renderer and version)`` or ``(False, why not)``."""
    try:
        c = get_context()
        return True, f"{c.renderer}; OpenGL {c.version}; {c.max_lights} lights"
    except ContextError as exc:
        return False, str(exc)
    except Exception as exc:  # a probe reports, it never crashes the doctor
        return False, f"{type(exc).__name__}: {exc}"


def stated_conventions(scene: Scene) -> dict:
    """The pipeline conventions of this engine's images of ``scene`` (what it is judged by)."""
    conv = scene.raster.to_dict()
    conv.update(interpolation="perspective", **PROFILES["opengl-fixed-function"].conventions,
                profile="opengl-fixed-function")
    if any(isinstance(l, AreaLight) for l in scene.lights):
        conv["area_sampling"] = "fixed"
    return conv


def refusal(scene: Scene, geometry: TriangleGeometry, shading: str, max_lights: int) -> str | None:
    """Why the fixed-function pipeline cannot render ``scene`` in ``shading`` (None: it can).

    The conventions it cannot compute are its registry record's data (``validation.engines``: the
    ``opengl`` engine's ``supports``), checked there before it is called; this is the rest.
    """
    if shading not in MODES:
        return f"the fixed-function pipeline lights vertices only: no {shading} shading (it has {', '.join(MODES)})"
    if scene.depth_cue is not None:
        return "depth cueing: GL fog blends per fragment by the eye-space depth, not the model's per-vertex distance"
    if any(l.attenuation_distance != "light" for l in scene.lights):
        return "attenuation by the viewer distance: glLight attenuates by the distance to the light only"
    ranged = [i for i, l in enumerate(scene.lights) if getattr(l, "range", None) is not None]
    if ranged:
        return f"lights[{ranged[0]}].range: glLight has no range window (its falloff never reaches zero)"
    used = np.unique(geometry.face_material)
    mats = geometry.materials
    shiny = [i for i in used if mats.ks[i].max() > 0]
    too_sharp = [mats.names[i] for i in shiny if mats.n[i] > MAX_SHININESS]
    if too_sharp and not scene.raster.forms.equation.exponent_cap:  # exponent_cap = "128": GL's own clamp, stated
        return (f"specular exponents above {MAX_SHININESS:g} (GL_MAX_SHININESS): materials {', '.join(too_sharp)} "
                "(exponent_cap = 128 states the clamp)")
    count = sum(l.samples if isinstance(l, AreaLight) else 1 for l in scene.lights if _emits(l))
    if count > max_lights:
        return (f"{count} lights (area lights count their samples) but GL_MAX_LIGHTS is {max_lights}")
    return None


def _emits(light) -> bool:
    return max(light.radiance if isinstance(light, AreaLight) else light.intensity) > 0


def _four(v, w: float = 1.0) -> list[float]:
    return [float(x) for x in v] + [w]


def gl_lights(scene: Scene) -> list[dict]:
    """Each scene light as ``glLight`` parameters: position (w = 0 for directional), colour, attenuation,
    and for area-light samples the spot direction (a one-sided Lambertian emitter: exponent 1, cut-off 90°)."""
    out = []
    for light in scene.lights:
        if not _emits(light):
            continue
        if isinstance(light, PointLight):
            out.append({"position": _four(light.position), "colour": light.intensity, "attenuation": light.attenuation})
        elif isinstance(light, DirectionalLight):
            out.append({"position": _four(-np.asarray(light.direction), 0.0), "colour": light.intensity,
                        "attenuation": (1.0, 0.0, 0.0)})
        else:
            positions, colour, normal = fixed_area_samples(light)  # the points of area_sampling = "fixed"
            out.extend({"position": _four(p), "colour": colour, "attenuation": light.attenuation, "spot": normal}
                       for p in positions)
    return out


def reversed_projection(camera: PinholeCamera, near: float) -> np.ndarray:
    """Eye → clip with depth near / z (1 at the near plane, 0 at infinity): 4×4 float64, row-major.

    x and y are the camera's own pixel mapping (vertical fov, aspect W/H), so GL's pixel centres
    fall exactly where the ray tracer's rays go.
    """
    m = np.zeros((4, 4))
    m[0, 0] = 1.0 / (camera.tan_half_fov * camera.aspect)
    m[1, 1] = 1.0 / camera.tan_half_fov
    m[2, 3] = near
    m[3, 2] = -1.0
    return m


def _oriented_faces(geometry: TriangleGeometry) -> np.ndarray:
    """Faces wound counter-clockwise about their face normal (GL's front face is then the side the
    normal points to, as the ray tracer's two-sided rule has it); the last vertex (flat shading's
    provoking one) is kept in place."""
    f = geometry.faces.astype(np.uint32)
    v = geometry.vertices.astype(np.float64)
    winding = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    flip = np.einsum("ij,ij->i", winding, geometry.face_normals) < 0
    f = f.copy()
    f[flip, 0], f[flip, 1] = geometry.faces[flip, 1], geometry.faces[flip, 0]
    return f


def render(scene: Scene, shading: str = "gouraud", progress=None) -> RenderResult:
    """Draw ``scene`` with the fixed-function pipeline (see the module docstring).

    Raises
    ------
    EngineUnavailable
        No compatibility-profile context here, or the pipeline cannot render this scene or mode.
    """
    t_start = time.perf_counter()
    try:
        context = get_context()
    except ContextError as exc:
        raise EngineUnavailable(f"the opengl engine needs an EGL compatibility-profile context: {exc}") from None
    width, height = scene.camera.width, scene.camera.height
    if max(width, height) > context.max_size:
        raise EngineUnavailable(f"the opengl engine cannot render {width}×{height}: {context.renderer} allows "
                                f"renderbuffers up to {context.max_size} pixels a side")
    geometry = build_geometry(scene)
    reason = refusal(scene, geometry, shading, context.max_lights)
    if reason is not None:
        raise EngineUnavailable(f"the opengl engine cannot render {scene.name}: {reason}")
    conventions = stated_conventions(scene)
    plan = make_plan(scene.with_overrides(raster=conventions), geometry, "opengl", shadows_supported=False,
                     highlight="blinn-phong")
    camera = PinholeCamera.from_scene(scene.camera)
    lights = gl_lights(scene)
    t_setup = time.perf_counter()
    with context.lock:
        beauty, alpha, seconds = _draw(context, scene, geometry, camera, lights, shading)
    t_end = time.perf_counter()
    if progress is not None:
        progress(width * height)
    zero = np.zeros_like(beauty)
    image = RenderImage(beauty=beauty, ambient=zero, diffuse=zero.copy(), specular=zero.copy(), alpha=alpha)
    stats = {
        "triangles": geometry.triangle_count, "primary_rays": 0, "shadow_rays": 0,
        "renderer": context.renderer, "gl_version": context.version, "gl_lights": len(lights),
        "max_lights": context.max_lights, "subpixel_bits": context.subpixel_bits,
        "edge_tolerance_px": max(1e-3, 2.0 ** -context.subpixel_bits),
        "covered_pixels": int(np.count_nonzero(alpha)), "shading": shading,
        "seconds": {"setup": t_setup - t_start, **seconds},
    }
    notes = list(geometry.notes) + [
        "opengl: the fixed-function pipeline computes Blinn-Phong highlights and clamps vertex colours; it is "
        "judged by those conventions, its profile opengl-fixed-function (the approximation is against a Blinn-Phong "
        "truth and says how far that truth is from the textbook's)",
        "opengl: only the beauty is rendered (no term layers)"]
    if any(isinstance(l, AreaLight) for l in scene.lights):
        notes.append("opengl: area lights are drawn as their fixed sample points (spot lights, exponent 1, cut-off 90°)")
    # The context's own grid (GL_SUBPIXEL_BITS), whatever the scene says: what it is judged by.
    settings = rasterizer_settings(scene, shading, {**conventions, "subpixel_bits": context.subpixel_bits,
                                                    "subpixel_weights": subpixel_weights(context.renderer)})
    return RenderResult(scene=scene.name, scene_hash=scene.source_hash, engine="opengl", image=image,
                        plan=plan.to_dict(), stats=stats, settings=settings, seconds=t_end - t_start, notes=notes,
                        has_layers=False)


def _draw(context: FixedFunctionContext, scene: Scene, geometry: TriangleGeometry, camera: PinholeCamera,
          lights: list[dict], shading: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """Make the context current, draw into a float framebuffer, read it back and release everything."""
    GL, EGL = _gl()
    width, height = camera.width, camera.height
    if not EGL.eglMakeCurrent(context.display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, context.context):
        raise EngineUnavailable("the opengl engine could not make its EGL context current")
    fbo = GL.glGenFramebuffers(1)
    colour, depth = GL.glGenRenderbuffers(2)
    t0 = time.perf_counter()
    try:
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, colour)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA32F, width, height)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, depth)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT32F, width, height)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, colour)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth)
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise EngineUnavailable("the opengl engine's RGBA32F framebuffer is incomplete on this driver")
        GL.glViewport(0, 0, width, height)
        GL.glClipControl(GL.GL_LOWER_LEFT, GL.GL_ZERO_TO_ONE)  # reversed float depth, as the gl engine's
        GL.glClampColor(GL.GL_CLAMP_VERTEX_COLOR, GL.GL_TRUE)  # the fixed-function default, said out loud
        GL.glClearColor(0.0, 0.0, 0.0, 0.0)
        GL.glClearDepth(0.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_GREATER)
        GL.glDisable(GL.GL_CULL_FACE)
        GL.glProvokingVertex(GL.GL_LAST_VERTEX_CONVENTION)
        near = NEAR_FRACTION * (float(np.linalg.norm(geometry.vertices.mean(axis=0) - camera.position))
                                + geometry.extent) if geometry.triangle_count else 1.0
        GL.glMatrixMode(GL.GL_PROJECTION)
        GL.glLoadMatrixd(np.ascontiguousarray(reversed_projection(camera, near).T))  # GL reads column-major
        GL.glMatrixMode(GL.GL_MODELVIEW)
        GL.glLoadMatrixd(np.ascontiguousarray(camera.view_matrix().T))
        GL.glEnable(GL.GL_LIGHTING)
        GL.glLightModelfv(GL.GL_LIGHT_MODEL_AMBIENT, _four(scene.ambient))
        GL.glLightModeli(GL.GL_LIGHT_MODEL_LOCAL_VIEWER, int(not scene.raster.forms.evaluation.infinite_viewer))
        # lit_sides = "front": one-sided lighting, back faces lit with the normal as given (GL_FALSE)
        GL.glLightModeli(GL.GL_LIGHT_MODEL_TWO_SIDE, int(not scene.raster.forms.evaluation.front_only))
        # clamp_terms = "separate-specular": the primary and secondary colours clamped apart (OpenGL 1.2+).
        separate = scene.raster.forms.evaluation.clamp_terms is ClampTerms.SEPARATE_SPECULAR
        GL.glLightModeli(GL.GL_LIGHT_MODEL_COLOR_CONTROL,
                         GL.GL_SEPARATE_SPECULAR_COLOR if separate else GL.GL_SINGLE_COLOR)
        for i, light in enumerate(lights):  # positions go through the modelview loaded above: world space
            n = GL.GL_LIGHT0 + i
            GL.glEnable(n)
            GL.glLightfv(n, GL.GL_AMBIENT, [0.0, 0.0, 0.0, 1.0])
            GL.glLightfv(n, GL.GL_DIFFUSE, _four(light["colour"]))
            GL.glLightfv(n, GL.GL_SPECULAR, _four(light["colour"]))
            GL.glLightfv(n, GL.GL_POSITION, light["position"])
            c0, c1, c2 = light["attenuation"]
            GL.glLightf(n, GL.GL_CONSTANT_ATTENUATION, float(c0))
            GL.glLightf(n, GL.GL_LINEAR_ATTENUATION, float(c1))
            GL.glLightf(n, GL.GL_QUADRATIC_ATTENUATION, float(c2))
            # Every parameter is set, spot ones too: the context keeps them from the previous render.
            spot = light.get("spot")
            GL.glLightfv(n, GL.GL_SPOT_DIRECTION, [float(x) for x in spot] if spot is not None else [0.0, 0.0, -1.0])
            GL.glLightf(n, GL.GL_SPOT_EXPONENT, 1.0 if spot is not None else 0.0)
            GL.glLightf(n, GL.GL_SPOT_CUTOFF, 90.0 if spot is not None else 180.0)
        GL.glShadeModel(GL.GL_FLAT if shading == "flat" else GL.GL_SMOOTH)
        if geometry.triangle_count:
            vertices = np.ascontiguousarray(geometry.vertices, np.float32)
            normals = np.ascontiguousarray(geometry.vertex_normals, np.float32)
            faces = _oriented_faces(geometry)
            GL.glEnableClientState(GL.GL_VERTEX_ARRAY)
            GL.glEnableClientState(GL.GL_NORMAL_ARRAY)
            GL.glVertexPointer(3, GL.GL_FLOAT, 0, vertices)
            GL.glNormalPointer(GL.GL_FLOAT, 0, normals)
            m = geometry.materials
            for mat in np.unique(geometry.face_material):  # one draw per material
                side = GL.GL_FRONT_AND_BACK
                GL.glMaterialfv(side, GL.GL_AMBIENT, _four(m.ka[mat]))
                GL.glMaterialfv(side, GL.GL_DIFFUSE, _four(m.kd[mat]))  # alpha 1: the coverage
                GL.glMaterialfv(side, GL.GL_SPECULAR, _four(m.ks[mat]))
                GL.glMaterialfv(side, GL.GL_EMISSION, [0.0, 0.0, 0.0, 1.0])
                GL.glMaterialf(side, GL.GL_SHININESS, float(min(m.n[mat], MAX_SHININESS)))
                index = np.ascontiguousarray(faces[geometry.face_material == mat].reshape(-1))
                GL.glDrawElements(GL.GL_TRIANGLES, len(index), GL.GL_UNSIGNED_INT, index)
            GL.glDisableClientState(GL.GL_VERTEX_ARRAY)
            GL.glDisableClientState(GL.GL_NORMAL_ARRAY)
        GL.glFinish()
        t1 = time.perf_counter()
        pixels = GL.glReadPixels(0, 0, width, height, GL.GL_RGBA, GL.GL_FLOAT)
        rgba = np.frombuffer(pixels, np.float32).reshape(height, width, 4)[::-1]  # row 0 at the top
        t2 = time.perf_counter()
        for i in range(len(lights)):
            GL.glDisable(GL.GL_LIGHT0 + i)
        GL.glClipControl(GL.GL_LOWER_LEFT, GL.GL_NEGATIVE_ONE_TO_ONE)
    finally:
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        GL.glDeleteRenderbuffers(2, [colour, depth])
        GL.glDeleteFramebuffers(1, [fbo])
        EGL.eglMakeCurrent(context.display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
    return (np.ascontiguousarray(rgba[..., :3]), np.ascontiguousarray(rgba[..., 3]),
            {"draw": t1 - t0, "readback": t2 - t1})
