"""The package layering of the README ("Arrows point down"), read from the source: every omnivo
subpackage imports only packages below it, ``geometry`` none at all, and no module takes part in a
circle of module-level imports (inside a package or across packages)."""

import ast
from collections import defaultdict
from pathlib import Path

import omnivo

ROOT = Path(omnivo.__file__).resolve().parent
ORDER = ("errors", "versions", "allocator", "config", "scale", "geometry", "io", "eval", "synth", "nets", "stereo", "calib",
         "mapping", "vo", "viz", "train", "cli")
"""Bottom first: a package may import only packages to its left."""


def _imported_modules(node: ast.AST, package: list[str]) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        if node.level == 0:
            return [node.module or ""]
        base = package[: len(package) - (node.level - 1)]
        return [".".join(base + ([node.module] if node.module else []))]
    return []


def package_imports(root: Path = ROOT) -> dict[str, set[str]]:
    """{omnivo subpackage: the other omnivo subpackages its modules import}, relative imports resolved."""
    edges: dict[str, set[str]] = defaultdict(set)
    for path in root.rglob("*.py"):
        parts = ["omnivo", *path.relative_to(root).with_suffix("").parts]
        package = parts[:-1]  # the containing package; for an __init__ module, its own
        if parts[1] in ("__init__", "__main__"):
            continue
        source = parts[1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            for name in _imported_modules(node, package):
                target = name.split(".")
                if target[0] == "omnivo" and len(target) > 1 and target[1] != source:
                    edges[source].add(target[1])
    return edges


def _module_name(path: Path, root: Path) -> str:
    parts = [root.name, *path.relative_to(root).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_level(body: list[ast.stmt]):
    """The statements run when the module is imported: not function bodies, not ``if TYPE_CHECKING:``."""
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        yield node
        if isinstance(node, ast.If):
            test = node.test
            checking = "TYPE_CHECKING" in (getattr(test, "id", None), getattr(test, "attr", None))
            yield from _module_level(([] if checking else node.body) + node.orelse)
        elif isinstance(node, (ast.Try, ast.With, ast.ClassDef)):
            blocks = [node.body] + [getattr(node, k, []) for k in ("orelse", "finalbody")]
            blocks += [h.body for h in getattr(node, "handlers", [])]
            yield from _module_level([stmt for block in blocks for stmt in block])


def module_imports(root: Path = ROOT, deferred: bool = False) -> dict[str, set[str]]:
    """{module: the modules of ``root``'s package it imports at module level}, e.g. ``from .base import x``
    → ``….base``; ``from . import m`` → ``….m`` when that is a module, else the package.  ``deferred``:
    also the imports inside functions and under ``if TYPE_CHECKING:``."""
    paths = {_module_name(p, root): p for p in root.rglob("*.py")}
    edges: dict[str, set[str]] = {name: set() for name in paths}
    for name, path in paths.items():
        package = name.split(".") if path.stem == "__init__" else name.split(".")[:-1]
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree) if deferred else _module_level(tree.body):
            for target in _imported_modules(node, package):
                names = [a.name for a in node.names] if isinstance(node, ast.ImportFrom) else []
                for sub in [f"{target}.{n}" for n in names if f"{target}.{n}" in paths] or [target]:
                    if sub in paths and sub != name:
                        edges[name].add(sub)
    return edges


def import_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The circles of the graph: its strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return cycles


class TestLayering:
    def test_every_package_is_placed(self):
        packages = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
        modules = {p.stem for p in ROOT.glob("*.py") if p.stem not in ("__init__", "__main__")}
        assert packages | modules <= set(ORDER), (packages | modules) - set(ORDER)

    def test_imports_point_down(self):
        upward = [f"{src} imports {dst}" for src, dsts in package_imports().items() for dst in dsts
                  if dst in ORDER and ORDER.index(dst) >= ORDER.index(src)]
        assert not upward

    def test_named_rules(self):
        edges = package_imports()
        assert edges.get("geometry", set()) == set()
        assert edges.get("scale", set()) <= {"errors"}  # the task engines know nothing of the tasks
        assert "viz" not in edges["vo"] and "viz" not in edges["eval"]
        assert not [src for src, dsts in edges.items() if "cli" in dsts]

    def test_the_reader_sees_relative_and_absolute_imports(self, tmp_path):
        pkg = tmp_path / "a"
        pkg.mkdir()
        (pkg / "__init__.py").write_text("")
        (pkg / "m.py").write_text("from ..b import x\nimport omnivo.c.d\nfrom . import sibling\n")
        assert package_imports(tmp_path) == {"a": {"b", "c"}}

    def test_no_circle_of_module_level_imports(self):
        assert import_cycles(module_imports()) == []

    def test_no_circle_through_deferred_imports_either(self):
        """A circle closed by an import inside a function (synth.scenes ↔ its layout builders, once)
        works at run time but is still a circle."""
        assert import_cycles(module_imports(deferred=True)) == []

    def test_the_circle_finder_sees_a_circle_inside_a_package(self, tmp_path):
        pkg = tmp_path / "p"
        (pkg / "sub").mkdir(parents=True)
        (pkg / "__init__.py").write_text("")
        (pkg / "sub" / "__init__.py").write_text("from . import a\n")
        (pkg / "sub" / "a.py").write_text("from .b import f\n\ndef g():\n    from . import c\n")
        (pkg / "sub" / "b.py").write_text("import typing\nif typing.TYPE_CHECKING:\n    pass\nfrom p.sub.a import x\n")
        (pkg / "sub" / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import g\n")
        edges = module_imports(pkg)
        assert edges == {"p": set(), "p.sub": {"p.sub.a"}, "p.sub.a": {"p.sub.b"}, "p.sub.b": {"p.sub.a"},
                         "p.sub.c": set()}
        assert import_cycles(edges) == [["p.sub.a", "p.sub.b"]]
        deferred = module_imports(pkg, deferred=True)
        assert deferred["p.sub.a"] == {"p.sub.b", "p.sub.c"} and deferred["p.sub.c"] == {"p.sub.a"}
        assert import_cycles(deferred) == [["p.sub.a", "p.sub.b", "p.sub.c"]]
