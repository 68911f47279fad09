"""EXR round-trips bit for bit with its metadata; PNG previews clamp and count overflow."""

from __future__ import annotations

import numpy as np

from shadecheck.raytrace import render
from shadecheck.shading.image_io import RenderImage, read_exr, read_exr_metadata, write_exr, write_png


def random_image(rng, h=7, w=11) -> RenderImage:
    layers = [rng.standard_normal((h, w, 3)).astype(np.float32) * 1e3 for _ in range(4)]
    layers[0][0, 0] = [3.0e38, 1e-40, -0.0]  # huge, subnormal, negative zero all survive
    return RenderImage(*layers, alpha=rng.random((h, w)).astype(np.float32))


def test_exr_round_trips_bit_for_bit(tmp_path):
    image = random_image(np.random.default_rng(1))
    meta = {"scene": "x", "scene_hash": "ab" * 32, "settings": {"spp": 3}, "stats": {"shadow_rays": 5}}
    write_exr(tmp_path / "a.exr", image, meta)
    back, meta_back = read_exr(tmp_path / "a.exr")
    for name in ("beauty", "ambient", "diffuse", "specular", "alpha"):
        a, b = image.layer(name), back.layer(name)
        assert a.dtype == b.dtype == np.float32
        assert a.tobytes() == b.tobytes(), name
    assert meta_back == meta == read_exr_metadata(tmp_path / "a.exr")


def test_exr_channels_follow_the_documented_layout(tmp_path):
    import OpenEXR

    write_exr(tmp_path / "a.exr", random_image(np.random.default_rng(2)), {})
    names = set(OpenEXR.File(str(tmp_path / "a.exr"), separate_channels=True).channels())
    assert names == {"R", "G", "B", "A"} | {f"{l}.{c}" for l in ("ambient", "diffuse", "specular") for c in "RGB"}


def test_render_result_saves_hdr_exr_and_clamped_png(tmp_path, scene_from_toml):
    scene = scene_from_toml("""
[camera]
position = [0, 3, 0.01]
look_at = [0, 0, 0]
width = 16
height = 12
[materials.m]
kd = 1.0
[[objects]]
shape = "plane"
size = [10, 10]
material = "m"
[[lights]]
type = "directional"
direction = [0, -1, 0]
intensity = 5.0
""")
    result = render(scene)
    result.save(tmp_path / "hdr.exr")
    back, meta = read_exr(tmp_path / "hdr.exr")
    assert back.beauty.max() > 4.9  # unclamped
    assert meta["scene_hash"] == scene.source_hash and meta["engine"] == "raytrace"
    assert meta["stats"]["primary_rays"] == 16 * 12
    saved = result.save(tmp_path / "preview.png")
    assert saved["overflow_pixels"] == 16 * 12
    from PIL import Image

    png = np.asarray(Image.open(tmp_path / "preview.png"))
    assert png.dtype == np.uint8 and png.max() == 255


def test_png_preview_is_srgb_encoded(tmp_path):
    rgb = np.full((2, 2, 3), 0.5, np.float32)
    rgb[0, 0] = 2.0
    assert write_png(tmp_path / "p.png", rgb) == 1
    from PIL import Image

    png = np.asarray(Image.open(tmp_path / "p.png"))
    assert png[1, 1, 0] == 188  # sRGB(0.5) = 0.7354 → 188
    assert png[0, 0, 0] == 255
