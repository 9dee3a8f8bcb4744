"""The package layering of the README ("Arrows point down"), read from the source: every omnivo
subpackage imports only packages below it, ``geometry`` none at all."""

import ast
from collections import defaultdict
from pathlib import Path

import omnivo

ROOT = Path(omnivo.__file__).resolve().parent
ORDER = ("errors", "versions", "config", "geometry", "io", "eval", "synth", "nets", "stereo", "mapping", "vo", "viz",
         "train", "cli")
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
        assert "viz" not in edges["vo"] and "viz" not in edges["eval"]
        assert not [src for src, dsts in edges.items() if "cli" in dsts]

    def test_the_reader_sees_relative_and_absolute_imports(self, tmp_path):
        pkg = tmp_path / "a"
        pkg.mkdir()
        (pkg / "__init__.py").write_text("")
        (pkg / "m.py").write_text("from ..b import x\nimport omnivo.c.d\nfrom . import sibling\n")
        assert package_imports(tmp_path) == {"a": {"b", "c"}}
