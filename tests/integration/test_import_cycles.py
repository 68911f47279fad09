"""No import cycles: every module pair of shadecheck, imports inside functions included (grimp).

A ``layers`` contract (pyproject.toml, checked in tests/integration/test_packaging.py) forbids imports that
point up between layers, but not a cycle inside one layer or one room; this test finds those.
"""

from __future__ import annotations

import shutil

import pytest

from tests.import_cycles import ROOT, cycles, describe, import_graph, package_dirs

pytestmark = pytest.mark.subprocess  # grimp builds the graph in a fresh interpreter


def test_no_module_imports_itself_through_others(tmp_path):
    graph = import_graph(ROOT, tmp_path)
    assert "shadecheck.validation.parallel.distributed" in graph and len(graph) > 50, sorted(graph)[:10]
    found = cycles(graph)
    assert not found, "import cycles (move what both need to the lower module):\n" + "\n".join(
        describe(graph, c) for c in found)


@pytest.mark.parametrize("module, planted, cycle", [
    # a function-level import (the kind a layers contract does not see) closing a loop in one package
    ("shading/illumination.py", "def _planted():\n    from shadecheck.shading import lights\n",
     {"shadecheck.shading.illumination", "shadecheck.shading.lights"}),
    # one of the three cycles this test was written for, put back
    ("validation/parallel/render_jobs.py",
     "def _planted():\n    from shadecheck.validation.parallel.references import fill_references\n",
     {"shadecheck.validation.parallel.render_jobs", "shadecheck.validation.parallel.references"}),
])
def test_a_planted_cycle_is_found(tmp_path, module, planted, cycle):
    src = tmp_path / "src"
    for folder in set(package_dirs().values()):
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", src / "pyproject.toml")
    path = src / module
    path.write_text(path.read_text() + "\n\n" + planted)
    graph = import_graph(src, tmp_path)
    found = cycles(graph)
    assert [c for c in found if cycle <= set(c)], found
