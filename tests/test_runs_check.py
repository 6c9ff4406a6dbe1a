"""`check_path`: summary of a run file or a data set."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from scooter_drake.runs import RunFormatError, SensorConfig, apply_sensors, check_path, write_run
from scooter_drake.runs.synthetic import (
    LEVEL_DECELERATION_MPS2,
    BrakingProfile,
    example_run,
    synthetic_braking_run,
)


def _dataset(folder):
    _, meta = example_run()
    truth = {}
    for k, level in enumerate(("heavy", "light", "medium")):
        for rep in (1, 2, 3):
            rng = np.random.default_rng(10 * k + rep)
            t_b = 1.0 + 0.1 * rep
            clean = synthetic_braking_run(
                BrakingProfile(t_brake_s=t_b, deceleration_mps2=LEVEL_DECELERATION_MPS2[level]),
                fs_hz=1000.0,
                rng=rng,
                with_brake=False,
            )
            df = apply_sensors(clean, SensorConfig(), rng)
            annotated = t_b if rep == 1 else None  # repetition 1 carries the true onset
            m = dataclasses.replace(
                meta,
                run_id=f"{level}{rep}",
                braking_level=level,
                repetition=rep,
                t_brake_s=annotated,
            )
            write_run(df, m, folder / f"{level}_{rep}.parquet")
            truth[f"{level}{rep}"] = t_b
    (folder / "dataset.yaml").write_text("name: demo set\n")
    return truth


def test_check_dataset_summary(tmp_path):
    truth = _dataset(tmp_path)
    text = check_path(tmp_path)
    assert "runs: 9" in text and "(demo set)" in text
    assert (
        "levels: light x3 (rep [1, 2, 3]), medium x3 (rep [1, 2, 3]), heavy x3 (rep [1, 2, 3])"
        in text
    )
    assert "sampling rate: 200 Hz" in text
    assert "signals absent (2): throttle, brake" in text
    lines = [ln for ln in text.splitlines() if "id=" in ln]
    assert len(lines) == 9
    for ln in lines:
        run_id = ln.split("id=")[1].split()[0]
        t_b = float(ln.split("t_b=")[1].split()[0])
        src = "metadata" if run_id.endswith("1") else "detected (ax)"
        assert f"({src})" in ln
        assert t_b == pytest.approx(truth[run_id], abs=0.010)


def test_check_single_file(tmp_path):
    df, meta = example_run(n_samples=100)
    path = write_run(
        df[["time_s", "omega_front_radps"]],
        dataclasses.replace(meta, filtered={}),
        tmp_path / "one.csv",
    )
    text = check_path(path)
    assert text.startswith(f"OK: run {path}")
    assert "runs: 1" in text and "duration: 0.495 .. 0.495 s" in text
    assert "signals present (1): omega_front_radps" in text
    assert "not detected" in text  # no braking in a constant-speed record


def test_check_bad_input_raises(tmp_path):
    with pytest.raises(RunFormatError) as info:
        check_path(tmp_path / "missing.csv")
    assert info.value.field == "path"
    df, meta = example_run()
    path = write_run(df, meta, tmp_path / "a.csv")
    path.with_suffix(".yaml").write_text("run_id: a\n")
    with pytest.raises(RunFormatError) as info:
        check_path(tmp_path)
    assert info.value.field == "braking_level" and info.value.value is None
