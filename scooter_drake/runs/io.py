"""Reading and writing runs and data sets (CSV or Parquet + YAML sidecar).

``read_run`` and ``read_dataset`` validate everything they read and raise
:class:`~scooter_drake.runs.format.RunFormatError` on any defect; ``write_run`` validates
before writing, writes atomically and never overwrites silently.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from scooter_drake import yaml_io

from .format import (
    DATA_EXTENSIONS,
    Run,
    RunFormatError,
    RunMetadata,
    level_sort_key,
    metadata_from_dict,
    metadata_to_dict,
    sidecar_path,
)
from .validate import check_columns, validate_frame

__all__ = [
    "DATASET_FILE",
    "read_dataset",
    "read_dataset_info",
    "read_metadata",
    "read_run",
    "write_run",
]

DATASET_FILE = "dataset.yaml"
"""Optional data-set descriptor in a data-set folder."""
_DATASET_KEYS = ("name", "description", "notes", "extra", "format_version")


def _kind(path: Path) -> str:
    ext = path.suffix.lower()
    if ext not in DATA_EXTENSIONS:
        msg = f"unsupported extension, use one of {DATA_EXTENSIONS}"
        raise RunFormatError(path, "file", path.suffix, msg)
    return "csv" if ext == ".csv" else "parquet"


def _line_of(message: str) -> int | None:
    m = re.search(r"line (\d+)", message)
    return int(m.group(1)) if m else None


def _read_csv_text(path: Path) -> pd.DataFrame:
    """Read a CSV as text cells (exact float parsing happens later)."""
    try:
        raw = pd.read_csv(
            path,
            header=None,
            dtype=str,
            keep_default_na=False,
            na_filter=False,
            encoding="utf-8",
            engine="c",
        )
    except pd.errors.EmptyDataError:
        raise RunFormatError(path, "file", "", "empty file") from None
    except pd.errors.ParserError as exc:
        line = _line_of(str(exc))
        row = None if line is None else line - 2
        raise RunFormatError(path, "file", str(exc), "malformed CSV", row=row) from None
    except UnicodeDecodeError as exc:
        bad = exc.object[exc.start : exc.end]
        raise RunFormatError(path, "file", bad, "not UTF-8 text", row=None) from None
    except (OSError, ValueError) as exc:
        raise RunFormatError(path, "file", str(exc), "unreadable file") from None
    names = [str(x).strip() for x in raw.iloc[0].tolist()]
    body = raw.iloc[1:].reset_index(drop=True)
    body.columns = range(len(names))
    check_columns(names, path)
    body.columns = names
    return body


def _read_parquet(path: Path) -> pd.DataFrame:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RunFormatError(path, "file", str(exc)[:200], "unreadable Parquet file") from None
    check_columns(table.column_names, path)
    for name, col in zip(table.column_names, table.columns, strict=True):
        typ = col.type
        if not (pa.types.is_floating(typ) or pa.types.is_integer(typ)):
            first = col[0].as_py() if len(col) else None
            raise RunFormatError(path, name, first, f"non-numeric column type {typ}", row=0)
        if col.null_count:
            row = int(np.argmax(col.is_null().to_numpy(zero_copy_only=False)))
            raise RunFormatError(path, name, None, "missing value (null)", row=row)
    try:
        return table.to_pandas()
    except (pa.ArrowException, ValueError) as exc:  # pragma: no cover - defensive
        raise RunFormatError(path, "file", str(exc)[:200], "unreadable Parquet file") from None


def read_metadata(path: str | Path) -> RunMetadata:
    """Read and validate the YAML sidecar of a run data file.

    Parameters
    ----------
    path : str or Path
        The data file (``.csv``/``.parquet``) or the sidecar itself (``.yaml``).

    Returns
    -------
    RunMetadata

    Raises
    ------
    RunFormatError
        Missing or unreadable sidecar, malformed YAML, missing/invalid fields.
    """
    side = sidecar_path(path)
    if not side.is_file():
        raise RunFormatError(side, "sidecar", side.name, "missing YAML sidecar <stem>.yaml")
    doc = _load_yaml(side)
    return metadata_from_dict(doc, side)


def _load_yaml(path: Path) -> Any:
    """The sidecar's data (:mod:`scooter_drake.yaml_io`: a key written twice is refused)."""
    try:
        return yaml_io.load(path)
    except OSError as exc:
        raise RunFormatError(path, "sidecar", str(exc), "unreadable YAML file") from None
    except yaml_io.YamlError as exc:
        if exc.key is not None:  # a key written twice
            message = f"line {exc.line}: {exc.message}"
            raise RunFormatError(path, str(exc.key), exc.value, message) from None
        where = "" if exc.line is None else f" (line {exc.line}, column {exc.column})"
        raise RunFormatError(path, "sidecar", exc.value, exc.message + where) from None


