"""Tests of the numpy z-buffer rasterizer (engine ``raster``) against the local-only ray tracer.

The rasterizer samples coverage at the pixel centres that the ray tracer's spp = 1 rays
pass through, so wherever both see the same triangle Phong shading must agree to float
precision; the only allowed disagreements are pixel centres (numerically) on a triangle
edge, which the tests locate by computing each centre's distance to every projected edge.
"""

from __future__ import annotations

import numpy as np
import pytest

import shadecheck.raster.coverage as coverage
import shadecheck.raster.software as software
from shadecheck import raytrace
from shadecheck.raster.clipping import clip_near
from shadecheck.raster.coverage import fragments, setup_triangles
from shadecheck.raytrace.caster import RayCaster
from shadecheck.scenes.geometry import build_geometry
from shadecheck.scenes.loader import load_scene
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION, Reflectance, ambient_term, direct_terms
from shadecheck.shading.samplers import light_samplers
from shadecheck.validation.cli.main import main as cli_main

REL_TOL = 1e-4  # relative agreement with the ray tracer at pixels both cover
EDGE_PX = 1e-3  # pixel centres closer than this to a projected edge may go either way

LIGHTS_TOML = """
[[lights]]
type = "point"
position = [2.5, 4.0, 3.0]
intensity = 0.9
attenuation = "none"
shadows = true

[[lights]]
type = "directional"
direction = [-0.3, -1.0, -0.4]
intensity = 0.4
shadows = true

[[lights]]
type = "area"
corner = [-1.5, 3.0, -0.5]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 1.0]    # edge1 × edge2 = −y: emits downward
radiance = 3.0
samples = 4
attenuation = "quadratic"
"""

SPHERES_TOML = """
name = "raster_spheres"
[camera]
position = [0.3, 1.4, 5.0]
look_at = [0.0, 0.5, 0.0]
fov = 40.0
width = 64
height = 48

[ambient]
intensity = 0.1

[materials.floor]
ka = 0.3
kd = [0.6, 0.6, 0.5]
ks = 0.1
n = 4.0
[materials.red]
ka = [0.3, 0.05, 0.05]
kd = [0.7, 0.1, 0.1]
ks = 0.6
n = 40.0
[materials.blue]
ka = [0.05, 0.05, 0.3]
kd = [0.1, 0.2, 0.8]
ks = 0.8
n = 120.0

[[objects]]
shape = "plane"
size = [10.0, 10.0]
material = "floor"

[[objects]]
shape = "sphere"
radius = 0.7
subdivisions = 3
material = "red"
translate = [-0.8, 0.9, 0.0]

[[objects]]
shape = "sphere"
radius = 0.5
subdivisions = 2
material = "blue"
translate = [0.9, 0.7, 0.6]

[[objects]]   # an open card seen from its back: shaded two-sided
shape = "plane"
size = [1.4, 0.8]
rotate = [-100.0, 20.0, 0.0]
material = "blue"
translate = [0.2, 1.9, -1.2]
""" + LIGHTS_TOML


