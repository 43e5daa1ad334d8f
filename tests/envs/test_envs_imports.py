"""es_bench.envs imports: no import hidden in a function except of an optional heavy engine.

An import moved into a function to dodge an import circle hides the circle; tests/test_layering.py
checks that the package has no circles. Inside es_bench.envs, only the optional engines (ale_py,
mujoco) and pygame, which are slow to import and not needed to build an env or step it headless,
may be imported in a function.
"""

import ast
from pathlib import Path

ENVS = Path(__file__).resolve().parents[2] / "es_bench" / "envs"
LAZY_OK = {"ale_py", "mujoco", "pygame"}


def _function_imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    found += [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom):
                    found.append("." * node.level + (node.module or ""))
    return found


def test_only_optional_engines_are_imported_inside_functions():
    bad = sorted(
        f"{path.relative_to(ENVS.parent)}: {name}"
        for path in ENVS.rglob("*.py")
        for name in _function_imports(path)
        if name.split(".")[0] not in LAZY_OK
    )
    assert not bad, "\n".join(bad)


def test_no_type_checking_imports():
    bad = [str(p) for p in ENVS.rglob("*.py") if "TYPE_CHECKING" in p.read_text(encoding="utf-8")]
    assert not bad
