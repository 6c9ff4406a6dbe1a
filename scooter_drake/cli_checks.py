"""Argument types and input/output checks of the command line (:mod:`scooter_drake.cli`).

Each argument type refuses a bad value while the arguments are parsed, before any work starts;
the output checks refuse an output that is one of the command's inputs, that exists (without
``--overwrite``) or whose folder cannot be written, also before any simulation.
"""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path


def one_line(text: str, width: int = 600) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= width else line[: width - 3] + "..."


# --------------------------------------------------------------------------------------------
# Argument types: each refuses a bad value before any work starts
# --------------------------------------------------------------------------------------------


def braking_level(text: str) -> float:
    from scooter_drake.schema import braking_level_value

    try:
        return braking_level_value(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def int_at_least(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be >= {minimum}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


count = int_at_least(1)
seed = int_at_least(0)


def suffixed(suffixes: tuple[str, ...], what: str):
    def parse(text: str) -> Path:
        path = Path(text)
        if path.suffix.lower() not in suffixes:
            ends = " or ".join(suffixes)
            raise argparse.ArgumentTypeError(f"{text!r}: {what} must end in {ends}")
        return path

    parse.__name__ = what
    return parse


output_path = suffixed((".csv", ".parquet", ".pq"), "output")
figure_path = suffixed((".png", ".pdf", ".svg"), "figure")
html_path = suffixed((".html", ".htm"), "replay")
yaml_path = suffixed((".yaml", ".yml"), "tuned parameter set")


def scheduler(text: str) -> str:
    if not re.fullmatch(r"(tcp|tls|ucx|ws|wss)://[^\s/:]+:\d{1,5}", text):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a scheduler address tcp://host:port")
    return text


def signal(text: str) -> str:
    """A compared signal: a measured column the model also simulates (schema.SIGNALS)."""
    from scooter_drake.schema import SIGNALS

    if text not in SIGNALS:
        raise argparse.ArgumentTypeError(f"{text!r}: not a signal; known: {', '.join(SIGNALS)}")
    return text


def level(text: str) -> str:
    """A level name as the data sets name them: heavy, medium, light or S_b=<value>."""
    from scooter_drake.schema import level_name

    return "all" if text == "all" else level_name(braking_level(text))


# --------------------------------------------------------------------------------------------
# Outputs: never an input, never an existing file without --overwrite, a folder one can write
# --------------------------------------------------------------------------------------------


def same(a, b) -> bool:
    return Path(a).expanduser().resolve() == Path(b).expanduser().resolve()


def writable_folder(folder: Path) -> None:
    """``folder`` exists as a writable folder or can be made (its first existing ancestor is a
    writable folder)."""
    probe = Path(folder).expanduser().absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise NotADirectoryError(f"{folder}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise PermissionError(f"{folder}: the folder {probe} is not writable")


def check_output(path, *, overwrite: bool, inputs=(), marker: str | None = None) -> None:
    """Refuse the output ``path`` (a file, or with ``marker`` a folder holding that file) when it
    is one of the ``inputs``, exists without --overwrite, or cannot be written."""
    if path is None:
        return
    path = Path(path)
    for source in inputs:
        if source is not None and same(path, source):
            raise ValueError(f"{path}: is an input of this command; choose another output")
    existing = path / marker if marker else path
    if existing.exists() and not overwrite:
        raise FileExistsError(f"{existing} exists: choose another output or pass --overwrite")
    if marker is None and path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder; give a file name")
    writable_folder(path if marker else path.parent)


def check_report_folder(args) -> None:
    """A report folder (validate, diagnose) is not the data set's folder and is writable."""
    if args.dataset.is_dir() and same(args.out, args.dataset):
        raise ValueError(
            f"{args.out}: is the data set folder (the report's files would read as runs); "
            "choose another --out"
        )
    check_output(args.out, overwrite=args.overwrite, inputs=(args.model,), marker="report.md")


def check_distinct(option: str, names) -> None:
    """No value of a list option given twice."""
    if names and len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{option} {' '.join(names)}: {', '.join(twice)} given twice")


def check_candidates(names) -> None:
    """Every ``--candidates`` name is a registered effect, each named once."""
    from scooter_drake.effects import registry

    known = sorted(registry())
    for name in names or ():
        if name not in known:
            raise ValueError(f"--candidates {name!r}: not an effect; known: {', '.join(known)}")
    check_distinct("--candidates", names)


def check_levels(dataset: Path, levels, option: str) -> None:
    """The data set reads, and holds runs at every one of ``levels`` (its names; None: the
    command's default, not checked here)."""
    if not levels:
        return
    from scooter_drake.runs import read_dataset
    from scooter_drake.schema import level_name

    present = sorted(
        {level_name(braking_level(str(r.meta.braking_level))) for r in read_dataset(dataset)}
    )
    missing = [level for level in levels if level not in present]
    if missing:
        raise ValueError(
            f"{dataset}: {option} {' '.join(missing)}: no run at that level; the data set has "
            f"{', '.join(present)}"
        )
