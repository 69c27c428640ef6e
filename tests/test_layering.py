"""Dependencies point one way: console -> pipeline -> scenes, robots; nothing imports
console; pipeline and below never import viser."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "scenes": {"console", "pipeline", "viser"},
    "robots": {"console", "pipeline", "viser"},
    "pipeline": {"console", "viser"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_point_one_way(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files
    bad = {str(f.relative_to(ROOT)): sorted(_imports(f) & FORBIDDEN[package]) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


def _module_imports(path: Path, top_level: bool = False) -> set[str]:
    """Modules ``path`` imports; ``top_level``: only its module-level statements (those
    run when it is imported; an import inside a function runs when it is called)."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in (tree.body if top_level else ast.walk(tree)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_the_pick_knows_its_cell_not_the_world() -> None:
    """robots.pick and robots.pick_plan see a world only through robots.cell.PickCell."""
    for name in ("pick", "pick_plan", "pick_preview", "cell", "freeze"):
        assert "robots.world" not in _module_imports(ROOT / "robots" / f"{name}.py"), name


def test_no_two_modules_import_each_other() -> None:
    mods = {}
    for package in ("scenes", "robots", "pipeline", "console"):
        for f in (ROOT / package).rglob("*.py"):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = _module_imports(f)
    cycles = sorted((a, b) for a, deps in mods.items() for b in deps
                    if b in mods and a < b and a in mods[b] and not a.endswith("__init__"))
    assert cycles == []


def test_the_core_never_imports_a_tool_at_import_time() -> None:
    """Benchmarks and tools sit in each package's ``tools`` subpackage; no module outside
    one (the command line's included) imports one when it is imported."""
    tools = {p for p in ("scenes", "robots", "pipeline", "console")
             if (ROOT / p / "tools" / "__init__.py").is_file()}
    assert tools == {"scenes", "robots", "pipeline", "console"}
    bad = {}
    for package in sorted(tools):
        for f in (ROOT / package).rglob("*.py"):
            if "tools" in f.relative_to(ROOT).parts:
                continue
            hits = sorted(m for m in _module_imports(f, top_level=True)
                          if any(m == f"{t}.tools" or m.startswith(f"{t}.tools.") for t in tools))
            if hits:
                bad[str(f.relative_to(ROOT))] = hits
    assert bad == {}
    top = {f.stem for p in tools for f in (ROOT / p).glob("*.py")}
    assert not {n for n in top if n.startswith(("bench", "fuzz"))}, top
