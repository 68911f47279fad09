"""The OpenGL engine ``gl``: the scene rasterized by a real GPU driver running GLSL shaders.

Each shading mode is one vertex/fragment pair under ``raster/shaders`` that includes
``phong_lighting.glsl``, a line-for-line GLSL mirror of ``shading/illumination.py`` and of the
light sampling. Geometry, camera, lights and materials come from the same numpy code the ray
tracer uses; this module only packs them into GL buffers:

* projection: clip coordinates are computed here in float64 from :class:`PinholeCamera`
  (vertical fov, aspect W/H); GL samples coverage at pixel centres, and the rows are flipped
  on readback so that row 0 is the top row, as in every shadecheck image;
* depth: reversed float32 depth (depth = near / z with ``glClipControl(ZERO_TO_ONE)``), whose
  relative precision is the same at every distance, so the near plane can sit at a millionth
  of the scene's size and the far plane at infinity; GL clips at the near plane;
* output: six float32 draw buffers (beauty, ambient, diffuse, specular, depth cue, coverage),
  so HDR values and the AOV layers survive unclamped.

It renders local illumination only (no shadows), like ``raytrace.render(local_only=True)``.
"""

from __future__ import annotations

import hashlib
import re
import time
from pathlib import Path

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry
from shadecheck.scenes.model import Scene
from shadecheck.shading.camera import NEAR_FRACTION, PinholeCamera
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.lights import AreaLightSampler, DirectionalLights, PointLights
from shadecheck.shading.light_sampler import LightSampler
from shadecheck.shading.plan import RenderPlan
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import rasterizer_settings
from shadecheck.shading.setup import RenderSetup, render_setup
from shadecheck.shading.sampling import STREAM_AREA_LIGHT
from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.scenes.forms import ClampTerms, EquationForm, EvaluationForm, FlatRule, Fresnel
from shadecheck.shading.engine import EngineUnavailable

from shadecheck.raster.conventions import convention_notes
from shadecheck.raster.gl_context import subpixel_weights  # the driver's interpolation rule
from shadecheck.raster.gl_context import (GL_DEPTH_COMPONENT32F, GL_LOWER_LEFT, GL_RENDERBUFFER, GL_ZERO_TO_ONE,
                         ContextError, GLContext, get_context)

SHADER_DIR = Path(__file__).parent / "shaders"
INCLUDE = re.compile(r'^[ \t]*#include[ \t]+"([^"]+)"[ \t]*$', re.MULTILINE)
GL_NEGATIVE_ONE_TO_ONE = 0x935E  # GL's default depth mode, restored after each render

LAYERS = ("beauty", "ambient", "diffuse", "specular", "depth_cue")
DEPTH_CUE_MODES = {"linear": 1, "exponential": 2, "exponential2": 3}  # u_depth_cue_mode; 0 = off


class ShaderError(RuntimeError):
    """A GLSL program that the driver refused to compile or link; the message has its log."""


def load_shader_sources(overrides: dict[str, str] | None = None) -> dict[str, str]:
    """The GLSL files of ``raster/shaders`` by file name, with ``overrides`` replacing some.

    Parameters
    ----------
    overrides : dict, optional
        File name → replacement text, e.g. ``{"phong_lighting.glsl": text}`` to test that a
        broken shader is caught.

    Raises
    ------
    KeyError
        An override names a file that does not exist.
    """
    sources = {p.name: p.read_text() for p in sorted(SHADER_DIR.glob("*.glsl"))}
    for name, text in (overrides or {}).items():
        if name not in sources:
            raise KeyError(f"no shader named {name!r} (expected one of: {', '.join(sources)})")
        sources[name] = text
    return sources


def expand_includes(text: str, sources: dict[str, str]) -> str:
    """Replace each ``#include "name"`` line by that file (one level; #version stays first)."""
    def include(match: re.Match) -> str:
        name = match.group(1)
        if name not in sources:
            raise ShaderError(f'#include "{name}": no such shader file')
        return sources[name]

    return INCLUDE.sub(include, text)


