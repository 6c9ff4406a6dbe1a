"""Parameter sweeps: spec, plan, derived parameters, metrics, Dask acceptance, kill and resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from scooter_drake import sweep
from scooter_drake.cli import main
from scooter_drake.config import resolve_model_path

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "experiments" / "sweep_braking.yaml"
SHORT_MANEUVER = {
    "standstill_s": 0.5,
    "throttle_ramp_s": 2.0,
    "acceleration_s": 9.0,
    "braking_s": 3.0,
}
SHORT_BASE = {"model": {"rider": "lumped"}, "maneuver": SHORT_MANEUVER}


def _has_effect(name: str) -> bool:
    from scooter_drake.effects import registry

    return name in registry()


needs_road_friction = pytest.mark.skipif(
    not _has_effect("road_friction"), reason="effect road_friction not registered"
)


def write_spec(folder: Path, data: dict, name: str = "spec.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# --------------------------------------------------------------------------------------------
# Spec and plan (no simulation)


def test_grid_plan_with_aliases_and_linspace():
    spec = sweep.load_spec(
        {
            "base": SHORT_BASE,
            "parameters": [
                {"name": "braking_level", "linspace": [0.2, 1.0, 3]},
                {"name": "kp_ankle", "path": "model.rider_gains.ankle_flexion.0", "values": [1, 5]},
            ],
            "metrics": ["stopping_distance_m"],
        }
    )
    plan = sweep.plan_runs(spec)
    assert [r["run_id"] for r in plan] == [f"run_{i:04d}" for i in range(6)]
    assert [tuple(r["values"].values()) for r in plan][:3] == [(0.2, 1.0), (0.2, 5.0), (0.6, 1.0)]
    assert spec.parameters[0].path == "maneuver.braking_level" and spec.parameters[0].post_onset
    assert not spec.parameters[1].post_onset  # gains change the cruise: not restarted across
    config = sweep.build_config(spec.base, spec.parameters, plan[-1]["values"])
    assert config.maneuver.braking_level == 1.0
    assert config.model.rider_gains["ankle_flexion"][0] == 5.0
    assert spec.plots == ("stopping_distance_m",)


def test_random_plan_is_seeded_and_within_bounds():
    data = {
        "base": SHORT_BASE,
        "design": "random",
        "samples": 200,
        "seed": 7,
        "parameters": [
            {"name": "braking_level", "distribution": "uniform", "lower": 0.3, "upper": 0.9},
            {
                "name": "rear_brake_torque_Nm",
                "distribution": "normal",
                "mean": 30.0,
                "std": 5.0,
                "lower": 25.0,
                "upper": 40.0,
            },
            {"name": "rider_mass_kg", "values": [60.0, 95.0]},
        ],
    }
    plan = pd.DataFrame([r["values"] for r in sweep.plan_runs(sweep.load_spec(data))])
    again = pd.DataFrame([r["values"] for r in sweep.plan_runs(sweep.load_spec(data))])
    pd.testing.assert_frame_equal(plan, again)
    assert plan.braking_level.between(0.3, 0.9).all()
    assert plan.rear_brake_torque_Nm.between(25.0, 40.0).all()  # truncated normal
    assert plan.rear_brake_torque_Nm.min() < 27 and plan.rear_brake_torque_Nm.max() > 36
    assert set(plan.rider_mass_kg) == {60.0, 95.0}
    other = pd.DataFrame(
        [r["values"] for r in sweep.plan_runs(sweep.load_spec({**data, "seed": 8}))]
    )
    assert not other.equals(plan)


@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ([{"name": "x", "path": "maneuver.no_such_field", "values": [1.0]}], "no_such_field"),
        ([{"name": "braking_level", "values": [1.5]}], "braking_level = 1.5"),
        ([{"name": "mystery", "values": [1.0]}], "give a path"),
        ([{"name": "braking_level"}], "needs values or linspace"),
        ([{"name": "braking_level", "values": [0.5], "std": 1.0}], "random design"),
        ([{"name": "e", "path": "effects.no_effect.level", "values": [1.0]}], "not registered"),
        (
            [
                {"name": "brake_split", "values": [0.5]},
                {"name": "rear_brake_torque_Nm", "values": [20.0]},
            ],
            "brake_split sets both",
        ),
    ],
)
def test_bad_specs_name_the_problem(parameters, message):
    with pytest.raises(ValueError, match=message):
        sweep.load_spec({"base": SHORT_BASE, "parameters": parameters})


def test_bad_metric_and_anatomical_rider_mass_are_refused():
    with pytest.raises(ValueError, match="unknown metric"):
        sweep.load_spec(
            {
                "base": SHORT_BASE,
                "parameters": [{"name": "braking_level", "values": [1.0]}],
                "metrics": ["stopping_distance_km"],
            }
        )
    with pytest.raises(ValueError, match="needs model.rider = lumped"):
        sweep.load_spec(
            {
                "base": {"model": {"rider": "anatomical"}},
                "parameters": [{"name": "rider_mass_kg", "values": [60.0]}],
            }
        )


def test_brake_split_keeps_the_total_torque():
    spec = sweep.load_spec(
        {"base": SHORT_BASE, "parameters": [{"name": "brake_split", "values": [0.0, 0.6]}]}
    )
    base = spec.base.powertrain
    total = base.front_brake_torque_Nm + base.rear_brake_torque_Nm
    config = sweep.build_config(spec.base, spec.parameters, {"brake_split": 0.6})
    assert config.powertrain.front_brake_torque_Nm == pytest.approx(0.6 * total)
    assert config.powertrain.rear_brake_torque_Nm == pytest.approx(0.4 * total)
    rear_only = sweep.build_config(spec.base, spec.parameters, {"brake_split": 0.0})
    assert sweep.run._brakes_used(rear_only) == "rear"  # pass/fail against the one-brake threshold
    with pytest.raises(ValueError, match="outside"):
        sweep.build_config(spec.base, spec.parameters, {"brake_split": 1.2})


@needs_road_friction
def test_road_friction_and_initial_speed_paths():
    spec = sweep.load_spec(
        {
            "base": SHORT_BASE,
            "parameters": [
                {"name": "road_friction", "values": [0.6]},
                {"name": "initial_speed_kmh", "values": [20.0]},
            ],
        }
    )
    config = sweep.build_config(
        spec.base, spec.parameters, {"road_friction": 0.6, "initial_speed_kmh": 20}
    )
    assert config.effects["road_friction"] == {"level": 0.6}
    assert config.powertrain.cutoff_speed_kmh == 20.0
    assert spec.base.effects == {}  # the base is never modified
    with pytest.raises(ValueError, match="outside"):
        sweep.build_config(
            spec.base, spec.parameters, {"road_friction": 5.0, "initial_speed_kmh": 20}
        )


def test_scaled_rider_model_is_cached_by_content(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep.plan, "_rider_cache", lambda: tmp_path / "riders")
    source = resolve_model_path("package://scooter_drake/rider_lumped.sdf")
    first = sweep.scaled_rider_sdf(source, 95.0)
    again = sweep.scaled_rider_sdf(source, 95.0)
    assert first == again and first.parent == tmp_path / "riders"
    assert sweep.scaled_rider_sdf(source, 60.0) != first
    assert not list((tmp_path / "riders").glob(".tmp-*"))  # atomic: no temporary left over
    inertial = ET.parse(first).getroot().find(".//link/inertial")
    assert float(inertial.find("mass").text) == pytest.approx(95.0)
    assert float(inertial.find("inertia/iyy").text) == pytest.approx(12.0 * 95.0 / 76.0)
    # The simulated plant weighs the scaled rider.
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(first))
    plant.Finalize()
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(95.0)


def test_sweep_plots_have_labelled_axes_with_units():
    from scooter_drake.viz import plot_sweep_heatmap, plot_sweep_metric

    levels, masses = np.meshgrid([0.2, 0.5, 1.0], [60.0, 95.0])
    table = pd.DataFrame({"braking_level": levels.ravel(), "rider_mass_kg": masses.ravel()}).assign(
        stopping_distance_m=lambda t: 10 / t.braking_level + t.rider_mass_kg / 50
    )
    fig = plot_sweep_metric(table, "braking_level", "stopping_distance_m", by="rider_mass_kg")
    axis = fig.axes[0]
    assert axis.get_xlabel() == "brake lever S$_b$ [-]"
    assert axis.get_ylabel() == "stopping distance [m]"
    assert len(axis.get_lines()) == 2 and axis.get_legend().get_title().get_text().endswith("[kg]")
    heat = plot_sweep_heatmap(table, "braking_level", "rider_mass_kg", "stopping_distance_m")
    assert heat.axes[0].get_ylabel() == "rider mass [kg]"
    assert heat.axes[1].get_ylabel() == "stopping distance [m]"  # colour bar


def test_cli_reports_a_bad_spec(tmp_path, capsys):
    spec = write_spec(tmp_path, {"parameters": [{"name": "braking_level", "values": [2.0]}]})
    assert main(["sweep", str(spec), "--out", str(tmp_path / "r.parquet")]) == 2
    assert "braking_level = 2.0" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2


# --------------------------------------------------------------------------------------------
# Acceptance: the example's 30 runs on a Dask LocalCluster of 2 workers (short maneuver)


@pytest.fixture(scope="module")
def acceptance(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep_acceptance")
    data = yaml.safe_load(EXAMPLE.read_text())
    data["base"]["maneuver"] = SHORT_MANEUVER
    spec_path = write_spec(folder, data)
    out = folder / "braking.parquet"
    start = time.perf_counter()
    code = main(
        ["sweep", str(spec_path), "--out", str(out), "--local-cluster", "--workers", "2", "--quiet"]
    )
    wall = time.perf_counter() - start
    print(f"\n30-run sweep on a 2-worker Dask LocalCluster: {wall:.1f} s wall")
    assert code == 0
    return {"spec": sweep.load_spec(spec_path), "out": out, "wall_s": wall}


def test_example_sweep_on_dask_local_cluster(acceptance):
    out = acceptance["out"]
    table = pd.read_parquet(out)
    spec = acceptance["spec"]
    assert len(table) == 30 and table.run_id.is_unique
    assert list(table.columns) == ["run_id", "braking_level", "rider_mass_kg", *spec.metrics]
    assert sorted(table.braking_level.unique()) == pytest.approx(np.linspace(0.1, 1.0, 10))
    assert set(table.rider_mass_kg) == {60.0, 76.0, 95.0}
    records = [json.loads(x) for x in sweep.checkpoint_path(out).read_text().splitlines()]
    assert len(records) == 30 and all(r["start"] == "cruise" and not r["error"] for r in records)
    for metric in spec.plots:
        assert (out.parent / f"braking_{metric}_vs_braking_level.png").stat().st_size > 10_000
        assert (out.parent / f"braking_{metric}_heatmap.png").stat().st_size > 10_000
    # Physics: harder braking decelerates more (MFDD); with all levels locking the rear wheel
    # (S_b = 1) a heavier rider stops later; a lighter rider locks the rear at a lower level.
    for _, group in table.groupby("rider_mass_kg"):
        finite = group.dropna(subset=["mfdd_mps2"]).sort_values("braking_level")
        assert len(finite) >= 3 and finite.mfdd_mps2.is_monotonic_increasing
    heavy = table[table.braking_level == 1.0].sort_values("rider_mass_kg")
    assert heavy.stopped.all() and heavy.stopping_distance_m.is_monotonic_increasing
    first_lock = table[table.rear_lock_total_s > 0].groupby("rider_mass_kg").braking_level.min()
    assert first_lock.is_monotonic_increasing and first_lock[60.0] < first_lock[95.0]
    assert table.initial_speed_mps.between(6.5, 7.2).all()  # 25 km/h reached (nearly) by all


def test_metrics_agree_with_an_independent_calculation(acceptance):
    spec, table = acceptance["spec"], pd.read_parquet(acceptance["out"])
    row = table[(table.braking_level == 1.0) & (table.rider_mass_kg == 76.0)].iloc[0]
    frame = sweep.simulate_point(spec, {"braking_level": 1.0, "rider_mass_kg": 76.0})
    t_b = spec.base.maneuver.t_brake_s
    t, v = frame.time_s.to_numpy(), frame.speed_mps.to_numpy()
    v0 = np.interp(t_b, t, v)
    after = np.flatnonzero(t > t_b)
    i = after[np.argmax(v[after] <= 0.05)]  # first sample at or below the stop threshold
    t_stop = t[i - 1] + (v[i - 1] - 0.05) / (v[i - 1] - v[i]) * (t[i] - t[i - 1])
    grid_t = np.concatenate(([t_b], t[(t > t_b) & (t < t_stop)], [t_stop]))
    distance = np.trapezoid(np.interp(grid_t, t, v), grid_t)
    assert row.initial_speed_mps == pytest.approx(v0, rel=1e-12)  # restart == full simulation
    assert row.stopping_time_s == pytest.approx(t_stop - t_b, abs=1e-9)
    assert row.stopping_distance_m == pytest.approx(distance, rel=2e-3)
    assert row.mean_decel_mps2 == pytest.approx(v0 / (t_stop - t_b), rel=1e-9)
    # MFDD from the speed trace: distances at 0.8 v0 and 0.1 v0 by the trapezoid integral.
    s = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    s -= np.interp(t_b, t, s)

    def distance_at(level):
        k = after[np.argmax(v[after] <= level)]
        return np.interp(level, [v[k], v[k - 1]], [s[k], s[k - 1]])

    mfdd = ((0.8 * v0) ** 2 - (0.1 * v0) ** 2) / (
        2 * (distance_at(0.1 * v0) - distance_at(0.8 * v0))
    )
    assert row.mfdd_mps2 == pytest.approx(mfdd, rel=3e-3)
    window = (t >= t_b) & (t <= t_stop)
    assert row.peak_decel_mps2 == pytest.approx(np.max(-frame.ax_deck_mps2.to_numpy()[window]))


# --------------------------------------------------------------------------------------------
# Kill mid-way, rerun: only the missing runs run, the table equals an uninterrupted run

RESUME_SPEC = {
    "base": SHORT_BASE,
    "parameters": [
        {"name": "braking_level", "values": [0.4, 0.6, 0.8, 1.0]},
        {"name": "brake_split", "values": [0.25, 0.5]},
    ],
    "metrics": ["stopping_time_s", "stopping_distance_m", "mfdd_mps2", "stopped", "brakes"],
}


def _records(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def test_killed_sweep_resumes_with_only_the_missing_runs(tmp_path):
    spec_path = write_spec(tmp_path, RESUME_SPEC)
    out = tmp_path / "resumed.parquet"
    log = sweep.checkpoint_path(out)
    command = [
        sys.executable, "-m", "scooter_drake.cli", "sweep", str(spec_path), "--out", str(out),
        "--workers", "2", "--quiet", "--no-plots",
    ]  # fmt: skip
    first = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 120
    while len(_records(log)) < 2 and time.monotonic() < deadline and first.poll() is None:
        time.sleep(0.05)
    os.killpg(first.pid, signal.SIGKILL)  # the CLI and its worker processes (its own group)
    first.wait()
    before = [line for line in _records(log) if line.endswith("}")]
    assert 2 <= len(before) < 8, f"{len(before)} runs logged before the kill"
    assert not out.exists()

    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    after = _records(log)
    assert after[: len(before)] == before  # the finished runs were kept, not redone
    run_ids = [json.loads(line)["run_id"] for line in after]
    assert len(run_ids) == 8 and len(set(run_ids)) == 8  # each missing run ran exactly once

    reference = sweep.run_sweep(
        spec_path, tmp_path / "reference.parquet", workers=1, progress=False
    )
    pd.testing.assert_frame_equal(pd.read_parquet(out), reference)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "reference.parquet"), reference)
    # A complete log: rerunning simulates nothing and rewrites the same table.
    again = sweep.run_sweep(spec_path, out, workers=2, progress=False)
    pd.testing.assert_frame_equal(again, reference)
    assert len(_records(log)) == 8


def test_a_log_of_another_spec_is_refused(tmp_path):
    spec_path = write_spec(tmp_path, RESUME_SPEC)
    out = tmp_path / "r.parquet"
    sweep.checkpoint_path(out).write_text(
        json.dumps({"spec": "0000", "run_id": "run_0000", "values": {}, "metrics": {}}) + "\n"
    )
    with pytest.raises(ValueError, match="another sweep spec"):
        sweep.run_sweep(spec_path, out, workers=1, progress=False)


@needs_road_friction
def test_random_sweep_of_cruise_changing_parameters_runs_from_rest(tmp_path):
    spec = {
        "base": SHORT_BASE,
        "design": "random",
        "samples": 2,
        "seed": 3,
        "parameters": [
            {"name": "road_friction", "distribution": "uniform", "lower": 0.5, "upper": 1.0},
            {
                "name": "braking_level",
                "distribution": "normal",
                "mean": 0.9,
                "std": 0.1,
                "lower": 0.7,
                "upper": 1.0,
            },
        ],  # fmt: skip
        "metrics": ["stopping_distance_m", "initial_speed_mps"],
    }
    out = tmp_path / "random.csv"
    table = sweep.run_sweep(spec, out, workers=1, progress=False)
    assert len(table) == 2 and table.road_friction.between(0.5, 1.0).all()
    records = [json.loads(line) for line in _records(sweep.checkpoint_path(out))]
    assert [r["start"] for r in records] == ["rest", "rest"]  # each its own cruise: no restart
    pd.testing.assert_frame_equal(pd.read_csv(out), table, check_exact=False, rtol=1e-12)
