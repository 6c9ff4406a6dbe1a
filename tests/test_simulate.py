"""Closed-loop runs of the scooter with the lumped rider: physical checks of whole maneuvers."""

import copy
import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from scooter_drake.config import (
    PACKAGE_PREFIX,
    SimulationConfig,
    load_config,
    resolve_model_path,
)
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import SimulationDivergedError, set_initial_state, simulate

LOCK_THRESHOLD_RADPS = 0.05  # far below the 0.5 rad/s creep of a soft brake model
STOP_SPEED_MPS = 0.05


def _lock_samples(frame, wheel, t_b):
    """Samples after t_b where the wheel is held (|omega| < threshold) while the scooter moves."""
    after = frame[frame.time_s >= t_b]
    held = (after[f"omega_{wheel}_radps"].abs() < LOCK_THRESHOLD_RADPS) & (after.speed_mps > 0.5)
    return after[held]


@pytest.fixture(scope="module")
def runs():
    """The three paper levels with default settings (about 5 s each)."""
    results = {}
    for name, level in (("heavy", 1.0), ("medium", 0.5), ("light", 0.2)):
        config = SimulationConfig()
        config.maneuver.braking_level = level
        results[name] = simulate(config)
    return results


def test_scooter_model_matches_table_3():
    """Masses of the paper's Table 3 and the 5 DoF of the in-plane scooter."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(resolve_model_path(PACKAGE_PREFIX + "scooter.sdf")))
    plant.Finalize()
    assert plant.num_positions() == 5 and plant.num_velocities() == 5
    context = plant.CreateDefaultContext()
    # Table 3: deck 6.970 + rear mudguard 0.180 + upper column 1.550 + lower column 0.932 +
    # front mudguard 0.05; motor 3.085 + tyre 0.482; rear wheel 0.551 + disc 0.225 + tyre 0.482.
    assert plant.CalcTotalMass(context) == pytest.approx(14.507, abs=1e-9)
    front = ["front_motor", "front_tyre"]
    front_mass = sum(plant.GetBodyByName(n).default_mass() for n in front)
    assert front_mass == pytest.approx(3.567, abs=1e-9)


def test_hub_kinematics_of_tyre_system_match_plant():
    """The tyre system's analytic hub position equals Drake's kinematics at a tilted deck."""
    built = MakeScooterDiagram(SimulationConfig())
    plant = built.plant
    context = plant.CreateDefaultContext()
    plant.GetJointByName("deck_x").set_translation(context, 1.3)
    plant.GetJointByName("deck_z").set_translation(context, 0.2)
    plant.GetJointByName("deck_pitch").set_angle(context, 0.15)
    for wheel in ("front", "rear"):
        joint = plant.GetJointByName(f"{wheel}_wheel_spin")
        p_DH = joint.frame_on_parent().GetFixedPoseInBodyFrame().translation()
        expected = plant.CalcPointsPositions(
            context, plant.GetFrameByName("deck"), p_DH.reshape(3, 1), plant.world_frame()
        ).ravel()
        c, s = math.cos(0.15), math.sin(0.15)
        analytic = np.array([1.3 + c * p_DH[0] + s * p_DH[2], 0.0, 0.2 - s * p_DH[0] + c * p_DH[2]])
        np.testing.assert_allclose(analytic, expected, atol=1e-12)


def test_speed_at_braking_onset_is_the_cutoff(runs):
    for name, frame in runs.items():
        t_b = frame.attrs["t_brake_s"]
        speed = np.interp(t_b, frame.time_s, frame.speed_mps) * 3.6
        assert speed == pytest.approx(25.0, abs=1.0), name


def test_heavy_braking_locks_rear_only(runs):
    frame = runs["heavy"]
    t_b = frame.attrs["t_brake_s"]
    rear = _lock_samples(frame, "rear", t_b)
    # Sustained: at least 1 s of consecutive 5 ms samples with the rear held.
    assert len(rear) * 0.005 >= 1.0
    assert np.all(np.diff(rear.time_s.to_numpy()) < 0.0051)
    assert len(_lock_samples(frame, "front", t_b)) == 0


@pytest.mark.parametrize("name", ["medium", "light"])
def test_medium_and_light_do_not_lock(runs, name):
    frame = runs[name]
    t_b = frame.attrs["t_brake_s"]
    assert len(_lock_samples(frame, "rear", t_b)) == 0
    assert len(_lock_samples(frame, "front", t_b)) == 0


def test_every_level_stops_and_heavier_stops_sooner(runs):
    stop_times = {}
    for name, frame in runs.items():
        t_b = frame.attrs["t_brake_s"]
        after = frame[frame.time_s >= t_b]
        stopped = after[after.speed_mps.abs() < STOP_SPEED_MPS]
        assert len(stopped) > 0, name
        stop_times[name] = stopped.time_s.iloc[0] - t_b
        last_second = frame[frame.time_s > frame.time_s.iloc[-1] - 1.0]
        assert last_second.speed_mps.abs().max() < STOP_SPEED_MPS, name
    assert stop_times["heavy"] < stop_times["medium"] < stop_times["light"]


def test_deceleration_matches_tyre_forces(runs):
    """Newton's second law: after the onset transient, m a = sum of tyre Fx."""
    frame = runs["medium"]
    t_b = frame.attrs["t_brake_s"]
    window = frame[(frame.time_s > t_b + 1.0) & (frame.time_s < t_b + 2.5)]
    mass = 14.507 + 76.0
    acceleration = np.gradient(window.speed_mps.to_numpy(), window.time_s.to_numpy())
    force = (window.fx_front_N + window.fx_rear_N).to_numpy()
    # The wheels' spin inertia takes a small share of the tyre force: allow 3 %.
    np.testing.assert_allclose(mass * acceleration.mean(), force.mean(), rtol=0.03)


