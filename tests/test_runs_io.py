"""Round trips, atomic writes and data-set reading of the run format."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import yaml

from scooter_drake.runs import (
    SIGNALS,
    Run,
    RunFormatError,
    RunMetadata,
    read_dataset,
    read_run,
    write_run,
)
from scooter_drake.runs.synthetic import example_run


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64).view(np.int64)


@pytest.mark.parametrize("ext", [".csv", ".parquet"])
def test_round_trip_is_bit_exact(tmp_path, ext):
    df, meta = example_run(n_samples=120)
    # Awkward floats in a custom column: shortest repr, subnormal, signed zero, 1/3.
    weird = np.array([0.1, 5e-324, -0.0, 1.0 / 3.0, 1e300, -2.2250738585072014e-308] * 20)
    df["x_weird"] = weird
    meta = dataclasses.replace(meta, braking_level=0.7, t_brake_s=0.123456789012345)
    path = write_run(df, meta, tmp_path / f"run{ext}")
    run = read_run(path)
    assert list(run.data.columns) == list(df.columns)
    for col in df.columns:
        np.testing.assert_array_equal(_bits(run.data[col].to_numpy()), _bits(df[col].to_numpy()))
    assert run.meta == meta
    assert run.meta.t_brake_s == 0.123456789012345
    assert run.path == path


def test_write_run_accepts_a_run_and_reads_back_same_metadata(tmp_path):
    df, meta = example_run()
    write_run(Run(df, meta), None, tmp_path / "a.csv")
    assert read_run(tmp_path / "a.csv").meta == meta


def test_write_refuses_to_overwrite(tmp_path):
    df, meta = example_run()
    path = write_run(df, meta, tmp_path / "a.csv")
    before = path.read_bytes()
    df2 = df.copy()
    df2["ax_deck_mps2"] = 1.0
    with pytest.raises(FileExistsError):
        write_run(df2, meta, path)
    assert path.read_bytes() == before
    write_run(df2, meta, path, overwrite=True)
    assert (read_run(path).data["ax_deck_mps2"] == 1.0).all()


def test_write_refuses_when_only_sidecar_exists(tmp_path):
    df, meta = example_run()
    (tmp_path / "a.yaml").write_text("keep me")
    with pytest.raises(FileExistsError):
        write_run(df, meta, tmp_path / "a.csv")
    assert (tmp_path / "a.yaml").read_text() == "keep me"
    assert not (tmp_path / "a.csv").exists()


def test_invalid_data_is_not_written_and_no_temp_left(tmp_path):
    df, meta = example_run()
    df.loc[3, "ax_deck_mps2"] = np.nan
    with pytest.raises(RunFormatError) as info:
        write_run(df, meta, tmp_path / "a.csv")
    assert info.value.field == "ax_deck_mps2" and info.value.row == 3
    assert list(tmp_path.iterdir()) == []
    write_run(example_run()[0], meta, tmp_path / "b.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.csv", "b.yaml"]


def test_write_does_not_mutate_input(tmp_path):
    df, meta = example_run()
    df.index = df.index + 1000
    copy = df.copy()
    write_run(df, meta, tmp_path / "a.parquet")
    pd.testing.assert_frame_equal(df, copy)


def test_absent_signals_and_presence(tmp_path):
    df, meta = example_run()
    keep = ["time_s", "omega_front_radps", "ax_deck_mps2"]
    meta = dataclasses.replace(meta, filtered={})
    run = read_run(write_run(df[keep], meta, tmp_path / "a.csv"))
    assert run.present_signals == ("omega_front_radps", "ax_deck_mps2")
    assert set(run.absent_signals) == set(SIGNALS) - {"omega_front_radps", "ax_deck_mps2"}
    assert len(run.absent_signals) == len(SIGNALS) - 2
    assert run.has("ax_deck_mps2") and not run.has("brake")


def test_metadata_constructor_validates():
    with pytest.raises(RunFormatError) as info:
        RunMetadata("r", "heavy", 0, 200.0, 80.0, 0.0)
    assert info.value.field == "repetition" and info.value.value == 0


def test_sidecar_is_plain_yaml_with_version(tmp_path):
    df, meta = example_run()
    write_run(df, meta, tmp_path / "a.csv")
    doc = yaml.safe_load((tmp_path / "a.yaml").read_text())
    assert doc["format_version"] == 1
    assert doc["braking_level"] == "medium" and doc["repetition"] == 1
    assert "t_brake_s" not in doc  # None is omitted


def _write_dataset(folder, order):
    df, meta = example_run()
    for name, level, rep in order:
        m = dataclasses.replace(meta, run_id=name, braking_level=level, repetition=rep)
        write_run(df, m, folder / f"{name}.csv")


def test_read_dataset_sorted_by_level_then_repetition(tmp_path):
    order = [
        ("a_heavy2", "heavy", 2),
        ("b_light3", "light", 3),
        ("c_medium1", "medium", 1),
        ("d_light1", "light", 1),
        ("e_heavy1", "heavy", 1),
        ("f_sb05", 0.5, 1),
        ("g_sb02", 0.2, 1),
    ]
    _write_dataset(tmp_path, order)
    (tmp_path / "dataset.yaml").write_text("name: demo\ndescription: test\n")
    runs = read_dataset(tmp_path)
    assert [r.meta.run_id for r in runs] == [
        "d_light1",
        "b_light3",
        "c_medium1",
        "e_heavy1",
        "a_heavy2",
        "g_sb02",
        "f_sb05",
    ]


def test_read_dataset_rejects_duplicate_level_repetition(tmp_path):
    _write_dataset(tmp_path, [("a", "heavy", 1), ("b", "heavy", 1)])
    with pytest.raises(RunFormatError) as info:
        read_dataset(tmp_path)
    assert info.value.field == "repetition" and info.value.value == 1
    assert "b.yaml" in str(info.value)


def test_read_dataset_rejects_orphan_sidecar_and_empty_folder(tmp_path):
    with pytest.raises(RunFormatError) as info:
        read_dataset(tmp_path)
    assert info.value.field == "folder"
    _write_dataset(tmp_path, [("a", "heavy", 1)])
    (tmp_path / "lost.yaml").write_text("run_id: lost\n")
    with pytest.raises(RunFormatError) as info:
        read_dataset(tmp_path)
    assert info.value.field == "sidecar" and info.value.value == "lost.yaml"


def test_read_dataset_rejects_bad_dataset_yaml(tmp_path):
    _write_dataset(tmp_path, [("a", "heavy", 1)])
    (tmp_path / "dataset.yaml").write_text("nmae: typo\n")
    with pytest.raises(RunFormatError) as info:
        read_dataset(tmp_path)
    assert info.value.field == "nmae" and info.value.value == "typo"
