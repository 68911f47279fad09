"""Hard cases 8, 9, 10, 12, 13: broken or awkward geometry, in every renderer.

Degenerate triangles, broken vertex normals, normals that cancel, slivers and sub-pixel
triangles, geometry crossing the camera plane. The ray tracer is checked against numbers
computed here; the rasterizers (Phong) against the same numbers and against the ray
tracer's local-only render at pixel centres.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from shadecheck.scenes.geometry import build_geometry
from shadecheck.scenes.loader import LIBRARY
from tests.hard_support import (
    RASTER_ENGINES,
    compare_images,
    finite_nonnegative,
    hard,
    measured,
    phong_direct,
    pixel_rays,
    plane_hits,
    raster_render,
    rel_error,
    sphere_mask,
    to_viewer,
    trace,
)

MESHES = LIBRARY / "hard" / "meshes"


def with_mesh(scene, path):
    return replace(scene, objects=(replace(scene.objects[0], path=path),) + scene.objects[1:])


def unit_normals(v):
    return np.abs(np.linalg.norm(v.astype(np.float64), axis=1) - 1).max()


def check_against_raytrace(engine, scene, label, max_mismatch=4):
    """A rasterizer's Phong render agrees with the ray tracer's local-only one at pixel centres."""
    tol = RASTER_ENGINES[engine][1]
    test = raster_render(engine, scene).image
    reference = trace(scene, local_only=True).image
    assert finite_nonnegative(test)
    worst, mismatched, both = compare_images(test, reference)
    measured(label, f"{engine} vs ray tracer: worst relative error",
             max(worst.values()))
    measured(label, f"{engine} vs ray tracer: coverage mismatches", mismatched)
    assert both.sum() > 0.5 * (reference.alpha == 1).sum()
    assert mismatched <= max_mismatch, f"{mismatched} pixels covered by one renderer only"
    assert max(worst.values()) <= tol, worst
    return test, reference


# --- case 8: degenerate triangles ---------------------------------------------------------------

def clean_degenerate_mesh(tmp_path):
    """meshes/degenerate.obj without the triangles whose float64 cross product is exactly zero."""
    lines = (MESHES / "degenerate.obj").read_text().splitlines()
    verts = np.array([[float(x) for x in l.split()[1:]] for l in lines if l.startswith("v ")])
    kept, dropped = [], 0
    for line in lines:
        if line.startswith("f "):
            a, b, c = (int(x) - 1 for x in line.split()[1:])
            if not np.cross(verts[b] - verts[a], verts[c] - verts[a]).any():
                dropped += 1
                continue
        kept.append(line)
    path = tmp_path / "clean.obj"
    path.write_text("\n".join(kept) + "\n")
    return path, dropped


def test_case8_degenerate_triangles_are_dropped_with_a_note_and_change_nothing(tmp_path):
    scene = hard("degenerate")
    geometry = build_geometry(scene)
    clean_path, dropped = clean_degenerate_mesh(tmp_path)
    assert dropped == 4
    assert geometry.notes == ("objects[0]: dropped 4 degenerate triangles",)
    assert geometry.triangle_count == 32
    for normals in (geometry.vertex_normals, geometry.face_normals):
        assert np.isfinite(normals).all() and unit_normals(normals) < 1e-6
    result, clean = trace(scene), trace(with_mesh(scene, clean_path))
    assert result.notes == ["objects[0]: dropped 4 degenerate triangles"] and clean.notes == []
    assert finite_nonnegative(result.image) and (result.image.alpha == 1).sum() > 300
    for layer in ("beauty", "diffuse", "specular", "alpha"):
        np.testing.assert_array_equal(result.image.layer(layer), clean.image.layer(layer))


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case8_degenerate_triangles_in_rasterizers(engine, tmp_path):
    scene = hard("degenerate")
    test, _ = check_against_raytrace(engine, scene, "8")
    clean = raster_render(engine, with_mesh(scene, clean_degenerate_mesh(tmp_path)[0])).image
    for layer in ("beauty", "alpha"):
        np.testing.assert_array_equal(test.layer(layer), clean.layer(layer))


# --- case 9: zero, NaN and inf vertex normals in a mesh file ----------------------------------

BROKEN = (6, 12, 18)


def read_ply(path):
    lines = path.read_text().splitlines()
    start = lines.index("end_header") + 1
    n_vert = int(next(l for l in lines if l.startswith("element vertex")).split()[-1])
    rows = np.array([[float(x) for x in l.split()] for l in lines[start:start + n_vert]])
    faces = np.array([[int(x) for x in l.split()[1:]] for l in lines[start + n_vert:]])
    return rows[:, :3], rows[:, 3:], faces


def expected_repaired_normals():
    """File normals, normalized, with the broken ones replaced by area-weighted face normals (float64)."""
    v, n, f = read_ply(MESHES / "bad_normals.ply")
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = n.copy()
    for k in BROKEN:
        s = cross[(f == k).any(axis=1)].sum(axis=0)
        out[k] = s / np.linalg.norm(s)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def test_case9_broken_vertex_normals_are_repaired_from_face_normals(tmp_path):
    scene = hard("bad_normals")
    geometry = build_geometry(scene)
    assert geometry.notes == ("objects[0]: repaired 3 zero-length or NaN vertex normals from face normals",)
    assert np.isfinite(geometry.vertex_normals).all() and unit_normals(geometry.vertex_normals) < 1e-6
    expected = expected_repaired_normals()
    err = np.abs(geometry.vertex_normals - expected).max()
    measured("9", "repaired vertex normals vs float64 area-weighted normals", err)
    assert err < 1e-6
    # The render equals that of a file holding the repaired normals.
    v, _, f = read_ply(MESHES / "bad_normals.ply")
    text = (MESHES / "bad_normals.ply").read_text().split("end_header\n")[0] + "end_header\n"
    text += "".join(" ".join(f"{x:.9g}" for x in (*p, *q)) + "\n" for p, q in zip(v, expected))
    text += "".join(f"3 {a} {b} {c}\n" for a, b, c in f)
    (tmp_path / "fixed.ply").write_text(text)
    broken, fixed = trace(scene).image, trace(with_mesh(scene, tmp_path / "fixed.ply")).image
    assert finite_nonnegative(broken) and (broken.alpha == 1).sum() > 300
    worst, mismatched, _ = compare_images(broken, fixed)
    measured("9", "render vs a file with the repaired normals, relative", max(worst.values()))
    assert mismatched == 0 and max(worst.values()) < 1e-5


@pytest.mark.subprocess
def test_case9_render_command_prints_the_repair_as_a_warning(tmp_path):
    out = tmp_path / "o.exr"
    r = subprocess.run([sys.executable, "-m", "shadecheck", "render", "hard/bad_normals", "-o", str(out),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    note = "objects[0]: repaired 3 zero-length or NaN vertex normals from face normals"
    assert f"shadecheck: warning: {note}" in r.stderr.splitlines()
    assert "Traceback" not in r.stderr and "RuntimeWarning" not in r.stderr
    assert json.loads(r.stdout)["notes"] == [note] and out.is_file()


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case9_repaired_normals_in_rasterizers(engine):
    check_against_raytrace(engine, hard("bad_normals"), "9")


# --- case 10: interpolated normals that cancel inside a triangle ------------------------------

def cancel_expected(scene):
    """Per pixel: the float64 interpolated normal's length and the expected diffuse, specular."""
    geometry = build_geometry(scene)
    origin, d = pixel_rays(scene)
    v = geometry.vertices.astype(np.float64)[geometry.faces]  # (2, 3, 3)
    vn = geometry.vertex_normals.astype(np.float64)[geometry.faces]
    e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    # Cramer's rule per (pixel, face): origin + t·d = v0 + u·e1 + w·e2
    m = np.stack([np.broadcast_to(-d[:, :, None, :], d.shape[:2] + (2, 3)),
                  np.broadcast_to(e1, d.shape[:2] + (2, 3)), np.broadcast_to(e2, d.shape[:2] + (2, 3))], axis=-1)
    sol = np.linalg.solve(m, (origin - v[:, 0])[None, None, :, :, None].repeat(d.shape[0], 0).repeat(d.shape[1], 1))[..., 0]
    t, u, w = sol[..., 0], sol[..., 1], sol[..., 2]
    inside = (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)
    face = np.argmax(inside, axis=-1)
    hit = inside.any(axis=-1)
    pick = lambda a: np.take_along_axis(a, face[..., None], axis=-1)[..., 0]
    u, w = pick(u), pick(w)
    weights = np.stack([1 - u - w, u, w], axis=-1)
    interp = np.einsum("hwk,hwkc->hwc", weights, vn[face])
    length = np.linalg.norm(interp, axis=-1)
    normal = np.where((length > 1e-6)[..., None], interp / np.maximum(length, 1e-300)[..., None],
                      geometry.face_normals.astype(np.float64)[face])
    m = scene.materials["paint"]
    sun = scene.lights[0]
    diffuse, specular = phong_direct(normal, to_viewer(scene), -np.array(sun.direction), sun.intensity,
                                     m.kd, m.ks, m.n)
    return hit, length, diffuse, specular


