"""The shape of the package, read from its files with ast (nothing is imported): no import circle,
counting the imports inside functions; imports at the top of each module; no module over 600
lines and no function over 80 outside the kernels; every public function annotated; at most 12
modules at the package's top level; no file of the package or its docs pointing outside the
repository."""

import ast
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "vdbmold"

#: Imports a function may make where it runs, with the reason (late loading of an optional or
#: process-specific dependency). Everything else is imported at the top of its module.
LATE_IMPORTS: dict[str, str] = {
    "vdbmold.io.vdb:openvdb": "OpenVDB comes from the OS under one of two names; a missing one is told with its fix",
    "vdbmold.io.vdb:pyopenvdb": "the name OpenVDB 10 and 11 give it (Debian 12's python3-openvdb)",
    "vdbmold.parts.meshes:manifold3d": "only the parts need it; where it is missing they stop with how to get it",
    "vdbmold.analysis.gaps:manifold3d": "only --gaps fuse needs it (the bodies united with their bridges)",
    "vdbmold.batch.cluster:distributed": "only a batch on a Dask cluster needs it, and it is slow to import",
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(ROOT).with_suffix("").as_posix().replace("/", ".")
        out[rel.removesuffix(".__init__")] = p
    return out


def _imported(mod: str, path: Path, node: ast.AST, mods: dict) -> set[str]:
    """The vdbmold modules an import statement of `mod` reads."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = mod.split(".")
        if node.level:
            base = base[: len(base) - node.level + (1 if path.name == "__init__.py" else 0)]
            head = ".".join(base + ([node.module] if node.module else []))
        else:
            head = node.module or ""
        names = [head] + [f"{head}.{a.name}" for a in node.names]
    out = set()
    for name in names:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        if name and name != mod and name != "vdbmold":
            out.add(name)
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph = {}
    for mod, path in mods.items():
        tree = ast.parse(path.read_text())
        graph[mod] = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                graph[mod] |= _imported(mod, path, node, mods)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def test_no_import_circle_counting_imports_inside_functions():
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_imports_are_at_the_top_of_each_module():
    late = []
    for mod, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for inner in ast.walk(node):
                    if isinstance(inner, (ast.Import, ast.ImportFrom)):
                        names = ",".join(a.name for a in inner.names)
                        key = (
                            f"{mod}:{inner.module or ''}:{names}"
                            if isinstance(inner, ast.ImportFrom)
                            else f"{mod}:{names}"
                        )
                        if key not in LATE_IMPORTS:
                            late.append(f"{path.relative_to(ROOT)}:{inner.lineno} {key}")
    assert late == []


def test_no_long_modules_or_functions():
    long_modules, long_functions = [], []
    for mod, path in _modules().items():
        text = path.read_text()
        if len(text.splitlines()) > 600:
            long_modules.append(mod)
        if ".kernels" in mod:
            continue
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 80:
                long_functions.append(f"{mod}.{node.name}")
    assert long_modules == [] and long_functions == []


def test_a_flat_top_level():
    assert len(list(PKG.glob("*.py"))) <= 12


def test_subpackages_import_nothing_in_their_init():
    for init in PKG.glob("*/__init__.py"):
        tree = ast.parse(init.read_text())
        assert not [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))], init


def test_public_functions_are_annotated():
    missing = []
    for mod, path in _modules().items():
        tree = ast.parse(path.read_text())

        def walk(body, owner="", mod=mod):
            for node in body:
                if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                    walk(node.body, f"{node.name}.", mod)
                elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
                    a = node.args
                    args = [x for x in a.posonlyargs + a.args + a.kwonlyargs if x.arg not in ("self", "cls")]
                    args += [x for x in (a.vararg, a.kwarg) if x is not None]
                    if node.returns is None or any(x.annotation is None for x in args):
                        missing.append(f"{mod}.{owner}{node.name}")

        walk(tree.body)
    assert missing == []


def test_nothing_points_outside_the_repository():
    files = subprocess.run(
        ["git", "ls-files", "README.md", "docs", "vdbmold"], capture_output=True, text=True, cwd=ROOT
    ).stdout.split()
    bad = []
    for f in files:
        p = ROOT / f
        if p.suffix not in (".md", ".py", ".js", ".toml", ".txt") or not p.is_file():
            continue
        text = p.read_text(errors="replace")
        if re.search(r"\.\./shared|\bDESIGN\.md\b", text):
            bad.append(f)
    assert bad == []
