"""Atomic output files: results appear complete or not at all, and inputs are never overwritten."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import pandas as pd


@contextlib.contextmanager
def atomic_write(path: str | Path, *, binary: bool = False):
    """Open a temporary file beside ``path``; on success it replaces ``path`` in one step."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
    try:
        with os.fdopen(fd, "wb" if binary else "w") as handle:
            yield handle
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_frame(frame: pd.DataFrame, path: str | Path) -> Path:
    """Write a DataFrame as CSV or Parquet (by extension), atomically, full float precision."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        with atomic_write(path) as handle:
            frame.to_csv(handle, index=False, float_format="%.17g")
    elif suffix in (".parquet", ".pq"):
        with atomic_write(path, binary=True) as handle:
            frame.to_parquet(handle, index=False)
    else:
        raise ValueError(
            f"{path}: output must end in .csv or .parquet, not {suffix or 'nothing'!r}"
        )
    return path


def content_addressed_file(directory: str | Path, stem: str, suffix: str, text: str) -> Path:
    """``directory/<stem>-<hash><suffix>`` holding ``text``: written atomically once, then reused.

    Derived model files (a scaled tyre, a scaled rider) get a name from their content, so equal
    content gives the same file from any process and a file never changes once written.
    """
    import hashlib

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    target = directory / f"{stem}-{digest}{suffix}"
    if target.is_file() and target.read_text() == text:
        return target
    with atomic_write(target) as handle:
        handle.write(text)
    return target
