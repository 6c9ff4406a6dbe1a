"""``scooter-drake check PATH``: validate a run file or a data-set folder and summarise it."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from .format import SIGNALS, TIME, Run, RunFormatError
from .io import read_dataset, read_dataset_info, read_run
from .processing import detect_braking_onset

__all__ = ["check_path", "onset_of"]


def onset_of(run: Run) -> tuple[float | None, str]:
    """Braking onset of a run and where it comes from.

    Parameters
    ----------
    run : Run

    Returns
    -------
    tuple of (float or None, str)
        Onset [s] and its source: ``"metadata"``, ``"detected (brake|ax|wheel)"`` or
        ``"not detected: <reason>"`` (onset ``None``).
    """
    if run.meta.t_brake_s is not None:
        return run.meta.t_brake_s, "metadata"
    cols = run.data.columns
    has_edge = "brake" in cols and bool((run.data["brake"] > 0.05).any())
    method = "brake" if has_edge else "ax" if "ax_deck_mps2" in cols else "wheel"
    try:
        return detect_braking_onset(run.data), f"detected ({method})"
    except ValueError as exc:
        return None, f"not detected: {exc}"


def _run_line(run: Run) -> str:
    t = run.data[TIME].to_numpy()
    tb, src = onset_of(run)
    tb_text = "-" if tb is None else f"{tb:.3f} s"
    name = run.path.name if run.path is not None else run.meta.run_id
    return (
        f"  {name}: id={run.meta.run_id} level={run.meta.braking_level} "
        f"rep={run.meta.repetition} {run.meta.sampling_rate_hz:g} Hz "
        f"{len(t)} samples {t[-1] - t[0]:.3f} s t_b={tb_text} ({src})"
    )


def _signals_block(runs: list[Run]) -> list[str]:
    present = Counter(s for r in runs for s in r.present_signals)
    n = len(runs)
    everywhere = [s for s in SIGNALS if present[s] == n]
    partly = [f"{s} ({present[s]}/{n})" for s in SIGNALS if 0 < present[s] < n]
    absent = [s for s in SIGNALS if present[s] == 0]
    lines = [f"signals present ({len(everywhere)}): {', '.join(everywhere) or '-'}"]
    if partly:
        lines.append(f"signals in some runs only: {', '.join(partly)}")
    lines.append(f"signals absent ({len(absent)}): {', '.join(absent) or '-'}")
    return lines


def check_path(path: str | Path) -> str:
    """Validate a run file or a data-set folder and return a human-readable summary.

    The summary gives the number of runs, the braking levels with their repetitions, the
    signals present/absent, sampling rate(s), and per run its duration and braking onset
    (from the metadata when annotated, else detected, see :func:`detect_braking_onset`).

    Parameters
    ----------
    path : str or Path
        A ``.csv``/``.parquet`` run file (with its sidecar) or a data-set folder.

    Returns
    -------
    str
        Multi-line summary (no trailing newline).

    Raises
    ------
    RunFormatError
        The path does not exist or any file violates the run format.
    """
    path = Path(path)
    if not path.exists():
        raise RunFormatError(path, "path", str(path), "no such file or folder")
    if path.is_dir():
        runs = read_dataset(path)
        info = read_dataset_info(path)
        title = f"data set {path}" + (f" ({info['name']})" if "name" in info else "")
    else:
        runs = [read_run(path)]
        title = f"run {path}"
    levels: dict[str, list[int]] = {}
    for r in runs:
        levels.setdefault(str(r.meta.braking_level), []).append(r.meta.repetition)
    level_text = ", ".join(f"{k} x{len(v)} (rep {sorted(v)})" for k, v in levels.items())
    rates = sorted({r.meta.sampling_rate_hz for r in runs})
    durations = [float(r.data[TIME].iloc[-1] - r.data[TIME].iloc[0]) for r in runs]
    lines = [
        f"OK: {title}",
        f"runs: {len(runs)}",
        f"levels: {level_text}",
        f"sampling rate: {', '.join(f'{x:g}' for x in rates)} Hz",
        f"duration: {min(durations):.3f} .. {max(durations):.3f} s",
        *_signals_block(runs),
        "runs:",
        *(_run_line(r) for r in runs),
    ]
    return "\n".join(lines)
