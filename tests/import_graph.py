"""Every import of showgen/ and sitl/, read with ``ast``, and the layering rules they keep.

An import counts wherever it is written: at module level, inside a function, under
``if TYPE_CHECKING:``. Relative imports are resolved against the importing module;
``from pkg import name`` is an import of the module ``pkg.name`` when that is a module,
else of ``pkg``. Nothing is imported or run. ``tests/test_architecture.py`` asserts the
rules; ``benchmarks/house.py`` prints the same facts as a table.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The packages whose modules are read.
PACKAGES = ("showgen", "sitl")
#: issue 16's "about 600 lines": the most one file may hold.
MAX_LINES = 650


@dataclass(frozen=True)
class Import:
    """``source`` (a module of ours) imports ``target`` (dotted, resolved) on ``line``."""

    source: str
    target: str
    line: int

    def __str__(self) -> str:
        return f"{self.source}:{self.line} imports {self.target}"


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> its file, for every ``.py`` under showgen/ and sitl/."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _resolve(
    node: ast.ImportFrom, module: str, is_package: bool, known: Iterable[str]
) -> list[str]:
    """The modules ``from ... import ...`` in ``module`` reaches."""
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        if node.module:
            base = [*base, *node.module.split(".")]
        prefix = ".".join(base)
    else:
        prefix = node.module or ""
    known = set(known)
    # ``from pkg import sub`` imports the module pkg.sub; ``from pkg import name``, pkg
    return sorted(
        {f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in known else prefix for a in node.names}
    )


def imports_of(module: str, path: Path, known: Iterable[str]) -> list[Import]:
    """Every import written in ``path`` (the module ``module``), in file order."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    known = set(known)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(module, a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out += [
                Import(module, t, node.lineno) for t in _resolve(node, module, is_package, known)
            ]
    return sorted(out, key=lambda i: (i.line, i.target))


def all_imports(root: Path = ROOT) -> list[Import]:
    """Every import of every module of showgen/ and sitl/."""
    files = module_files(root)
    return [imp for name, path in files.items() for imp in imports_of(name, path, files)]


def within(name: str, prefix: str) -> bool:
    """``name`` is the module or package ``prefix`` or lies inside it."""
    return name == prefix or name.startswith(prefix + ".")


def graph(imports: Iterable[Import], nodes: Iterable[str]) -> dict[str, set[str]]:
    """Module -> the modules of ``nodes`` it imports (itself left out)."""
    nodes = set(nodes)
    out: dict[str, set[str]] = {n: set() for n in nodes}
    for imp in imports:
        if imp.source in nodes and imp.target in nodes and imp.target != imp.source:
            out[imp.source].add(imp.target)
    return out


def cycles(edges: Mapping[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan's, iterative), each
    given as one cycle through them: ``[a, b, c, a]``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components = []
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    n = stack.pop()
                    on_stack.discard(n)
                    comp.append(n)
                    if n == node:
                        break
                if len(comp) > 1:
                    components.append(_cycle_through(sorted(comp), edges))
    return components


def _cycle_through(component: list[str], edges: Mapping[str, set[str]]) -> list[str]:
    """A shortest cycle from the component's first node back to it (breadth first)."""
    inside = set(component)
    start = component[0]
    came: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for node in frontier:
            for child in sorted(edges[node] & inside):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(came[path[-1]])
                    return [start, *reversed(path[:-1]), start]
                if child not in came:
                    came[child] = node
                    nxt.append(child)
        frontier = nxt
    raise AssertionError(f"{component} is not strongly connected")


# ---------------------------------------------------------------- the rules (DESIGN.md)

#: showgen's parts that are not stages: the edges (CLI, link, rehearsal) and the driver.
NOT_STAGES = ("showgen.cli", "showgen.link", "showgen.rehearse", "showgen.pipeline")


def is_stage(module: str) -> bool:
    """A module of showgen that is a stage (or shared by the stages)."""
    return within(module, "showgen") and not any(within(module, p) for p in NOT_STAGES)


def _stdlib_or_numpy(target: str) -> bool:
    top = target.split(".")[0]
    return top in sys.stdlib_module_names or top == "numpy"


#: (rule, does the import break it): DESIGN.md's layering, one line each.
RULES = (
    (
        "only showgen.cli imports showgen.cli",
        lambda i: within(i.target, "showgen.cli") and not within(i.source, "showgen.cli"),
    ),
    (
        "stages import neither showgen.link, showgen.rehearse nor sitl",
        lambda i: (
            is_stage(i.source)
            and any(within(i.target, p) for p in ("showgen.link", "showgen.rehearse", "sitl"))
        ),
    ),
    (
        "showgen.link, showgen.rehearse and showgen.files import nothing of showgen.mission",
        lambda i: (
            any(within(i.source, p) for p in ("showgen.link", "showgen.rehearse", "showgen.files"))
            and within(i.target, "showgen.mission")
        ),
    ),
    (
        "showgen.autopilot imports only itself, the standard library and numpy",
        lambda i: (
            within(i.source, "showgen.autopilot")
            and not within(i.target, "showgen.autopilot")
            and not _stdlib_or_numpy(i.target)
        ),
    ),
    (
        "sitl imports nothing of showgen but showgen.autopilot",
        lambda i: (
            within(i.source, "sitl")
            and within(i.target, "showgen")
            and not within(i.target, "showgen.autopilot")
        ),
    ),
    (
        "showgen.link imports nothing of sitl, nor sitl of showgen.link",
        lambda i: (
            (within(i.source, "showgen.link") and within(i.target, "sitl"))
            or (within(i.source, "sitl") and within(i.target, "showgen.link"))
        ),
    ),
)


def broken_rules(imports: Iterable[Import]) -> dict[str, list[Import]]:
    """Each rule -> the imports that break it (an empty list: it holds)."""
    imports = list(imports)
    return {rule: [i for i in imports if breaks(i)] for rule, breaks in RULES}


def line_count(path: Path) -> int:
    """Lines of a text file (a last line without its newline counts)."""
    return len(path.read_text(encoding="utf-8").splitlines())


def long_files(root: Path = ROOT, limit: int = MAX_LINES) -> list[tuple[str, int]]:
    """(path, lines) of the ``.py`` files of showgen/ and sitl/ over ``limit`` lines."""
    out = []
    for path in module_files(root).values():
        n = line_count(path)
        if n > limit:
            out.append((str(path.relative_to(root)), n))
    return sorted(out, key=lambda f: -f[1])