def check_cancel(image, scene, label, rtol):
    hit, length, diffuse, specular = cancel_expected(scene)
    assert finite_nonnegative(image)
    m = scene.materials["paint"]
    bound = np.array(m.ka) * scene.ambient[0] + np.array(m.kd) + np.array(m.ks)
    assert (image.beauty <= bound * (1 + 1e-6)).all()
    away = hit & (image.alpha == 1) & (length > 1e-2)  # clear of the cancellation lines
    near = hit & (image.alpha == 1) & (length <= 1e-2)
    assert away.sum() > 500
    lit, dark = away & (diffuse[..., 0] > 0), away & (diffuse[..., 0] == 0)
    assert lit.sum() > 100 and dark.sum() > 100  # both sides of each line are in view
    err = max(rel_error(image.diffuse[lit], diffuse[lit]).max(), np.abs(image.specular[away] - specular[away]).max())
    measured(label, f"away from the lines (|N_interp| > 1e-2, {away.sum()} px), worst error", err)
    assert err <= rtol
    assert (image.diffuse[dark] == 0).all()
    measured(label, "pixels within |N_interp| ≤ 1e-2 of a cancellation line (finite, bounded)", near.sum())


def test_case10_cancelling_normals_are_finite_and_fall_back_to_the_face_normal():
    scene = hard("cancel_normals")
    check_cancel(trace(scene).image, scene, "10 raytrace", 1e-5)


