"""Rasterization precision as the GPU has it: subpixel_bits, ties on both sides of every edge, the clip range.

Small scenes (96 × 72): a card over the background or over a floor behind it, whose left and right
edges project exactly onto a column of pixel centres, so those centres are exact ties on any grid.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from shadecheck.raytrace.edge_ties import edge_distance_image
from shadecheck.raytrace.renderer import render as trace
from shadecheck.raytrace.snapping import snapped_vertices, window_positions
from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.geometry import build_geometry
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.image_io import RenderImage
from shadecheck.validation import api
from shadecheck.validation.cli.main import main
from shadecheck.validation.interop.clip_range import clip_range, frustum_depth_range
from tests.support import TESTS

RENDERER = TESTS / "independent_renderer.py"
W, H = 96, 72
LEFT, RIGHT, TOP, BOTTOM = 30.5, 60.5, 20.25, 50.25  # the card's window rectangle (x: on centres)


def card_scene(behind: bool, bits: int | None = None) -> str:
    """A card at depth 2 seen straight down (fov 90°), its left and right edges on centres x = 30.5, 60.5."""
    # window x = (x / depth / aspect + 1)·W/2, window y = (1 + z / depth)·H/2 with the camera looking down −y.
    def x_of(wx):
        return (wx / (W / 2) - 1) * (W / H) * 2.0

    def z_of(wy):
        return (wy / (H / 2) - 1) * 2.0

    cx, cz = (x_of(LEFT) + x_of(RIGHT)) / 2, (z_of(TOP) + z_of(BOTTOM)) / 2
    sx, sz = x_of(RIGHT) - x_of(LEFT), z_of(BOTTOM) - z_of(TOP)
    floor = ('[[objects]]\nshape = "plane"\nsize = [20.0, 20.0]\ntranslate = [0.0, -2.0, 0.0]\n'
             'material = "floor"\n') if behind else ""
    raster = f"[raster]\nsubpixel_bits = {bits}\n" if bits is not None else ""
    return f"""
name = "card"
[camera]
position = [0.0, 2.0, 0.0]
look_at = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
fov = 90.0
width = {W}
height = {H}
[ambient]
intensity = 0.2
[materials.card]
ka = 0.5
kd = [0.9, 0.6, 0.2]
[materials.floor]
ka = 0.1
kd = [0.1, 0.3, 0.6]
[[objects]]
shape = "plane"
size = [{sx!r}, {sz!r}]
translate = [{cx!r}, 0.0, {cz!r}]
material = "card"
{floor}
[[lights]]
type = "directional"
direction = [0.0, -1.0, 0.0]
intensity = 1.0
{raster}"""


def flat_values(scene):
    """The model reference in flat mode, the card's colour and what lies beside it (background or floor)."""
    ref = trace(scene, shading="flat", threads=1).image
    card = ref.beauty[int((TOP + BOTTOM) / 2), int((LEFT + RIGHT) / 2)]
    other = ref.beauty[2, 2]
    return ref, card, other, ref.alpha[2, 2]


def swapped(ref: RenderImage, where: np.ndarray, card, other, other_alpha) -> RenderImage:
    """``ref`` with the pixels ``where`` showing the other side of the edge from the reference's."""
    on_card = np.isclose(ref.beauty, card, atol=1e-6).all(axis=2) & (ref.alpha > 0)
    beauty = ref.beauty.copy()
    alpha = ref.alpha.copy()
    to_other = where & on_card
    to_card = where & ~on_card
    beauty[to_other], alpha[to_other] = other, other_alpha
    beauty[to_card], alpha[to_card] = card, 1.0
    zero = np.zeros_like(beauty)
    return RenderImage(beauty=beauty, ambient=beauty.copy(), diffuse=zero, specular=zero.copy(), alpha=alpha)


# --- the convention --------------------------------------------------------------------------------

def test_subpixel_bits_is_an_optional_integer_convention(scene_from_toml):
    from shadecheck.scenes.conventions import CONVENTIONS

    c = CONVENTIONS["subpixel_bits"]
    assert list(CONVENTIONS)[-2:] == ["subpixel_bits", "subpixel_weights"]
    assert c.kind == "integer" and c.default is None and CONVENTIONS["subpixel_weights"].default == "snapped"
    assert scene_from_toml(card_scene(False)).raster.subpixel_bits is None
    assert scene_from_toml(card_scene(False, bits=4)).raster.subpixel_bits == 4


