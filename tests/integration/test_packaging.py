"""One import root: the wheel installs ``shadecheck`` and nothing else, with every module and data
file, and its imports keep the layers stated in pyproject.toml (import-linter)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from tests.support import ROOT

pytestmark = pytest.mark.subprocess

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIRS = PYPROJECT["tool"]["setuptools"]["package-dir"]  # "shadecheck.x" → folder


def _copy_sources(dest: Path) -> None:
    """The files a build reads (so it never writes build/ or *.egg-info into the checkout)."""
    for folder in set(PACKAGE_DIRS.values()):
        shutil.copytree(ROOT / folder, dest / folder, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, dest / name)


def build_wheel(src: Path, out: Path) -> Path:
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                           "-w", str(out), str(src)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (wheel,) = out.glob("shadecheck-*.whl")
    return wheel


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The built wheel, unpacked as a site directory."""
    base = tmp_path_factory.mktemp("wheel")
    _copy_sources(base / "src")
    wheel = build_wheel(base / "src", base / "dist")
    site = base / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
    return site


def run_in(site: Path, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """Run a command that imports shadecheck from ``site`` first (ahead of the editable checkout)."""
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)


def test_the_wheel_installs_one_top_level_name(installed):
    tops = {p.name for p in installed.iterdir()}
    assert tops == {"shadecheck", "shadecheck-0.1.0.dist-info"}, tops
    entry_points = (installed / "shadecheck-0.1.0.dist-info" / "entry_points.txt").read_text()
    assert "shadecheck = shadecheck.validation.cli.main:main" in entry_points
    assert "shadecheck = shadecheck.validation.pytest_plugin" in entry_points


def test_every_module_and_data_file_is_in_the_wheel(installed):
    """Each source module and data file of the checkout is installed (a subpackage missing from
    pyproject's list would leave, say, a subcommand out of normal installs)."""
    missing = []
    for package, folder in PACKAGE_DIRS.items():
        if package == "shadecheck":
            continue
        for f in (ROOT / folder).rglob("*"):
            if f.is_file() and "__pycache__" not in f.parts:
                rel = Path(*package.split(".")) / f.relative_to(ROOT / folder)
                if not (installed / rel).is_file():
                    missing.append(str(rel))
    assert not missing, missing


def test_the_installed_copy_runs_from_anywhere(installed, tmp_path):
    code = ("import shadecheck, shadecheck.validation.cli.main as m; "
            "assert shadecheck.__file__.startswith(%r), shadecheck.__file__; "
            "raise SystemExit(m.main(['render', 'lowpoly', '--width', '16', '--height', '12', '-o', 'x.png']))"
            % str(installed))
    proc = run_in(installed, [sys.executable, "-c", code], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "x.png").is_file()


def lint(site: Path, cwd: Path) -> subprocess.CompletedProcess:
    linter = Path(sys.executable).with_name("lint-imports")
    return run_in(site, [str(linter), "--no-cache", "--no-logo", str(ROOT / "pyproject.toml")], cwd)


def test_imports_keep_the_layers(installed, tmp_path):
    proc = lint(installed, tmp_path)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "3 kept, 0 broken" in proc.stdout


@pytest.mark.parametrize("module, upward", [
    ("shading/camera.py", "from shadecheck.validation.comparison import metrics  # planted"),
    ("validation/comparison/metrics.py", "from shadecheck.validation.cli import options  # planted"),
    ("raytrace/offset.py", "from shadecheck.raster import zbuffer  # planted"),
    # The front ends go through the public API: a CLI module reaching into the suite breaks that contract.
    ("validation/cli/render.py", "from shadecheck.validation.suite import runner  # planted"),
    ("validation/pytest_plugin.py", "from shadecheck.shading import image_io  # planted"),
])
def test_an_import_against_the_layers_fails_the_contract(tmp_path, module, upward):
    """The contract can fail: one planted import that points up (or across) breaks it."""
    src = tmp_path / "src"
    _copy_sources(src)
    path = src / module
    path.write_text(path.read_text() + f"\n{upward}\n")
    site = tmp_path / "site"
    with zipfile.ZipFile(build_wheel(src, tmp_path / "dist")) as z:
        z.extractall(site)
    proc = lint(site, tmp_path)
    assert proc.returncode == 1, proc.stdout[-3000:]
    assert "BROKEN" in proc.stdout
