"""The house rules of the package layout (docs/architecture.md, "Packages"): every import points down.

Checked on the source with :mod:`ast` (every ``import`` statement, including the ones inside functions
and under ``TYPE_CHECKING``), so a lazy import cannot hide an arrow up the layers.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("protocol", "vehicle_sim", "swarm", "gcs")

GCS_ROOMS = ("cli", "insim", "station", "controller", "dashboard", "report", "engine", "mission")
"""The rooms of ``gcs`` from the top down: a room may import the rooms after it, never one before it."""

ALLOWED_PACKAGES = {
    "protocol": {"protocol"},
    "swarm": {"swarm"},
    "vehicle_sim": {"vehicle_sim", "protocol", "swarm"},
    "gcs": {"gcs", "vehicle_sim", "protocol", "swarm"},
}
"""Which of the project's top-level packages each package may import."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[_module_name(path)] = path
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules that module ``name`` imports (``from a import b``: ``a.b`` if that is a module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".") if is_pkg else name.split(".")[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # `import gcs.mission.schema` -> that module; a name -> its module
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {name: _imports(name, path, known) for name, path in mods.items()}


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "gcs" and len(parts) > 1 else None


def test_gcs_has_only_rooms() -> None:
    loose = sorted(p.name for p in (ROOT / "gcs").glob("*.py") if p.name != "__init__.py")
    assert not loose, f"modules directly in gcs/: {loose} (each belongs in a room: {GCS_ROOMS})"
    rooms = sorted(p.name for p in (ROOT / "gcs").iterdir() if p.is_dir() and (p / "__init__.py").exists())
    assert sorted(GCS_ROOMS) == rooms


@pytest.mark.parametrize("room", GCS_ROOMS)
def test_every_room_says_what_lives_there(room: str) -> None:
    doc = ast.get_docstring(ast.parse((ROOT / "gcs" / room / "__init__.py").read_text(encoding="utf-8")))
    assert doc and "import" in doc, f"gcs/{room}/__init__.py: a docstring that says what lives there and what it may import"


def test_packages_import_only_what_they_may() -> None:
    bad = []
    for mod, deps in _graph().items():
        top = mod.split(".")[0]
        bad += [f"{mod} -> {d}" for d in sorted(deps) if d.split(".")[0] not in ALLOWED_PACKAGES[top]]
    assert not bad, "imports across packages that the layering forbids:\n" + "\n".join(bad)


def test_gcs_rooms_import_downwards() -> None:
    rank = {room: i for i, room in enumerate(GCS_ROOMS)}
    bad = []
    for mod, deps in _graph().items():
        src = _room(mod)
        if src is None:
            continue
        for d in sorted(deps):
            dst = _room(d)
            if dst is not None and rank[dst] < rank[src]:
                bad.append(f"{mod} ({src}) -> {d} ({dst})")
    assert not bad, "arrows up the rooms of gcs (order: " + " > ".join(GCS_ROOMS) + "):\n" + "\n".join(bad)


def test_no_import_cycle_between_modules() -> None:
    graph = _graph()
    # a package's __init__ is not an edge target for its own modules' cycles unless it imports them
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_checker_sees_a_lazy_import_up_the_rooms(tmp_path: Path) -> None:
    """The checker itself: an import inside a function is an import."""
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from gcs.cli.main import main\n    return main\n")
    assert _imports("gcs.mission.m", src, {"gcs.cli.main", "gcs.cli", "gcs"}) == {"gcs.cli.main"}
