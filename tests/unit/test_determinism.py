"""Determinism: the same scene and settings give bit-identical EXRs across runs and thread counts.

The pixels of every layer are compared bit for bit, and then the whole files: the EXR header
keeps the plan and the ray counts but not what measures the run (wall-clock seconds, thread
count), so the files themselves are byte-identical.
"""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.raytrace import render
from shadecheck.scenes.loader import load_scene
from shadecheck.shading.image_io import read_exr
from tests.hard_support import RASTER_ENGINES, raster_render

LAYERS = ("beauty", "ambient", "diffuse", "specular", "alpha")

# Scenes that exercise every random stream and every parallel path: jittered primary rays
# (spp > 1), area-light samples with both estimators, shadow rays, 1,000 lights, meshes.
CASES = {
    "spheres spp 3": ("spheres", dict(width=40, height=30, spp=3)),
    "cornell area light": ("cornell", dict(width=32, height=32, spp=2, area_samples=8)),
    "cornell analytic": ("cornell", dict(width=32, height=32, area_estimator="analytic")),
    "torus mesh": ("torus", dict(width=40, height=30)),
    "many lights": ("hard/many_lights", dict(width=24, height=18)),
    "edge-on area": ("hard/edge_on_area", dict(area_samples=4)),
}


@pytest.mark.parametrize("case", CASES)
def test_bit_identical_across_runs_and_thread_counts(case, tmp_path, monkeypatch):
    import shadecheck.raytrace.renderer as raytrace_renderer

    # Small chunks, so that even these tiny images are split over many chunks and threads.
    monkeypatch.setattr(raytrace_renderer, "MAX_CHUNK_RAYS", 128)
    monkeypatch.setattr(raytrace_renderer, "MIN_CHUNK_RAYS", 32)
    name, overrides = CASES[case]
    scene = load_scene(name).with_overrides(**overrides)
    runs = {threads: render(scene, threads=threads) for threads in (1, 2, 4)}
    runs["again"] = render(scene, threads=4)
    assert runs[1].stats["chunks"] >= 4
    files = {}
    for key, result in runs.items():
        files[key] = tmp_path / f"{key}.exr"
        result.save(files[key])
    reference_image, reference_meta = read_exr(files[1])
    assert reference_image.beauty.max() > 0
    for key in (2, 4, "again"):
        image, meta = read_exr(files[key])
        for layer in LAYERS:
            a, b = reference_image.layer(layer), image.layer(layer)
            assert a.tobytes() == b.tobytes(), f"{case}: layer {layer} differs between threads=1 and {key}"
        assert meta == reference_meta
        assert "seconds" not in meta["stats"] and meta["stats"]["shadow_rays"] == runs[1].stats["shadow_rays"]
    blobs = {key: path.read_bytes() for key, path in files.items()}
    assert len(set(blobs.values())) == 1


def test_chunk_size_does_not_change_any_pixel(monkeypatch):
    """Chunk size changes which pixels share a batch; it must not change any pixel."""
    import shadecheck.raytrace.renderer as raytrace_renderer

    scene = load_scene("cornell").with_overrides(width=24, height=24, spp=2, area_samples=4)
    default = render(scene, threads=2).image
    monkeypatch.setattr(raytrace_renderer, "MAX_CHUNK_RAYS", 96)
    monkeypatch.setattr(raytrace_renderer, "MIN_CHUNK_RAYS", 16)
    small = render(scene, threads=2).image
    for layer in LAYERS:
        assert default.layer(layer).tobytes() == small.layer(layer).tobytes()


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_rasterizers_are_deterministic_across_runs(engine):
    scene = load_scene("spheres").with_overrides(width=40, height=30)
    a = raster_render(engine, scene).image
    b = raster_render(engine, scene).image
    for layer in LAYERS:
        assert np.array_equal(a.layer(layer), b.layer(layer)), layer
