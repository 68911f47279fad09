"""Saved profiles: compare --save-profile writes a pipeline's fingerprint, and every place that takes a profile
name takes the file (--profile, [raster] profile, the API, the pytest fixture, shadecheck profiles)."""

from __future__ import annotations

import json
import os
import tomllib

import pytest

import shadecheck
from shadecheck.scenes.profile_files import SavedProfile, read_profile_file, write_profile_file
from shadecheck.validation.cli.main import main

pytest_plugins = ["pytester"]

PIPELINE = {"highlight": "blinn-phong", "flat": "fragment"}  # the "unknown" pipeline's conventions
SIZE = ("--width", 64, "--height", 48)


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def scene():
    return shadecheck.load_scene("spheres", width=64, height=48)


def png(path, conventions, mode):
    """A header-less 8-bit image of the numpy rasterizer under ``conventions`` (nothing states them)."""
    from PIL import Image

    from shadecheck.shading.image_io import srgb_encode

    import numpy as np

    beauty = shadecheck.render(scene().with_overrides(raster=conventions), engine="raster", shading=mode).image.beauty
    Image.fromarray(np.round(srgb_encode(np.clip(beauty, 0, 1)) * 255).astype(np.uint8)).save(path)
    return path


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """The fingerprint of a flat image of PIPELINE, saved by compare --identify --save-profile."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("saved")
    image = png(folder / "flat.png", PIPELINE, "flat")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in ("compare", image, "spheres", *SIZE, "--shading", "flat", "--store",
                                      folder / "store", "--identify", "--save-profile", folder / "mine.toml")])
    return folder, code, out.getvalue(), err.getvalue()


def test_save_profile_writes_the_fingerprint_with_its_evidence(saved):
    folder, code, out, err = saved
    assert code == 1  # the image fails as stated; its fingerprint passes
    assert "fingerprint: " in out and "judge it with: shadecheck compare" in out
    assert f"saved the profile {folder / 'mine.toml'}" in err
    doc = tomllib.loads((folder / "mine.toml").read_text())
    assert doc["profile"]["name"] == "mine" and doc["profile"]["base"] == "textbook"
    assert doc["conventions"] == PIPELINE
    (evidence,) = doc["evidence"]
    assert evidence["image"].endswith("flat.png") and evidence["scene"] == "spheres"
    assert evidence["shading"] == "flat" and evidence["max_error"] <= 1e-4
    assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []  # no temporary left


def test_the_saved_profile_passes_the_pipelines_other_mode_and_fails_a_planted_mistake(saved, capsys):
    folder = saved[0]
    phong = png(folder / "phong.png", PIPELINE, "phong")
    code, out, _ = cli(capsys, "compare", phong, "spheres", *SIZE, "--shading", "phong", "--store", folder / "store",
                       "--profile", folder / "mine.toml")
    assert code == 0 and out.startswith("PASS")
    # Another scene of the same pipeline.
    from PIL import Image

    import numpy as np

    from shadecheck.shading.image_io import srgb_encode

    other = shadecheck.load_scene("lowpoly", width=64, height=48).with_overrides(raster=PIPELINE)
    beauty = shadecheck.render(other, engine="raster", shading="flat").image.beauty
    Image.fromarray(np.round(srgb_encode(np.clip(beauty, 0, 1)) * 255).astype(np.uint8)).save(folder / "low.png")
    code, out, _ = cli(capsys, "compare", folder / "low.png", "lowpoly", *SIZE, "--shading", "flat", "--store",
                       folder / "store", "--profile", folder / "mine.toml")
    assert code == 0 and out.startswith("PASS")
    # The same pipeline but with the scene's highlight (a planted mistake): the saved profile fails it.
    wrong = png(folder / "wrong.png", {"flat": "fragment"}, "phong")
    code, out, _ = cli(capsys, "compare", wrong, "spheres", *SIZE, "--shading", "phong", "--store", folder / "store",
                       "--profile", folder / "mine.toml", "--no-identify")
    assert code == 1 and out.startswith("FAIL")


def test_a_profile_file_is_taken_by_the_scene_file_the_api_and_shadecheck_profiles(saved, tmp_path, capsys):
    folder = saved[0]
    wanted = {**shadecheck.load_scene("spheres").raster.values(), **PIPELINE}
    # The API.
    assert shadecheck.load_scene("spheres", profile=str(folder / "mine.toml")).raster.values() == wanted
    # [raster] profile = "FILE.toml", relative to the scene file (not to the working folder).
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "mine.toml").write_bytes((folder / "mine.toml").read_bytes())
    text = open(shadecheck.load_scene("spheres").path, encoding="utf-8").read()
    assert "[raster]" not in text
    (tmp_path / "scene.toml").write_text(text + '\n[raster]\nprofile = "profiles/mine.toml"\ninterpolation = "screen"\n')
    loaded = shadecheck.load_scene(tmp_path / "scene.toml")
    assert loaded.raster.values() == {**wanted, "interpolation": "screen"}
    # shadecheck profiles FILE.toml
    code, out, _ = cli(capsys, "profiles", folder / "mine.toml")
    assert code == 0 and out.startswith("mine: ") and "on the textbook profile" in out and "evidence: " in out
    assert "highlight" in out and "set by the fingerprint" in out
    code, out, _ = cli(capsys, "profiles", folder / "mine.toml", "--json")
    row = json.loads(out)["mine"]
    assert row["base"] == "textbook" and row["conventions"]["flat"]["value"] == "fragment" and row["evidence"]


def test_the_pytest_fixture_takes_a_profile_file(saved, pytester, tmp_path):
    folder = saved[0]
    pytester.makepyfile(test_saved=f"""
        import shadecheck

        def test_saved(shadecheck_compare):
            scene = shadecheck.load_scene("spheres", width=64, height=48)
            result = shadecheck.render(scene.with_overrides(raster={PIPELINE!r}), engine="raster", shading="phong")
            shadecheck_compare(result.image, reference=scene, shading="phong", profile={str(folder / 'mine.toml')!r})

        def test_bad(shadecheck_compare):
            scene = shadecheck.load_scene("spheres", width=64, height=48)
            shadecheck_compare(scene, reference=scene, profile="missing-file.toml")
    """)
    run = pytester.runpytest("-q", "-p", "no:cacheprovider", "--shadecheck-store", str(tmp_path / "s"))
    run.assert_outcomes(passed=1, failed=1)
    assert "missing-file.toml: cannot read the profile file" in run.stdout.str()


DAMAGED = {
    "bad-toml": ("[profile\nname = 1", ": invalid TOML"),
    "unknown-convention": ('[profile]\nname = "x"\n[conventions]\nglossiness = "high"\n',
                           ": conventions.glossiness: unknown field"),
    "bad-value": ('[profile]\nname = "x"\n[conventions]\nflat = "sideways"\n',
                  ": conventions.flat: expected one of 'centroid', 'provoking', 'fragment', got 'sideways'"),
    "bad-integer": ('[profile]\nname = "x"\n[conventions]\nsubpixel_bits = 99\n',
                    ": conventions.subpixel_bits: expected an integer from 0 to 16"),
    "name-type": ("[profile]\nname = 3\n", ": profile.name: expected a non-empty string, got 3"),
    "base": ('[profile]\nname = "x"\nbase = "unreal"\n', ": profile.base: unknown profile 'unreal'"),
    "table-type": ('conventions = 1\n[profile]\nname = "x"\n', ": conventions: expected a table, got int"),
    "evidence-type": ('[profile]\nname = "x"\n[[evidence]]\nmax_error = "small"\n',
                      ": evidence[0].max_error: expected a number ≥ 0, got 'small'"),
    "no-profile-table": ('[conventions]\nflat = "fragment"\n', ": profile: missing (expected a table)"),
}


@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_a_damaged_profile_file_is_one_line_naming_the_file_and_field(case, tmp_path, capsys):
    text, expected = DAMAGED[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    for args in (("profiles", path), ("render", "spheres", "-o", tmp_path / "x.exr", *SIZE, "--profile", path)):
        code, out, err = cli(capsys, *args)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, (args, err)
        assert err.startswith(f"shadecheck: {path}{expected}"), err
    assert not (tmp_path / "x.exr").exists()
    # In a scene file's [raster] table the line names the profile file too.
    text = open(shadecheck.load_scene("spheres").path, encoding="utf-8").read()
    (tmp_path / "scene.toml").write_text(text + f'\n[raster]\nprofile = "{case}.toml"\n')
    with pytest.raises(shadecheck.SceneError, match="^" + str(path).replace(".", r"\.")):
        shadecheck.load_scene(tmp_path / "scene.toml")


def test_the_profile_file_is_written_atomically_and_never_over_a_users_file(tmp_path, monkeypatch, capsys):
    profile = SavedProfile("p", "d", "threejs-phong", {"clamp": "vertex"}, [{"image": "a.png", "max_error": 0.0}])
    path = write_profile_file(tmp_path / "p.toml", profile)
    back = read_profile_file(path)
    assert (back.name, back.base, back.conventions, back.evidence) == ("p", "threejs-phong", {"clamp": "vertex"},
                                                                       [{"image": "a.png", "max_error": 0.0}])
    before = path.read_bytes()

    def broken(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError):
        write_profile_file(path, SavedProfile("q", "d", "textbook", {}))
    monkeypatch.undo()
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["p.toml"]
    # A file that is not a profile is never replaced; a name that is not .toml is refused: before comparing.
    notes = tmp_path / "notes.toml"
    notes.write_text("my notes = [\n")
    for target, reason in ((notes, "exists and is not a profile file"), (tmp_path / "p.txt", "ending in .toml"),
                           (tmp_path / "nowhere" / "p.toml", "no such folder")):
        code, out, err = cli(capsys, "compare", "missing.png", "spheres", "--save-profile", target)
        assert code == 2 and f"--save-profile: {target}" in err and reason in err, err
    assert notes.read_text() == "my notes = [\n"


def test_save_profile_refuses_to_pick_among_exact_ties_that_hold_no_profile(tmp_path, capsys):
    # No clamp, judged as clamping per vertex: in an 8-bit file clamp = none and clamp = fragment are the same
    # image (the file clamps at 1), so the images cannot tell them apart, and no profile matches: nothing to save.
    from tests.support import SCENES

    scene_path = SCENES / "separate_specular.toml"
    small = ("--width", 48, "--height", 36)
    image = tmp_path / "none.png"
    code, _, err = cli(capsys, "render", scene_path, "--engine", "raster", "--shading", "gouraud", *small,
                       "-o", image)
    assert code == 0, err
    code, out, err = cli(capsys, "compare", image, scene_path, *small, "--shading", "gouraud", "--clamp", "vertex",
                         "--store", tmp_path / "store", "--identify", "--save-profile", tmp_path / "tie.toml")
    assert code == 1 and "undetermined: these images do not tell apart clamp = none; clamp = fragment" in out, out
    assert "none is advised over the others" in out
    assert "not saved: the images do not tell apart clamp = none; clamp = fragment" in err, err
    assert not (tmp_path / "tie.toml").exists()
