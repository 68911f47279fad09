"""The export's ``pipelines.threejs`` section (validation/interop/threejs/mapping.py): the scene's values as
three.js parameters — the identity where three.js has the parameter, one-term attenuations folded into
the intensity, and what three.js cannot express listed with the reason. No browser needed."""

from __future__ import annotations

import json

import numpy as np

from shadecheck.scenes.loader import loads_scene
from shadecheck.validation.interop.threejs.mapping import threejs_pipeline
from tests.support import scene_text, with_profile, with_range

PLANE = scene_text("threejs_plane")
FOG = scene_text("fog_linear")


def test_mapping_is_the_identity_where_threejs_has_the_parameter():
    scene = loads_scene(PLANE + FOG, source="plane.toml")
    section = threejs_pipeline(scene, 0.5, 20.0)
    sun, lamp = section["lights"]
    assert sun["class"] == "DirectionalLight" and lamp["class"] == "PointLight"
    assert np.allclose(np.multiply(sun["parameters"]["color"], sun["parameters"]["intensity"]), [0.7, 0.6, 0.5])
    assert lamp["parameters"]["decay"] == 2 and lamp["parameters"]["distance"] == 0.0
    assert np.allclose(np.multiply(lamp["parameters"]["color"], lamp["parameters"]["intensity"]), [1.0, 0.9, 0.8])
    mat = section["materials"]["m"]["parameters"]
    assert mat["color"] == [0.6, 0.5, 0.4] and mat["specular"] == [0.5, 0.4, 0.3] and mat["shininess"] == 20.0
    assert mat["emissive"] == [0.0, 0.0, 0.0]
    assert np.allclose(np.multiply(section["ambient"]["parameters"]["color"], section["ambient"]["parameters"]["intensity"]),
                       [0.1, 0.12, 0.15])
    assert section["fog"]["class"] == "Fog" and section["fog"]["parameters"]["near"] == 2.5
    assert section["camera"]["parameters"]["near"] == 0.5 and section["unsupported"] == []
    assert {m["material"] for m in section["modes"].values()} == {"MeshPhongMaterial", "MeshGouraudMaterial"}
    assert section["modes"]["flat"]["flatShading"] is True
    for entry in [sun, lamp, section["materials"]["m"], section["ambient"], section["fog"], section["camera"]]:
        assert set(entry["parameters"]) <= set(entry["explain"]), "every parameter has its line of explanation"
    assert "ka" in section["materials"]["m"]["explain"]


def test_mapping_folds_one_term_attenuations_and_refuses_the_rest():
    base = PLANE.replace('attenuation = "quadratic"', "attenuation = ATT")
    for att, decay, scale in (("[2.0, 0.0, 0.0]", 0, 0.5), ("[0.0, 4.0, 0.0]", 1, 0.25), ("[0.0, 0.0, 0.5]", 2, 2.0)):
        lamp = threejs_pipeline(loads_scene(base.replace("ATT", att), source="a.toml"), 0.5, 20)["lights"][1]
        assert lamp["parameters"]["decay"] == decay
        assert np.allclose(np.multiply(lamp["parameters"]["color"], lamp["parameters"]["intensity"]),
                           np.multiply([1.0, 0.9, 0.8], scale))
    section = threejs_pipeline(loads_scene(base.replace("ATT", "[1.0, 0.1, 0.0]"), source="a.toml"), 0.5, 20)
    assert "one term" in section["unsupported"][0]
    ranged = with_range(loads_scene(PLANE, source="r.toml"), 1, 2.5)
    assert threejs_pipeline(ranged, 0.5, 20)["lights"][1]["parameters"]["distance"] == 2.5


def test_mapping_refuses_what_threejs_cannot_express():
    scene = loads_scene(PLANE + FOG.replace('mode = "linear"\nnear = 2.5\nfar = 5.0', 'mode = "exponential"\ndensity = 0.2')
                        + '[[lights]]\ntype = "area"\ncorner = [0, 2, 0]\nedge1 = [1, 0, 0]\nedge2 = [0, 0, 1]\n'
                          'radiance = 1\n', source="x.toml")
    reasons = " ".join(threejs_pipeline(scene, 0.5, 20)["unsupported"])
    assert "Lambertian emitter" in reasons and "e^(−density·d)" in reasons
    lambert = threejs_pipeline(with_profile(loads_scene(PLANE, source="l.toml"), "threejs-lambert"), 0.5, 20)
    assert lambert["modes"]["phong"]["material"] == "MeshLambertMaterial" and "unsupported" in lambert["modes"]["gouraud"]


def test_export_writes_the_threejs_section(tmp_path):
    from shadecheck.validation.interop.export import export

    path = export(loads_scene(PLANE, source="plane.toml"), tmp_path / "out")
    section = json.loads(path.read_text())["pipelines"]["threejs"]
    assert section["three"] == "0.171.0" and section["lights"][1]["class"] == "PointLight"


def test_every_parameter_is_explained_and_every_colour_says_how_to_set_it():
    # The recipe a user follows literally (issue 29): no parameter without its line, every colour linear
    # sRGB set with setRGB(…, LinearSRGBColorSpace) (three's Color.set ignores a plain array), and the
    # materials' fog flag stated (MeshGouraudMaterial is constructed with fog = false).
    fogged = threejs_pipeline(loads_scene(PLANE + FOG, source="plane.toml"), 0.5, 20.0)
    clear = threejs_pipeline(loads_scene(PLANE, source="plane.toml"), 0.5, 20.0)
    entries = [*fogged["lights"], *fogged["materials"].values(), fogged["ambient"], fogged["fog"], fogged["camera"],
               fogged["renderer"], fogged["meshes"]]
    for entry in entries:
        assert set(entry["parameters"]) <= set(entry["explain"])
        for key, value in entry["parameters"].items():
            if key in ("color", "specular", "emissive", "clearColor"):
                assert "setRGB(r, g, b, THREE.LinearSRGBColorSpace)" in entry["explain"][key], key
    for mode in fogged["modes"].values():
        assert set(mode) - {"explain"} <= set(mode["explain"])
    assert fogged["materials"]["m"]["parameters"]["fog"] is True
    assert clear["materials"]["m"]["parameters"]["fog"] is False
    assert "MeshGouraudMaterial is constructed with fog = false" in clear["materials"]["m"]["explain"]["fog"]
    target = fogged["renderer"]["parameters"]["renderTarget"]
    assert (target["width"], target["height"], target["type"]) == (96, 72, "FloatType")
