"""The reference store: reuse only a matching key, say why a file is stale, write atomically."""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.shading.image_io import read_exr_metadata, write_exr
from shadecheck.validation.engines import render_with
from shadecheck.validation.suite.store import ReferenceStore, reference_key

SCENE = """
name = "pair"
[camera]
position = [0, 1, 4]
look_at = [0, 0.3, 0]
width = 40
height = 30
[ambient]
intensity = 0.1
[materials.m]
ka = 0.3
kd = 0.6
[[objects]]
shape = "plane"
size = [4, 4]
material = "m"
[[objects]]
shape = "sphere"
radius = 0.4
subdivisions = 2
translate = [0, 0.4, 0]
material = "m"
[[lights]]
type = "point"
position = [1, 3, 1]
intensity = 0.8
"""


def must_not_render(scene, **kwargs):
    raise AssertionError("a current reference must be reused, not rendered")


class Counting:
    """A render function that counts its calls (the ray tracer underneath)."""

    def __init__(self):
        self.calls = []

    def __call__(self, scene, *, local_only, shading=None, threads=None, progress=None):
        self.calls.append(local_only)
        return render_with("raytrace", scene, local_only=local_only, shading=shading, threads=threads)


@pytest.fixture
def scene(scene_from_toml):
    return scene_from_toml(SCENE, "pair.toml")


def test_missing_reference_is_rendered_and_stored_then_reused(scene, tmp_path):
    store = ReferenceStore(tmp_path / "refs")
    assert store.status(scene, "local").state == "missing"
    render = Counting()
    image, record = store.get(scene, "local", render=render)
    assert render.calls == [True]  # local: no shadow rays
    assert record.state == "missing" and record.stored and "missing, rendered" in record.message
    path = store.path_for(scene, "local")
    assert path.parent.name == "pair" and path.name.startswith("local-") and path.is_file()
    meta = read_exr_metadata(path)
    assert meta["scene_hash"] == scene.source_hash and meta["engine"] == "raytrace"
    assert meta["settings"]["shadows"] == [False] and meta["store"]["variant"] == "local"

    again, record = store.get(scene, "local", render=must_not_render)
    assert record.state == "current" and not record.stored and "reused" in record.message
    np.testing.assert_array_equal(again.beauty, image.beauty)
    np.testing.assert_array_equal(again.diffuse, image.diffuse)
    # the shadowed variant is a different key and file
    assert store.status(scene, "shadows").state == "missing"
    assert store.path_for(scene, "shadows") != path


def test_changed_scene_is_stale_re_rendered_and_only_update_rewrites_it(scene, scene_from_toml, tmp_path):
    store = ReferenceStore(tmp_path)
    store.get(scene, "local")
    path = store.path_for(scene, "local")
    before = path.read_bytes()
    brighter = scene_from_toml(SCENE.replace("intensity = 0.8", "intensity = 1.2"), "pair.toml")
    assert store.path_for(brighter, "local") == path  # same name and settings: same place
    status = store.status(brighter, "local")
    assert status.state == "stale" and "scene file or its meshes changed" in status.reason

    render = Counting()
    image, record = store.get(brighter, "local", render=render)
    assert render.calls == [True] and record.state == "stale" and not record.stored
    assert "STALE" in record.message and "--update" in record.message and "left alone" in record.message
    assert path.read_bytes() == before  # without --update the stored file is not touched
    # the image used is the fresh one, never the mismatching stored file
    fresh = render_with("raytrace", brighter, local_only=True).image
    np.testing.assert_array_equal(image.beauty, fresh.beauty)

    image, record = store.get(brighter, "local", update=True)
    assert record.stored and "rewritten" in record.message
    assert store.status(brighter, "local").state == "current"
    assert store.status(scene, "local").state == "stale"


