"""Writes the intersphinx inventories of torch, tensordict and torchrl, offline.

The docs build has no internet, so Sphinx cannot download ``objects.inv`` from
the three sites. This script builds equivalent inventories from the *installed*
packages: every public name (``__all__`` of the modules TorchRL and tensordict
document, the torch names our docstrings use) mapped to the page where the
site documents it, following each site's URL layout
(``generated/<full name>.html#<full name>``). Each object is listed under its
public path and under its defining module's path, so that both the names in our
docstrings and the annotations autodoc renders resolve. Run by ``docs/conf.py``
at build time; the links are not checked here (no network).

    python docs/make_inventories.py docs/_inventories
"""

from __future__ import annotations

import importlib
import inspect
import sys
import zlib
from pathlib import Path

SITES = {
    "torch": "https://docs.pytorch.org/docs/stable/",
    "tensordict": "https://docs.pytorch.org/tensordict/stable/",
    "torchrl": "https://docs.pytorch.org/rl/stable/",
}

TORCH_NAMES = {
    # name: page (relative to the torch site)
    "torch.Tensor": "tensors.html",
    "torch.Size": "size.html",
    "torch.device": "tensor_attributes.html",
    "torch.dtype": "tensor_attributes.html",
}
TORCH_GENERATED = [
    "torch.nn.Module",
    "torch.nn.Linear",
    "torch.nn.Parameter",
    "torch.nn.Tanh",
    "torch.nn.ReLU",
    "torch.nn.LeakyReLU",
    "torch.optim.Adam",
    "torch.optim.Optimizer",
    "torch.compile",
    "torch.func.grad_and_value",
    "torch.func.functional_call",
    "torch.manual_seed",
    "torch.no_grad",
    "torch.randn",
    "torch.load",
    "torch.save",
]
DOCUMENTED_MODULES = {
    "tensordict": ["tensordict", "tensordict.nn"],
    "torchrl": [
        "torchrl.envs",
        "torchrl.envs.transforms",
        "torchrl.data",
        "torchrl.data.replay_buffers",
        "torchrl.objectives",
        "torchrl.objectives.value",
        "torchrl.collectors",
        "torchrl.trainers",
        "torchrl.modules",
        "torchrl.record.loggers",
    ],
}


def _role(obj) -> str:
    if inspect.isclass(obj):
        return "py:class"
    if callable(obj):
        return "py:function"
    return "py:data"


def _entries(package: str) -> dict[str, tuple[str, str]]:
    """``{name: (role, uri)}`` for one package."""
    out: dict[str, tuple[str, str]] = {}
    if package == "torch":
        for name, page in TORCH_NAMES.items():
            out[name] = ("py:class", f"{page}#{name}")
        for name in TORCH_GENERATED:
            module, _, attr = name.rpartition(".")
            obj = getattr(importlib.import_module(module), attr)
            out[name] = (_role(obj), f"generated/{name}.html#{name}")
        return out
    for module_name in DOCUMENTED_MODULES[package]:
        module = importlib.import_module(module_name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr, None)
            if obj is None or inspect.ismodule(obj):
                continue
            public = f"{module_name}.{attr}"
            uri = f"reference/generated/{public}.html#{public}"
            out.setdefault(public, (_role(obj), uri))
            defining = getattr(obj, "__module__", None)
            qualname = getattr(obj, "__qualname__", attr)
            if defining and defining.startswith(package):
                out.setdefault(f"{defining}.{qualname}", (_role(obj), uri))
    return out


def write_inventory(path: Path, project: str, version: str, entries) -> None:
    header = (
        "# Sphinx inventory version 2\n"
        f"# Project: {project}\n# Version: {version}\n"
        "# The remainder of this file is compressed using zlib.\n"
    ).encode()
    body = "".join(
        f"{name} {role} 1 {uri} -\n" for name, (role, uri) in sorted(entries.items())
    ).encode()
    path.write_bytes(header + zlib.compress(body))


def main(out_dir: str) -> None:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for package in SITES:
        version = importlib.import_module(package).__version__
        entries = _entries(package)
        write_inventory(out / f"{package}.inv", package, str(version), entries)
        print(f"{package} {version}: {len(entries)} names -> {out / (package + '.inv')}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).parent / "_inventories"))
