"""The layers of DESIGN.md: no module imports a layer above its own, at module level or in a function."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "waterborne"

#: The house from the ground floor up (docs/architecture.md). ``errors``, ``io`` and
#: ``interrupt`` are plumbing every floor may use.
LAYERS = ["vessel", "port", "fleet", "scenario", "guidance", "control", "schedule", "sim", "report", "jobs", "cli"]
PLUMBING = {"errors", "io", "interrupt"}


def _layer(module: str) -> int | None:
    """Floor of a dotted module name inside the package (-1 for plumbing), None outside it."""
    parts = module.split(".")
    if parts[0] != "waterborne" or len(parts) < 2:
        return None
    top = "cli" if parts[1] == "__main__" else parts[1]
    if top in PLUMBING:
        return -1
    return LAYERS.index(top)


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, int]]:
    """Every imported module (absolute name) with its line, module level and inside functions."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((target, node.lineno))
    return out


def upward_imports() -> list[str]:
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        me = _module_name(path)
        mine = _layer(me) if me != "waterborne" else None
        if mine is None:
            continue
        for target, line in _imports(path):
            theirs = _layer(target)
            if theirs is not None and theirs > mine:
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {me} ({LAYERS[mine] if mine >= 0 else 'plumbing'}) "
                           f"imports {target} ({LAYERS[theirs]})")
    return bad


def test_every_top_level_name_has_a_floor():
    """Each subpackage or top-level module of waterborne is a layer or plumbing (a new one must be placed)."""
    names = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").exists()))}
    names -= {"__init__", "__main__"}
    assert names <= set(LAYERS) | PLUMBING, names - set(LAYERS) - PLUMBING


def test_no_module_imports_a_higher_layer():
    """Data flows one way: vessel → port → fleet → scenario → guidance → control → schedule → sim → report → jobs → cli."""
    assert upward_imports() == []


def test_the_check_sees_an_upward_import(tmp_path, monkeypatch):
    """The checker itself: a sim module importing report is reported (a check that cannot fail proves nothing)."""
    fake = tmp_path / "waterborne"
    (fake / "sim").mkdir(parents=True)
    (fake / "sim" / "__init__.py").write_text("")
    (fake / "sim" / "bad.py").write_text("def f():\n    from waterborne.report import itt\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", fake)
    found = upward_imports()
    assert len(found) == 1 and "waterborne.sim.bad (sim) imports waterborne.report (report)" in found[0]
