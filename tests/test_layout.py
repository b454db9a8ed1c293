"""The package's layout, read from the modules' own imports: wings stacked in one direction.

kernels (compiled) < common < sim < learn < run < report < cli: a module may import its own
wing and the wings below it, never one above, and no chain of imports comes back to where it
started (lazy imports inside functions count too). The package's __init__ (the version, the
env's registration) and __main__ (`python -m corridor_rl`, the command line) are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import corridor_rl

PACKAGE = Path(corridor_rl.__file__).parent
LAYERS = ("kernels", "common", "sim", "learn", "run", "report", "cli")


def modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(("corridor_rl", *parts))] = path
    return found


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The corridor_rl modules that `path` imports, anywhere in the file."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        out |= {n for n in names if n in known}
    return out


def wing(module: str) -> str:
    return module.split(".")[1]


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    outside = ("corridor_rl", "corridor_rl.__main__")
    return {m: imports_of(p, known) - {m} for m, p in mods.items() if m not in outside}


def test_every_module_sits_in_a_wing():
    for module in graph():
        assert wing(module) in LAYERS, f"{module} is outside the wings {LAYERS}"


def test_imports_point_down_the_wings():
    rank = {name: i for i, name in enumerate(LAYERS)}
    upward = [
        f"{m} imports {dep}"
        for m, deps in graph().items()
        for dep in deps
        if dep != "corridor_rl" and rank[wing(dep)] > rank[wing(m)]
    ]
    assert not upward, upward


def test_no_import_circle():
    edges = graph()
    state: dict[str, int] = {}  # 1 on the current path, 2 done

    def visit(m, path):
        state[m] = 1
        for dep in sorted(edges.get(m, ())):
            if state.get(dep) == 1:
                raise AssertionError(" -> ".join([*path, m, dep]))
            if dep not in state:
                visit(dep, [*path, m])
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [])


def test_the_checker_sees_a_wrong_way_import(tmp_path):
    # The test above must be able to fail: an import of run/ from sim/ is reported.
    source = tmp_path / "bad.py"
    source.write_text("def f():\n    from corridor_rl.run import experiment\n")
    found = imports_of(source, set(modules()))
    assert "corridor_rl.run.experiment" in found