def test_accelerometer_reads_gravity_along_pitched_deck(runs):
    """At rest, the deck accelerometer's specific force along x is -g sin(pitch)."""
    frame = runs["heavy"]
    rest = frame[(frame.time_s > 5.0) & (frame.time_s < 9.0)]
    expected = -9.81 * np.sin(rest.pitch_deck_rad.to_numpy())
    assert np.abs(expected).max() > 1e-3  # the rider's offset CoM pitches the deck
    np.testing.assert_allclose(rest.ax_deck_mps2.to_numpy(), expected, atol=2e-4)


def _short_config(**numerics):
    config = SimulationConfig()
    config.maneuver.standstill_s = 0.5
    config.maneuver.throttle_ramp_s = 2.0
    config.maneuver.acceleration_s = 9.0
    config.maneuver.braking_s = 2.5
    config.numerics = dataclasses.replace(config.numerics, **numerics)
    return config


@pytest.mark.parametrize("tyres", ["python", "python_spatial", "symbolic"])
def test_locked_wheel_does_not_chatter_at_plant_rate(tyres):
    """Log every plant step through a rear lock: no period-2 limit cycle, the scooter stops.

    Seen on a prototype of this model: an explicit tyre made the locked wheel flip between about
    -62 and -2 rad/s every step while the scooter kept rolling; a logger at 10 ms saw only one
    phase.
    """
    config = _short_config(time_step_s=0.002, log_period_s=0.002, tyre_implementation=tyres)
    frame = simulate(config)
    t_b = config.maneuver.t_brake_s
    assert np.all(np.diff(frame.time_s.to_numpy())[1:] == pytest.approx(0.002))
    locked = _lock_samples(frame, "rear", t_b)
    assert len(locked) * 0.002 >= 0.5
    during = frame[
        (frame.time_s >= locked.time_s.iloc[0]) & (frame.time_s <= locked.time_s.iloc[-1])
    ]
    assert during.omega_rear_radps.abs().max() < LOCK_THRESHOLD_RADPS
    step_changes = np.abs(np.diff(during.omega_rear_radps.to_numpy()))
    assert step_changes.max() < 0.01  # rad/s per step
    assert abs(frame.speed_mps.iloc[-1]) < STOP_SPEED_MPS