def edge_distance(scene, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Distance in pixels from points (K,) to the nearest projected triangle edge.

    Edges that cross the camera plane are cut at a small forward depth first, as the
    rasterizer's clipping does; edges wholly behind the camera are ignored.
    """
    geometry = build_geometry(scene)
    camera = PinholeCamera.from_scene(scene.camera)
    cam = camera.to_camera_space(geometry.vertices)
    f = geometry.faces
    a = cam[np.concatenate([f[:, 0], f[:, 1], f[:, 2]])]
    b = cam[np.concatenate([f[:, 1], f[:, 2], f[:, 0]])]
    near = 1e-6 * geometry.extent
    keep = (a[:, 2] >= near) | (b[:, 2] >= near)
    a, b = a[keep], b[keep]
    for p, o in ((a, b), (b, a)):  # move an endpoint behind the plane onto it, along the edge
        behind = p[:, 2] < near
        t = (near - o[behind, 2]) / (p[behind, 2] - o[behind, 2])
        p[behind] = o[behind] + t[:, None] * (p[behind] - o[behind])
    ax, ay = camera.camera_to_pixels(a)
    bx, by = camera.camera_to_pixels(b)
    dx, dy = bx - ax, by - ay  # (E,)
    qx, qy = px[:, None] - ax, py[:, None] - ay  # (K, E)
    t = np.clip((qx * dx + qy * dy) / np.maximum(dx * dx + dy * dy, 1e-300), 0, 1)
    return np.hypot(qx - t * dx, qy - t * dy).min(axis=1)


def compare_with_ray_tracer(scene, shading: str, layers=("beauty", "ambient", "diffuse", "specular")):
    """Render both, check coverage and values; return (max relative error, pixels excused at edges)."""
    test = software.render(scene, shading=shading).image
    ref = raytrace.render(scene, local_only=True).image
    w = scene.camera.width
    both = (test.alpha > 0) & (ref.alpha > 0)
    bad = test.alpha != ref.alpha
    worst = 0.0
    for name in layers:
        a, b = getattr(test, name), getattr(ref, name)
        # Relative to the reference, floored at 1e-3 of the image's brightest value, so
        # a pixel that is black in both does not divide by zero.
        floor = 1e-3 * max(float(np.abs(b).max()), 1e-12)
        rel = (np.abs(a - b) / np.maximum(np.abs(b), floor)).max(axis=-1)
        worst = max(worst, float(rel[both & (rel <= REL_TOL)].max(initial=0.0)))
        bad |= both & (rel > REL_TOL)
    i, j = np.nonzero(bad)
    if i.size:
        dist = edge_distance(scene, j + 0.5, i + 0.5)
        far = dist > EDGE_PX
        assert not far.any(), (f"{shading}: {int(far.sum())} pixels differ from the ray tracer away from "
                               f"edges, e.g. {(i[far][0], j[far][0])} at {dist[far][0]:.3g} px from the nearest edge")
    assert i.size <= 0.005 * both.size, f"{i.size} pixels excused at edges is too many"
    assert both.sum() > 0.5 * both.size
    return worst, int(i.size)


def test_phong_equals_local_ray_tracer_with_point_directional_and_area_lights(scene_from_toml):
    scene = scene_from_toml(SPHERES_TOML)
    worst, excused = compare_with_ray_tracer(scene, "phong")
    # Measured: worst relative difference 2.2e-5 (Embree's float32 hit points against exact
    # ray–plane weights), no pixel at all excused.
    assert worst < REL_TOL
    assert excused == 0


def per_vertex_reference(scene, shading: str):
    """Gouraud or flat shading recomputed independently from the ray tracer's hits.

    Gouraud: the shared equation at the three vertices of the hit triangle (vertex normal
    flipped toward the viewer where the face is seen from behind, light streams = vertex
    index), each term interpolated with the hit's barycentrics. Flat: once at the centroid
    with the face normal (streams = triangle index).

    Returns
    -------
    terms : (3, H, W, 3) float32 ambient, diffuse, specular; hit : (H, W) bool
    """
    g = build_geometry(scene)
    camera = PinholeCamera.from_scene(scene.camera)
    w, h = camera.width, camera.height
    px, py = camera.sample_positions(0, w * h, 1, 0)
    d = camera.directions(px, py)
    hits = RayCaster(g).intersect(np.broadcast_to(camera.position.astype(np.float32), d.shape), d)
    hit = hits.face >= 0
    face = hits.face[hit]
    samplers = light_samplers(scene.lights, scene.render.seed, MIN_DISTANCE_FRACTION * g.extent)
    m = g.materials
    mat = g.face_material[face]

    def shade(point, normal, ids):
        to_viewer = camera.position - point
        to_viewer /= np.linalg.norm(to_viewer, axis=1, keepdims=True)
        facing = np.einsum("ij,ij->i", g.face_normals[face], to_viewer) >= 0
        normal = np.where(facing[:, None], normal, -normal).astype(np.float32)
        v32 = to_viewer.astype(np.float32)
        dif = np.zeros((len(ids), 3), np.float32)
        spe = np.zeros((len(ids), 3), np.float32)
        for s in samplers:
            ls = s.sample(point, ids)
            a, b = direct_terms(normal[:, None], v32[:, None], ls.to_light, ls.intensity,
                                Reflectance(m.kd[mat][:, None], m.ks[mat][:, None], m.n[mat][:, None]))
            dif += a.sum(axis=1)
            spe += b.sum(axis=1)
        return np.stack([ambient_term(np.asarray(scene.ambient, np.float32), m.ka[mat]), dif, spe])

    corners = g.faces[face].astype(np.int64)
    if shading == "flat":
        terms = shade(g.vertices[corners].astype(np.float64).mean(axis=1), g.face_normals[face],
                      face.astype(np.int64))
    else:
        bary = np.stack([1 - hits.u[hit].astype(np.float64) - hits.v[hit], hits.u[hit], hits.v[hit]])
        terms = sum(bary[k][None, :, None] * shade(g.vertices[corners[:, k]].astype(np.float64),
                                                   g.vertex_normals[corners[:, k]], corners[:, k])
                    for k in range(3))
    out = np.zeros((3, w * h, 3), np.float32)
    out[:, hit] = terms
    return out.reshape(3, h, w, 3), hit.reshape(h, w)


@pytest.mark.parametrize("shading", ["gouraud", "flat"])
def test_gouraud_and_flat_equal_an_independent_per_vertex_reference(scene_from_toml, shading):
    scene = scene_from_toml(SPHERES_TOML)  # with an area light: the stream ids must match too
    image = software.render(scene, shading=shading).image
    ref, hit = per_vertex_reference(scene, shading)
    both = hit & (image.alpha > 0)
    bad = hit != (image.alpha > 0)
    worst = 0.0
    for a, b in zip((image.ambient, image.diffuse, image.specular), ref):
        rel = (np.abs(a - b) / np.maximum(np.abs(b), 1e-3 * float(b.max()))).max(axis=-1)
        worst = max(worst, float(rel[both & (rel <= REL_TOL)].max(initial=0.0)))
        bad |= both & (rel > REL_TOL)
    i, j = np.nonzero(bad)
    assert (edge_distance(scene, j + 0.5, i + 0.5) <= EDGE_PX).all()
    assert i.size <= 0.005 * hit.size  # measured: none
    # Measured: gouraud 4.5e-5 (Embree's float32 barycentrics, e.g. on the two big clipped
    # floor triangles, where screen-space weights instead of perspective-correct ones would
    # be off by percent), flat 0 (the same numbers in the same order).
    assert worst < REL_TOL


def test_flat_equals_ray_tracer_on_flat_objects_under_a_directional_light(scene_from_toml):
    scene = scene_from_toml("""
name = "raster_flat"
[camera]
position = [2.0, 2.2, 4.5]
look_at = [0.0, 0.5, 0.0]
fov = 45.0
width = 64
height = 48
[ambient]
intensity = 0.15
[materials.grey]
ka = 0.4
kd = [0.6, 0.6, 0.55]
[materials.gold]
ka = [0.3, 0.2, 0.05]
kd = [0.8, 0.6, 0.2]
[[objects]]
shape = "plane"
size = [8.0, 8.0]
material = "grey"
[[objects]]
shape = "sphere"
radius = 0.8
subdivisions = 1
normals = "flat"
material = "gold"
translate = [-0.6, 0.8, 0.0]
[[objects]]
shape = "box"
extents = [0.8, 1.0, 0.8]
rotate = [0.0, 30.0, 0.0]
material = "grey"
translate = [1.0, 0.5, -0.3]
[[objects]]   # an open card seen from its back
shape = "plane"
size = [1.2, 0.8]
rotate = [-110.0, 0.0, 0.0]
material = "gold"
translate = [0.3, 1.8, -1.2]
[[lights]]
type = "directional"
direction = [-0.4, -1.0, -0.2]
intensity = 0.9
""")
    assert all(o.normals == "flat" for o in scene.objects)
    worst, excused = compare_with_ray_tracer(scene, "flat")
    assert worst < REL_TOL  # measured 0: the same numbers in the same order as the ray tracer
    assert excused == 0


def test_gouraud_misses_the_lowpoly_highlight_that_phong_reproduces():
    scene = load_scene("lowpoly").with_overrides(width=64, height=64)
    ref = raytrace.render(scene, local_only=True).image
    hi = np.unravel_index(np.argmax(ref.specular.max(axis=-1)), ref.specular.shape[:2])
    assert ref.specular[hi].max() > 0.8  # the highlight is there: measured 0.891
    phong = software.render(scene, shading="phong").image
    gouraud = software.render(scene, shading="gouraud").image
    phong_err = float(np.abs(phong.beauty[hi] - ref.beauty[hi]).max())
    gouraud_err = float(np.abs(gouraud.beauty[hi] - ref.beauty[hi]).max())
    # Measured at 64×64: Phong 0.0 (bit-identical to the ray tracer), Gouraud 0.944 — its
    # vertices see almost no highlight (specular 2.3e-6 there against 0.891).
    assert phong_err < 1e-4
    assert gouraud_err > 0.5
    assert gouraud.specular[hi].max() < 1e-3


def test_no_cracks_in_a_fine_closed_mesh_in_front_of_a_background(scene_from_toml):
    radius, centre = 1.0, np.array([0.1, -0.05, 0.0])
    scene = scene_from_toml(f"""
name = "raster_cracks"
[camera]
position = [0.0, 0.0, 3.2]
look_at = [0.0, 0.0, 0.0]
fov = 45.0
width = 96
height = 72
[ambient]
intensity = 1.0
[materials.red]
ka = [1.0, 0.0, 0.0]
[materials.blue]
ka = [0.0, 0.0, 1.0]
[[objects]]
shape = "sphere"
radius = {radius}
subdivisions = 5
material = "red"
rotate = [17.0, 31.0, 5.0]
translate = [{centre[0]}, {centre[1]}, {centre[2]}]
[[objects]]
shape = "plane"
size = [20.0, 20.0]
rotate = [90.0, 0.0, 0.0]
translate = [0.0, 0.0, -2.0]
material = "blue"
[[lights]]
type = "directional"
direction = [0.0, 0.0, -1.0]
intensity = 0.0
""")
    result = software.render(scene, shading="flat")
    image = result.image
    assert result.stats["triangles"] > 20000
    # Pixels whose ray meets the sphere inscribed in the polyhedron must see the mesh.
    geometry = build_geometry(scene)
    tri = geometry.vertices[geometry.faces[geometry.face_object == 0]].astype(np.float64)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    inscribed = np.abs(np.einsum("ij,ij->i", tri[:, 0] - centre, normal)).min()
    camera = PinholeCamera.from_scene(scene.camera)
    px, py = camera.sample_positions(0, 96 * 72, 1, 0)
    d = camera.directions(px, py).astype(np.float64)
    oc = camera.position - centre
    b = d @ oc
    inside = (b * b - (oc @ oc - inscribed**2) > 0).reshape(72, 96)
    assert inside.sum() > 2000  # measured 2562 pixels
    red, blue = image.beauty[..., 0], image.beauty[..., 2]
    assert (blue[inside] == 0).all(), f"{int((blue[inside] > 0).sum())} background pixels inside the silhouette"
    assert (red[inside] == 1).all() and (image.alpha[inside] == 1).all()
    assert (blue[~inside] > 0).any()  # the background is really there


def test_triangles_crossing_the_near_plane_render_like_the_ray_tracer(scene_from_toml):
    scene = scene_from_toml("""
name = "raster_near"
[camera]
position = [0.0, 0.03, 0.0]
look_at = [0.2, -0.25, -1.0]
fov = 60.0
width = 64
height = 48
[ambient]
intensity = 0.1
[materials.floor]
ka = 0.3
kd = [0.6, 0.55, 0.5]
ks = 0.3
n = 12.0
[materials.glow]
ka = 1.0
[[objects]]
shape = "plane"
size = [100.0, 100.0]
material = "floor"
[[objects]]
shape = "sphere"
radius = 0.3
subdivisions = 1
normals = "flat"
material = "glow"
translate = [0.0, 0.5, 2.0]
[[lights]]
type = "point"
position = [0.5, 0.4, -0.6]
intensity = 0.5
attenuation = "linear"
""")
    result = software.render(scene, shading="phong")
    ref = raytrace.render(scene, local_only=True).image
    image = result.image
    # Both floor triangles cross the camera plane; the sphere is wholly behind the camera.
    assert result.stats["triangles_clipped"] == 2
    assert result.stats["triangles_behind"] == 80
    assert (image.alpha == ref.alpha).all()
    assert image.alpha.mean() > 0.5  # measured 0.729: the top rows see the sky past the floor's far edge
    assert (image.alpha[-1] == 1).all()  # the bottom row sees the floor within 0.06 of the camera
    rel = np.abs(image.beauty - ref.beauty) / np.maximum(np.abs(ref.beauty), 1e-3)
    assert rel.max() < REL_TOL
    # Nothing from behind the camera, not even inverted through the eye: ka = 1 would show as 1.0.
    assert image.beauty.max() < 0.99


def test_clip_near_keeps_the_front_part_of_a_crossing_triangle():
    near = 0.1
    # One triangle with one vertex behind, one with two behind, one wholly in front, one behind.
    tris = np.array([
        [[0, 0, 1.0], [1, 0, -1.0], [0, 1, 1.0]],
        [[0, 0, 1.0], [1, 0, -1.0], [0, 1, -1.0]],
        [[0, 0, 2.0], [1, 0, 2.0], [0, 1, 2.0]],
        [[0, 0, -2.0], [1, 0, -2.0], [0, 1, 0.05]],
    ])
    clipped = clip_near(np.ascontiguousarray(tris.transpose(2, 1, 0)), near)
    v = clipped.vertices.transpose(2, 1, 0)  # (T, corner, component)
    assert sorted(clipped.source.tolist()) == [0, 0, 1, 2]
    assert (v[..., 2] >= near).all()

    def area(t):
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)

    full = area(tris[:1])[0]  # triangle 0 in its own plane: the front part is the part with z ≥ near
    # In the (x, y) plane triangle 0 is the unit right triangle; z = 1 − 2x, so z ≥ near ⇔ x ≤ 0.45:
    # the kept trapezoid has area 1/2 − (1 − 0.45)²/2 of the 1/2 in x, y, scaled by the slope.
    kept = (0.5 - 0.55**2 / 2) / 0.5 * full
    assert area(v[clipped.source == 0]).sum() == pytest.approx(kept, rel=1e-12)
    # Triangle 1: z = 1 − 2x − 2y, kept where x + y ≤ 0.45: a corner triangle of side 0.45.
    assert area(v[clipped.source == 1]).sum() == pytest.approx((0.45**2 / 2) / 0.5 * area(tris[1:2])[0], rel=1e-12)
    # Every piece keeps the winding (normal direction) of its source triangle.
    n_src = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])[clipped.source]
    n_new = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    assert (np.einsum("ij,ij->i", n_src, n_new) > 0).all()


def _coverage_count(tris: np.ndarray, width: int, height: int) -> np.ndarray:
    """How many triangles (T, 3, 2) in pixel coordinates cover each pixel centre: (H, W) int."""
    screen = setup_triangles(tris[..., 0].T, tris[..., 1].T, width, height)
    count = np.zeros(width * height, np.int64)
    for frag in fragments(screen, width, height):
        np.add.at(count, frag.pixel, 1)
    return count.reshape(height, width)


def test_shared_edges_through_pixel_centres_are_covered_exactly_once():
    # A closed fan of 16 triangles around a vertex on a pixel centre; the ring is a square of
    # side 12 whose vertices are pixel centres, so every edge (slopes 0, ∞, ±1, ±2, ±1/2)
    # runs through pixel centres.
    rng = np.random.default_rng(7)
    c = np.array([8.5, 8.5])
    ring = [(6, 0), (6, 3), (6, 6), (3, 6), (0, 6), (-3, 6), (-6, 6), (-6, 3),
            (-6, 0), (-6, -3), (-6, -6), (-3, -6), (0, -6), (3, -6), (6, -6), (6, -3)]
    ring = c + np.array(ring, float)
    fan = np.stack([np.broadcast_to(c, ring.shape), ring, np.roll(ring, -1, axis=0)], axis=1)
    flip = rng.random(len(fan)) < 0.5  # winding must not matter
    fan[flip] = fan[flip][:, [0, 2, 1]]
    count = _coverage_count(fan, 17, 17)
    # Top-left rule on the square [2.5, 14.5]²: its left and top edges are in, right and bottom out.
    expected = np.zeros((17, 17), np.int64)
    expected[2:14, 2:14] = 1
    assert count.max() == 1
    assert (count == expected).all(), np.argwhere(count != expected)[:5]


def test_shared_edges_with_inexact_coordinates_are_covered_exactly_once():
    # Pairs of triangles sharing an edge that runs (up to rounding) through pixel centres,
    # with endpoints at arbitrary floats: only an edge function that negates exactly when
    # the edge is reversed gives every centre on it to exactly one of the two.
    rng = np.random.default_rng(11)
    w = h = 24
    on_edge = 0
    for scale in (1.0, 1e5):  # 1e5: far off-screen endpoints, as near-plane clipping makes
        for _ in range(150):
            p, q = rng.integers(2, 22, size=(2, 2)) + 0.5
            if (p == q).all():
                continue
            s, t = rng.uniform(-scale, -1.0), rng.uniform(2.0, 1.0 + scale)
            a, b = p + s * (q - p), p + t * (q - p)
            side = np.array([-(q - p)[1], (q - p)[0]])
            c = p + rng.uniform(0.2, 1.0) * (q - p) + rng.uniform(3, 30) * side
            d = p + rng.uniform(0.2, 1.0) * (q - p) - rng.uniform(3, 30) * side
            count = _coverage_count(np.array([[a, b, c], [b, a, d]]), w, h)
            assert count.max() <= 1, (a.tolist(), b.tolist())
            for centre in (p, q):  # both lie on the shared edge, well inside both triangles' span
                j, i = (centre - 0.5).astype(int)
                assert count[i, j] == 1, (a.tolist(), b.tolist(), centre.tolist())
                on_edge += 1
    assert on_edge > 500


def test_a_jittered_mesh_covering_the_image_covers_every_pixel_exactly_once():
    # A triangulated grid reaching past the image on all sides, with random diagonals and
    # windings, half its vertices jittered and half exactly on pixel centres or pixel corners.
    rng = np.random.default_rng(3)
    w, h, step = 40, 30, 2.0
    gx, gy = np.meshgrid(np.arange(-3, w + 4, step), np.arange(-3, h + 4, step))
    x = gx + 0.5 * (rng.random(gx.shape) < 0.5)  # on a centre (.5) or a corner (.0)
    y = gy + 0.5 * (rng.random(gy.shape) < 0.5)
    jitter = rng.random(gx.shape) < 0.5
    x = np.where(jitter, x + rng.uniform(-0.7, 0.7, gx.shape), x)
    y = np.where(jitter, y + rng.uniform(-0.7, 0.7, gy.shape), y)
    p = np.stack([x, y], axis=-1)
    a, b, c, d = p[:-1, :-1], p[:-1, 1:], p[1:, 1:], p[1:, :-1]
    diag = (rng.random(a.shape[:2]) < 0.5)[..., None, None]
    t1 = np.where(diag, np.stack([a, b, c], -2), np.stack([a, b, d], -2)).reshape(-1, 3, 2)
    t2 = np.where(diag, np.stack([a, c, d], -2), np.stack([b, c, d], -2)).reshape(-1, 3, 2)
    tris = np.concatenate([t1, t2])
    flip = rng.random(len(tris)) < 0.5
    tris[flip] = tris[flip][:, [0, 2, 1]]
    count = _coverage_count(tris, w, h)
    assert (count == 1).all(), f"{int((count == 0).sum())} cracks, {int((count > 1).sum())} double covers"


def test_whole_tile_tests_and_triangle_chunks_change_nothing_but_the_work(monkeypatch):
    # Big triangles are first tested a whole tile at a time; that shortcut must give the
    # very same fragments as testing every centre (cornell: big walls, a box, edges on
    # pixel centres along the image diagonals).
    scene = load_scene("cornell").with_overrides(width=80, height=80)
    frame = software.Frame.build(scene)
    owner, counts = software.rasterize(frame)
    screen_tiles = []
    real = coverage.classify_tiles

    def spy(tris, tiles):
        state = real(tris, tiles)
        screen_tiles.append(state)
        return state

    monkeypatch.setattr(coverage, "classify_tiles", spy)
    software.rasterize(frame)
    state = screen_tiles[0]
    assert (state == coverage._FULL).sum() > 0 and (state == coverage._EMPTY).sum() > 0
    monkeypatch.setattr(coverage, "TRIVIAL_TILES", False)
    owner_all, counts_all = software.rasterize(frame)
    assert np.array_equal(owner, owner_all)
    assert counts["fragments"] == counts_all["fragments"]
    # Nor do the chunks of triangles (here 5 triangles each) that bound memory on big meshes.
    monkeypatch.setattr(software, "TRIANGLE_CHUNK", 5)
    owner_chunked, counts_chunked = software.rasterize(frame)
    assert np.array_equal(owner, owner_chunked)
    assert counts["fragments"] == counts_chunked["fragments"]


def test_results_are_deterministic_and_report_what_was_done(scene_from_toml):
    scene = scene_from_toml(SPHERES_TOML)
    done = []
    first = software.render(scene, shading="gouraud", progress=done.append)
    second = software.render(scene, shading="gouraud")
    for name in ("beauty", "ambient", "diffuse", "specular", "alpha"):
        a, b = getattr(first.image, name), getattr(second.image, name)
        assert a.dtype == np.float32 and a.shape[:2] == (48, 64)
        assert np.array_equal(a, b)
    assert set(np.unique(first.image.alpha)) <= {0.0, 1.0}
    assert sum(done) == 64 * 48
    s = first.stats
    assert first.engine == "raster" and first.settings["shading"] == "gouraud"
    assert s["primary_rays"] == 0 and s["shadow_rays"] == 0
    assert s["triangles"] == build_geometry(scene).triangle_count
    assert s["covered_pixels"] == int(first.image.alpha.sum())
    assert s["fragments"] >= s["covered_pixels"]
    assert 0 < s["triangles_visible"] <= s["triangles_drawn"] <= s["triangles"]
    # Gouraud evaluates vertices (at most twice each), never pixels.
    assert 0 < s["shading_evaluations"] <= 3 * s["triangles_visible"]
    assert s["light_samples_per_evaluation"] == 1 + 1 + 4
    assert {"setup", "coverage", "pixel_shading"} <= set(s["seconds"])
    with pytest.raises(ValueError, match="shading"):
        software.render(scene, shading="toon")


def test_the_shader_is_looked_up_in_this_module(scene_from_toml, monkeypatch):
    # The mutation tests plant broken equations this way; it must reach every mode.
    from shadecheck.shading.shade import Shader

    scene = scene_from_toml(SPHERES_TOML)
    base = {m: software.render(scene, shading=m).image for m in ("flat", "gouraud", "phong")}

    def doubled(*args, **kwargs):
        d, s = direct_terms(*args, **kwargs)
        return 2 * d, s

    class Doubled(Shader):
        direct_terms = staticmethod(doubled)

    monkeypatch.setattr(software, "Shader", Doubled)
    for mode, image in base.items():
        broken = software.render(scene, shading=mode).image
        np.testing.assert_allclose(broken.diffuse, 2 * image.diffuse, rtol=1e-6)
        assert np.array_equal(broken.specular, image.specular)


def test_cli_renders_a_gouraud_png(tmp_path):
    out = tmp_path / "x.png"
    code = cli_main(["render", "spheres", "--engine", "raster", "--shading", "gouraud",
                     "--width", "64", "--height", "48", "-o", str(out)])
    assert code == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (64, 48)
        rgb = np.asarray(im.convert("RGB"))
    assert rgb.reshape(-1, 3).std(axis=0).min() > 10  # an image, not a flat colour
