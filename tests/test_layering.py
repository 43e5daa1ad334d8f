"""The package's house plan, checked: which rooms may import which, and no import circles.

Every ``import`` in every module counts, at module level or inside a function, so an import
moved into a function to dodge a circle still shows up as the circle it is. See
docs/architecture.md for the plan these rules encode.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "es_bench"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


MODULES = _modules()


def _resolve(current: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = current.split(".") if is_package else current.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def _imports(name: str, path: Path) -> set[str]:
    """Every module that ``name`` imports (es_bench modules and third-party top-level names)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(name, path.name == "__init__.py", node)
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in MODULES else target)
        elif isinstance(node, ast.Call) and _is_import_module(node):
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                found.add(arg.value)
    return found


def _is_import_module(node: ast.Call) -> bool:
    func = node.func
    return (isinstance(func, ast.Attribute) and func.attr == "import_module") or (
        isinstance(func, ast.Name) and func.id == "import_module"
    )


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _internal(name: str) -> set[str]:
    return {m for m in GRAPH[name] if m in MODULES and m != name}


def _in(module: str, room: str) -> bool:
    return module == room or module.startswith(room + ".")


# (room, rooms it must not import)
FORBIDDEN = [
    ("es_bench.envs", ("es_bench.algos", "es_bench.protocols", "es_bench.zoo", "es_bench.cli")),
    ("es_bench.algos", ("es_bench.protocols", "es_bench.zoo", "es_bench.cli")),
    ("es_bench.protocols", ("es_bench.zoo", "es_bench.cli")),
    ("es_bench.zoo", ("es_bench.protocols", "es_bench.cli")),
    (
        "es_bench.protocols.store",
        (
            "es_bench.protocols.study",
            "es_bench.protocols.execution",
            "es_bench.protocols.results",
        ),
    ),
    ("es_bench.protocols.study", ("es_bench.protocols.execution", "es_bench.protocols.results")),
    ("es_bench.protocols.results", ("es_bench.protocols.execution", "es_bench.protocols.study")),
    (
        "es_bench.errors",
        ("es_bench.envs", "es_bench.algos", "es_bench.protocols", "es_bench.zoo", "es_bench.cli"),
    ),
]


@pytest.mark.parametrize(("room", "forbidden"), FORBIDDEN, ids=[r for r, _ in FORBIDDEN])
def test_rooms_import_only_downwards(room: str, forbidden: tuple[str, ...]) -> None:
    bad = sorted(
        f"{name} imports {target}"
        for name in GRAPH
        if _in(name, room)
        for target in _internal(name)
        if any(_in(target, f) for f in forbidden)
    )
    assert not bad, "\n".join(bad)


def _cycles() -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(_internal(v)):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return components


def test_the_import_graph_has_no_circles() -> None:
    assert _cycles() == []


def test_the_layering_test_sees_a_circle() -> None:
    """The checker itself: a circle added to the graph is found."""
    GRAPH["es_bench.errors"].add("es_bench.envs.reference")
    GRAPH["es_bench.envs.reference"].add("es_bench.errors")
    try:
        assert any("es_bench.errors" in c for c in _cycles())
    finally:
        GRAPH["es_bench.errors"].discard("es_bench.envs.reference")


def test_the_es_core_imports_with_numpy_alone(tmp_path: Path) -> None:
    """In an interpreter that sees only NumPy and es_bench (no site-packages), the core works."""
    import numpy as np

    site = Path(np.__file__).resolve().parents[1]
    for entry in site.glob("numpy*"):
        (tmp_path / entry.name).symlink_to(entry)
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from es_bench.algos.es_core import OpenAIES
        es = OpenAIES(np.zeros(3, dtype=np.float32), population_size=4, sigma=0.1,
                      learning_rate=0.01, seed=0)
        ask = es.ask()
        es.tell(ask, np.arange(4, dtype=np.float64))
        heavy = sorted({"gymnasium", "torch", "stable_baselines3"} & set(sys.modules))
        print("ok", es.theta.shape, heavy)
        """
    )
    env = {"PYTHONPATH": f"{tmp_path}:{PACKAGE.parent}", "PATH": "/usr/bin:/bin"}
    proc = subprocess.run(
        [sys.executable, "-S", "-c", code], capture_output=True, text=True, timeout=120, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert "ok (3,) []" in proc.stdout
