"""The house in numbers (issue 16): files and lines per package, the largest files, the
package-level import graph, and whether any import cycle or back arrow exists.

Read with ``ast`` by the same collector ``tests/test_architecture.py`` asserts on
(``tests/import_graph.py``); nothing is imported or run. A back arrow is an import that
breaks one of DESIGN.md's layering rules (``import_graph.RULES``).

Run: python benchmarks/house.py [--largest 12] [--root PATH]

``--root`` reads another tree (a ``git worktree`` of an older commit, say) with this
collector, so that two trees are counted the same way.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import import_graph as ig  # noqa: E402  (tests/ is not a package)

#: The folders counted besides showgen's packages.
OTHER_FOLDERS = ("sitl", "tests", "benchmarks")


def package_of(module: str) -> str:
    """showgen.link.upload -> showgen.link; sitl.vehicle -> sitl; showgen -> showgen."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "showgen" else parts[0]


def _folder_of(path: Path, root: Path = ROOT) -> str:
    """The row of the size table ``path`` counts in: showgen/<package>, sitl, tests, ..."""
    rel = path.relative_to(root)
    if rel.parts[0] == "showgen" and len(rel.parts) > 1:
        return "showgen/" + Path(rel.parts[1]).stem
    return rel.parts[0]


def sizes(root: Path = ROOT) -> dict[str, tuple[int, int]]:
    """showgen/<package>, sitl, tests, benchmarks -> (files, lines) of their ``.py`` files."""
    out: dict[str, list[int]] = {}
    for path in python_files(root):
        row = out.setdefault(_folder_of(path, root), [0, 0])
        row[0] += 1
        row[1] += ig.line_count(path)
    # showgen's packages by name, then the other folders in their order
    order = sorted(k for k in out if k.startswith("showgen")) + list(OTHER_FOLDERS)
    return {k: (out[k][0], out[k][1]) for k in order if k in out}


def python_files(root: Path = ROOT) -> list[Path]:
    """Every ``.py`` file of showgen/, sitl/, tests/ and benchmarks/ under ``root``."""
    return sorted(p for top in ("showgen", *OTHER_FOLDERS) for p in (root / top).rglob("*.py"))


def package_edges(imports: list[ig.Import], root: Path = ROOT) -> Counter[tuple[str, str]]:
    """(package, package) -> how many module pairs import across, ours only."""
    ours = set(ig.module_files(root))
    pairs = {
        (i.source, i.target)
        for i in imports
        if i.target in ours and package_of(i.source) != package_of(i.target)
    }
    return Counter((package_of(a), package_of(b)) for a, b in pairs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--largest", type=int, default=12, help="how many of the largest files")
    ap.add_argument(
        "--root", type=Path, default=ROOT, help="the tree to read (default: this checkout)"
    )
    args = ap.parse_args()
    root = args.root.resolve()
    if not (root / "showgen").is_dir():
        ap.error(f"--root {args.root}: no showgen/ folder there")

    table = sizes(root)
    showgen = [v for k, v in table.items() if k.startswith("showgen")]
    table = {
        **{k: v for k, v in table.items() if k.startswith("showgen")},
        "showgen (all)": (sum(f for f, _ in showgen), sum(n for _, n in showgen)),
        **{k: v for k, v in table.items() if not k.startswith("showgen")},
    }
    width = max(len(k) for k in table)
    print(f"{'package':<{width}}  files   lines")
    for name, (files, lines) in table.items():
        print(f"{name:<{width}}  {files:>5}  {lines:>6}")

    print(f"\nlargest files (limit {ig.MAX_LINES} lines for showgen/ and sitl/):")
    ranked = sorted(((ig.line_count(p), p) for p in python_files(root)), reverse=True)
    for lines, path in ranked[: args.largest]:
        rel = path.relative_to(root)
        over = rel.parts[0] in ig.PACKAGES and lines > ig.MAX_LINES
        print(f"  {lines:>5}  {rel}{'  OVER' if over else ''}")

    imports = ig.all_imports(root)
    edges = package_edges(imports, root)
    print(f"\npackage imports ({len(edges)} edges: importer -> imported, module pairs):")
    for (a, b), n in sorted(edges.items()):
        print(f"  {a} -> {b}  {n}")

    modules = ig.module_files(root)
    module_cycles = ig.cycles(ig.graph(imports, modules))
    package_graph: dict[str, set[str]] = {package_of(m): set() for m in modules}
    for a, b in edges:
        package_graph[a].add(b)
    package_cycles = ig.cycles(package_graph)
    back = {rule: bad for rule, bad in ig.broken_rules(imports).items() if bad}
    print()
    for what, found in (("module cycles", module_cycles), ("package cycles", package_cycles)):
        print(f"{what}: {len(found) or 'none'}")
        for c in found:
            print("  " + " -> ".join(c))
    print(f"back arrows: {sum(len(b) for b in back.values()) or 'none'}")
    for rule, bad in back.items():
        print(f"  {rule}:")
        for imp in bad:
            print(f"    {imp}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
