"""The package's layers (docs/architecture.md), checked on the source: every feseg import runs
down, the physics and the reference oracles know no model, nothing imports another module's
private names, and no exit is forced (no ``os._exit``). Read with ``ast``; nothing is run."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "feseg"

#: the layers from the ground up: a unit may import its own and lower layers only
LAYERS = [
    {"feseg", "reference", "parallel", "params"},
    {"fem", "io"},
    {"physics"},
    {"stepping"},
    {"models"},
    {"run"},
    {"analysis", "handoff", "cases"},
    {"cli"},
]
LEVEL = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def _unit(module: str) -> str:
    """The layer unit of a dotted feseg module: its subpackage or top-level module (a name of
    the package itself, such as ``feseg.__version__``, is the package's)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LEVEL else "feseg"


def _absolute(node: ast.ImportFrom, path: Path) -> str | None:
    """The absolute module of an ``ImportFrom`` in ``path`` (relative imports resolved)."""
    if node.level == 0:
        return node.module
    rel = path.resolve().relative_to(ROOT).with_suffix("").parts
    package = rel[: len(rel) - node.level]  # the file's package, up node.level - 1 more
    return ".".join([*package, *([node.module] if node.module else [])])


def _feseg_imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, imported names, line) of every feseg import in ``path``: lazy ones (inside
    functions) and relative ones included."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        module = _absolute(node, path) if isinstance(node, ast.ImportFrom) else None
        if module and module.split(".")[0] == "feseg":
            if module == "feseg":  # from feseg import physics, ...
                out += [(f"feseg.{a.name}", [], node.lineno) for a in node.names]
            else:
                out.append((module, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names
                    if a.name.split(".")[0] == "feseg"]
    return out


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _unit_of(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("")
    return rel.parts[0] if len(rel.parts) > 1 else ("feseg" if rel.name == "__init__"
                                                     else rel.name)


def test_every_unit_is_in_a_layer():
    """A new subpackage or top-level module must be given its layer here and in the docs."""
    assert {_unit_of(p) for p in _modules()} <= set(LEVEL)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_down_the_layers(path):
    """Every feseg import of ``path`` targets its own layer or a lower one."""
    unit = _unit_of(path)
    up = [(m, line) for m, _, line in _feseg_imports(path) if LEVEL[_unit(m)] > LEVEL[unit]]
    assert not up, f"{path.relative_to(ROOT)} imports up the layers: {up}"


def test_the_physics_and_the_oracles_know_no_model():
    """physics/ and fem/ import no model, stepper or run; reference/ imports nothing of feseg."""
    for path in [*(PACKAGE / "physics").glob("*.py"), *(PACKAGE / "fem").glob("*.py")]:
        bad = [m for m, _, _ in _feseg_imports(path)
               if _unit(m) in {"models", "stepping", "run", "analysis", "handoff", "cli"}]
        assert not bad, f"{path.name} imports {bad}"
    for path in (PACKAGE / "reference").glob("*.py"):
        assert not _feseg_imports(path), f"reference/{path.name} imports feseg"


def test_no_private_names_cross_modules():
    """No module of feseg, the tests' helpers, the demos or the benchmarks imports a private
    (underscored) name of a feseg module."""
    files = [*_modules(), *(ROOT / "demos").glob("*.py"), *(ROOT / "benchmarks").glob("*.py")]
    bad = [(str(p.relative_to(ROOT)), m, n) for p in files for m, names, _ in _feseg_imports(p)
           for n in names if n.startswith("_")]
    assert not bad, bad


def test_no_forced_exit():
    """No ``os._exit`` anywhere: a run ends through MPI_Finalize on every rank."""
    files = [*_modules(), *(ROOT / "demos").glob("*.py"), *(ROOT / "benchmarks").glob("*.py")]
    hits = [str(p.relative_to(ROOT)) for p in files if "os._exit(" in p.read_text()]
    assert not hits, hits
