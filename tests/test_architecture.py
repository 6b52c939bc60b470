"""The layout DESIGN.md draws, held on the code: no import circle, imports in one direction
only, prints only in the CLI, no file much over 600 lines (issue 16). Read with ``ast``
(``import_graph``), every import counting wherever it is written, even under ``TYPE_CHECKING``."""

from __future__ import annotations

import ast
from pathlib import Path

import import_graph as ig
import pytest


@pytest.fixture(scope="module")
def imports() -> list[ig.Import]:
    return ig.all_imports()


def test_no_import_cycle_among_modules(imports: list[ig.Import]) -> None:
    found = ig.cycles(ig.graph(imports, ig.module_files()))
    assert not found, "import cycles:\n" + "\n".join(" -> ".join(c) for c in found)


@pytest.mark.parametrize("rule", [rule for rule, _ in ig.RULES])
def test_imports_flow_one_way(imports: list[ig.Import], rule: str) -> None:
    bad = ig.broken_rules(imports)[rule]
    assert not bad, f"{rule}, but:\n" + "\n".join(str(i) for i in bad)


def test_only_the_cli_prints() -> None:
    """The stages, the link and the rehearsal hand their words to the CLI (``Progress``,
    ``Listener``, return values); only showgen.cli prints them."""
    found = []
    for name, path in ig.module_files().items():
        if ig.within(name, "showgen") and not ig.within(name, "showgen.cli"):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            found += [
                f"{path.relative_to(ig.ROOT)}:{node.lineno}"
                for node in ast.walk(tree)
                if isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id == "print"
            ]
    assert not found, "print outside showgen/cli:\n" + "\n".join(found)


def test_no_test_module_imports_another() -> None:
    """Builders the tests share live in conftest.py or a helper module not named ``test_*``
    (upload_kit, choreo_helpers, sitl_support): a test module is never imported by another."""
    found = []
    for path in sorted((ig.ROOT / "tests").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            found += [
                f"{path.name}:{node.lineno} imports {name}"
                for name in names
                if name.split(".")[-1].startswith("test_")
            ]
    assert not found, "test modules imported by others:\n" + "\n".join(found)


def test_no_file_over_the_limit() -> None:
    long = ig.long_files()
    assert not long, f"over {ig.MAX_LINES} lines:\n" + "\n".join(f"{p}: {n}" for p, n in long)


# ---------------------------------------------------------------- the collector itself


def _tree(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_the_collector_sees_every_kind_of_import(tmp_path: Path) -> None:
    _tree(
        tmp_path,
        {
            "showgen/__init__.py": "",
            "showgen/link/__init__.py": "from .upload import run\nfrom . import wire\n",
            "showgen/link/wire.py": "import numpy as np\n",
            "showgen/link/upload.py": (
                "from typing import TYPE_CHECKING\n"
                "if TYPE_CHECKING:\n    from ..mission import Item\n"
                "def run():\n    from .. import cli\n    from sitl.vehicle import Vehicle\n"
            ),
            "showgen/mission.py": "",
            "showgen/cli/__init__.py": "",
            "sitl/__init__.py": "",
            "sitl/vehicle.py": "import showgen.link.upload as up\n",
        },
    )
    found = {(i.source, i.target) for i in ig.all_imports(tmp_path)}
    assert {
        ("showgen.link", "showgen.link.upload"),
        ("showgen.link", "showgen.link.wire"),
        ("showgen.link.wire", "numpy"),
        ("showgen.link.upload", "showgen.mission"),
        ("showgen.link.upload", "showgen.cli"),
        ("showgen.link.upload", "sitl.vehicle"),
        ("sitl.vehicle", "showgen.link.upload"),
    } <= found
    broken = {rule for rule, bad in ig.broken_rules(ig.all_imports(tmp_path)).items() if bad}
    assert broken == {
        "only showgen.cli imports showgen.cli",
        "showgen.link, showgen.rehearse and showgen.files import nothing of showgen.mission",
        "sitl imports nothing of showgen but showgen.autopilot",
        "showgen.link imports nothing of sitl, nor sitl of showgen.link",
    }
    edges = ig.graph(ig.all_imports(tmp_path), ig.module_files(tmp_path))
    assert ig.cycles(edges) == [["showgen.link.upload", "sitl.vehicle", "showgen.link.upload"]]


def test_a_cycle_is_named_node_by_node() -> None:
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set()}
    assert ig.cycles(edges) == [["a", "b", "c", "a"]]