@pytest.mark.parametrize("value", ["4.0", '"4"', "-1", "17", "true"])
def test_a_bad_subpixel_bits_is_one_line(scene_from_toml, value):
    with pytest.raises(SceneError) as err:
        scene_from_toml(card_scene(False).replace("[[lights]]", f"[raster]\nsubpixel_bits = {value}\n[[lights]]"))
    text = str(err.value)
    assert "raster.subpixel_bits" in text and "an integer from 0 to 16" in text and "\n" not in text


def test_a_bad_subpixel_bits_option_is_one_line(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["validate", "lowpoly", "--subpixel-bits", "99", "--no-report"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert stop.value.code == 2 and "--subpixel-bits" in err and "an integer from 0 to 16" in err


# --- snapping -------------------------------------------------------------------------------------

def test_snapped_vertices_project_onto_the_grid_and_those_behind_stay(scene_from_toml):
    from shadecheck.scenes.loader import load_scene

    scene = load_scene("hard/near_plane").with_overrides(width=W, height=H)
    g = build_geometry(scene)
    cam = PinholeCamera.from_scene(scene.camera)
    moved = snapped_vertices(cam, g.vertices, 4, g.extent)
    px, py, z = window_positions(cam, moved)
    _, _, z0 = window_positions(cam, g.vertices)
    front = z0 > 0
    assert front.any() and (~front).any()
    np.testing.assert_allclose(z, z0, rtol=1e-12)  # each vertex keeps its depth (the GPU's w)
    for c in (px[front], py[front]):
        np.testing.assert_allclose(c * 16, np.round(c * 16), atol=1e-6)
    np.testing.assert_array_equal(moved[~front], g.vertices[~front].astype(np.float64))


def test_edge_distance_is_exactly_zero_only_at_grid_ties():
    cam = PinholeCamera(np.zeros(3), np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]),
                        np.array([0.0, 1.0, 0.0]), 1.0, 8, 8)
    # A triangle whose vertical edge projects onto x = 3.5 (pixel centres) and whose other edges do not tie.
    def world(wx, wy):
        return [(wx / 4 - 1) * 2.0, (1 - wy / 4) * 2.0, -2.0]

    verts = np.array([world(3.5, 0.3), world(3.5, 6.9), world(7.3, 4.1)])
    d = edge_distance_image(cam, verts, np.array([[0, 1, 2]]), 4, 1.0).reshape(8, 8)
    ties = np.argwhere(d == 0)
    assert len(ties) == 7 and (ties[:, 1] == 3).all()  # rows 0 … 6 of column 3; row 7 lies past the corner
    assert (d[:, 2] > 0.9).all() and (d[d != 0] > 0.01).all()  # the column beside it, and no near-ties
    shifted = np.array([world(3.5 + 1 / 16, 0.3), world(3.5 + 1 / 16, 6.9), world(7.3, 4.1)])
    assert not (edge_distance_image(cam, shifted, np.array([[0, 1, 2]]), 4, 1.0) == 0).any()


# --- ties on both sides of a silhouette --------------------------------------------------------------

@pytest.mark.parametrize("behind", [False, True], ids=["over-background", "over-a-surface-behind"])
@pytest.mark.parametrize("bits", [4, None], ids=["grid-known", "no-grid"])
def test_a_silhouette_tie_is_exempt_whichever_side_the_reference_saw(scene_from_toml, tmp_path, behind, bits):
    scene = scene_from_toml(card_scene(behind, bits))
    ref, card, other, other_alpha = flat_values(scene)
    exempt = ref.edge_distance == 0 if bits is not None else ref.edge_distance < 2.0 ** -8
    ties = np.zeros_like(exempt)
    ties[20:50, [int(LEFT), int(RIGHT)]] = True  # the card's side edges, rows 20 … 49
    assert exempt[ties].all()
    if not behind:  # nothing else ties (the floor's edges leave the image: they keep a 2^-N band)
        assert not (exempt & ~ties).any()
    # Both sides: the reference shows the card at some tie centres or the other side at others; the
    # test shows the opposite of the reference at every one of them.
    test = swapped(ref, ties, card, other, other_alpha)
    result = api.compare(test, scene, shading="flat", store=tmp_path / "refs")
    assert result.passed and result.exempt_pixels == int(exempt.sum()), result.summary()
    assert result.labels["ties"].startswith("exact ties" if bits is not None else "centres within")
    # The same swap one column off the edges (no tie there) fails.
    beside = np.zeros_like(ties)
    beside[20:50, int(LEFT) + 1] = True
    beside[20:50, int(RIGHT) - 1] = True
    bad = api.compare(swapped(ref, beside, card, other, other_alpha), scene, shading="flat",
                      store=tmp_path / "refs")
    assert not bad.passed


