"""Virtual test rig: a seeded campaign whose truth is known, measured with the sensor models."""

import filecmp

import numpy as np
import pytest

from scooter_drake.config import SimulationConfig
from scooter_drake.runs import read_dataset
from scooter_drake.runs.processing import detect_braking_onset
from scooter_drake.runs.rig import RigConfig, plan_campaign, run_rig, truth_config
from scooter_drake.simulate import simulate


def _short_rig(seed=7, levels=("heavy", "medium", "light")):
    truth = SimulationConfig()
    truth.maneuver.standstill_s = 6.0
    truth.maneuver.throttle_ramp_s = 2.0
    truth.maneuver.acceleration_s = 9.0
    truth.maneuver.braking_s = 2.0
    return RigConfig(seed=seed, levels=levels, repetitions=1, truth=truth)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig")
    config = _short_rig()
    paths = run_rig(config, folder, progress=False)
    return config, folder, paths


def test_campaign_round_trips_through_the_loader(campaign):
    config, folder, paths = campaign
    runs = read_dataset(folder)
    assert sorted(r.meta.run_id for r in runs) == ["heavy_1", "light_1", "medium_1"]
    for run in runs:
        assert run.meta.sampling_rate_hz == 200.0
        assert np.allclose(np.diff(run.data.time_s), 0.005)
        assert {"omega_front_radps", "omega_rear_radps", "ax_deck_mps2"} <= set(run.data)
        assert "brake" not in run.data  # the onset must come from the signals


def test_onset_detection_within_10_ms_at_every_level(campaign):
    _, folder, _ = campaign
    for run in read_dataset(folder):
        error = detect_braking_onset(run.data) - run.meta.t_brake_s
        assert abs(error) <= 0.010, (run.meta.run_id, error)


def test_measured_noise_and_bias_match_the_sensor_config(campaign):
    """During the standstill the truth is constant: measured minus truth is bias + noise."""
    config, folder, _ = campaign
    run = next(r for r in read_dataset(folder) if r.meta.run_id == "heavy_1")
    plan = {p.run_id: p for p in plan_campaign(config)}["heavy_1"]
    clean = simulate(truth_config(config, plan))
    window = (run.data.time_s > 1.0) & (run.data.time_s < 5.9)
    measured = run.data.loc[window, "ax_deck_mps2"].to_numpy()
    truth = np.interp(run.data.time_s[window], clean.time_s, clean.ax_deck_mps2)
    error = measured - truth
    model = config.sensors.accelerometer
    expected_sd = np.hypot(model.noise_sd, model.quantisation_step / np.sqrt(12.0))
    assert error.std() == pytest.approx(expected_sd, rel=0.10)
    injected_bias = run.meta.extra["sensor_biases"]["ax_deck_mps2"]
    assert error.mean() == pytest.approx(injected_bias, abs=0.10 * max(abs(injected_bias), 0.01))


def test_same_seed_gives_identical_files_and_other_seed_differs(tmp_path):
    config = _short_rig(seed=11, levels=("medium",))
    first = run_rig(config, tmp_path / "a", progress=False)
    second = run_rig(config, tmp_path / "b", progress=False)
    other = run_rig(_short_rig(seed=12, levels=("medium",)), tmp_path / "c", progress=False)
    assert filecmp.cmp(first[0], second[0], shallow=False)
    assert filecmp.cmp(first[0].with_suffix(".yaml"), second[0].with_suffix(".yaml"), shallow=False)
    assert not filecmp.cmp(first[0], other[0], shallow=False)


def test_rig_never_overwrites_a_data_set(campaign):
    config, folder, _ = campaign
    with pytest.raises(FileExistsError, match="exists"):
        run_rig(config, folder, progress=False)


def test_run_variation_changes_level_and_onset():
    plan = plan_campaign(RigConfig())
    assert len(plan) == 9
    heavy = [p for p in plan if p.level == "heavy"]
    assert len({p.t_brake_s for p in heavy}) == 3  # onset time jitters between repetitions
    assert all(0.0 <= p.braking_level <= 1.0 for p in plan)


def test_check_command_summarises_and_rejects(campaign, tmp_path):
    import shutil
    import subprocess
    import sys

    _, folder, _ = campaign
    command = [sys.executable, "-m", "scooter_drake.cli", "check"]
    good = subprocess.run([*command, str(folder)], capture_output=True, text=True, timeout=120)
    assert good.returncode == 0, good.stderr
    assert "runs: 3" in good.stdout
    broken = tmp_path / "broken"
    shutil.copytree(folder, broken)
    run_file = broken / "heavy_1.csv"
    lines = run_file.read_text().splitlines()
    lines[10] = lines[10].replace(lines[10].split(",")[1], "nan", 1)
    run_file.write_text("\n".join(lines) + "\n")
    bad = subprocess.run([*command, str(broken)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert "heavy_1.csv" in bad.stderr and "Traceback" not in bad.stderr


def test_anatomical_truth_gives_body_signals_with_configured_gyro_noise(tmp_path):
    """Default truth: the anatomical rider; its gyros are measured with the Opal-class model."""
    config = _short_rig(levels=("heavy",))
    config.truth.model.rider = "anatomical"
    (path,) = run_rig(config, tmp_path, progress=False)
    run = read_dataset(tmp_path)[0]
    assert {"gyro_trunk_y_radps", "gyro_thigh_z_radps", "gyro_shank_z_radps"} <= set(run.data)
    plan = plan_campaign(config)[0]
    clean = simulate(truth_config(config, plan))
    window = (run.data.time_s > 3.0) & (run.data.time_s < 5.9)  # rider settled, at rest
    model = config.sensors.gyroscope
    expected_sd = np.hypot(model.noise_sd, model.quantisation_step / np.sqrt(12.0))
    for column in ("gyro_trunk_y_radps", "gyro_thigh_z_radps", "gyro_shank_z_radps"):
        truth = np.interp(run.data.time_s[window], clean.time_s, clean[column])
        error = run.data.loc[window, column].to_numpy() - truth
        assert error.std() == pytest.approx(expected_sd, rel=0.10), column
        injected = run.meta.extra["sensor_biases"][column]
        assert error.mean() == pytest.approx(injected, abs=0.2 * model.noise_sd), column
    assert abs(detect_braking_onset(run.data) - run.meta.t_brake_s) <= 0.010