def test_same_config_gives_identical_output():
    config = _short_config()
    first = simulate(config)
    second = simulate(config)
    pd.testing.assert_frame_equal(first, second, check_exact=True)


def test_divergence_names_time_and_quantity():
    # A 50 ms step is far beyond the tyre's radial spring (natural period about 0.13 s).
    config = _short_config(time_step_s=0.05, log_period_s=0.05)
    with pytest.raises(SimulationDivergedError, match=r"t = \d+\.\d+ s.*(deck|wheel|tyre|fz)"):
        simulate(config)


def test_initial_state_is_near_static_equilibrium():
    built = MakeScooterDiagram(SimulationConfig())
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    forces = (
        built.systems["tyres"]
        .GetOutputPort("tyre_forces")
        .Eval(built.systems["tyres"].GetMyContextFromRoot(context))
    )
    total_fz = forces[1] + forces[6]
    assert total_fz == pytest.approx((14.507 + 76.0) * 9.81, rel=1e-6)


def test_config_yaml_overrides_and_rejects_bad_values(tmp_path):
    good = tmp_path / "cfg.yaml"
    good.write_text("maneuver:\n  braking_level: 0.3\nnumerics:\n  time_step_s: 0.001\n")
    config = load_config(good)
    assert config.maneuver.braking_level == 0.3
    assert config.numerics.time_step_s == 0.001
    assert config.maneuver.standstill_s == 10.0  # default kept
    bad = tmp_path / "bad.yaml"
    bad.write_text("maneuver:\n  braking_level: 1.5\n")
    with pytest.raises(ValueError, match="braking_level"):
        load_config(bad)


def _cli(args, cwd):
    env = dict(os.environ)
    command = [sys.executable, "-m", "scooter_drake.cli", *args]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_cli_simulate_writes_csv_and_png_from_another_directory(tmp_path):
    config = tmp_path / "short.yaml"
    config.write_text(
        "maneuver:\n  standstill_s: 0.5\n  throttle_ramp_s: 2.0\n  acceleration_s: 9.0\n"
        "  braking_s: 2.0\n"
    )
    result = _cli(
        ["simulate", "--braking", "medium", "--config", str(config), "--out", "r.csv"], tmp_path
    )
    assert result.returncode == 0, result.stderr
    frame = pd.read_csv(tmp_path / "r.csv")
    assert {"time_s", "omega_front_radps", "ax_deck_mps2", "slip_rear"} <= set(frame.columns)
    assert frame.brake.max() == 0.5
    assert (tmp_path / "r.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "args, word",
    [
        (["simulate", "--braking", "hard"], "braking"),
        (["simulate", "--braking", "1.5"], "[0, 1]"),
        (["simulate", "--out", "run.txt"], ".csv"),
        (["simulate", "--time-step", "-1"], "> 0"),
        (["simulate", "--config", "missing.yaml"], "missing.yaml"),
    ],
)
def test_cli_bad_arguments_get_one_clear_line(tmp_path, args, word):
    result = _cli(args, tmp_path)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and word in lines[0]


def test_restart_from_saved_cruise_matches_the_full_run():
    """Restarting from a pickled cruise state reproduces the uninterrupted run."""
    import pickle

    from scooter_drake.simulate import cruise_state, simulate_from

    config = _short_config()
    full = simulate(config)
    saved = pickle.loads(pickle.dumps(cruise_state(config)))
    assert saved.time_s == pytest.approx(config.maneuver.t_brake_s - 0.5)
    restarted = simulate_from(config, saved)
    overlap = full[full.time_s >= restarted.time_s.iloc[0] - 1e-9].reset_index(drop=True)
    n = min(len(overlap), len(restarted))
    for column in ("speed_mps", "omega_rear_radps", "fz_front_N"):
        np.testing.assert_allclose(restarted[column][:n], overlap[column][:n], atol=1e-9)
    # The braking level acts after the snapshot: the same cruise serves another level...
    medium = dataclasses.replace(
        config, maneuver=dataclasses.replace(config.maneuver, braking_level=0.5)
    )
    assert simulate_from(medium, saved).brake.max() == 0.5
    # ...but a change that acts before it does not.
    other = dataclasses.replace(
        config, powertrain=dataclasses.replace(config.powertrain, motor_peak_torque_Nm=12.0)
    )
    with pytest.raises(ValueError, match="recompute"):
        simulate_from(other, saved)