def program_sources(shading: str, sources: dict[str, str]) -> tuple[str, str]:
    """The expanded vertex and fragment shader of one shading mode."""
    return (expand_includes(sources[f"{shading}.vert.glsl"], sources),
            expand_includes(sources[f"{shading}.frag.glsl"], sources))


# Compiled programs per (shading, source hash): a context outlives renders, so does its cache.
_programs: dict[tuple[int, str, str], object] = {}


def _program(gl: GLContext, shading: str, vertex: str, fragment: str):
    key = (id(gl), shading, hashlib.sha256((vertex + "\0" + fragment).encode()).hexdigest())
    if key not in _programs:
        try:
            _programs[key] = gl.ctx.program(vertex_shader=vertex, fragment_shader=fragment)
        except Exception as exc:  # moderngl.Error carries the driver's compile/link log
            raise ShaderError(f"the {shading} shaders do not compile on {gl.renderer}: {exc}") from None
    return _programs[key]


def clip_coordinates(camera: PinholeCamera, points: np.ndarray, near: float) -> np.ndarray:
    """World points (N, 3) to GL clip coordinates (N, 4) float32, computed in float64.

    x and y follow :meth:`PinholeCamera.camera_to_pixels` exactly (NDC x = x_cam / (z·tan·aspect),
    y = y_cam / (z·tan)); w = z (forward depth) and the clip z is the constant ``near``, so that
    with ``glClipControl(ZERO_TO_ONE)`` the depth is near / z: 1 at the near plane, 0 at infinity.
    """
    cam = camera.to_camera_space(points)
    clip = np.empty((len(cam), 4), np.float64)
    clip[:, 0] = cam[:, 0] / (camera.tan_half_fov * camera.aspect)
    clip[:, 1] = cam[:, 1] / camera.tan_half_fov
    clip[:, 2] = near
    clip[:, 3] = cam[:, 2]
    return clip.astype(np.float32)


def near_plane(camera: PinholeCamera, geometry: TriangleGeometry) -> float:
    """The near-plane distance: a millionth of the scene's size as seen from the camera."""
    if geometry.vertices.size == 0:
        return 1.0
    lo, hi = geometry.vertices.min(axis=0), geometry.vertices.max(axis=0)
    reach = float(np.linalg.norm((lo + hi) / 2 - camera.position)) + geometry.extent
    return NEAR_FRACTION * reach


def _vec4(rows: np.ndarray, count: int) -> np.ndarray:
    out = np.zeros((count, 4), np.float32)
    out[:, : rows.shape[1]] = rows
    return out


def pack_lights(samplers: list) -> dict[str, tuple[np.ndarray, int]]:
    """The samplers of :func:`shading.lights.light_samplers` as std430 arrays for the shaders.

    Returns
    -------
    dict
        ``"point"``, ``"directional"``, ``"area"`` → (float32 array of rows, count); each array
        has at least one (zero) row, since GL cannot bind an empty buffer.
    """
    point = [s for s in samplers if isinstance(s, PointLights)]
    directional = [s for s in samplers if isinstance(s, DirectionalLights)]
    area = [s for s in samplers if isinstance(s, AreaLightSampler)]
    out = {}
    if point:
        p = point[0]
        n = len(p.index)
        att = _vec4(p.coefficients, n)
        att[:, 3] = p.viewer  # 1: f_att of the viewer distance
        position = _vec4(p.position.astype(np.float32), n)
        position[:, 3] = p.range  # 0: no range window
        out["point"] = (np.hstack([position, _vec4(p.intensity, n), att]), n)
    else:
        out["point"] = (np.zeros((1, 12), np.float32), 0)
    if directional:
        d = directional[0]
        n = len(d.index)
        att = _vec4(d.coefficients, n)
        att[:, 3] = d.viewer
        out["directional"] = (np.hstack([_vec4(d.to_light, n), _vec4(d.intensity, n), att]), n)
    else:
        out["directional"] = (np.zeros((1, 12), np.float32), 0)
    rows = np.zeros((max(1, len(area)), 28), np.float32)
    info = rows.view(np.uint32)
    for r, s in enumerate(area):  # one row per area light (a handful), not per sample
        rows[r, 0:3], rows[r, 4:7], rows[r, 8:11] = s.corner, s.edge1, s.edge2
        rows[r, 12:15], rows[r, 15] = s.normal, s.area / s.light.samples
        rows[r, 16:19], rows[r, 20:23], rows[r, 23] = s.radiance, s.coefficients, s.viewer_attenuated
        info[r, 24], info[r, 25] = s.light.samples, STREAM_AREA_LIGHT + 2 * s.index
    out["area"] = (rows, len(area))
    return out


