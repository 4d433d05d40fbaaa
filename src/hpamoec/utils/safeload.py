"""Loading a file never runs its code (docs/experiments.md, "Loading never runs code").

A pickle names the functions it calls while it is read; ``torch.load(weights_only=False)`` or
``pickle.loads`` calls whatever a file names, so a crafted checkpoint could run ``os.system``.
Everything hpamoec reads goes through one of two doors instead:

- :func:`load_torch`: ``torch.load(weights_only=True)``. torch's own unpickler builds only
  tensors, plain containers and the types allow-listed here: NumPy arrays and dtypes (a
  checkpoint's replay buffer, RNG states and observations) and ``bytes``.
- :func:`restricted_loads`: a pickle blob stored inside a checkpoint (an env snapshot, an SB3
  replay buffer or model entry) read by an unpickler that imports only the globals its caller
  lists (:class:`Allowed`), e.g. the env's own classes, never a function it was not told of.

A refused file is a one-line :class:`UnsafeFileError` (a ValueError) naming the file and the first
global it asked for.
"""

from __future__ import annotations

import io
import os
import pickle
from dataclasses import dataclass
from typing import IO, Any

#: NumPy's array and dtype pickles (``_reconstruct``, ``ndarray``, ``dtype`` and the dtype classes,
#: e.g. ``numpy.dtypes.Float32DType``), and its scalars (``scalar``, ``float32``, ...)
NUMPY_GLOBALS = frozenset({
    "numpy._core.multiarray._reconstruct", "numpy._core.multiarray.scalar", "numpy._core.numeric._frombuffer",
    "numpy.ndarray", "numpy.dtype",
    *(f"numpy.{t}" for t in ("bool_", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
                              "float16", "float32", "float64")),
    *(f"numpy.dtypes.{t}" for t in ("BoolDType", "Int8DType", "Int16DType", "Int32DType", "Int64DType",
                                     "UInt8DType", "UInt16DType", "UInt32DType", "UInt64DType", "Float16DType",
                                     "Float32DType", "Float64DType", "LongDType", "ULongDType", "LongLongDType",
                                     "ULongLongDType")),
})
#: what ``torch.load(weights_only=True)`` may build beyond torch's own set: NumPy's arrays, and
#: ``bytes``, which pickle protocol 2 (torch.save's) calls for an empty one (an empty array's data)
TORCH_GLOBALS = NUMPY_GLOBALS | {"builtins.bytes"}
#: NumPy's random generators (``Generator``, ``PCG64``, ``SeedSequence``) as they pickle themselves
NUMPY_RANDOM_GLOBALS = frozenset({
    "numpy.random._pickle.__generator_ctor", "numpy.random._pickle.__bit_generator_ctor",
    "numpy.random._pcg64.PCG64", "numpy.random._mt19937.MT19937", "numpy.random.bit_generator.SeedSequence",
    "numpy.random.bit_generator.__pyx_unpickle_SeedSequence",
})


class UnsafeFileError(ValueError):
    """A file that names a global outside the allow-list (loading it could run code)."""


def refusal(source: str, names: str) -> UnsafeFileError:
    return UnsafeFileError(f"{source} holds types that are not allowed ({names}), so loading it could run code; "
                           f"refusing to load it (hpamoec loads only the types its own files hold)")


@dataclass(frozen=True)
class Allowed:
    """What :func:`restricted_loads` may import: the exact ``module.name`` globals in ``names``,
    and any class (a type, never a function) defined in a module under one of ``class_packages``
    (its ``__module__`` too, so a class a module merely imports from elsewhere does not pass)."""

    names: frozenset[str] = frozenset()
    class_packages: tuple[str, ...] = ()

    def __or__(self, other: "Allowed") -> "Allowed":
        return Allowed(self.names | other.names, self.class_packages + other.class_packages)

    def _in_packages(self, module: str) -> bool:
        return any(module == p or module.startswith(p + ".") for p in self.class_packages)

    def admits(self, module: str, name: str, found: Any) -> bool:
        if f"{module}.{name}" in self.names:
            return True
        return (isinstance(found, type) and self._in_packages(module)
                and self._in_packages(getattr(found, "__module__", "") or ""))


class _Refused(Exception):
    pass


class _AllowListUnpickler(pickle.Unpickler):
    def __init__(self, file: IO[bytes], allowed: Allowed):
        super().__init__(file)
        self._allowed = allowed

    def find_class(self, module: str, name: str) -> Any:
        key = f"{module}.{name}"
        if key not in self._allowed.names and not self._allowed._in_packages(module):
            raise _Refused(key)  # refused before its module is even imported
        found = super().find_class(module, name)
        if not self._allowed.admits(module, name, found):
            raise _Refused(key)
        return found


def restricted_loads(blob: bytes, allowed: Allowed, source: str) -> Any:
    """``pickle.loads(blob)`` importing only what ``allowed`` admits; :class:`UnsafeFileError`
    naming ``source`` (e.g. "CKPT's env snapshot") and the refused global otherwise. Other
    failures (a class that moved, a damaged blob) propagate as pickle raises them."""
    try:
        return _AllowListUnpickler(io.BytesIO(blob), allowed).load()
    except _Refused as exc:
        raise refusal(source, str(exc)) from None


def _torch_safe_globals() -> list[Any]:
    import importlib

    found = []
    for key in TORCH_GLOBALS:
        module, _, name = key.rpartition(".")
        obj = getattr(importlib.import_module(module), name, None)
        if obj is not None:
            found.append(obj)
    return found


def load_torch(source: str | os.PathLike | IO[bytes], name: str | None = None) -> Any:
    """``torch.load(source, weights_only=True)`` on the CPU, :data:`TORCH_GLOBALS` allowed. A file
    that names anything else is refused: :class:`UnsafeFileError` naming ``name``
    (default: ``source``) and the globals it holds. Other failures (a truncated or foreign file)
    propagate as torch raises them."""
    import torch

    name = str(source) if name is None else name
    try:
        with torch.serialization.safe_globals(_torch_safe_globals()):
            return torch.load(source, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "weights_only" not in str(exc) and "Weights only" not in str(exc):
            raise
        raise refusal(name, _unsafe_globals(source, str(exc))) from None


def _unsafe_globals(source: Any, message: str) -> str:
    """The globals ``source`` names beyond the allow-list (as torch lists them), else the line of
    torch's message that names the type."""
    import torch

    try:
        if hasattr(source, "seek"):
            source.seek(0)
        names = [g for g in torch.serialization.get_unsafe_globals_in_checkpoint(source) if g not in TORCH_GLOBALS]
    except Exception:  # not a zip checkpoint: torch's message says what it refused
        names = []
    if names:
        return ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")
    lines = [ln.strip() for ln in message.splitlines() if "global" in ln.lower() or "got <class" in ln]
    return " ".join((lines[0] if lines else "an unknown type").split())[:160]
