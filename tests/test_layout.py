"""The package's import graph runs one way: modules <- objectives <- envs, data <- trainers."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "torchrl_lapal"
#: A sub-package may import from sub-packages of a lower rank only (and from itself).
RANK = {"utils": 0, "viz": 0, "modules": 1, "objectives": 2, "envs": 3, "data": 3, "trainers": 4}


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.module.startswith("torchrl_lapal")
        ):
            yield node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("torchrl_lapal"):
                    yield alias.name, []


def _part(module: str) -> str | None:
    parts = module.split(".")
    return parts[1].removesuffix(".py") if len(parts) > 1 else None


def test_imports_run_one_way_and_use_public_names_only():
    problems = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE)
        if rel.name == "__init__.py" and len(rel.parts) == 1:
            continue  # the top level re-exports from everywhere
        here = rel.parts[0].removesuffix(".py")
        for module, names in _imports(path):
            there = _part(module)
            if there is None:
                problems.append(f"{rel}: imports the top-level package")
                continue
            if there != here and RANK[there] >= RANK[here]:
                problems.append(f"{rel}: {here} imports {module} ({there} is not below it)")
            if there != here:
                private = [n for n in names if n.startswith("_")]
                if private:
                    problems.append(f"{rel}: private {private} from {module}")
    assert not problems, "\n".join(problems)
