"""The one-way import order of docs/architecture.md, and maxq's independence from USAR."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "usarteam"

# Each package may import only packages of a strictly lower layer (and itself).
LAYERS: dict[str, int] = {
    "scene": 0,
    "world": 1,
    "perception": 2,
    "mapping": 2,
    "maxq": 0,
    "control": 3,
    "operators": 4,
    "experiments": 5,
    "envs": 5,
    "ui": 6,
    "testing": 6,
    "precompile": 7,
    "cli": 8,
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.add(alias.name)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return {m.split(".")[1] for m in found if m.startswith("usarteam.") and m.count(".") >= 1}


def _package_of(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0].removesuffix(".py")


SOURCES = sorted(p for p in SRC.rglob("*.py") if _package_of(p) in LAYERS)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(SRC)))
def test_imports_flow_one_way(path: Path) -> None:
    pkg = _package_of(path)
    for dep in _imports(path):
        if dep == pkg or dep not in LAYERS:
            continue
        if pkg == "maxq" or dep == "maxq":
            ok = pkg != "maxq"
        else:
            ok = LAYERS[dep] < LAYERS[pkg] or (
                LAYERS[dep] == LAYERS[pkg] and {dep, pkg} == {"perception", "mapping"}
            )
        assert ok, (
            f"{path.relative_to(SRC)} ({pkg}) imports usarteam.{dep}: against the layer order"
        )


USAR_WORDS = re.compile(r"\b(robots?|victims?|rescue|usar|scenes?|sub-?scenes?|rubble)\b", re.I)


def test_maxq_has_no_usar_words() -> None:
    for path in (SRC / "maxq").rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        hit = USAR_WORDS.search(text)
        assert hit is None, f"{path.relative_to(SRC)} mentions {hit.group(0)!r}"
        assert "import usarteam" not in text and "from usarteam" not in text.replace(
            "from usarteam.maxq", ""
        ), f"{path.relative_to(SRC)} imports another usarteam package"
