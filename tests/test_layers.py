"""The layer rule of ``tsigl/__init__.py``: every module imports only from the layers before its own.

Each module's imports are read with ``ast``, at module level and inside functions (where the optional
dependencies are imported), including relative ones; an import of the same or a later layer, other than
of the module's own package, fails with the file, the line and the import.

Inside a package the same holds for its modules: :data:`PACKAGE_ORDER` declares their order, and a module
imports only the modules before it. Imports made only for type annotations (under ``if TYPE_CHECKING:``)
run nothing and are exempt there. No module anywhere in tsigl imports one that imports it back.
"""

from __future__ import annotations

import ast
from pathlib import Path

import tsigl

ROOT = Path(tsigl.__file__).parent

#: The layers in order, as ``tsigl/__init__.py`` states them; a name is a module or package under ``tsigl``.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("jsonio", "rotations", "overrides", "gym_ids"), ("runfolder",),
    ("hand",), ("shapes",), ("objects",), ("sim",), ("control",), ("tasks",), ("rl",), ("bench",), ("viz",),
    ("experiments",), ("demo",), ("cli",),
)
LAYER_OF = {name: i for i, names in enumerate(LAYERS) for name in names}


#: The modules of a package in order, lowest first: each may import (at module level or inside a function)
#: only those before it, and the package's ``__init__`` counts as after all of them (its ``__main__`` after that).
#: tasks/: the episodes take their grasp pool from grasp_screen's grasp_pool through registry.make_task, since
#: the screen builds a task. cli/: the command modules register on the apps of common.
PACKAGE_ORDER: dict[str, tuple[str, ...]] = {
    "hand": ("description", "constants", "model", "hands"),
    "tasks": ("success", "methods", "settings", "config", "controller", "grasps", "goals", "goal_stats", "episode", "base",
              "e2e", "skills", "grasp_screen", "registry", "preflight"),
    "cli": ("common", "bench", "runs", "studies"),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_only_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes inside ``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``) blocks."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and (getattr(node.test, "id", None) == "TYPE_CHECKING"
                                         or getattr(node.test, "attr", None) == "TYPE_CHECKING"):
            out |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return out


def _is_module(name: str) -> bool:
    """Whether ``name`` (dotted, under tsigl) is a module or a package of the tree under ``ROOT``."""
    where = ROOT.parent.joinpath(*name.split("."))
    return where.with_suffix(".py").is_file() or (where / "__init__.py").is_file()


def _imports(path: Path, type_only: bool = True) -> list[tuple[int, str]]:
    """(line, absolute module name) of every tsigl module ``path`` imports, anywhere in the file; without
    those under ``if TYPE_CHECKING:`` where not ``type_only``."""
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = []
    tree = ast.parse(path.read_text(), str(path))
    skip = set() if type_only else _type_only_nodes(tree)
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolved against the module's package
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            # "from tsigl import jsonio" imports the module tsigl.jsonio; "from tsigl.x import f" imports tsigl.x,
            # and "from tsigl.x import y" the module tsigl.x.y where there is one
            out += [(node.lineno, f"{base}.{a.name}" if base == "tsigl" or _is_module(f"{base}.{a.name}") else base)
                    for a in node.names]
    return sorted((line, name) for line, name in out if name == "tsigl" or name.startswith("tsigl."))


