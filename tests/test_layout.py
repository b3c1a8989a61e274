"""The package layout (issue 12): subpackages by stage of the pipeline, imports in one direction.

Walks every module of ``src/relume`` with :mod:`ast` (imports inside functions included) and checks
that the numerical core imports no file, image, renderer, cluster or CLI library; that no part
imports one above it (:data:`MAY_IMPORT`); that no module imports itself back through others; that no
two modules share a name across subpackages (the CLI's per-command modules aside); and that every
subpackage says in its docstring what it owns and what it may import; and that README's layout
tree lists exactly the subpackages and top-level modules of ``src/relume``.
"""

from __future__ import annotations

import ast
import re
from collections import Counter
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "relume"

#: The base modules: every part may import them (and they import only each other).
BASE = {"errors", "_optional", "_startup", "sizes", "cluster"}

#: What each part of relume may import besides itself and the base modules: the pipeline's order,
#: core <- io <- scenes <- capture; core, io <- lighting; capture, scenes <- evaluation; all <- cli.
#: ``relume/__init__.py`` (the public API) imports from all of them.
MAY_IMPORT = {
    "core": set(),
    "io": {"core"},
    "scenes": {"core", "io"},
    "capture": {"core", "io", "scenes"},
    "lighting": {"core", "io"},
    "viewer": {"core", "io", "lighting"},
    "evaluation": {"core", "io", "scenes", "capture", "viewer"},
    "cli": {"core", "io", "scenes", "capture", "lighting", "viewer", "evaluation"},
}

#: Libraries the numerical core must not import: files, images, renderers, clusters, the CLI.
CORE_FORBIDDEN = {
    "zarr", "h5py", "OpenEXR", "Imath", "cv2", "imageio", "imageio_ffmpeg", "PIL", "pywt", "mitsuba", "drjit",
    "dask", "distributed", "matplotlib", "typer", "rich", "json", "pickle", "pathlib", "shutil", "tempfile", "io",
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def imports(name: str) -> list[tuple[str, int]]:
    """``(absolute name, line)`` of everything ``name`` imports, at module level or inside functions."""
    package = name.split(".") if is_package(name) else name.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(MODULES[name].read_text(), str(MODULES[name]))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[: len(package) - node.level + 1] + ([node.module] if node.module else [])) \
                if node.level else node.module
            out.append((base, node.lineno))
            out += [(f"{base}.{a.name}", node.lineno) for a in node.names if f"{base}.{a.name}" in MODULES]
    return out


def internal(target: str) -> str | None:
    """The relume module an imported name lives in (its longest prefix that is a module)."""
    parts = target.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in MODULES:
            return ".".join(parts[:k])
    return None


def part(name: str) -> str:
    return name.split(".")[1] if "." in name else ""


GRAPH = {m: {internal(t) for t, _ in imports(m)} - {None, m} for m in MODULES}


def test_every_module_belongs_to_a_part():
    assert {part(m) for m in MODULES if m != "relume"} <= set(MAY_IMPORT) | BASE


def test_core_imports_no_io_renderer_or_cluster_library():
    bad = [(m, t, line) for m in MODULES if part(m) == "core" for t, line in imports(m)
           if t.split(".")[0] in CORE_FORBIDDEN]
    assert not bad, f"relume.core must stay numpy/scipy only: {bad}"


@pytest.mark.parametrize("name", sorted(m for m in MODULES if m != "relume"))
def test_no_part_imports_one_above_it(name):
    here = part(name)
    allowed = BASE | {here} | MAY_IMPORT.get(here, set())
    bad = [(t, line) for t, line in imports(name) if (m := internal(t)) and (m == "relume" or part(m) not in allowed)]
    assert not bad, f"{name} may import only {sorted(allowed)}, imports {bad}"


def test_no_module_imports_itself_back():
    # Tarjan's strongly connected components over the import graph: any component of two or more
    # modules is an import loop.
    index, low, stack, on, loops = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                loops.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not loops, f"import loops: {loops}"


def test_no_two_modules_share_a_name_across_subpackages():
    leaves = [m.rsplit(".", 1)[-1] for m in MODULES
              if not is_package(m) and not m.startswith("relume.cli.commands.") and m.rsplit(".", 1)[-1] != "__main__"]
    assert [n for n, k in Counter(leaves).items() if k > 1] == []


@pytest.mark.parametrize("name", sorted(m for m in MODULES if is_package(m) and m != "relume"))
def test_every_subpackage_says_what_it_owns_and_may_import(name):
    doc = ast.get_docstring(ast.parse(MODULES[name].read_text())) or ""
    assert "May import" in doc, f"{name}'s docstring must say what it may import"


def test_readme_tree_lists_every_subpackage_and_top_level_module():
    text = (SRC.parent / "README.md").read_text()
    tree = re.search(r"## Layout\n+```\n(.*?)```", text, flags=re.S).group(1)
    listed = set()
    for line in tree.splitlines():
        m = re.match(r"  (\S.*?)(?:\s{2,}|$)", line)
        if m:
            listed |= {name.strip().rstrip("/").removesuffix(".py") for name in m.group(1).split(",")}
    actual = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    actual |= {p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}
    assert listed == actual
