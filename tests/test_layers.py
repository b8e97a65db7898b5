"""The layer rule of ``tsigl/__init__.py``: every module imports only from the layers before its own.

Each module's imports are read with ``ast``, at module level and inside functions (where the optional
dependencies are imported), including relative ones; an import of the same or a later layer, other than
of the module's own package, fails with the file, the line and the import.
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


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every tsigl module ``path`` imports, anywhere in the file."""
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolved against the module's package
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            # "from tsigl import jsonio" imports the module tsigl.jsonio; "from tsigl.x import f" imports tsigl.x
            out += [(node.lineno, f"{base}.{a.name}" if base == "tsigl" else base) for a in node.names]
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
