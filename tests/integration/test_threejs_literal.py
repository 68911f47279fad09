"""The export's ``pipelines.threejs`` section is a recipe a user can follow literally (issue 29).

1. The engine's page (validation/interop/threejs/render.js) sets nothing the section does not name: every
   property of every material, light, camera, fog, renderer and render target it builds that differs from
   a freshly constructed default object of the same class (inspect.js, in the page) is a parameter of the
   section. (Before the section named ``fog``, the page set ``material.fog = true`` on MeshGouraudMaterial,
   whose default is false, and this failed.)
2. A minimal literal page (tests/data/threejs_literal, written from the section and docs/threejs.md alone,
   no shadecheck code) renders every built-in scene three.js can express in every mode three.js has, fog
   included (the fog scene with its lamp attenuated by the light distance, spheres under FogExp2), and each
   float image passes the project's compare under the mode's threejs profile.

One browser for the module (validation/interop/threejs/browser.py), references in one store.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest

import shadecheck
from shadecheck.scenes.loader import LIBRARY, builtin_names, loads_scene
from shadecheck.validation.interop.export import export
from shadecheck.validation.interop.threejs import browser
from shadecheck.validation.interop.threejs.engine import refusal
from shadecheck.validation.interop.threejs.mapping import modes
from tests.conftest import skip_optional
from tests.integration.test_threejs import FOG, PLANE
from tests.support import with_profile

pytestmark = pytest.mark.browser

SIZE = {"width": 64, "height": 48}
LITERAL_PAGE = Path(__file__).parents[1] / "data" / "threejs_literal" / "page.html"

# Properties three.js derives from a named parameter (three.js's own bookkeeping, not a setting):
# the camera's orientation from lookAt, a render target's viewport and scissor from its size, its
# texture's settings from the target's options, MeshGouraudMaterial's uniforms and its diffuse (= color).
DERIVED = {"camera": {"rotation": "lookAt", "quaternion": "lookAt"},
           "renderTarget": {"viewport": "width", "scissor": "width", "textures": None, "texture": None},
           "material": {"uniforms": None, "diffuse": "color"},
           "renderer": {"contextAttributes": "constructor"}}


@pytest.fixture(scope="module")
def threejs_here():
    reason = browser.missing()
    if reason is not None:
        skip_optional(f"threejs unavailable: {reason}")
    yield
    browser.close()


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return tmp_path_factory.mktemp("literal-references")


def _named(parameters: dict, path: list[str], kind: str) -> bool:
    """Whether the property ``path`` (its dotted parts) is a parameter of ``parameters`` (a section entry's)."""
    head, rest = path[0], path[1:]
    derived = DERIVED.get(kind, {})
    if head in derived:
        if derived[head] is None:  # textures.0.type → type; uniforms.diffuse.value → diffuse
            return _named(parameters, [p for p in rest if not p.isdigit()][:1] or [head], kind)
        head = derived[head]
    if head not in parameters:
        return False
    value = parameters[head]
    return not (isinstance(value, dict) and rest) or rest[0] in value


def unnamed(section: dict, mode: str, differences: list[dict]) -> list[str]:
    """The page's property differences that the section does not name."""
    out = []
    for d in differences:
        obj, path = d["object"], d["property"].split(".")
        if obj.startswith("materials."):
            entry = {**section["materials"][obj.split(".", 1)[1]]["parameters"], **section["modes"][mode]}
            ok = _named(entry, path, "material")
        elif obj.startswith("lights."):
            ok = _named(section["lights"][int(obj.split(".")[1])]["parameters"], path, "light")
        elif obj == "renderTarget":
            ok = _named(section["renderer"]["parameters"]["renderTarget"], path, obj)
        elif obj == "renderer":
            ok = _named(section["renderer"]["parameters"], path, obj)
        else:  # ambient, fog, camera
            ok = _named(section[obj]["parameters"], path, obj)
        if not ok:
            out.append(f"{obj}.{d['property']}")
    return out


EXP2 = '\n[depth_cue]\nmode = "exponential2"\ndensity = 0.12\ncolor = [0.5, 0.55, 0.6]\n'


def inspected_scenes():
    """(label, scene): both light types, both fogs, and every material class (MeshLambertMaterial too)."""
    yield "plane+Fog", loads_scene(PLANE + FOG, source="plane-fog.toml")
    yield "plane+FogExp2", loads_scene(PLANE + EXP2, source="plane-exp2.toml")
    yield "plane lambert", with_profile(loads_scene(PLANE, source="plane.toml"), "threejs-lambert")


def test_the_engine_page_sets_only_what_the_section_names(threejs_here, tmp_path):
    found = {}
    for label, scene in inspected_scenes():
        path = export(scene, tmp_path / label.replace(" ", "_").replace("+", "_"))
        section = json.loads(path.read_text())["pipelines"]["threejs"]
        for mode in [m for m, entry in section["modes"].items() if "unsupported" not in entry]:
            answer = browser.render(path.parent, mode, inspect=True)
            assert answer["differences"], "the page reported nothing: the inspection is broken"
            found[(label, mode)] = unnamed(section, mode, answer["differences"])
            if mode == "gouraud" and section["fog"]:  # the rule that was hidden: MeshGouraudMaterial's fog = false
                assert {"object": "materials.m", "property": "fog"} in answer["differences"]
    assert len(found) == 3 + 3 + 2  # every mode of each scene (threejs-lambert has no Gouraud mode)
    assert {k: v for k, v in found.items() if v} == {}


def test_the_inspection_names_what_the_section_lacks():
    # The checker itself: a property the section does not name is reported, a named one (and what three.js
    # derives from one) is not.
    section = {"materials": {"m": {"parameters": {"color": [1, 1, 1]}}}, "modes": {"phong": {"flatShading": False}},
               "camera": {"parameters": {"lookAt": [0, 0, 0]}},
               "renderer": {"parameters": {"shadowMap": {"enabled": False}, "renderTarget": {"type": "FloatType"}}}}
    diffs = [{"object": "materials.m", "property": p} for p in ("color", "fog", "uniforms.diffuse.value", "flatShading")]
    diffs += [{"object": "camera", "property": "quaternion"}, {"object": "renderer", "property": "shadowMap.type"},
              {"object": "renderTarget", "property": "textures.0.type"},
              {"object": "renderTarget", "property": "depthTexture"}]
    assert unnamed(section, "phong", diffs) == ["materials.m.fog", "renderer.shadowMap.type",
                                                "renderTarget.depthTexture"]


# ---- the minimal literal page ------------------------------------------------------------------------------

def library_cases():
    """(label, scene) for every built-in scene three.js can express, and the fog variants."""
    for name in builtin_names():
        yield name, shadecheck.load_scene(name, **SIZE)
    fog = (LIBRARY / "fog.toml").read_text()
    lamp = 'attenuation = [1.0, 0.08, 0.0]\nattenuation_distance = "viewer"'
    assert lamp in fog
    yield "fog, lamp by the light distance", loads_scene(
        fog.replace(lamp, "attenuation = [1.0, 0.0, 0.0]"), source="fog-light.toml", base=LIBRARY).with_overrides(**SIZE)
    yield "spheres+FogExp2", loads_scene((LIBRARY / "spheres.toml").read_text() + EXP2, source="spheres-exp2.toml",
                                         base=LIBRARY).with_overrides(**SIZE)


def literal_render(scene, mode: str) -> tuple[np.ndarray, int]:
    with tempfile.TemporaryDirectory(prefix="shadecheck-literal-") as tmp:
        folder = Path(tmp) / "export"
        export(scene, folder)
        answer = browser.render(folder, mode, page=LITERAL_PAGE)
    rgba = np.frombuffer(answer["pixels"], np.float32).reshape(scene.camera.height, scene.camera.width, 4)
    return np.ascontiguousarray(rgba[..., :3]), int(answer["subpixel_bits"])


def test_a_literal_page_passes_every_supported_scene_in_every_mode(threejs_here, store):
    rows, refused = {}, {}
    for label, scene in library_cases():
        for mode, entry in modes(scene).items():
            reason = refusal(scene, mode)
            if reason is not None:
                refused[(label, mode)] = reason
                continue
            beauty, bits = literal_render(scene, mode)
            judged = with_profile(scene, entry["profile"]).with_overrides(raster={"subpixel_bits": bits})
            c = shadecheck.compare(beauty, judged, shading=mode, store=store)
            rows[(label, mode)] = c
            print(f"\n{label} {mode}: {'pass' if c.passed else 'FAIL'} max {c.beauty.max_error:.2e}, "
                  f"{c.beauty.percent_over_fail:.2f} % over")
    assert {name for name, _ in refused} == {"cornell", "fog"}  # an area light; attenuation by the viewer distance
    assert {label for label, _ in rows} >= {"fog, lamp by the light distance", "spheres+FogExp2"}
    assert len(rows) == 3 * (len(builtin_names()) - 2) + 6
    failed = {k: c.summary() for k, c in rows.items() if not c.passed}
    assert failed == {}