def pack_materials(geometry: TriangleGeometry, highlight_model: str | None = None) -> np.ndarray:
    """(Mt, 16) float32: ka, kd, ks, (n, blinn, 0, 0) per material (blinn 1 for Blinn-Phong, per
    material or, with a pipeline's ``highlight_model`` (:attr:`scenes.forms.EquationForm.highlight_model`), for all)."""
    m = geometry.materials
    count = max(1, len(m.names))
    out = np.zeros((count, 16), np.float32)
    out[: len(m.names), 0:3], out[: len(m.names), 4:7], out[: len(m.names), 8:11] = m.ka, m.kd, m.ks
    blinn = m.blinn if highlight_model is None else np.full(len(m.names), highlight_model == "blinn-phong")
    out[: len(m.names), 12], out[: len(m.names), 13] = m.n, blinn
    return out


def pack_faces(geometry: TriangleGeometry) -> np.ndarray:
    """(F, 12) float32 (last 4 as uint32): face normal, centroid (float64 mean), material, smooth."""
    f = len(geometry.faces)
    out = np.zeros((max(1, f), 12), np.float32)
    out[:f, 0:3] = geometry.face_normals
    out[:f, 4:7] = geometry.vertices[geometry.faces].astype(np.float64).mean(axis=1)
    info = out.view(np.uint32)
    info[:f, 8] = geometry.face_material
    info[:f, 9] = geometry.face_smooth
    return out


def _set_uniforms(program, values: dict) -> None:
    # The driver drops uniforms a stage does not use, and moderngl refuses unknown names.
    for name, value in values.items():
        if name in program:
            program[name].value = value


class _Frame:
    """The framebuffer of one render: five RGBA32F layers, R32F coverage, float32 depth."""

    def __init__(self, gl: GLContext, width: int, height: int):
        ctx = gl.ctx
        self.colour = [ctx.texture((width, height), 4, dtype="f4") for _ in LAYERS]
        self.coverage = ctx.texture((width, height), 1, dtype="f4")
        self.depth = ctx.depth_renderbuffer((width, height))
        # moderngl allocates 24-bit fixed-point depth; re-allocate it as float32.
        gl.bind_renderbuffer(GL_RENDERBUFFER, self.depth.glo)
        gl.renderbuffer_storage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT32F, width, height)
        gl.bind_renderbuffer(GL_RENDERBUFFER, 0)
        self.fbo = ctx.framebuffer(color_attachments=self.colour + [self.coverage], depth_attachment=self.depth)
        self.width, self.height = width, height

    def read(self) -> dict[str, np.ndarray]:
        """Every layer as (H, W, 3) or (H, W) float32 with row 0 at the top."""
        h, w = self.height, self.width
        out = {name: np.frombuffer(t.read(), np.float32).reshape(h, w, 4)[::-1, :, :3].copy()
               for name, t in zip(LAYERS, self.colour)}
        out["alpha"] = np.frombuffer(self.coverage.read(), np.float32).reshape(h, w)[::-1].copy()
        return out

    def release(self) -> None:
        for obj in (self.fbo, self.depth, self.coverage, *self.colour):
            obj.release()