def test_the_reference_side_at_ties_covers_both_cases(scene_from_toml):
    """Among the grid ties the reference sometimes hit the card and sometimes not: both sides were tested."""
    seen = set()
    for behind in (False, True):
        ref, card, _, _ = flat_values(scene_from_toml(card_scene(behind, 4)))
        on_card = np.isclose(ref.beauty, card, atol=1e-6).all(axis=2)[ref.edge_distance == 0]
        seen |= set(on_card.tolist())
    assert seen == {True, False}


# --- a renderer that snaps to 1/16 px -----------------------------------------------------------------

@pytest.fixture(scope="module")
def lowpoly_export(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "lowpoly"
    assert main(["export", "lowpoly", "-o", str(out), "--width", str(W), "--height", str(H)]) == 0
    return out


def independent(export_dir, output, shading, bits=None, bug=""):
    env = {**os.environ, "SHADECHECK_TEST_BUG": bug, "SHADECHECK_TEST_SNAP_BITS": "" if bits is None else str(bits)}
    subprocess.run([sys.executable, str(RENDERER), str(export_dir), str(output), shading], check=True, env=env)


def compare_row(capsys, image, scene, shading, store, *extra):
    code = main(["compare", str(image), scene, "--shading", shading, "--width", str(W), "--height", str(H),
                 "--store", str(store), "--json", *extra])
    (row,) = json.loads(capsys.readouterr().out)["results"]
    return code, row


@pytest.mark.subprocess
@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_a_renderer_snapping_to_a_sixteenth_passes_with_four_bits_and_fails_shifted(lowpoly_export, tmp_path,
                                                                                      capsys, shading):
    snapped, shifted = tmp_path / "snapped.exr", tmp_path / "shifted.exr"
    independent(lowpoly_export, snapped, shading, bits=4)
    independent(lowpoly_export, shifted, shading, bits=4, bug="shift-eighth")
    code, row = compare_row(capsys, snapped, "lowpoly", shading, tmp_path / "refs", "--subpixel-bits", "4")
    assert code == 0 and row["comparison"]["beauty"]["max_error"] < 1e-4, row["summary"]
    assert "1/16 px grid" in row["comparison"]["labels"]["ties"]
    code, row = compare_row(capsys, shifted, "lowpoly", shading, tmp_path / "refs", "--subpixel-bits", "4")
    assert code == 1
    # Judged as exact arithmetic, the snapping itself shows (why the convention is needed).
    code, row = compare_row(capsys, snapped, "lowpoly", shading, tmp_path / "refs")
    assert code == 1


@pytest.mark.parametrize("weights", ["snapped", "exact"])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_the_numpy_rasterizer_snaps_as_the_reference_does(shading, weights):
    from shadecheck.raster.software import render as rasterize
    from shadecheck.scenes.loader import load_scene

    scene = load_scene("lowpoly").with_overrides(width=W, height=H, raster={"subpixel_bits": 4,
                                                                            "subpixel_weights": weights})
    ref = trace(scene, shading=shading, threads=1).image
    img = rasterize(scene, shading).image
    assert np.array_equal(img.alpha, ref.alpha)
    assert np.abs(img.beauty - ref.beauty).max() < 1e-4
    exact = rasterize(load_scene("lowpoly").with_overrides(width=W, height=H), shading).image
    assert np.abs(exact.beauty - ref.beauty).max() > 0.05  # snapping moved silhouettes


# --- the GL engines state their own grid --------------------------------------------------------------

@pytest.mark.parametrize("engine", ["gl", "opengl"])
def test_gl_engines_state_their_subpixel_bits_and_pass_with_them(engine, tmp_path):
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.engines import EngineUnavailable

    scene = load_scene("lowpoly").with_overrides(width=W, height=H)
    try:
        result = api.render(scene, engine, shading="gouraud")
    except EngineUnavailable as exc:
        if os.environ.get("SHADECHECK_REQUIRE_ALL") == "1":
            raise
        pytest.skip(str(exc))
    bits = result.settings["raster"]["subpixel_bits"]
    assert isinstance(bits, int) and bits == result.stats["subpixel_bits"]
    assert result.settings["raster"]["subpixel_weights"] in ("snapped", "exact")
    verdict = api.compare(result, scene, store=tmp_path / "refs")
    assert verdict.passed and verdict.labels["ties"].startswith(f"exact ties on the 1/{2 ** bits} px grid")
    assert verdict.beauty.max_error < 1e-4  # its own grid and interpolation rule: nothing left but rounding


# --- the exported clip range ----------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["hard/grazing", "hard/near_plane", "lowpoly"])
def test_the_clip_range_holds_everything_visible_and_little_more(name):
    from shadecheck.scenes.loader import load_scene

    scene = load_scene(name).with_overrides(width=W, height=H)
    g = build_geometry(scene)
    cam = PinholeCamera.from_scene(scene.camera)
    near, far = clip_range(cam, g)
    nearest, farthest = frustum_depth_range(cam, g.vertices, g.faces, 1e-6 * g.extent)
    assert near < nearest and far > farthest
    # The rays through the pixel centres hit nothing nearer or farther than the frustum range.
    from shadecheck.raytrace.caster import RayCaster

    px, py = cam.sample_positions(0, W * H, 1, 0)
    d = cam.directions(px, py)
    hits = RayCaster(g).intersect(np.broadcast_to(cam.position.astype(np.float32), d.shape), d)
    z = (hits.t * (d @ cam.forward))[hits.face >= 0]
    assert nearest <= z.min() * (1 + 1e-5) and z.max() <= farthest * (1 + 1e-5)
    assert near > 0.8 * z.min()  # not half the nearest vertex: hard/grazing's vertices are far away


@pytest.mark.subprocess
@pytest.mark.parametrize("name", ["hard/grazing", "hard/near_plane"])
@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_an_outside_renderer_clipping_at_the_exported_planes_passes(tmp_path, capsys, name, shading):
    out = tmp_path / "export"
    assert main(["export", name, "-o", str(out), "--width", str(W), "--height", str(H)]) == 0
    capsys.readouterr()
    camera = json.loads((out / "scene.json").read_text())["camera"]
    image = tmp_path / "image.exr"
    independent(out, image, shading)
    code, row = compare_row(capsys, image, name, shading, tmp_path / "refs")
    assert code == 0, (camera["near"], camera["far"], row["summary"])


def test_the_edge_walk_finds_every_centre_near_an_edge():
    """Against brute force over every edge: the vectorized walk misses no centre within REACH_PX."""
    from shadecheck.raytrace.edge_ties import REACH_PX, _segment_distance
    from shadecheck.scenes.loader import load_scene

    scene = load_scene("torus").with_overrides(width=W, height=H)
    g = build_geometry(scene)
    cam = PinholeCamera.from_scene(scene.camera)
    d = edge_distance_image(cam, g.vertices, g.faces, None, g.extent)
    px, py, z = window_positions(cam, g.vertices)
    assert (z > 0).all()
    f = g.faces.astype(np.int64)
    e = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    pixels = np.random.default_rng(1).choice(W * H, 400, replace=False)
    for p in pixels:
        i, j = divmod(int(p), W)
        n = len(e)
        truth = _segment_distance(px[e[:, 0]], py[e[:, 0]], px[e[:, 1]], py[e[:, 1]], np.full(n, j + 0.5),
                                  np.full(n, i + 0.5)).min()
        if truth <= REACH_PX:
            assert abs(d[p] - truth) < 1e-6
        else:
            assert d[p] > REACH_PX


def test_negative_values_count_only_where_the_model_is_not_negative_too():
    """With subpixel_weights = exact the model extrapolates a little past a triangle's edge; a test that
    matches it there is not a missing max(0, ·), one that goes negative elsewhere still is."""
    from shadecheck.validation.comparison.metrics import image_metrics

    ref = np.full((4, 4, 3), 0.2, np.float32)
    ref[0, 0] = -1e-4
    test = ref.copy()
    assert image_metrics(test, ref, 0.005, with_flip=False)[0].negative_pixels == 0
    test[3, 3] = -1e-4
    assert image_metrics(test, ref, 0.005, with_flip=False)[0].negative_pixels == 1