def _layer_name(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_has_a_layer():
    tops = {p.stem if p.is_file() else p.name for p in ROOT.iterdir()
            if (p.suffix == ".py" and p.name != "__init__.py") or (p.is_dir() and any(p.glob("*.py")))}
    assert tops - set(LAYER_OF) == set(), "modules missing from the layer rule"
    assert set(LAYER_OF) - tops == set(), "layers naming no module"


def test_the_layer_rule_holds():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        own = _layer_name(_module_name(path))
        for line, target in _imports(path):
            dep = _layer_name(target)
            if own is None:  # tsigl/__init__.py: registers the gymnasium ids, nothing else
                if target != "tsigl.gym_ids":
                    bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {target}")
                continue
            if dep is None or dep == own:
                continue
            if LAYER_OF[dep] >= LAYER_OF[own]:
                bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {own} imports {target} ({dep} is not before it)")
    assert not bad, "imports against the layer rule in tsigl/__init__.py:\n" + "\n".join(bad)


def test_the_checker_sees_function_level_and_relative_imports(tmp_path):
    pkg = tmp_path / "tsigl" / "viz"
    pkg.mkdir(parents=True)
    f = pkg / "x.py"
    f.write_text("def f():\n    from tsigl.experiments import runner\n\nfrom ..rl import train\nfrom . import plots\n")
    global ROOT
    root, ROOT = ROOT, tmp_path / "tsigl"
    try:
        assert _imports(f) == [(2, "tsigl.experiments"), (4, "tsigl.rl"), (5, "tsigl.viz")]
    finally:
        ROOT = root


def _order_violations(package: str, order: tuple[str, ...]) -> list[str]:
    """Each runtime import (module level or in a function) by a module of ``tsigl/<package>/`` of a module
    of the package that is not before it in ``order`` (the package's ``__init__`` is after every module)."""
    rank = {f"tsigl.{package}.{m}": i for i, m in enumerate(order)}
    rank[f"tsigl.{package}"] = len(order)
    rank[f"tsigl.{package}.__main__"] = len(order) + 1  # ``python -m``: runs the package, so comes after it
    bad = []
    for path in sorted((ROOT / package).glob("*.py")):
        own = _module_name(path)
        for line, target in _imports(path, type_only=False):
            inside = next((m for m in sorted(rank, key=len, reverse=True) if target == m or target.startswith(m + ".")),
                          None)
            if inside is not None and inside != own and rank[inside] >= rank[own]:
                bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {own} imports {target}, which is not before it")
    return bad


def test_every_ordered_package_lists_its_modules():
    for package, order in PACKAGE_ORDER.items():
        modules = {p.stem for p in (ROOT / package).glob("*.py") if p.name not in ("__init__.py", "__main__.py")}
        assert len(set(order)) == len(order), f"{package}: a module listed twice"
        assert modules - set(order) == set(), f"modules of tsigl/{package}/ missing from PACKAGE_ORDER"
        assert set(order) - modules == set(), f"PACKAGE_ORDER names modules tsigl/{package}/ does not have"


def test_modules_import_only_the_modules_before_them_in_their_package():
    bad = [v for package, order in PACKAGE_ORDER.items() for v in _order_violations(package, order)]
    assert not bad, "imports against the module order of PACKAGE_ORDER:\n" + "\n".join(bad)


def _runtime_graph() -> dict[str, set[str]]:
    """Module -> the tsigl modules it imports at runtime (module level or in a function), across tsigl."""
    graph: dict[str, set[str]] = {}
    for path in sorted(ROOT.rglob("*.py")):
        own = _module_name(path)
        graph[own] = {t for _, t in _imports(path, type_only=False) if t != own}
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as [a, b, ..., a], or None (a depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(v: str) -> list[str] | None:
        state[v] = 1
        path.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == 1:
                return path[path.index(w):] + [w]
            if w in graph and w not in state and (found := visit(w)):
                return found
        path.pop()
        state[v] = 2
        return None

    for v in sorted(graph):
        if v not in state and (found := visit(v)):
            return found
    return None


def test_no_module_imports_one_that_imports_it_back():
    cycle = _find_cycle(_runtime_graph())
    assert cycle is None, "an import cycle in tsigl (type-only imports aside): " + " -> ".join(cycle or [])


def test_the_order_check_sees_function_level_imports_and_spares_type_only_ones(tmp_path):
    pkg = tmp_path / "tsigl" / "tasks"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    # the cycle tasks/ had: a low module reaching a high one inside a function
    (pkg / "low.py").write_text("def f():\n    from tsigl.tasks.high import g\n")
    (pkg / "high.py").write_text("from typing import TYPE_CHECKING\n\nfrom tsigl.tasks import low\n\n"
                                 "if TYPE_CHECKING:\n    from tsigl.tasks.top import T\n")
    (pkg / "top.py").write_text("from . import high\n")
    global ROOT
    root, ROOT = ROOT, tmp_path / "tsigl"
    try:
        assert _order_violations("tasks", ("low", "high", "top")) == [
            "tsigl/tasks/low.py:2: tsigl.tasks.low imports tsigl.tasks.high, which is not before it"]
        assert _order_violations("tasks", ("high", "low", "top")) == [
            "tsigl/tasks/high.py:3: tsigl.tasks.high imports tsigl.tasks.low, which is not before it"]
        assert _find_cycle(_runtime_graph()) == ["tsigl.tasks.high", "tsigl.tasks.low", "tsigl.tasks.high"]
        (pkg / "low.py").write_text("")
        assert _order_violations("tasks", ("low", "high", "top")) == [] and _find_cycle(_runtime_graph()) is None
    finally:
        ROOT = root