def _mesh_buffers(ctx, program, shading: str, geometry: TriangleGeometry, clip: np.ndarray):
    """Vertex buffers and the vertex array of one mode (flat: unshared vertices, no index buffer)."""
    if shading == "flat":
        corners = geometry.faces.reshape(-1)  # unshared: three vertices per face
        data = {"in_clip": (clip[corners], "4f"), "in_position": (geometry.vertices[corners], "3f"),
                "in_normal": (geometry.vertex_normals[corners], "3f"),
                "in_vertex": (corners.astype(np.uint32), "1u")}
        index = None
    else:
        material = np.zeros(len(geometry.vertices), np.uint32)
        material[geometry.faces.reshape(-1)] = np.repeat(geometry.face_material, 3)
        data = {"in_clip": (clip, "4f"), "in_position": (geometry.vertices, "3f"),
                "in_normal": (geometry.vertex_normals, "3f"), "in_material": (material, "1u")}
        index = ctx.buffer(np.ascontiguousarray(geometry.faces, np.uint32).tobytes())
    buffers = []
    content = []
    for name, (array, fmt) in data.items():
        if name not in program:
            continue
        buf = ctx.buffer(np.ascontiguousarray(array).tobytes())
        buffers.append(buf)
        content.append((buf, fmt, name))
    if index is not None:
        buffers.append(index)
        vao = ctx.vertex_array(program, content, index_buffer=index, index_element_size=4)
    else:
        vao = ctx.vertex_array(program, content)
    return vao, buffers


def _check_shading(shading: str) -> None:
    if shading not in SHADING_MODES:
        raise ValueError(f"shading: expected one of {', '.join(SHADING_MODES)}, got {shading!r}")


def render(scene: Scene, shading: str = "phong", progress=None, *,
           shader_overrides: dict[str, str] | None = None) -> RenderResult:
    """Rasterize ``scene`` with OpenGL, shading with the GLSL mirror of the Phong equation.

    Parameters
    ----------
    scene : Scene
        With any command-line overrides applied; rendered at one sample per pixel centre.
    shading : {"flat", "gouraud", "phong"}
        Flat: the equation once per triangle at its centroid (or provoking vertex; or, under
        ``flat = "fragment"``, per fragment with the face normal). Gouraud: at the vertices, each
        term interpolated. Phong: at every pixel centre with the interpolated normal.
    progress : callable, optional
        Called once with the number of pixels when the image is done.
    shader_overrides : dict, optional
        Replacement text for shader files (see :func:`load_shader_sources`).

    Returns
    -------
    RenderResult
        Engine ``gl``; layers (H, W, 3) / alpha (H, W) float32; stats with ``triangles``,
        ``primary_rays`` = ``shadow_rays`` = 0, ``renderer`` and per-stage ``seconds``.

    Raises
    ------
    EngineUnavailable
        No EGL / OpenGL 4.5 here, or an image larger than the driver's framebuffer limit.
    ShaderError
        The (possibly overridden) shaders do not compile.
    """
    _check_shading(shading)
    t_start = time.perf_counter()
    try:
        gl = get_context()
    except ContextError as exc:
        raise EngineUnavailable(f"the gl engine needs a headless OpenGL context: {exc}") from None
    width, height = scene.camera.width, scene.camera.height
    if max(width, height) > gl.max_size:
        raise EngineUnavailable(f"the gl engine cannot render {width}×{height}: {gl.renderer} "
                                f"allows framebuffers up to {gl.max_size} pixels a side")
    setup = render_setup(scene, "gl", fixed_area_samples=scene.raster.forms.evaluation.fixed_area_samples)
    geometry, plan, camera = setup.geometry, setup.plan, setup.camera
    vertex_src, fragment_src = program_sources(shading, load_shader_sources(shader_overrides))
    t_geometry = time.perf_counter()

    with gl.lock, gl.ctx:
        layers, stage = _draw(gl, setup, shading, vertex_src, fragment_src)
    t_end = time.perf_counter()
    if progress is not None:
        progress(width * height)

    image = RenderImage(beauty=layers["beauty"], ambient=layers["ambient"], diffuse=layers["diffuse"],
                        specular=layers["specular"], alpha=layers["alpha"],
                        depth_cue=layers["depth_cue"] if plan.depth_cue else None)
    stats = {
        "triangles": geometry.triangle_count,
        "primary_rays": 0,
        "shadow_rays": 0,
        "renderer": gl.renderer,
        "gl_version": gl.version,
        "shading": shading,
        "depth": "float32 reversed (near / z)",
        "subpixel_bits": gl.subpixel_bits,
        # The driver snaps vertices to 1/2**bits of a pixel: centres that close to an edge may tie.
        "edge_tolerance_px": max(1e-3, 2.0 ** -gl.subpixel_bits),
        "covered_pixels": int(np.count_nonzero(layers["alpha"])),
        "seconds": {"geometry": t_geometry - t_start, **stage},
    }
    notes = list(geometry.notes) + convention_notes(scene, shading)
    if plan.spp > 1:
        notes.append(f"gl: one sample at each pixel centre (the scene's spp = {plan.spp} is for the ray tracer)")
    if plan.area_estimator != "sampled" and any(lp.type == "area" and lp.contributes for lp in plan.lights):
        notes.append(f"gl: area lights use the sampled estimator (area_estimator = {plan.area_estimator!r} "
                     "is the ray tracer's)")
    # The context's own grid (GL_SUBPIXEL_BITS), whatever the scene says: what it is judged by.
    settings = rasterizer_settings(scene, shading, {**scene.raster.to_dict(), "subpixel_bits": gl.subpixel_bits,
                                                    "subpixel_weights": subpixel_weights(gl.renderer)})
    return RenderResult(scene=scene.name, scene_hash=scene.source_hash, engine="gl", image=image,
                        plan=plan.to_dict(), stats=stats, settings=settings,
                        seconds=t_end - t_start, notes=notes)