def test_other_settings_are_another_reference_not_a_stale_one(scene, tmp_path):
    store = ReferenceStore(tmp_path)
    store.get(scene, "local")
    small = scene.with_overrides(width=20, height=15)
    assert store.path_for(small, "local") != store.path_for(scene, "local")
    image, record = store.get(small, "local")
    assert record.state == "missing" and image.beauty.shape == (15, 20, 3)
    assert store.status(scene, "local").state == "current"


def test_a_file_whose_header_key_does_not_match_is_never_used(scene, tmp_path):
    store = ReferenceStore(tmp_path)
    image, _ = store.get(scene, "local")
    path = store.path_for(scene, "local")
    key = reference_key(scene, "local")
    forged = {"scene_hash": key["scene_hash"], "engine": "raster",
              "settings": {**key["settings"], "spp": 4}}
    write_exr(path, image, forged)
    status = store.status(scene, "local")
    assert status.state == "stale"
    assert "engine 'raster' ≠ 'raytrace'" in status.reason and "settings changed: spp 4 → 1" in status.reason
    _, record = store.get(scene, "local", update=True)
    assert record.stored and store.status(scene, "local").state == "current"


def test_an_unreadable_file_is_damaged_and_replaced_without_update(scene, tmp_path):
    store = ReferenceStore(tmp_path)
    path = store.path_for(scene, "local")
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not an EXR at all")
    status = store.status(scene, "local")
    assert status.state == "damaged" and "unreadable header" in status.reason
    image, record = store.get(scene, "local")  # no update=True: a damaged file is rewritten anyway
    assert record.stored and image.beauty.shape == (30, 40, 3) and "DAMAGED" in record.message
    assert store.status(scene, "local").state == "current"


def test_read_only_store_and_unhashed_scenes(scene, tmp_path):
    from dataclasses import replace

    store = ReferenceStore(tmp_path)
    _, record = store.get(scene, "local", write=False)
    assert not record.stored and "for this run (not stored)" in record.message
    assert not any(tmp_path.rglob("*.exr"))
    unhashed = replace(scene, source_hash="")
    _, record = store.get(unhashed, "local")
    assert record.state == "stale" and "no source hash" in record.reason and not record.stored


def test_writes_are_atomic(scene, scene_from_toml, tmp_path):
    store = ReferenceStore(tmp_path)
    store.get(scene, "local")
    path = store.path_for(scene, "local")
    before = path.read_bytes()
    brighter = scene_from_toml(SCENE.replace("intensity = 0.8", "intensity = 1.2"), "pair.toml")

    def broken(scene, *, local_only, **kwargs):
        result = render_with("raytrace", scene, local_only=local_only)
        result.image.alpha = result.image.alpha[:, :3]  # the EXR writer fails half-way
        return result

    with pytest.raises(Exception):
        store.get(brighter, "local", update=True, render=broken)
    assert path.read_bytes() == before  # the old reference survives the failed rewrite
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temporary file left


def test_unknown_variant(scene, tmp_path):
    with pytest.raises(ValueError, match="unknown reference variant 'blurry'"):
        ReferenceStore(tmp_path).get(scene, "blurry")


def test_a_reference_from_another_renderer_version_is_never_reused(tmp_path, monkeypatch):
    import shadecheck.raytrace.renderer as raytrace_renderer
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.suite.store import ReferenceStore

    scene = load_scene("lowpoly").with_overrides(width=16, height=16)
    store = ReferenceStore(tmp_path)
    _, first = store.get(scene, "local")
    assert first.state == "missing" and first.stored
    assert store.status(scene, "local").state == "current"
    monkeypatch.setattr(raytrace_renderer, "RENDERER_VERSION", raytrace_renderer.RENDERER_VERSION + 1)
    status = store.status(scene, "local")
    assert status.state == "missing" and str(status.path) != first.path
    _, again = store.get(scene, "local")
    assert again.state == "missing" and again.metadata["settings"]["renderer_version"] == first.metadata["settings"]["renderer_version"] + 1
