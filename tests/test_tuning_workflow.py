"""Tuning against measured runs, end to end, on fast lumped-rider rig data with a known truth."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from tiny_data import rear_brake

from scooter_drake.config import SimulationConfig, dump_config
from scooter_drake.evaluation.prepared import prepare_run
from scooter_drake.evaluation.validation import write_report
from scooter_drake.runs import read_dataset
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.tuning.objective import BrakingObjective
from scooter_drake.tuning.problem import TuningProblem
from scooter_drake.tuning.solvers import solve

TRUE_REAR_BRAKE_NM = 24.0  # the truth differs from the model's default 30 N m
SIGNALS = ("ax_deck_mps2", "omega_rear_radps")


def short_lumped():
    config = SimulationConfig()
    config.maneuver.standstill_s = 1.0
    config.maneuver.throttle_ramp_s = 2.0
    config.maneuver.acceleration_s = 9.0
    config.maneuver.braking_s = 2.0
    return config


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lumped_rig")
    truth = short_lumped()
    truth.powertrain.rear_brake_torque_Nm = TRUE_REAR_BRAKE_NM
    # Medium braking: the rear wheel does not lock, so the deceleration measures the torque.
    rig = RigConfig(truth=truth, levels=("medium",), repetitions=2, seed=3)
    run_rig(rig, folder, progress=False)
    return folder


def test_prepared_runs_are_aligned_filtered_and_timed(dataset):
    runs = read_dataset(dataset)
    prepared = prepare_run(runs[0], SIGNALS)
    assert list(prepared.data.columns) == ["time_s", *SIGNALS]
    assert prepared.braking_level == 0.5
    assert abs(prepared.t_brake_s - runs[0].meta.t_brake_s) < 0.010


def test_tuning_recovers_the_injected_brake_torque(dataset):
    runs = tuple(prepare_run(r, SIGNALS) for r in read_dataset(dataset))
    parameters = rear_brake()
    objective = BrakingObjective(short_lumped(), parameters, runs, SIGNALS).precompute()
    assert objective.cruise_neutral  # brakes act after the onset: one cruise serves all x
    problem = TuningProblem(parameters, objective)
    result = solve(problem, method="bobyqa", seed=0, progress=False)
    assert result.x[0] == pytest.approx(TRUE_REAR_BRAKE_NM, rel=0.05)
    assert result.cost <= objective(np.array([TRUE_REAR_BRAKE_NM])) + 1e-6
    assert result.cost < objective(np.array([30.0]))


def test_validation_report_tables_and_files(dataset, tmp_path):
    runs = [prepare_run(r, SIGNALS) for r in read_dataset(dataset)]
    tables = write_report(short_lumped(), runs, tmp_path / "report", signals=SIGNALS)
    errors = tables["errors"]
    assert set(errors.run_id) == {"medium_1", "medium_2"}
    # The per-level table is the mean over repetitions of the per-run errors.
    expected = errors[errors.signal == "ax_deck_mps2"]["eps"].mean()
    by_level = tables["errors_by_level"].set_index("signal").loc["ax_deck_mps2", "eps"]
    assert by_level == pytest.approx(expected)
    assert errors[["eps_u", "eps_v", "eps_tau"]].max().max() <= 1.0  # saturated terms
    for name in (
        "report.md",
        "errors.csv",
        "agreement.csv",
        "errors.png",
        "time_histories_medium.png",
    ):
        assert (tmp_path / "report" / name).stat().st_size > 0
    agreement = pd.read_csv(tmp_path / "report" / "agreement.csv")
    assert agreement.pearson_r.between(-1, 1).all()
    with pytest.raises(FileExistsError):
        write_report(short_lumped(), runs, tmp_path / "report", signals=SIGNALS)


def _log_lines(path):
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_killed_tuning_resumes_from_its_checkpoint(dataset, tmp_path):
    model = tmp_path / "model.yaml"
    model.write_text(dump_config(short_lumped()))
    parameters = tmp_path / "parameters.yaml"
    rear_brake().to_yaml(parameters)
    out = tmp_path / "tuned.yaml"
    command = [
        sys.executable, "-m", "scooter_drake.cli", "tune", str(dataset), "--out", str(out),
        "--model", str(model), "--parameters", str(parameters), "--signals", *SIGNALS,
        "--population", "6", "--generations", "3", "--workers", "1", "--seed", "5",
        "--levels", "medium",
    ]  # fmt: skip
    log = out.with_name("tuned.evaluations.jsonl")
    first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while len(_log_lines(log)) < 4 and time.monotonic() < deadline and first.poll() is None:
        time.sleep(0.1)
    first.send_signal(signal.SIGKILL)
    first.wait()
    logged_before = len(_log_lines(log))
    assert logged_before >= 4 and not out.exists()
    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    records = _log_lines(log)
    keys = [tuple(r["x"]) if isinstance(r["x"], list) else r["x"] for r in records]
    assert len(keys) == len(set(map(str, keys)))  # nothing evaluated twice
    assert len(records) > logged_before  # it went on from where it stopped
    tuned = out.read_text()
    assert "rear_brake_torque_Nm" in tuned and (tmp_path / "tuned_report" / "report.md").exists()
    assert os.path.getsize(out) > 0
