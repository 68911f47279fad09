"""shadecheck installed beside a user's project whose own packages are called validation, scenes,
shading, raster and raytrace: the user's tests and the shadecheck_compare fixture both work,
with and without pytest's cache provider."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.subprocess

USER_PACKAGES = ("validation", "scenes", "shading", "raster", "raytrace")

TEST_FILE = '''
import shadecheck
from raster.rules import MODE
from validation.rules import LIMIT


def test_own_packages_import():
    from scenes.rules import NAME
    from shading.rules import MODE as SHADING_MODE
    from raytrace.rules import RAYS

    assert (LIMIT, NAME, SHADING_MODE, RAYS) == (3, "mine", "toon", 7)


def test_phong_against_the_reference(shadecheck_compare):
    scene = shadecheck.load_scene("lowpoly", width=24, height=18)
    result = shadecheck.render(scene, engine="raster", shading=MODE)
    verdict = shadecheck_compare(result, reference=scene)
    assert verdict.passed and verdict.labels["shading"] == "phong"
'''


@pytest.fixture
def project(tmp_path):
    root = tmp_path / "userproject"
    values = {"validation": "LIMIT = 3", "scenes": "NAME = 'mine'", "shading": "MODE = 'toon'",
              "raster": "MODE = 'phong'", "raytrace": "RAYS = 7"}
    for name in USER_PACKAGES:
        (root / name).mkdir(parents=True)
        (root / name / "__init__.py").write_text("")
        (root / name / "rules.py").write_text(values[name] + "\n")
    (root / "tests").mkdir()
    (root / "tests" / "test_user.py").write_text(textwrap.dedent(TEST_FILE))
    (root / "pytest.ini").write_text("[pytest]\npythonpath = .\n")
    return root


@pytest.mark.parametrize("extra", [[], ["-p", "no:cacheprovider"]], ids=["plain", "no-cacheprovider"])
def test_a_project_with_packages_of_the_same_names(project, extra):
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", *extra], cwd=project,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "2 passed" in proc.stdout
    where = "pytest's cache" if not extra else "a temporary folder (no cache provider"
    assert f"shadecheck references: " in proc.stdout and where in proc.stdout, proc.stdout[-1500:]
