"""The mutation suite: classic rasterizer bugs planted one at a time must fail validate.

Each bug is planted into one rasterizer (the numpy one by monkeypatching its own functions, the GL
one by editing its shader source) and never into the references. For every built-in scene, the
bug's effect is measured (the mutated render against the clean one, same engine): where it changes
at least 0.5 % of the pixels by more than 0.01, the comparison against the model-matched reference
must fail under the default gate; where it changes less, it is "not visible" and nothing is
required. The unmodified rasterizers pass everything (tests/integration/test_validate.py and the hard cases in
tests/integration/test_gate.py).
"""

from __future__ import annotations

from contextlib import contextmanager

from dataclasses import replace

import numpy as np
import pytest

from shadecheck.scenes.loader import builtin_names
from shadecheck.shading.illumination import direct_terms
from shadecheck.validation.comparison.metrics import threshold_error
from shadecheck.validation.engines import ENGINES, render_with
from shadecheck.validation.suite.runner import SuiteCache, SuiteOptions, Task, run_task
from tests.support import need_gl

pytestmark = pytest.mark.library

SIZE = {"width": 80, "height": 60}  # a quarter of the library's size: the bugs must show even here
VISIBLE_SHARE, VISIBLE_ERROR = 0.005, 0.01


# --- the numpy rasterizer's bugs ---------------------------------------------------------------------

def _shader(terms):
    from shadecheck.shading.shade import Shader

    class Mutant(Shader):
        direct_terms = staticmethod(terms)

    return Mutant


def _no_specular(normal, to_viewer, to_light, incident, surface, specular=True, blinn=False):
    d, s = direct_terms(normal, to_viewer, to_light, incident, surface, specular=specular, blinn=blinn)
    return d, None if s is None else np.zeros_like(s)


def _always_blinn(normal, to_viewer, to_light, incident, surface, specular=True, blinn=False):
    return direct_terms(normal, to_viewer, to_light, incident, surface, specular=specular, blinn=True)


def _half_exponent(normal, to_viewer, to_light, incident, surface, specular=True, blinn=False):
    return direct_terms(normal, to_viewer, to_light, incident, replace(surface, shininess=surface.shininess * np.float32(0.5)),
                        specular=specular, blinn=blinn)


def _no_clamp_of_n_dot_l(normal, to_viewer, to_light, incident, surface, specular=True, blinn=False):
    from shadecheck.shading.illumination import n_dot_l

    _, s = direct_terms(normal, to_viewer, to_light, incident, surface, specular=specular, blinn=blinn)
    return (incident * surface.kd * n_dot_l(normal, to_light)[..., None]).astype(np.float32), s


def _affine_gouraud(software):
    def barycentrics(frame, vis, tri, px, py):  # screen-space weights where the scene says perspective
        b = vis.rays.weights(vis.row[tri], *frame.camera.image_plane(px, py))[0]
        return software.screen_weights(frame, tri, b)

    return barycentrics


def _always_clamped(software):
    def clamps(self, shading):  # as OpenGL's fixed function does, whatever the scene says
        return True

    return clamps


def _provoking_normal_flat(software):
    def face_terms(frame, vis):  # the centroid, but the last vertex's normal instead of the face's
        g = frame.geometry
        tris = vis.tris
        geometric = g.face_normals[tris]
        point = frame.world[frame.corners[:, tris].T].mean(axis=1)
        normal = g.vertex_normals[frame.corners[2, tris]]
        toward_eye = software._unit(frame.camera.position - point).astype(np.float32)
        facing = np.einsum("ij,ij->i", geometric, toward_eye) >= 0
        normal = np.where(facing[:, None], normal, -normal).astype(np.float32)
        terms = software.illuminate_chunked(frame, point, normal, toward_eye, g.face_material[tris],
                                            tris.astype(np.int64))
        return software._term_table(terms)

    return face_terms


def _unnormalized_phong(software):
    def shade_phong(frame, vis, pixel, tri):  # the interpolated normal used without renormalizing it
        g, cam = frame.geometry, frame.camera
        rows = vis.row[tri]
        dx, dy = cam.image_plane(*software.pixel_centres(pixel, cam.width))
        d = cam.ray_components(dx, dy)
        b = vis.rays.weights(rows, dx, dy)[0]
        z = vis.rays.depth(rows, software.dot_ray(vis.rays.total, rows, dx, dy))
        position = np.stack([cam.position[c] + z * d[c] for c in range(3)], axis=1)
        corners = frame.corners[:, tri]
        normal = sum(b[k][:, None] * g.vertex_normals[corners[k]].astype(np.float64) for k in range(3))
        geometric = np.take(g.face_normals, tri, axis=0)
        normal = np.where(g.face_smooth[tri][:, None], normal, geometric)
        to_viewer = software.toward_viewer(d)
        normal = software.two_sided(normal, geometric, to_viewer)
        return software.illuminate(frame, position, normal, to_viewer, g.face_material[tri], pixel)

    return shade_phong