def test_restart_into_a_diagram_with_an_added_stateful_effect_is_exact():
    """A cruise state restarts a diagram that gained a stateful system (a brake dead time adds
    a delay line): every saved system is restored by name, so before the onset,
    where the effect has nothing to delay, the run equals the base model's restart exactly."""
    import copy

    from scooter_drake.simulate import cruise_state, simulate_from

    config = SimulationConfig()
    config.maneuver.acceleration_s = 6.0
    config.maneuver.braking_s = 0.5
    saved = cruise_state(config, lead_s=0.3)
    effect = copy.deepcopy(config)
    effect.effects = {"brake_actuation": {"dead_time_s": 0.05, "time_constant_s": 0.02}}
    end = config.maneuver.t_brake_s + 0.2
    base = simulate_from(config, saved, end_time_s=end)
    added = simulate_from(effect, saved, end_time_s=end, strict=False)
    before = base.time_s < config.maneuver.t_brake_s
    columns = ["speed_mps", "omega_front_radps", "omega_rear_radps", "fx_front_N", "fx_rear_N"]
    np.testing.assert_array_equal(added[before][columns], base[before][columns])


def test_restart_into_a_delay_line_of_another_length():
    """A cruise saved with one brake dead time (a 25-step delay line) restarts a diagram with
    another (50 steps): the line of the new length starts empty (zero brake command, its value
    in the cruise), everything else is restored, and the brake acts after the new dead time."""
    import copy

    from scooter_drake.simulate import cruise_state, simulate_from

    config = SimulationConfig()
    config.maneuver.acceleration_s = 6.0
    config.maneuver.braking_s = 0.5
    short, long = copy.deepcopy(config), copy.deepcopy(config)
    short.effects = {"brake_actuation": {"dead_time_s": 0.05, "time_constant_s": 0.0}}
    long.effects = {"brake_actuation": {"dead_time_s": 0.1, "time_constant_s": 0.0}}
    saved = cruise_state(short, lead_s=0.3)
    end = config.maneuver.t_brake_s + 0.3
    base = simulate_from(config, cruise_state(config, lead_s=0.3), end_time_s=end)
    restarted = simulate_from(long, saved, end_time_s=end, strict=False)
    t_b = config.maneuver.t_brake_s
    before = base.time_s < t_b
    columns = ["speed_mps", "omega_front_radps", "omega_rear_radps", "fx_front_N", "fx_rear_N"]
    np.testing.assert_array_equal(restarted[before][columns], base[before][columns])
    # the rear wheel's spin-down (brake torque) starts 0.1 s later than without the effect
    strong = 0.5 * base.omega_rear_radps.diff().min()  # half the base's largest step change

    def onset(frame):
        return frame.time_s[(frame.omega_rear_radps.diff() < strong) & (frame.time_s > t_b)].iloc[0]

    assert onset(restarted) - onset(base) == pytest.approx(0.1, abs=0.01)


