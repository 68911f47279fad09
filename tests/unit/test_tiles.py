"""Tiled rendering: tiles traced separately and assembled are bit-identical to one whole render."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import shadecheck.raytrace.renderer as renderer
import shadecheck.raytrace.tiles as tiles
from shadecheck.raytrace import render
from shadecheck.scenes.loader import load_scene
from tests.support import assert_same_render

@pytest.fixture
def small_chunks(monkeypatch):
    """Shrink the chunk grid so a tiny image has dozens of chunk (and tile) boundaries to get wrong."""
    monkeypatch.setattr(renderer, "MIN_CHUNK_RAYS", 96)
    monkeypatch.setattr(renderer, "MAX_CHUNK_RAYS", 96)
    tiles._cache.clear()  # cached frames hold the grid they were built with
    yield
    tiles._cache.clear()


CASES = [
    # area light, spp > 1: stratified pixel jitter and area-light streams both keyed by ray index
    ("cornell", dict(width=48, height=36, spp=3, area_samples=6), False),
    # two point lights with hard shadows and specular highlights, jittered
    ("spheres", dict(width=48, height=36, spp=2), False),
    # directional sun and fill light
    ("sun", dict(width=48, height=36), False),
    # many unshadowed point lights, HDR overflow; local illumination only
    ("disco", dict(width=40, height=30, spp=2), True),
    # the analytic area-light estimator: closed-form diffuse, ratio-estimated shadows
    ("cornell", dict(width=48, height=36, spp=2, area_samples=6, area_estimator="analytic"), False),
]


@pytest.mark.parametrize("name,overrides,local_only", CASES,
                         ids=[c[0] + ("-" + c[1]["area_estimator"] if "area_estimator" in c[1] else "") for c in CASES])
def test_tiles_assemble_bit_identical_to_the_whole_render(small_chunks, name, overrides, local_only):
    scene = load_scene(name).with_overrides(**overrides)
    whole = render(scene, threads=2, local_only=local_only)
    n_chunks = whole.stats["chunks"]
    assert n_chunks >= 15  # the fixture really did cut the image into many chunks
    assert whole.stats["hits"] > 0 and whole.image.beauty.max() > 0
    for count in (2, 3, 7, n_chunks, n_chunks + 5):
        tiled = tiles.render_tiled(scene, count, local_only=local_only, threads=1)
        assert tiled.stats["tiles"] == count
        assert_same_render(whole, tiled)


def test_area_light_tiles_hold_soft_shadows_not_a_constant_image(small_chunks):
    # Guard against a vacuous identity: the image must vary and the light must cast shadow rays.
    scene = load_scene("cornell").with_overrides(width=48, height=36, spp=2, area_samples=4)
    tiled = tiles.render_tiled(scene, 5)
    assert tiled.stats["shadow_rays"] > 0
    assert tiled.stats["shadow_rays_per_light"] == [tiled.stats["shadow_rays"]]
    assert len(np.unique(tiled.image.diffuse)) > 100


def test_each_tile_is_a_contiguous_band_and_tiles_partition_the_image(small_chunks):
    scene = load_scene("spheres").with_overrides(width=48, height=36, spp=2)
    n_pix = 48 * 36
    parts = [tiles.render_tile(scene, k, 4) for k in range(4)]
    bounds = [(t.block.first, t.block.stop) for t in parts]
    assert bounds[0][0] == 0 and bounds[-1][1] == n_pix
    assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:]))
    # Tile edges fall on the renderer's chunk grid.
    grid = {a for a, _ in renderer.chunk_ranges(n_pix, 2, 2)} | {n_pix}
    assert all(a in grid and b in grid for a, b in bounds)
    # The same tile traced again (from the cached frame, other thread count) is the same bytes.
    again = tiles.render_tile(scene, 2, 4, threads=2)
    assert again.block.layers["diffuse"].tobytes() == parts[2].block.layers["diffuse"].tobytes()
    assert again.seconds["bvh"] == 0.0  # came from the per-process frame cache


def test_tiles_in_any_order_and_misfit_tiles_are_refused(small_chunks):
    scene = load_scene("spheres").with_overrides(width=48, height=36)
    parts = [tiles.render_tile(scene, k, 3) for k in range(3)]
    whole = render(scene)
    assert_same_render(whole, tiles.assemble(scene, parts[::-1]))
    with pytest.raises(ValueError, match="exactly once"):
        tiles.assemble(scene, parts[:2])
    with pytest.raises(ValueError, match="exactly once"):
        tiles.assemble(scene, parts + parts[:1])
    other = scene.with_overrides(seed=7)
    with pytest.raises(ValueError, match="another scene"):
        tiles.assemble(other, parts)
    with pytest.raises(ValueError, match="another scene"):
        tiles.assemble(scene, parts, local_only=True)


def test_default_grid_splits_a_large_render_and_tile_count_never_exceeds_chunks():
    big = load_scene("cornell").with_overrides(width=1920, height=1080, spp=16, area_samples=64)
    assert tiles.tile_count(big) > 8
    small = load_scene("spheres").with_overrides(width=48, height=36)
    assert tiles.tile_count(small) == 1
    # The estimate is capped by the coarsest grid, so no tile is empty at the default chunk sizes.
    mid = load_scene("spheres").with_overrides(width=256, height=256, spp=4)
    count = tiles.tile_count(mid, tile_work=1)
    grid = renderer.chunk_ranges(256 * 256, 4, 2)
    assert 1 < count <= len(grid)
    assert all(a < b for a, b in (tiles.tile_chunks(len(grid), k, count) for k in range(count)))


def test_frame_key_tracks_every_setting():
    scene = load_scene("cornell").with_overrides(width=48, height=36)
    key = tiles.frame_key(scene)
    assert key == tiles.frame_key(load_scene("cornell").with_overrides(width=48, height=36))
    for changed in (scene.with_overrides(spp=2), scene.with_overrides(area_samples=3),
                    scene.with_overrides(shadows=False), dataclasses.replace(scene, ambient=(0.1, 0.1, 0.1))):
        assert tiles.frame_key(changed) != key
    assert tiles.frame_key(scene, local_only=True) != key