NUMPY_BUGS = {
    "no specular": (("flat", "gouraud", "phong"), lambda s: ("Shader", _shader(_no_specular))),
    "Blinn-Phong for Phong": (("flat", "gouraud", "phong"), lambda s: ("Shader", _shader(_always_blinn))),
    "half the exponent": (("flat", "gouraud", "phong"), lambda s: ("Shader", _shader(_half_exponent))),
    "no max(0, N·L)": (("flat", "gouraud", "phong"), lambda s: ("Shader", _shader(_no_clamp_of_n_dot_l))),
    "affine interpolation": (("gouraud",), lambda s: ("barycentrics", _affine_gouraud(s))),
    "clamped vertex colours": (("gouraud",), lambda s: ("Frame.clamps", _always_clamped(s))),
    "provoking vertex's normal": (("flat",), lambda s: ("face_terms", _provoking_normal_flat(s))),
    "unnormalized Phong normal": (("phong",), lambda s: ("shade_phong", _unnormalized_phong(s))),
}

# --- the GL rasterizer's bugs: edits of its shader files ----------------------------------------------

GL_BUGS = {
    "no specular": (("flat", "gouraud", "phong"), {"phong_lighting.glsl": [("specular += s;", "")]}),
    "Blinn-Phong for Phong": (("flat", "gouraud", "phong"),
                              {"phong_lighting.glsl": [("bool blinn = m.shininess.y != 0.0;", "bool blinn = true;")]}),
    "half the exponent": (("flat", "gouraud", "phong"),
                          {"phong_lighting.glsl": [("m.ks.rgb, shininess, u_specular_on", "m.ks.rgb, shininess * 0.5, u_specular_on")]}),
    "no max(0, N·L)": (("flat", "gouraud", "phong"),
                       {"phong_lighting.glsl": [("diffuse = incident * kd * max(cos_theta, 0.0);",
                                                 "diffuse = incident * kd * cos_theta;")]}),
    "affine interpolation": (("gouraud",), {"phong_lighting.glsl": [
        ("return u_screen_interpolation ? clip.w : 1.0;", "return clip.w;"),
        ("return u_screen_interpolation ? weighted / weight : weighted;", "return weighted / weight;")]}),
    "clamped vertex colours": (("gouraud",), {
        "phong_lighting.glsl": [("return u_clamp_vertex ? clamp(beauty, 0.0, 1.0) : beauty;",
                                 "return clamp(beauty, 0.0, 1.0);")],
        "gouraud.frag.glsl": [("if (u_clamp_vertex) {", "if (true) {")]}),
    "provoking vertex's normal": (("flat",), {"flat.vert.glsl": [
        ("vec3 normal = u_flat_provoking ? in_normal : face.normal.xyz;", "vec3 normal = in_normal;")]}),
    "unnormalized Phong normal": (("phong",), {"phong.frag.glsl": [
        ("vec3 normal = usable ? interpolated / len : geometric;", "vec3 normal = usable ? interpolated : geometric;")]}),
}


@contextmanager
def planted(engine: str, bug: str, monkeypatch):
    """Plant ``bug`` into ``engine`` for the duration of the block."""
    if engine == "raster":
        import shadecheck.raster.software as software

        where, value = NUMPY_BUGS[bug][1](software)
        if where.startswith("Frame."):
            monkeypatch.setattr(software.Frame, where.split(".", 1)[1], value)
        else:
            monkeypatch.setattr(software, where, value)
    else:
        from shadecheck.raster import gl

        sources = gl.load_shader_sources()
        overrides = {}
        for name, edits in GL_BUGS[bug][1].items():
            text = sources[name]
            for old, new in edits:
                assert old in text, f"the GL shader no longer has {old!r}: update the planted bug"
                text = text.replace(old, new)
            overrides[name] = text

        def mutant(scene, *, shading=None, local_only=False, threads=None, progress=None):
            return gl.render(scene, shading=shading or "phong", progress=progress, shader_overrides=overrides)

        monkeypatch.setitem(ENGINES, "gl", mutant)
    try:
        yield
    finally:
        monkeypatch.undo()


@pytest.fixture(scope="module")
def references(library_store):
    """One store and cache for the whole suite: every bug is judged against the same references (those of
    the other library-wide runs at this size: the store is the session's)."""
    return SuiteOptions(store=str(library_store), flip="none"), SuiteCache()


def changed_share(clean, mutated) -> float:
    return float((threshold_error(mutated.image.beauty, clean.image.beauty) > VISIBLE_ERROR).mean())


CASES = [(engine, bug, mode) for engine, bugs in (("raster", NUMPY_BUGS), ("gl", GL_BUGS))
         for bug, (modes, _) in bugs.items() for mode in modes]


@pytest.mark.parametrize("engine, bug, mode", CASES, ids=[f"{e}-{b}-{m}" for e, b, m in CASES])
def test_a_planted_bug_fails_validate_wherever_it_shows(engine, bug, mode, references, monkeypatch):
    if engine == "gl":
        need_gl()
    options, cache = references
    overrides = tuple(sorted(SIZE.items()))
    visible = 0
    for name in builtin_names():
        task = Task(name, engine, mode, overrides)
        scene = cache.scene(task)
        clean = render_with(engine, scene, shading=mode)
        with planted(engine, bug, monkeypatch):
            mutated = render_with(engine, scene, shading=mode)
            result = run_task(task, options, cache)
        share = changed_share(clean, mutated)
        if share >= VISIBLE_SHARE:
            visible += 1
            assert result.status == "fail", (f"{bug} in {engine} {mode} changes {100 * share:.2f} % of {name}'s "
                                             f"pixels but passes: {result.message}")
    # Each bug shows on at least one built-in scene (or the suite would test nothing).
    assert visible > 0, f"{bug} ({engine} {mode}) changes no built-in scene visibly"
