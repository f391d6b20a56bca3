"""The layout promises: one import package, no import cycle among its modules, no sys.path
edits, and kernels/ free of I/O, plotting and orchestration imports."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {
    "gearsweep": "gearsweep",
    "gearsweep.kernels": "kernels",
    "gearsweep.study": "study",
    "gearsweep.bench": "bench",
}
#: what kernels/ may not import: I/O, plotting, orchestration
NOT_IN_KERNELS = ("pyarrow", "pandas", "matplotlib", "duckdb", "dask", "jinja2", "gearsweep.study")


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg, folder in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            mods[".".join([pkg, *rel.parts]).removesuffix(".__init__")] = path
    return mods


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def _module_level_deps(path: Path, mods: dict[str, Path]) -> set[str]:
    deps = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("gearsweep"):
            for a in node.names:
                name = f"{node.module}.{a.name}"
                deps.add(name if name in mods else node.module)
    return {d for d in deps if d in mods}


def test_no_import_cycle():
    mods = _modules()
    graph = {m: _module_level_deps(p, mods) - {m} for m, p in mods.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(u: str, stack: list[str]) -> None:
        state[u] = 1
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v) :] + [v])
            elif v not in state:
                visit(v, stack + [v])
        state[u] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, f"import cycles: {cycles}"


def test_no_sys_path_edits():
    offenders = [
        str(p.relative_to(ROOT))
        for p in _modules().values()
        if "sys.path" in p.read_text(encoding="utf-8")
    ]
    assert not offenders


def test_kernels_do_no_io_plotting_or_orchestration():
    bad = {}
    for name, path in _modules().items():
        if name.startswith("gearsweep.kernels"):
            hits = [i for i in _imports(path) if i.startswith(NOT_IN_KERNELS)]
            if hits:
                bad[name] = hits
    assert not bad, bad


def test_every_module_imports_through_the_package():
    """No module imports the folders by their bare names (kernels, study, bench)."""
    bare = {
        str(p.relative_to(ROOT)): sorted(
            i for i in _imports(p) if i.split(".")[0] in {"kernels", "study", "bench"}
        )
        for p in [*_modules().values(), *(ROOT / "tests").glob("*.py")]
    }
    assert not {k: v for k, v in bare.items() if v}