def read_run(path: str | Path) -> Run:
    """Read and validate one run (data file + ``<stem>.yaml`` sidecar).

    Parameters
    ----------
    path : str or Path
        ``.csv`` or ``.parquet``/``.pq`` data file.

    Returns
    -------
    Run
        float64 data (columns in file order, RangeIndex), metadata, path, absent signals.

    Raises
    ------
    RunFormatError
        Any format violation (see ``docs/run-format.md``).
    """
    path = Path(path)
    kind = _kind(path)
    if not path.is_file():
        raise RunFormatError(path, "file", str(path), "no such file")
    meta = read_metadata(path)
    raw = _read_csv_text(path) if kind == "csv" else _read_parquet(path)
    data = validate_frame(raw, meta, path, sidecar=sidecar_path(path))
    return Run(data=data, meta=meta, path=path)


def read_dataset_info(folder: str | Path) -> dict[str, Any]:
    """Read the optional ``dataset.yaml`` of a data-set folder.

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    dict
        Keys ``name``, ``description``, ``notes`` (str) and ``extra`` (dict); empty when the
        folder has no ``dataset.yaml``.

    Raises
    ------
    RunFormatError
    """
    path = Path(folder) / DATASET_FILE
    if not path.exists():
        return {}
    doc = _load_yaml(path)
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise RunFormatError(path, "dataset", type(doc).__name__, "expected a YAML mapping")
    for key, val in doc.items():
        if key not in _DATASET_KEYS:
            raise RunFormatError(path, str(key), val, f"unknown key, expected {_DATASET_KEYS}")
        if key == "extra" and not isinstance(val, dict):
            raise RunFormatError(path, key, val, "expected a mapping")
        if key in ("name", "description", "notes") and not isinstance(val, str):
            raise RunFormatError(path, key, val, "expected a string")
    return {k: v for k, v in doc.items() if k != "format_version"}