def test_case10_surface_points_use_the_face_normal_where_the_interpolation_vanishes():
    """On the line w1 = 1/2 the interpolated normal is exactly 0: the documented fallback."""
    from shadecheck.raytrace.offset import face_offsets
    from shadecheck.raytrace.renderer import surface_points

    geometry = build_geometry(hard("cancel_normals"))
    u = np.array([0.5, 0.25, 0.75], np.float32)  # w1 = u: on the line, lit side, dark side
    v = np.array([0.0, 0.25, 0.0], np.float32)
    face = np.zeros(3, np.int32)
    view = np.tile(np.float32([0.0, 0.0, -1.0]), (3, 1))  # looking down −z at the +z side
    points = surface_points(geometry, face_offsets(geometry), face, u, v, view)
    assert np.isfinite(points.normal).all()
    np.testing.assert_array_equal(points.normal[0], geometry.face_normals[0])
    np.testing.assert_allclose(points.normal[1], [0, 0, 1], atol=1e-7)
    np.testing.assert_allclose(points.normal[2], [0, 0, -1], atol=1e-7)


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case10_cancelling_normals_in_rasterizers(engine):
    scene = hard("cancel_normals")
    check_cancel(raster_render(engine, scene).image, scene, f"10 {engine}", RASTER_ENGINES[engine][1])


# --- case 12: slivers and sub-pixel triangles --------------------------------------------------

def sliver_masks(scene):
    """Pixels certainly inside / outside the fan's square and the sphere's outline."""
    fan, ball = scene.objects
    origin = np.array(fan.translate)
    side = fan.scale[0]
    _, d = pixel_rays(scene)
    pixel = 2 * np.tan(np.radians(scene.camera.fov) / 2) * np.linalg.norm(
        np.array(scene.camera.position) - origin) / scene.camera.height
    margin = 1e-3 * pixel
    p, _, _ = plane_hits(scene, origin, (0, 0, 1))
    a, b = (p - origin)[..., 0], (p - origin)[..., 1]
    in_square = (a > margin) & (a < side - margin) & (b > margin) & (b < side - margin)
    off_square = (a < -margin) | (a > side + margin) | (b < -margin) | (b > side + margin)
    # The icosphere's faces stay within 2e-4·r of the sphere (subdivision 5).
    in_ball = sphere_mask(scene, ball.translate, 0.999 * ball.radius)
    off_ball = ~sphere_mask(scene, ball.translate, 1.001 * ball.radius)
    return in_square, off_square, in_ball, off_ball