def _depth_cue_uniforms(plan: RenderPlan) -> dict:
    """The ``u_depth_cue_*`` uniforms of the plan's depth cue (mode 0 when there is none)."""
    cue = plan.depth_cue
    if cue is None:
        return {"u_depth_cue_mode": 0}
    return {"u_depth_cue_mode": DEPTH_CUE_MODES[cue["mode"]],
            "u_depth_cue_color": tuple(float(c) for c in np.asarray(cue["color"], np.float32)),
            "u_depth_cue_near": float(cue.get("near", 0.0)), "u_depth_cue_far": float(cue.get("far", 1.0)),
            "u_depth_cue_density": float(cue.get("density", 0.0))}


FRESNEL_FORMS = {Fresnel.NONE: 0, Fresnel.SCHLICK: 1, Fresnel.SCHLICK_SG: 2}  # u_fresnel
CLAMP_TERMS = {ClampTerms.SUM: 0, ClampTerms.SEPARATE_SPECULAR: 1, ClampTerms.AMBIENT_DIFFUSE: 2}  # u_clamp_terms


def equation_uniforms(equation: EquationForm, cue_mode: str | None) -> dict:
    """The uniforms of the equation form, named after its fields (``u_`` + field): what ``shade`` takes.

    ``cue_mode`` is the plan's depth-cue mode (None: no cue), which the smoothstep curve applies to.
    """
    return {
        "u_specular_cosine": equation.highlight.cosine,
        "u_specular_normalized": equation.highlight.normalized,
        "u_fresnel": FRESNEL_FORMS[equation.highlight.fresnel],
        "u_diffuse_over_pi": equation.diffuse_over_pi,
        "u_ambient_from_kd": equation.ambient_from_kd,
        "u_inverse_power": equation.inverse_power,
        "u_depth_cue_smoothstep": equation.smoothstep_cue(cue_mode),
        "u_depth_cue_view_depth": equation.depth_cue_view_depth,
        "u_specular_ungated": not equation.highlight.gated,
        "u_exponent_floor": equation.exponent_floor,
        "u_exponent_cap": equation.exponent_cap,
        "u_linear_range": equation.linear_range,
    }