def read_dataset(folder: str | Path) -> list[Run]:
    """Read every run of a data-set folder, sorted by braking level then repetition.

    Hidden files (``.name``) are ignored.  Named levels sort light < medium < heavy before
    numeric S_b levels (ascending).

    Parameters
    ----------
    folder : str or Path
        Folder holding ``<stem>.csv|parquet`` + ``<stem>.yaml`` pairs and optionally
        ``dataset.yaml``.

    Returns
    -------
    list of Run

    Raises
    ------
    RunFormatError
        Not a folder, no runs, orphan sidecars, two data files sharing a stem, duplicated
        run ids or (level, repetition) pairs, or any invalid run.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RunFormatError(folder, "folder", str(folder), "not a folder")
    read_dataset_info(folder)
    entries = sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith("."))
    data_files = [p for p in entries if p.suffix.lower() in DATA_EXTENSIONS]
    stems: dict[str, Path] = {}
    for p in data_files:
        if p.stem in stems:
            raise RunFormatError(p, "file", p.name, f"shares its sidecar with {stems[p.stem].name}")
        if p.stem == Path(DATASET_FILE).stem:
            raise RunFormatError(p, "file", p.name, "the stem 'dataset' is reserved")
        stems[p.stem] = p
    for p in entries:
        if p.suffix.lower() in (".yaml", ".yml") and p.name != DATASET_FILE:
            if p.suffix.lower() == ".yml":
                raise RunFormatError(p, "sidecar", p.name, "sidecars must end in .yaml")
            if p.stem not in stems:
                raise RunFormatError(p, "sidecar", p.name, "sidecar without a data file")
    if not data_files:
        raise RunFormatError(folder, "folder", str(folder), "no run files (.csv/.parquet)")
    runs = [read_run(p) for p in data_files]
    _check_unique(runs)
    return sorted(
        runs, key=lambda r: (level_sort_key(r.meta.braking_level), r.meta.repetition, r.meta.run_id)
    )


def _check_unique(runs: list[Run]) -> None:
    ids: dict[str, Path | None] = {}
    pairs: dict[tuple, Path | None] = {}
    for r in runs:
        side = sidecar_path(r.path) if r.path is not None else None
        if r.meta.run_id in ids:
            raise RunFormatError(side, "run_id", r.meta.run_id, f"duplicates {ids[r.meta.run_id]}")
        ids[r.meta.run_id] = r.path
        key = (level_sort_key(r.meta.braking_level), r.meta.repetition)
        if key in pairs:
            msg = f"same braking level and repetition as {pairs[key]}"
            raise RunFormatError(side, "repetition", r.meta.repetition, msg)
        pairs[key] = r.path


def _format_csv(df: pd.DataFrame) -> str:
    """CSV text with shortest round-trip float repr (bit-exact on reading)."""
    cols = [[float.__repr__(v) for v in df[c].to_numpy(dtype=np.float64).tolist()] for c in df]
    lines = [",".join(str(c) for c in df.columns)]
    lines.extend(",".join(cells) for cells in zip(*cols, strict=True))
    return "\n".join(lines) + "\n"


def _atomic_write(target: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
    try:
        write(Path(tmp))
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_run(
    run_or_df: Run | pd.DataFrame,
    meta: RunMetadata | None,
    path: str | Path,
    *,
    overwrite: bool = False,
) -> Path:
    """Validate and write a run: data file + ``<stem>.yaml`` sidecar, each atomically.

    Each file is first written to a hidden temporary file in the target folder and then moved
    into place with :func:`os.replace`, so a reader never sees a half-written file.  The data
    file is moved first; the sidecar last.

    Parameters
    ----------
    run_or_df : Run or pandas.DataFrame
        Data with ``time_s`` [s] and SI signal columns.
    meta : RunMetadata or None
        Metadata; ``None`` takes ``run_or_df.meta`` when a :class:`Run` is given.
    path : str or Path
        Target data file; the extension selects CSV or Parquet.
    overwrite : bool
        Replace existing files; otherwise refuse with :class:`FileExistsError`.

    Returns
    -------
    Path
        The data file written.

    Raises
    ------
    FileExistsError
        The data file or its sidecar exists and ``overwrite`` is false.
    RunFormatError
        The data or the metadata do not follow the format (nothing is written).
    """
    path = Path(path)
    kind = _kind(path)
    if isinstance(run_or_df, Run):
        df = run_or_df.data
        meta = run_or_df.meta if meta is None else meta
    else:
        df = run_or_df
    if not isinstance(meta, RunMetadata):
        raise TypeError("write_run needs a RunMetadata (meta, or a Run carrying one)")
    side = sidecar_path(path)
    if not overwrite:
        for p in (path, side):
            if p.exists():
                raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    clean = validate_frame(df.reset_index(drop=True), meta, path, sidecar=side)
    try:
        sidecar_text = yaml.safe_dump(metadata_to_dict(meta), sort_keys=False, allow_unicode=True)
    except yaml.YAMLError as exc:
        raise RunFormatError(side, "extra", str(exc), "metadata not YAML-serialisable") from None
    if kind == "csv":
        text = _format_csv(clean)
        _atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))
    else:
        _atomic_write(path, lambda p: clean.to_parquet(p, index=False, engine="pyarrow"))
    _atomic_write(side, lambda p: p.write_text(sidecar_text, encoding="utf-8"))
    return path
