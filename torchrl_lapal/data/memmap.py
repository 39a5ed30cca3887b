"""A reader of TensorDict's memmap folders that accepts plain tensors only, so reading runs no code.

``TensorDict.load_memmap`` restores whatever a folder describes: non-tensor entries are
unpickled (``other.pickle``) and class names in ``meta.json`` are resolved, so a folder
from elsewhere (demonstrations, a replay segment) can run code when loaded.
:func:`load_tensor_folder` reads the same layout itself: each ``meta.json`` may list only
tensors of a known dtype and sub-folders of plain ``TensorDict`` type, nothing else may
lie in the folder, and each tensor file must have exactly the size its shape and dtype
give. Anything else raises :class:`UnsafeFolderError` naming the file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import torch
from tensordict import TensorDict

__all__ = ["UnsafeFolderError", "load_tensor_folder"]

_DTYPES = {
    str(d): d
    for d in (
        torch.float16,
        torch.bfloat16,
        torch.float32,
        torch.float64,
        torch.uint8,
        torch.int8,
        torch.int16,
        torch.int32,
        torch.int64,
        torch.bool,
    )
}
_TENSORDICT_TYPE = "<class 'tensordict._td.TensorDict'>"
_TENSOR_FIELDS = {"device", "shape", "dtype", "is_nested"}
_HEADER_FIELDS = {"shape", "device", "_type"}


class UnsafeFolderError(ValueError):
    """A memmap folder holds something other than plain tensors, or a damaged tensor file."""


def _shape(value, where: Path) -> list[int]:
    if not (isinstance(value, list) and all(isinstance(v, int) and v >= 0 for v in value)):
        raise UnsafeFolderError(f"{where}: invalid shape {value!r}")
    return value


def _plain_name(key: str) -> bool:
    """A key that names a file in this folder: no separators, not ``.``/``..``, not empty."""
    return bool(key) and key not in (".", "..") and not any(c in key for c in "/\\\0")


def load_tensor_folder(path: str | Path) -> TensorDict:
    """Loads a folder written by ``TensorDict.memmap`` that holds plain tensors only.

    Examples:
        >>> import tempfile
        >>> td = TensorDict(a=torch.arange(6.0).reshape(3, 2), nested=TensorDict(b=torch.ones(3, dtype=torch.bool), batch_size=[3]), batch_size=[3])
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = td.memmap(d + "/td")
        ...     back = load_tensor_folder(d + "/td")
        ...     torch.equal(back["a"], td["a"]), back["nested", "b"].dtype, back.batch_size
        (True, torch.bool, torch.Size([3]))
    """
    path = Path(path)
    meta_file = path / "meta.json"
    if not meta_file.is_file():
        raise UnsafeFolderError(f"{meta_file} not found")
    if meta_file.is_symlink() or path.is_symlink():
        raise UnsafeFolderError(f"{meta_file}: symbolic links are not followed")
    try:
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UnsafeFolderError(f"{meta_file} is not valid JSON: {err}") from err
    if not isinstance(meta, dict):
        raise UnsafeFolderError(f"{meta_file} is not a JSON object")
    if meta.get("_type") != _TENSORDICT_TYPE:
        raise UnsafeFolderError(
            f"{meta_file}: type {meta.get('_type')!r} is not a plain TensorDict (only tensors are read)"
        )
    expected = {"meta.json"}
    entries: dict[str, torch.Tensor | TensorDict] = {}
    for key, info in meta.items():
        if key in _HEADER_FIELDS:
            continue
        if not _plain_name(key):
            raise UnsafeFolderError(f"{meta_file}: entry name {key!r} is not a plain file name")
        if not isinstance(info, dict):
            raise UnsafeFolderError(f"{meta_file}: entry {key!r} is not described by an object")
        if info == {"type": "TensorDict"}:
            expected.add(key)
            if (path / key).is_symlink():
                raise UnsafeFolderError(f"{path / key} is a symbolic link")
            entries[key] = load_tensor_folder(path / key)
            continue
        if set(info) != _TENSOR_FIELDS or info.get("is_nested") is not False:
            raise UnsafeFolderError(
                f"{meta_file}: entry {key!r} is not a plain tensor ({info!r}); "
                "non-tensor entries are refused because reading them can run code"
            )
        dtype = _DTYPES.get(str(info["dtype"]))
        if dtype is None:
            raise UnsafeFolderError(
                f"{meta_file}: entry {key!r} has unsupported dtype {info['dtype']!r}"
            )
        shape = _shape(info["shape"], meta_file)
        file = path / f"{key}.memmap"
        expected.add(file.name)
        numel = math.prod(shape)
        size = numel * torch.empty((), dtype=dtype).element_size()
        if numel == 0 and not file.exists():  # tensordict writes no file for an empty tensor
            entries[key] = torch.empty(shape, dtype=dtype)
            continue
        if file.is_symlink():
            raise UnsafeFolderError(f"{file} is a symbolic link")
        if not file.is_file() or file.stat().st_size != size:
            found = file.stat().st_size if file.is_file() else "no file"
            raise UnsafeFolderError(
                f"{file}: expected {size} bytes for shape {shape} {dtype}, found {found}"
            )
        data = torch.from_file(str(file), shared=False, size=numel, dtype=dtype)
        entries[key] = data.reshape(shape)
    unexpected = sorted(p.name for p in path.iterdir() if p.name not in expected)
    if unexpected:
        raise UnsafeFolderError(
            f"{path}: unexpected files {unexpected} (only the tensors meta.json lists are read)"
        )
    batch = _shape(meta.get("shape", []), meta_file)
    try:
        return TensorDict(entries, batch_size=batch)
    except RuntimeError as err:
        raise UnsafeFolderError(
            f"{meta_file}: entries do not match the batch shape {batch}"
        ) from err
