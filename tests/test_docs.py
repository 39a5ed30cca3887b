"""The API reference covers every public name, and every public name documents an example."""

from __future__ import annotations

import importlib
import inspect
import re
from pathlib import Path

import pytest

import torchrl_lapal

ROOT = Path(__file__).resolve().parents[1]
API = (ROOT / "docs" / "api.rst").read_text()
PUBLIC_MODULES = [
    "torchrl_lapal",
    "torchrl_lapal.envs",
    "torchrl_lapal.modules",
    "torchrl_lapal.objectives",
    "torchrl_lapal.data",
    "torchrl_lapal.data.minari_io",
    "torchrl_lapal.trainers.configs",
    "torchrl_lapal.trainers",
    "torchrl_lapal.trainers.distributed",
    "torchrl_lapal.modules.sac",
    "torchrl_lapal.modules.functional",
    "torchrl_lapal.viz",
    "torchrl_lapal.utils",
]
# Constants carry no docstring of their own; they are documented where they are defined.
CONSTANTS = {
    "REWARD_FORMS",
    "TRANSITION_KEYS",
    "LAPAL_MODES",
    "TRANSFER_ROWS",
}


def _documented() -> set[str]:
    """``module.name`` for every entry of an autosummary block in docs/api.rst."""
    names, module = set(), None
    for line in API.splitlines():
        m = re.match(r"\.\. currentmodule:: (\S+)", line)
        if m:
            module = m.group(1)
        elif module and re.match(r"^   [A-Za-z_]\w*$", line):
            names.add(f"{module}.{line.strip()}")
    return names


def _public_names():
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            yield module_name, name, getattr(module, name)


def test_every_public_name_appears_in_the_api_reference():
    documented = _documented()
    top = set(torchrl_lapal.__all__)
    missing = []
    for module_name, name, _ in _public_names():
        # Re-exports of top-level names are documented at the top level.
        where = "torchrl_lapal" if name in top else module_name
        if f"{where}.{name}" not in documented:
            missing.append(f"{module_name}.{name}")
    assert not missing, f"not in docs/api.rst: {missing}"
    # ...and the reference lists nothing that does not exist.
    for entry in documented:
        module_name, _, name = entry.rpartition(".")
        assert hasattr(importlib.import_module(module_name), name), entry


@pytest.mark.parametrize("name", torchrl_lapal.__all__)
def test_top_level_names_have_a_docstring_with_an_example(name):
    obj = getattr(torchrl_lapal, name)
    if name in CONSTANTS:
        return
    doc = inspect.getdoc(obj) or ""
    assert len(doc.splitlines()) >= 3, f"{name} has no real docstring"
    assert ">>> " in doc, f"{name}'s docstring has no example"


def test_subpackage_functions_and_classes_have_docstrings():
    bare = [
        f"{m}.{n}"
        for m, n, obj in _public_names()
        if n not in CONSTANTS
        and (inspect.isclass(obj) or inspect.isfunction(obj))
        and not (inspect.getdoc(obj) or "").strip()
    ]
    assert not bare, f"public names without a docstring: {bare}"
