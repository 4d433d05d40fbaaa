"""Atomic file writes: a crash never leaves a half-written file behind."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (ending in ``suffix``, for writers that pick the
    format from the name); on success it is renamed over ``path``, on error removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600 files; give the file the usual permissions
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None], mode: str = "wb") -> Path:
    """Write through ``write(fileobj)`` to a temporary file beside ``path``, then rename over it."""
    with atomic_path(path) as tmp:
        with open(tmp, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write(path, lambda fh: fh.write(text), mode="w")


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def read_json(path: str | os.PathLike, default: Any = None) -> Any:
    """The JSON in ``path``, or ``default`` when the file is missing or not valid JSON."""
    path = Path(path)
    if not path.exists():
        return default
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return default


def read_csv_frame(path: str | os.PathLike) -> Any:
    """``pandas.read_csv(path)``; a file that is empty, not UTF-8 text or not parsable as CSV is a
    one-line ValueError naming it (pandas' own messages name no file)."""
    import pandas as pd

    try:
        return pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{path} is empty (no CSV header)") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is damaged: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except pd.errors.ParserError as exc:
        raise ValueError(f"{path} is damaged: not a readable CSV ({' '.join(str(exc).split())[:160]})") from None


def merge_json(path: str | os.PathLike, updates: dict[str, Any]) -> dict[str, Any]:
    """Update the top-level keys of the JSON object in ``path`` (atomically); returns the result."""
    data = read_json(path, {})
    data = dict(data) if isinstance(data, dict) else {}
    data.update(updates)
    atomic_write_json(path, data)
    return data


def atomic_savefig(fig: Any, path: str | os.PathLike, **kwargs: Any) -> Path:
    """``fig.savefig`` into ``path`` atomically (the format from its suffix: a crash leaves no
    truncated image), and the matplotlib figure closed whether or not it was written."""
    import matplotlib.pyplot as plt

    path = Path(path)
    try:
        with atomic_path(path, suffix=path.suffix) as tmp:
            fig.savefig(tmp, **kwargs)
    finally:
        plt.close(fig)
    return path


def atomic_torch_save(obj: Any, path: str | os.PathLike, header: dict[str, Any] | None = None) -> Path:
    """``torch.save`` to ``path`` atomically (a crash keeps the previous file).

    ``header``: a small JSON object stored beside the pickle inside the zip archive (member
    ``archive/hpamoec_header.json``), readable with :func:`read_torch_header` without unpickling
    the payload; ``torch.load`` ignores it.
    """
    import io as _io

    import torch

    buf = _io.BytesIO()
    torch.save(obj, buf)
    if header is not None:
        import zipfile

        with zipfile.ZipFile(buf, "a") as zf:
            zf.writestr(f"archive/{TORCH_HEADER}", json.dumps(header))
    data = buf.getvalue()
    return atomic_write(path, lambda fh: fh.write(data))


TORCH_HEADER = "hpamoec_header.json"


def read_torch_header(path: str | os.PathLike) -> dict[str, Any] | None:
    """The header :func:`atomic_torch_save` stored in ``path``; None when the file has none."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            names = [n for n in zf.namelist() if n.endswith("/" + TORCH_HEADER)]
            return json.loads(zf.read(names[0])) if names else None
    except (zipfile.BadZipFile, json.JSONDecodeError, OSError):
        return None
