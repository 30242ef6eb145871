"""S1 checkpoint files: their format, its checks, and a reader that needs no torch.

Training writes checkpoints with ``torch.save`` (``train.save_checkpoint``): a zip
archive holding a pickle (``data.pkl``) whose tensors point at raw little-endian
storages (``data/<key>``).  Jobs that only *run* S1 (evaluation, relabelling,
probes) read that archive here into numpy arrays, so they never import torch
(about 2 CPU-s per process).  The unpickler admits only the globals a dualmp
checkpoint contains (an ``OrderedDict``, float/int storages and the tensor
rebuild function), as ``torch.load(weights_only=True)`` does; anything else is a
``CheckpointError`` naming the file.
"""
from __future__ import annotations

import collections
import io
import pickle
import zipfile
from pathlib import Path

import numpy as np

from ..io import CorruptFileError

FORMAT = "dualmp-s1-policy"
FORMAT_VERSION = 1

_STORAGE_DTYPES = {
    "FloatStorage": np.float32, "DoubleStorage": np.float64, "HalfStorage": np.float16,
    "LongStorage": np.int64, "IntStorage": np.int32, "ShortStorage": np.int16,
    "CharStorage": np.int8, "ByteStorage": np.uint8, "BoolStorage": np.bool_,
}


class CheckpointError(CorruptFileError):
    """A checkpoint file that is missing, unreadable or not a dualmp S1 policy."""


def corrupt(path: str | Path, exc: BaseException) -> CheckpointError:
    """The error for a file that does not read as a checkpoint, with the reader's first line."""
    detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return CheckpointError(f"checkpoint {path} is corrupt or not a torch file ({detail[:200]})")


def missing(path: Path) -> None:
    """CheckpointError when ``path`` is not a file."""
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")


def check_format(ckpt, path: str | Path) -> dict:
    """``ckpt`` if it is a dualmp S1 checkpoint of this format version, else CheckpointError."""
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a dualmp S1 checkpoint")
    if int(ckpt.get("format_version", -1)) != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {ckpt.get('format_version')} != {FORMAT_VERSION}")
    return ckpt


def _rebuild_array(storage: np.ndarray, offset: int, size, stride, *_ignored) -> np.ndarray:
    """``torch._utils._rebuild_tensor_v2`` for numpy: a strided view, copied to own its memory."""
    item = storage.itemsize
    view = np.lib.stride_tricks.as_strided(storage[offset:], shape=tuple(size),
                                           strides=tuple(s * item for s in stride))
    return np.array(view)


class _Unpickler(pickle.Unpickler):
    def __init__(self, fh, archive: zipfile.ZipFile, prefix: str) -> None:
        super().__init__(fh)
        self._archive, self._prefix = archive, prefix

    def find_class(self, module: str, name: str):
        if module == "collections" and name == "OrderedDict":
            return collections.OrderedDict
        if module == "torch._utils" and name == "_rebuild_tensor_v2":
            return _rebuild_array
        if module == "torch" and name in _STORAGE_DTYPES:
            return _STORAGE_DTYPES[name]
        raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a checkpoint")

    def persistent_load(self, pid):
        kind, dtype, key, _location, numel = pid
        if kind != "storage" or not isinstance(dtype, type):
            raise pickle.UnpicklingError(f"unexpected persistent id {pid!r}")
        raw = self._archive.read(f"{self._prefix}data/{key}")
        return np.frombuffer(raw, dtype=np.dtype(dtype).newbyteorder("<"), count=int(numel))


def read_checkpoint(path: str | Path) -> dict:
    """A checkpoint written by ``torch.save`` with every tensor as a numpy array (no torch)."""
    path = Path(path)
    missing(path)
    try:
        with zipfile.ZipFile(path) as archive:
            pkl = next(n for n in archive.namelist() if n.endswith("data.pkl"))
            prefix = pkl[: -len("data.pkl")]
            order = prefix + "byteorder"
            if order in archive.namelist() and archive.read(order).strip() != b"little":
                raise pickle.UnpicklingError("big-endian storages")
            ckpt = _Unpickler(io.BytesIO(archive.read(pkl)), archive, prefix).load()
    except (zipfile.BadZipFile, StopIteration, KeyError, EOFError, pickle.UnpicklingError, ValueError,
            TypeError) as exc:
        raise corrupt(path, exc) from None
    return check_format(ckpt, path)