def check_slivers(image, scene, label):
    in_square, off_square, in_ball, off_ball = sliver_masks(scene)
    assert in_square.sum() > 200 and in_ball.sum() > 300
    covered = image.alpha == 1
    cracks = int((in_square & ~covered).sum() + (in_ball & ~covered).sum())
    spill = int((off_square & off_ball & covered).sum())
    measured(label, "uncovered pixel centres inside the square or the sphere (cracks)", cracks)
    assert cracks == 0 and spill == 0
    # The fan is one flat plane lit by a directional light: one value across all its slivers.
    fan = image.diffuse[in_square]
    spread = float(np.abs(fan - fan[0]).max() / fan[0].max())
    measured(label, "diffuse spread across the 600 slivers, relative", spread)
    assert spread < 1e-6
    m, sun = scene.materials["fan"], scene.lights[0]
    expected = np.array(m.kd) * (-np.array(sun.direction) @ np.array([0.0, 0.0, 1.0]))
    assert rel_error(fan, expected).max() < 1e-5


def test_case12_slivers_and_sub_pixel_triangles_leave_no_cracks():
    scene = hard("slivers")
    result = trace(scene)
    assert result.stats["triangles"] == 600 + 20480
    check_slivers(result.image, scene, "12 raytrace")


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case12_slivers_in_rasterizers(engine):
    scene = hard("slivers")
    test, _ = check_against_raytrace(engine, scene, "12", max_mismatch=2)
    check_slivers(test, scene, f"12 {engine}")


# --- case 13: geometry crossing the near plane and behind the camera ------------------------

def without_behind_sphere(scene):
    return replace(scene, objects=scene.objects[:2])


def near_plane_expected(scene):
    """Analytic first hits: floor (y = 0, |x|, |z| ≤ 20) or the axis-aligned box; floor shading."""
    origin, d = pixel_rays(scene)
    box = scene.objects[1]
    lo = np.array(box.translate) - np.array(box.extents) / 2
    hi = np.array(box.translate) + np.array(box.extents) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - origin) / d, (hi - origin) / d
    t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    box_hit = (t_near <= t_far) & (t_far > 0)
    box_edge = np.abs(t_near - t_far) < 1e-3 * np.abs(t_far)  # rays grazing a box edge
    p, t_floor, floor = plane_hits(scene, (0, 0, 0), (0, 1, 0), half_size=(20, 20), axes=((1, 0, 0), (0, 0, 1)))
    floor_first = floor & ~(box_hit & (t_near < t_floor))
    m = scene.materials["floor"]
    sun, bulb = scene.lights
    up = np.array([0.0, 1.0, 0.0])
    V = to_viewer(scene)
    d1, s1 = phong_direct(up, V, -np.array(sun.direction), sun.intensity, m.kd, m.ks, m.n)
    L = np.array(bulb.position) - p
    L /= np.linalg.norm(L, axis=-1, keepdims=True)
    d2, s2 = phong_direct(up, V, L, bulb.intensity, m.kd, m.ks, m.n)
    return floor | box_hit, box_edge, floor_first, d1 + d2, s1 + s2


def check_near_plane(image, scene, label, rtol):
    covered, box_edge, floor_first, diffuse, specular = near_plane_expected(scene)
    assert finite_nonnegative(image)
    got = image.alpha == 1
    wrong = (got != covered) & ~box_edge
    measured(label, "coverage mismatches against the analytic floor and box", int(wrong.sum()))
    assert not wrong.any()
    assert covered.sum() > 600 and (~covered).sum() > 300  # floor below, sky above the horizon
    px = floor_first & got & ~box_edge
    err = max(rel_error(image.diffuse[px], diffuse[px]).max(), np.abs(image.specular[px] - specular[px]).max())
    measured(label, "floor shading vs float64 formula, worst error", err)
    assert err <= rtol
    # The sphere behind the camera (ka = kd = 1) shows up nowhere.
    assert image.ambient.max() <= np.float32(0.3) * np.float32(scene.ambient[0]) + 1e-7


def test_case13_near_plane_and_behind_camera():
    scene = hard("near_plane")
    image = trace(scene).image
    check_near_plane(image, scene, "13 raytrace", 1e-5)
    alone = trace(without_behind_sphere(scene)).image
    for layer in ("beauty", "alpha"):
        np.testing.assert_array_equal(image.layer(layer), alone.layer(layer))


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case13_near_plane_in_rasterizers(engine):
    scene = hard("near_plane")
    test, _ = check_against_raytrace(engine, scene, "13")
    check_near_plane(test, scene, f"13 {engine}", RASTER_ENGINES[engine][1])