@pytest.mark.parametrize(
    "rider, effects",
    [("lumped", {}), ("lumped", {"time_offset": {"offset_s": 0.02}}), ("anatomical", {})],
)
def test_a_rerun_from_a_checkpoint_is_the_run_of_the_other_cut_off(rider, effects):
    """The diagnosis simulates a record twice, the second time with the motor cut-off rescaled
    to the run's cruise speed. Below both fade speeds the cut-off does not act
    (systems/powertrain.py), so the second run restarts from the first one's last checkpoint
    before the driven wheel reaches the lower fade speed: it must equal a run from rest to the
    last bit, the sensor hooks (a time offset shifts samples across the restart) and the
    anatomical rider's held static term and implicit PD included."""
    from scooter_drake.diagnosis.verdict import same_drive_until
    from scooter_drake.simulate import simulate_checkpointed

    first_config = _short_config()
    first_config.model.rider = rider
    first_config.effects = effects
    first_config.numerics.log_period_s = first_config.numerics.time_step_s  # as a record
    if rider == "anatomical":  # shorter: the fade is reached about 5.5 s after the throttle
        first_config.maneuver.acceleration_s = 7.0
        first_config.maneuver.braking_s = 0.3
    second_config = copy.deepcopy(first_config)
    second_config.powertrain.cutoff_speed_kmh *= 0.97
    first = simulate_checkpointed(first_config)
    pd.testing.assert_frame_equal(first.frame, simulate(first_config), check_exact=True)
    same_until = same_drive_until(first.raw, first_config, second_config)
    t_throttle = first_config.maneuver.standstill_s
    assert t_throttle + 1.0 < same_until < first_config.maneuver.t_brake_s  # a restart mid-run
    expected = simulate(second_config)
    rerun = first.rerun(second_config, same_until)
    pd.testing.assert_frame_equal(rerun, expected, check_exact=True)
    # The check can fail: the cut-off changes the run, and a restart after the runs part is wrong.
    assert np.max(np.abs(first.frame.speed_mps - expected.speed_mps)) > 0.02
    late = first.rerun(second_config, first_config.maneuver.t_brake_s)
    assert np.max(np.abs(late.speed_mps - expected.speed_mps)) > 0.02


@pytest.mark.parametrize("until_onset", [True, False])
def test_a_record_frame_is_the_same_with_and_without_the_rerun(until_onset):
    """verdict._record_frame (the diagnosis' whole-record run, cut-off rematched) on both paths
    of numerics.reuse_between_runs: the same frame, to the last bit (through the braking, the
    new path's first run ends just after the onset: its cruise speed is all it is run for)."""
    from types import SimpleNamespace

    from scooter_drake.diagnosis.verdict import _record_frame

    config = SimulationConfig()
    measured = simulate(config)  # the "measured" run: the model itself, onset 0.3 s later
    run = SimpleNamespace(
        run_id="r", data=measured, t_brake_s=config.maneuver.t_brake_s + 0.3, braking_level=1.0
    )
    old = copy.deepcopy(config)
    old.numerics.reuse_between_runs = False
    new_frame = _record_frame((config, run, 1.03, until_onset))
    pd.testing.assert_frame_equal(
        new_frame, _record_frame((old, run, 1.03, until_onset)), check_exact=True
    )
    assert new_frame["time_s"].iloc[-1] > run.t_brake_s  # the record through the onset
    if not until_onset:  # and through the braking, to the stop
        assert new_frame["speed_mps"].iloc[-1] < 0.1 < new_frame["speed_mps"].max()


def test_same_drive_until_is_the_first_sample_at_the_lower_fade_speed():
    from scooter_drake.diagnosis.verdict import same_drive_until

    first, second = SimulationConfig(), SimulationConfig()
    first.numerics.log_period_s = first.numerics.time_step_s  # 2 ms, as a record
    second.powertrain.cutoff_speed_kmh = 20.0
    # 20 km/h, fade 1.5 km/h: the fade starts at 18.5 km/h = 5.139 m/s
    fade = 18.5 / 3.6 / second.powertrain.speedometer_radius_m
    raw = pd.DataFrame({"time_s": [0.0, 0.002, 0.004, 0.006], "omega_front_radps": [0, 1, 2, 3]})
    raw["omega_front_radps"] = [0.0, fade * (1 - 1e-6), fade * (1 + 1e-6), fade + 1.0]
    assert same_drive_until(raw, first, second) == pytest.approx(0.004 - 0.002)
    raw["omega_front_radps"] = 0.5 * fade
    assert same_drive_until(raw, first, second) == np.inf
    first.numerics.log_period_s = 0.005  # a coarser log could hide a crossing: refused
    with pytest.raises(ValueError, match="every plant step"):
        same_drive_until(raw, first, second)
