"""Import cycles between the modules of ``shadecheck``, found with grimp.

grimp reads every ``import`` statement of every module — those inside functions included, which
is where a cycle hides from a ``layers`` contract — into a graph; a cycle is a strongly
connected component of more than one module (or a module importing itself).

The checkout maps ``shadecheck.scenes`` onto ``scenes/`` and so on (pyproject's package-dir), which
grimp cannot follow through the editable install, so the sources are first laid out as the wheel
installs them, and grimp runs in a child process that imports ``shadecheck`` from that copy.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, sys
import grimp
graph = grimp.build_graph("shadecheck", include_external_packages=False)
edges = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
json.dump(edges, sys.stdout)
"""


def package_dirs(root: Path = ROOT) -> dict[str, str]:
    return tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]


def stage(root: Path, dest: Path) -> Path:
    """Copy the Python sources of ``root`` into ``dest`` laid out as installed; returns ``dest``."""
    for package, folder in package_dirs(root).items():
        target = dest.joinpath(*package.split("."))
        for source in (root / folder).rglob("*.py"):
            rel = source.relative_to(root / folder)
            if "__pycache__" in rel.parts or (package == "shadecheck" and len(rel.parts) > 1):
                continue  # the root package's folder holds only its own modules
            (target / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target / rel)
    return dest


def import_graph(root: Path, work: Path) -> dict[str, list[str]]:
    """Module → the modules it imports (anywhere in its body), for the sources under ``root``."""
    site = stage(root, work / "site")
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run([sys.executable, "-c", _CHILD], cwd=work, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"grimp failed: {proc.stderr[-3000:]}")
    return json.loads(proc.stdout)


def cycles(edges: dict[str, list[str]]) -> list[list[str]]:
    """The strongly connected components with a cycle (Tarjan, iterative), each sorted, largest first."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(edges.get(start, ())))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(edges.get(child, ()))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1 or node in edges.get(node, ()):
                        found.append(sorted(component))
    return sorted(found, key=lambda c: (-len(c), c))


def describe(edges: dict[str, list[str]], component: list[str]) -> str:
    """One cycle of a component as ``a → b → … → a`` (the shortest through its first module)."""
    members = set(component)
    start = component[0]
    previous, frontier = {start: None}, [start]
    while frontier:  # breadth-first inside the component back to start
        nxt = []
        for node in frontier:
            for child in edges.get(node, ()):
                if child == start:
                    path = [node]
                    while previous[path[-1]] is not None:
                        path.append(previous[path[-1]])
                    return " → ".join([*reversed(path), start])
                if child in members and child not in previous:
                    previous[child] = node
                    nxt.append(child)
        frontier = nxt
    return " ↔ ".join(component)


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        graph = import_graph(ROOT, Path(tmp))
    found = cycles(graph)
    print(f"{len(graph)} modules, {sum(map(len, graph.values()))} imports, {len(found)} cycles")
    for component in found:
        print(" ", describe(graph, component))