def evaluation_uniforms(evaluation: EvaluationForm, shading: str, has_cue: bool) -> dict:
    """The uniforms of where the mode evaluates the equation (the evaluation form, for ``shading``)."""
    return {
        "u_infinite_viewer": evaluation.infinite_viewer,
        "u_clamp_vertex": evaluation.clamps(shading),
        "u_clamp_fragment": evaluation.clamp_fragment,
        "u_clamp_terms": CLAMP_TERMS[evaluation.clamp_terms],
        "u_flat_provoking": evaluation.flat is FlatRule.PROVOKING,
        "u_screen_interpolation": evaluation.screen_interpolation,
        "u_fixed_area_samples": evaluation.fixed_area_samples,
        "u_depth_cue_fragment": evaluation.fragment_cue(shading, has_cue),
        "u_flat_fragment": evaluation.flat_per_fragment(shading),
        "u_lit_front_only": evaluation.front_only,
    }


def _draw(gl: GLContext, setup: RenderSetup, shading: str, vertex_src: str, fragment_src: str) -> tuple[dict, dict]:
    """Upload, draw and read back, with the context current; returns layers and stage seconds."""
    scene, geometry, plan, camera, samplers = setup.scene, setup.geometry, setup.plan, setup.camera, setup.samplers
    import moderngl

    ctx = gl.ctx
    t0 = time.perf_counter()
    program = _program(gl, shading, vertex_src, fragment_src)
    t_compile = time.perf_counter()
    lights = pack_lights(samplers)
    forms = scene.raster.forms
    storage = [np.ascontiguousarray(lights["point"][0]), np.ascontiguousarray(lights["directional"][0]),
               np.ascontiguousarray(lights["area"][0]), pack_materials(geometry, forms.equation.highlight_model), pack_faces(geometry)]
    near = near_plane(camera, geometry)
    frame = _Frame(gl, camera.width, camera.height)
    buffers = []
    vao = None
    try:
        for binding, array in enumerate(storage):
            buf = ctx.buffer(array.tobytes())
            buf.bind_to_storage_buffer(binding)
            buffers.append(buf)
        _set_uniforms(program, {
            "u_camera": tuple(float(c) for c in camera.position),
            "u_ambient": tuple(float(c) for c in np.asarray(scene.ambient, np.float32)),
            "u_ambient_on": bool(plan.ambient), "u_specular_on": bool(plan.specular),
            "u_min_distance": float(np.float32(MIN_DISTANCE_FRACTION * geometry.extent)),
            "u_seed": int(scene.render.seed) & 0xFFFFFFFF,
            "u_point_count": lights["point"][1], "u_directional_count": lights["directional"][1],
            "u_area_count": lights["area"][1],
            "u_width": camera.width, "u_height": camera.height,
            "u_forward": tuple(float(c) for c in camera.forward),
            **_depth_cue_uniforms(plan),
            **equation_uniforms(forms.equation, None if plan.depth_cue is None else plan.depth_cue["mode"]),
            **evaluation_uniforms(forms.evaluation, shading, plan.depth_cue is not None),
        })
        if geometry.triangle_count:
            vao, mesh_buffers = _mesh_buffers(ctx, program, shading, geometry,
                                              clip_coordinates(camera, geometry.vertices, near))
            buffers += mesh_buffers
        ctx.finish()
        t_upload = time.perf_counter()

        frame.fbo.use()
        ctx.provoking_vertex = moderngl.LAST_VERTEX_CONVENTION  # flat = "provoking": the last vertex
        ctx.enable_only(moderngl.DEPTH_TEST)
        ctx.depth_func = ">"  # reversed depth: nearer is larger
        gl.clip_control(GL_LOWER_LEFT, GL_ZERO_TO_ONE)
        try:
            frame.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=0.0)
            if vao is not None:
                vao.render(moderngl.TRIANGLES, vertices=3 * geometry.triangle_count)
            ctx.finish()
        finally:
            gl.clip_control(GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE)
        t_draw = time.perf_counter()
        layers = frame.read()
        t_read = time.perf_counter()
    finally:
        if vao is not None:
            vao.release()
        for buf in buffers:
            buf.release()
        frame.release()
    return layers, {"compile": t_compile - t0, "upload": t_upload - t_compile,
                    "draw": t_draw - t_upload, "readback": t_read - t_draw}
