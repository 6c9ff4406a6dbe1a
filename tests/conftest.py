"""Shared fixtures: the tiny data set of the command-line, output and fault tests."""

import pytest


@pytest.fixture(scope="session")
def tiny_files(tmp_path_factory):
    """``dataset`` (two short runs, tests/tiny_data.py), ``model``, ``parameters`` and ``spec``:
    written once per session, read by the tests, never modified (tests change copies)."""
    from tiny_data import write_dataset, write_inputs

    folder = tmp_path_factory.mktemp("tiny")
    files = write_inputs(folder / "inputs")
    files["dataset"] = write_dataset(folder / "data")
    return files
