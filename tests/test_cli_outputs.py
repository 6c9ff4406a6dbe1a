"""Inputs are never overwritten and a second run never replaces an output silently.

Every command that writes runs twice into the same output: the second run, without
``--overwrite``, is refused (exit 2, one line) and leaves the first run's files as they were.
Each also runs once into the folder that holds its input (the data set, the config, the spec):
refused, or safe, and the input's bytes are unchanged.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import shutil
from pathlib import Path

import pytest
from tiny_data import SIGNALS, short_lumped

from scooter_drake.cli import main
from scooter_drake.config import dump_config


def cli(*argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, err.getvalue()


def hashes(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (by relative path)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def refused(err: str, *words: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert all(word in lines[0] for word in words), lines[0]


@pytest.fixture
def data(tiny_files, tmp_path) -> Path:
    """A private copy of the tiny data set (with the model beside its runs' folder)."""
    folder = Path(shutil.copytree(tiny_files["dataset"], tmp_path / "data"))
    (tmp_path / "model.yaml").write_text(tiny_files["model"].read_text())
    return folder


def twice(tmp_path: Path, argv: list, output: Path, *words: str) -> None:
    """``argv`` runs, then runs again and is refused, the output's files unchanged."""
    code, err = cli(*argv)
    assert code == 0, err
    folder = output if output.is_dir() else output.parent
    before = hashes(folder)
    code, err = cli(*argv)
    assert code == 2
    refused(err, "exists", *words)
    assert hashes(folder) == before


def test_simulate(tmp_path):
    config = tmp_path / "in" / "short.yaml"
    config.parent.mkdir()
    config.write_text(dump_config(short_lumped()))
    before = hashes(config.parent)
    out = tmp_path / "out" / "run.csv"
    twice(tmp_path, ["simulate", "--config", config, "--out", out], out, "run.csv")
    # Into the folder of its input: safe, the config untouched.
    code, err = cli("simulate", "--config", config, "--out", config.with_name("run.parquet"))
    assert code == 0, err
    assert hashes(config.parent).items() >= before.items()


def test_rig(tmp_path):
    truth = tmp_path / "in" / "truth.yaml"
    truth.parent.mkdir()
    truth.write_text(dump_config(short_lumped()))
    out = tmp_path / "rig"
    argv = ["rig", "--config", truth, "--out", out, "--repetitions", "1", "--workers", "1"]
    twice(tmp_path, argv, out, "heavy_1")
    before = hashes(truth.parent)
    code, err = cli("rig", "--config", truth, "--out", truth.parent, "--repetitions", "1")
    assert code == 2
    refused(err, "holds other files", "truth.yaml")
    assert hashes(truth.parent) == before


def test_tune(data, tiny_files, tmp_path):
    out = tmp_path / "tuned.yaml"
    argv = [
        "tune", data, "--model", tmp_path / "model.yaml", "--parameters",
        tiny_files["parameters"], "--levels", "medium", "--signals", *SIGNALS,
        "--population", "2", "--generations", "1", "--workers", "1", "--out", out,
    ]  # fmt: skip
    twice(tmp_path, argv, out, "tuned.yaml")
    before = hashes(data)
    code, err = cli(*argv[:-1], data / "tuned.yaml")
    assert code == 2
    refused(err, "inside the data set folder")
    code, err = cli(*argv[:-1], tmp_path / "model.yaml", "--overwrite")
    assert code == 2
    refused(err, "model.yaml", "is an input")
    assert hashes(data) == before


def test_validate(data, tmp_path):
    out = tmp_path / "validation"
    argv = ["validate", data, "--model", tmp_path / "model.yaml", "--signals", *SIGNALS]
    twice(tmp_path, [*argv, "--out", out], out, "report.md")
    before = hashes(data)
    code, err = cli(*argv, "--out", data)
    assert code == 2
    refused(err, "is the data set folder")
    assert hashes(data) == before


def test_diagnose_refuses_a_report_and_the_data_set_folder(data, tmp_path):
    out = tmp_path / "diagnosis"
    out.mkdir()
    (out / "report.md").write_text("a finished report\n")
    before = hashes(data)
    argv = ["diagnose", data, "--model", tmp_path / "model.yaml", "--candidates", "aero_drag"]
    code, err = cli(*argv, "--out", out)
    assert code == 2
    refused(err, "report.md", "exists")
    code, err = cli(*argv, "--out", data, "--overwrite")
    assert code == 2
    refused(err, "is the data set folder")
    assert hashes(data) == before and (out / "report.md").read_text() == "a finished report\n"


@pytest.mark.slow
def test_diagnose_twice(data, tmp_path):
    out = tmp_path / "diagnosis"
    argv = ["diagnose", data, "--model", tmp_path / "model.yaml", "--candidates", "aero_drag"]
    argv += ["--max-effects", "1", "--no-match-speeds", "--workers", "1", "--out", out]
    twice(tmp_path, argv, out, "report.md")


def test_sweep(tiny_files, tmp_path):
    spec = Path(shutil.copy(tiny_files["spec"], tmp_path / "spec.yaml"))
    before = hashes(tmp_path)
    out = tmp_path / "sweep.parquet"  # beside its input: safe
    argv = ["sweep", spec, "--out", out, "--workers", "1", "--quiet"]
    twice(tmp_path, argv, out, "sweep.parquet")
    assert hashes(tmp_path).items() >= before.items()
    figures = sorted(p.name for p in tmp_path.glob("sweep_*.png"))
    assert figures  # written by the first run, kept by the refused second
    code, err = cli(*argv, "--overwrite")  # the finished runs come from the log
    assert code == 0, err


def test_check_reads_only(data):
    before = hashes(data)
    code, err = cli("check", data)
    assert code == 0, err
    assert hashes(data) == before
