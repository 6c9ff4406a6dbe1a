"""The effect library (scooter_drake/effects): registry, neutral = base model, and each
effect's signal against a hand calculation or physical law.

Lumped rider: one base cruise (0.5 s standstill, 9 s acceleration to the 25 km/h cut-off, about
2 s of CPU) is simulated once; every case restarts from its plant state 10 ms before braking
and runs 1.5 s of braking or coasting with the effect on (the effects' own states start at
rest, which is their value in a cruise without brake). The anatomical rider only for the
neuromuscular delay, one short maneuver.
"""

import copy
import dataclasses
import math
import types

import numpy as np
import pandas as pd
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from scooter_drake.config import SimulationConfig, resolve_model_path
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.effects import (
    brake_actuation,
    imu_misalignment,
    neuromuscular_delay,
    registry,
    road_friction,
    road_grade,
)
from scooter_drake.layout import rolling_mass_kg
from scooter_drake.runs.processing import align_body_to_vehicle
from scooter_drake.simulate import run, set_initial_state, simulate, to_dataframe
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal

T_B = 9.5  # braking onset of the short maneuver [s]
END = T_B + 1.5
G = 9.81
LIBRARY = (
    "aero_drag",
    "rolling_resistance",
    "road_grade",
    "brake_actuation",
    "tyre_relaxation",
    "road_friction",
    "neuromuscular_delay",
    "imu_misalignment",
    "gyro_bias",
    "time_offset",
    "lever_rate",
    "lumbar_compliance",
)


def short_config(effects=None, braking_level=1.0, rider="lumped") -> SimulationConfig:
    config = SimulationConfig()
    m = config.maneuver
    m.standstill_s, m.throttle_ramp_s, m.acceleration_s, m.braking_s = 0.5, 2.0, 9.0, 1.5
    m.braking_level = braking_level
    config.model.rider = rider
    config.effects = dict(effects or {})
    return config


def base_tyre() -> MagicFormulaLongitudinal:
    return MagicFormulaLongitudinal.from_tir(resolve_model_path(SimulationConfig().model.tyre_file))


def window(frame, start, end):
    return frame[(frame.time_s >= start - 1e-9) & (frame.time_s <= end + 1e-9)]


def speed_slope(frame, start, end) -> float:
    part = window(frame, start, end)
    return float(np.polyfit(part.time_s, part.speed_mps, 1)[0])


@pytest.fixture(scope="module")
def cruise():
    """(time, plant state) 10 ms before braking of the base model at the cut-off speed (no drive
    torque, tyre slip about 0)."""
    config = short_config()
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    run(built, context, T_B - 0.01)
    plant_context = built.plant.GetMyContextFromRoot(context)
    return context.get_time(), built.plant.GetPositionsAndVelocities(plant_context)


def restart(cruise, effects, braking_level, *, step_s=0.002, end_s=END, log_tyres=False):
    """Continue the cruise with ``effects``; returns the DataFrame (and the applied rear tyre
    force log: times after t_b, fx, fz, when ``log_tyres``) and the built diagram."""
    config = short_config(effects, braking_level)
    config.numerics.time_step_s = config.numerics.log_period_s = step_s
    logs = {}

    def log_applied(builder, plant, systems):
        source = systems.get("tyre_relaxation") or systems["tyres"]
        logs["tyres"] = LogVectorOutput(source.GetOutputPort("tyre_forces"), builder, step_s)

    built = MakeScooterDiagram(config, extra_systems=(log_applied,) if log_tyres else ())
    context = built.diagram.CreateDefaultContext()
    time, state = cruise
    context.SetTime(time)
    built.plant.SetPositionsAndVelocities(built.plant.GetMyMutableContextFromRoot(context), state)
    run(built, context, end_s)
    frame = to_dataframe(built, context)
    if not log_tyres:
        return frame, built
    log = logs["tyres"].FindLog(context)
    after = log.sample_times() >= T_B - 1e-9
    tyres = (log.sample_times()[after] - T_B, log.data()[5][after], log.data()[6][after])
    return frame, built, tyres


def rolling_mass(frame, built) -> tuple[float, float]:
    """(mass [kg], rolling mass [kg]) of the lumped model at the coasting wheel load."""
    context = built.plant.CreateDefaultContext()
    tyre = base_tyre()
    radius = tyre.UNLOADED_RADIUS - window(frame, T_B + 0.5, END).fz_rear_N.mean() / (
        tyre.VERTICAL_STIFFNESS
    )
    return built.plant.CalcTotalMass(context), rolling_mass_kg(built.plant, context, radius)


@pytest.fixture(scope="module")
def coast(cruise):
    """Throttle released at t_b, no brake (level 0): the base model coasts at constant speed."""
    cases = {
        "base": {},
        "neutral": {name: {} for name in LIBRARY},
        "rolling": {"rolling_resistance": {"crr": 0.01}},
        "grade": {"road_grade": {"grade_rad": 0.05}},
    }
    return {name: restart(cruise, e, 0.0) for name, e in cases.items()}


@pytest.fixture(scope="module")
def medium(cruise):
    """Medium braking (no wheel locks): braking force proportional to the brake torque."""
    cases = {
        "base": {},
        "dead": {"brake_actuation": {"dead_time_s": 0.05}},
        "lag": {"brake_actuation": {"dead_time_s": 0.031, "time_constant_s": 0.1}},
        "lever": {"lever_rate": {"full_lever_time_s": 0.2}},
    }
    return {name: restart(cruise, e, 0.5)[0] for name, e in cases.items()}


# -- registry and neutral values ---------------------------------------------------------------


def test_registry_lists_the_library():
    known = registry()
    for name in LIBRARY:
        cls = known[name]
        assert cls.name == name and cls.description and cls.signals
        assert 1 <= len(cls.parameters) <= 3
        for p in cls.parameters:
            assert p.unit and p.lower <= p.neutral <= p.upper
        with pytest.raises(ValueError, match=name):
            cls.validate({cls.parameters[0].name: cls.parameters[0].upper + 1.0})


def test_neutral_values_reproduce_the_base_model_exactly(coast):
    """Every effect named at its neutral values: the very same DataFrame."""
    pd.testing.assert_frame_equal(coast["neutral"][0], coast["base"][0], check_exact=True)


def test_neutral_run_from_rest_equals_the_base_model():
    """A whole (short) maneuver from rest with heavy braking and a rear lock, all neutral."""
    config = short_config()
    config.maneuver.acceleration_s = 3.0
    base = simulate(config)
    neutral = simulate(dataclasses.replace(config, effects={name: {} for name in LIBRARY}))
    pd.testing.assert_frame_equal(neutral, base, check_exact=True)


@pytest.mark.parametrize("rider", ["lumped", "anatomical"])
def test_neutral_effects_add_no_systems(rider):
    """At neutral no hook adds a system (so every path, the rider's too, equals the base)."""
    count = len(MakeScooterDiagram(short_config(rider=rider)).diagram.GetSystems())
    neutral = short_config({name: {} for name in LIBRARY}, rider=rider)
    assert len(MakeScooterDiagram(neutral).diagram.GetSystems()) == count


# -- rolling resistance and grade: coasting deceleration ------------------------------------


def test_rolling_resistance_decelerates_a_coasting_scooter_by_crr_g(coast):
    """Crr = 0.01: a = -Crr g m / m_roll (moment -Crr Fz r per wheel, sum Fz = m g)."""
    frame, built = coast["rolling"]
    mass, rolling = rolling_mass(frame, built)
    expected = -0.01 * G * mass / rolling
    base = speed_slope(coast["base"][0], T_B + 0.5, END)
    assert abs(base) < 1e-4
    assert speed_slope(frame, T_B + 0.5, END) - base == pytest.approx(expected, rel=0.005)


def test_road_grade_decelerates_uphill_by_g_sin_grade(coast):
    """5 % uphill: a = -g sin(grade) m / m_roll while coasting."""
    frame, built = coast["grade"]
    mass, rolling = rolling_mass(frame, built)
    expected = -G * math.sin(0.05) * mass / rolling
    assert speed_slope(frame, T_B + 0.5, END) == pytest.approx(expected, rel=0.005)


def test_road_grade_accelerometer_sees_the_slope(coast):
    """Deck specific force f_x = a_x cos p - (a_z + g) sin p + g sin(grade) cos p: averaged over
    the coast, mean(ax + g sin p) - dv/dt is g sin(grade) with the grade and 0 without."""
    for name, grade in (("base", 0.0), ("grade", 0.05)):
        part = window(coast[name][0], T_B + 0.3, END)
        duration = part.time_s.iloc[-1] - part.time_s.iloc[0]
        accel = (part.speed_mps.iloc[-1] - part.speed_mps.iloc[0]) / duration
        reading = np.trapezoid(part.ax_deck_mps2 + G * np.sin(part.pitch_deck_rad), part.time_s)
        assert reading / duration - accel == pytest.approx(G * math.sin(grade), abs=2e-4)


def test_road_grade_forces_and_sign_by_hand():
    """Total added force m g (-sin, 0, 1 - cos); at rest on an uphill the AHRS reads +g sin."""
    built = MakeScooterDiagram(short_config())
    plant = built.plant
    mass = plant.CalcTotalMass(plant.CreateDefaultContext())
    forces = road_grade.slope_gravity_forces(plant, 0.08, G)
    total = sum(f.F_Bq_W.translational() for f in forces)
    np.testing.assert_allclose(total, mass * G * np.array([-math.sin(0.08), 0, 1 - math.cos(0.08)]))
    dax, daz = road_grade.specific_force_correction(0.08, G, np.array([0.0]))
    # level deck at rest on the slope: f = (g sin, 0, g cos) = plant's (0, 0, g) + correction
    assert dax[0] == pytest.approx(G * math.sin(0.08))
    assert G + daz[0] == pytest.approx(G * math.cos(0.08))
    # the same reading as a deck pitched nose-up by the grade on a level road: -g sin(-grade)
    assert dax[0] == pytest.approx(-G * math.sin(-0.08))


# -- brake actuation ------------------------------------------------------------------------


def test_brake_filter_step_response():
    """Lever step at 0.1 s: nothing before the dead time, then the step-averaged lag; the
    impulse deficit is dead time + tau (11.3 ms, 20 ms at h = 2 ms)."""
    h, dead, tau = 0.002, 0.0113, 0.02
    whole, fraction = brake_actuation.delay_split(dead, h)
    assert whole == 5 and fraction == pytest.approx(0.65)
    builder = DiagramBuilder()
    step = PiecewisePolynomial.FirstOrderHold([0, 0.1 - 1e-6, 0.1, 1], np.array([[0, 0, 1, 1]]))
    source = builder.AddSystem(TrajectorySource(step))
    delay = builder.AddSystem(brake_actuation.whole_step_delay(h, whole, 1))
    lag = builder.AddSystem(brake_actuation.fraction_and_lag_system(fraction, tau, h))
    builder.Connect(source.get_output_port(), delay.get_input_port())
    builder.Connect(delay.get_output_port(), lag.get_input_port())
    logs = [LogVectorOutput(p.get_output_port(), builder, h) for p in (delay, lag)]
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    Simulator(diagram, context).AdvanceTo(0.4)
    t = logs[0].FindLog(context).sample_times()
    delayed, out = (log.FindLog(context).data()[0] for log in logs)
    assert np.all(delayed[t < 0.1 + 5 * h - 1e-9] == 0) and np.all(delayed[t > 0.11 - 1e-9] == 1)
    assert np.all(out[t < 0.11 - 1e-9] == 0)
    assert np.sum(1.0 - out[t >= 0.1 - 1e-9]) * h == pytest.approx(dead + tau, rel=1e-3)
    late = t > 0.2
    np.testing.assert_allclose(out[late], 1.0 - np.exp(-(t[late] - 0.1 - dead) / tau), atol=2e-3)


def test_brake_dead_time_shifts_the_stop(medium):
    """50 ms dead time: the scooter coasts 50 ms, then brakes exactly as the base model."""
    base, dead = medium["base"], medium["dead"]
    t = base.time_s.to_numpy()
    shifted = np.interp(t - 0.05, t, base.speed_mps)
    after = t >= T_B + 0.05
    assert np.abs(dead.speed_mps.to_numpy()[after] - shifted[after]).max() < 1e-3
    onset = [f[(f.time_s >= T_B) & (f.fx_rear_N < -20)].time_s.iloc[0] - T_B for f in (base, dead)]
    assert onset[0] == pytest.approx(0.0, abs=1e-9) and onset[1] == pytest.approx(0.05, abs=1e-6)
    pd.testing.assert_series_equal(dead.brake, base.brake)  # the lever signal is unchanged


def test_brake_lag_delays_the_stop_by_dead_time_plus_tau(medium):
    """Braking force proportional to the torque: v(t) is later by T_d + tau = 0.131 s."""
    base, lag = medium["base"], medium["lag"]
    decel = -speed_slope(base, T_B + 0.5, END)
    loss = lag.speed_mps.iloc[-1] - base.speed_mps.iloc[-1]
    assert loss == pytest.approx(decel * 0.131, rel=0.01)


def test_lever_rate_ramps_the_lever_and_delays_the_stop_by_half_the_ramp(medium):
    """Full pull 0.2 s at S_b = 0.5: the brake torque rises linearly to its level in 0.1 s, so
    the braking force half-way up the ramp is half the settled one; and with the force
    proportional to the torque the ramp's impulse comes on average half a ramp (0.05 s) late:
    the speed afterwards is higher by a * 0.05 s."""
    base, lever = medium["base"], medium["lever"]
    t = lever.time_s.to_numpy() - T_B
    force = (lever.fx_front_N + lever.fx_rear_N).to_numpy()
    half, settled = (force[int(np.argmin(np.abs(t - at)))] for at in (0.05, 0.3))
    assert half / settled == pytest.approx(0.5, abs=0.05)
    decel = -speed_slope(base, T_B + 0.5, END)
    gain = lever.speed_mps.iloc[-1] - base.speed_mps.iloc[-1]
    assert gain == pytest.approx(decel * 0.05, rel=0.03)


# -- tyre relaxation --------------------------------------------------------------------------


def test_tyre_relaxation_wheel_tyre_mode(cruise):
    """Brake step on a rolling wheel with a lagged slip: the wheel's inertia and the carcass
    make an oscillator of omega_n^2 = C_kappa r^2 / (sigma J), zeta = V / (2 sigma omega_n);
    the force's first peak comes at pi / omega_d (0.5 ms step; the base force has none) and
    settles on the base force (the mode is lightly damped: 0.3 s at sigma = 0.3 m)."""

    def onset(sigma):
        effects = {"tyre_relaxation": {"sigma_m": sigma}} if sigma else {}
        frame, built, tyres = restart(
            cruise, effects, 0.5, step_s=0.0005, end_s=T_B + 0.3, log_tyres=True
        )
        return frame, built, tyres

    _, _, (t, base_fx, _) = onset(0.0)
    assert base_fx[:80].min() >= 1.02 * base_fx[80]  # no overshoot without relaxation
    tyre = base_tyre()
    peaks = {}
    for sigma in (0.1, 0.3):
        frame, built, (t, fx, fz) = onset(sigma)
        speed = float(window(frame, T_B, T_B + 0.01).speed_mps.mean())
        inertia = built.layout.wheels[1].spin_inertia_kgm2  # rear: 1 / (M^-1)_jj
        radius = tyre.UNLOADED_RADIUS - fz[0] / tyre.VERTICAL_STIFFNESS
        omega_n = math.sqrt(tyre.slip_stiffness(fz[0]) * radius**2 / (sigma * inertia))
        zeta = speed / (2 * sigma * omega_n)
        first = int(np.argmin(fx[: int(0.04 / 0.0005)]))
        peaks[sigma] = t[first]
        assert t[first] == pytest.approx(math.pi / (omega_n * math.sqrt(1 - zeta**2)), rel=0.2)
        assert fx[first] < 1.3 * base_fx[first]  # overshoot (force negative: braking)
        assert fx[-1] == pytest.approx(base_fx[-1], rel=0.02)
    assert peaks[0.3] / peaks[0.1] == pytest.approx(math.sqrt(3), rel=0.15)


# -- road friction ----------------------------------------------------------------------------


def test_road_friction_writes_a_scaled_tyre_file():
    config = short_config({"road_friction": {"level": 0.6}})
    effect = registry()["road_friction"]()
    configured = effect.configure(config, {"level": 0.6})
    assert config.model.tyre_file == SimulationConfig().model.tyre_file  # input untouched
    path = resolve_model_path(configured.model.tyre_file)
    assert path.parent == road_friction.cache_directory()
    scaled = MagicFormulaLongitudinal.from_tir(path)
    assert scaled.LMUX == pytest.approx(0.6 * base_tyre().LMUX)
    assert scaled.peak_fx_bound(400.0) == pytest.approx(0.6 * base_tyre().peak_fx_bound(400.0))
    again = effect.configure(configured, {"level": 0.6})  # idempotent: no 0.36
    assert again.model.tyre_file == configured.model.tyre_file
    assert effect.configure(config, {"level": 1.0}) is config


def test_road_friction_scales_the_locked_wheel_force(cruise):
    """Heavy braking at level 0.6: the locked rear wheel's friction is the scaled formula's at
    kappa = -1 (0.557 x the base's, B rises as D falls); the stop is slower."""
    frames = {
        level: restart(cruise, {"road_friction": {"level": level}}, 1.0)[0] for level in (1.0, 0.6)
    }
    tyre = base_tyre()
    scaled = dataclasses.replace(tyre, LMUX=0.6)
    mu = {}
    for level, frame in frames.items():
        locked = frame[
            (frame.time_s > T_B + 0.5)
            & (frame.omega_rear_radps.abs() < 0.05)
            & (frame.speed_mps > 0.5)
        ]
        assert len(locked) > 100
        model = scaled if level != 1 else tyre
        pairs = zip(locked.slip_rear, locked.fz_rear_N, strict=True)
        expected = [model.fx(slip, fz) for slip, fz in pairs]
        np.testing.assert_allclose(locked.fx_rear_N, expected, rtol=1e-6)
        mu[level] = (locked.fx_rear_N / locked.fz_rear_N).mean()
    ratio = scaled.fx(-1.0, 220.0) / tyre.fx(-1.0, 220.0)
    assert ratio == pytest.approx(0.557, abs=0.005)
    assert mu[0.6] / mu[1.0] == pytest.approx(ratio, rel=0.05)
    speeds = [f.speed_mps.iloc[-1] for f in frames.values()]
    assert speeds[1] > speeds[0] + 0.3


# -- neuromuscular delay ----------------------------------------------------------------------


@pytest.mark.parametrize("delay", [0.0113, 0.0013, 0.006])
def test_neuromuscular_delay_line_is_exact(delay):
    """One actuated joint turning at w: tau = K_r (q(t) - q(t - T)) = K_r w T once t > T
    (T = 5.65, 0.65 and 3 steps of h = 2 ms), K_r w t + K_d w before (the line starts at the
    posture at rest). Also pins Drake's order of discrete updates the delay line relies on."""
    h, w, kp, kd = 0.002, 0.7, 19.0, 0.5
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=h)
    instance = plant.AddModelInstance("rider")
    body = plant.AddRigidBody(
        "shank", instance, SpatialInertia(1.0, np.zeros(3), UnitInertia(1.0, 1.0, 1.0))
    )
    joint = plant.AddJoint(
        RevoluteJoint("right_knee_flexion", plant.world_frame(), body.body_frame(), [0, 1, 0])
    )
    plant.AddJointActuator("right_knee_flexion", joint)
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    plant.Finalize()
    builder.Connect(
        builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(),
        plant.get_actuation_input_port(instance),
    )
    config = types.SimpleNamespace(
        model=types.SimpleNamespace(rider_gains={"knee_flexion": [kp, kd]}),
        numerics=types.SimpleNamespace(time_step_s=h),
    )
    q0 = 0.3
    info = types.SimpleNamespace(instance=instance, q0={"right_knee_flexion": q0})
    port = neuromuscular_delay.add_delayed_reflex(builder, plant, info, config, delay)
    log = LogVectorOutput(port, builder, h)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    joint.set_angle(plant_context, q0)
    joint.set_angular_rate(plant_context, w)
    Simulator(diagram, context).AdvanceTo(0.1)
    t, torque = log.FindLog(context).sample_times(), log.FindLog(context).data()[0]
    late = t > delay + 2 * h
    np.testing.assert_allclose(torque[late], kp * w * delay, rtol=1e-6)
    whole = neuromuscular_delay.delay_split(delay, h)[0]
    early = t < whole * h - 1e-9  # the line still holds the initial state: the posture at rest
    np.testing.assert_allclose(torque[early], kp * w * t[early] + kd * w, rtol=1e-6)


def test_neuromuscular_delay_changes_the_rider_response():
    """100 ms reflex delay, anatomical rider, heavy braking after a short acceleration: the
    delayed (phase-lagged, so less damping) reflex lets the shank swing further; the change is
    small, the Table 6 gains being small beside the added posture stiffness."""

    def rider_config(effects):
        config = short_config(effects, rider="anatomical")
        m = config.maneuver
        m.standstill_s, m.throttle_ramp_s, m.acceleration_s, m.braking_s = 0.5, 0.5, 1.5, 1.0
        return config

    base = simulate(rider_config({}))
    delayed = simulate(rider_config({"neuromuscular_delay": {"delay_s": 0.1}}))
    t_b = 2.0
    peaks = {}
    for name, frame in (("base", base), ("delayed", delayed)):
        after = frame[frame.time_s >= t_b]
        assert np.isfinite(after.filter(like="gyro_").to_numpy()).all()
        peaks[name] = after.gyro_shank_z_radps.max()
    assert 1.05 < peaks["delayed"] / peaks["base"] < 1.5


# -- sensor effects (exact transforms) --------------------------------------------------------


def sensor_frame(with_az=False, n=200):
    t = np.arange(n) * 0.005
    frame = pd.DataFrame(
        {
            "time_s": t,
            "speed_mps": np.full(n, 5.0),
            "pitch_deck_rad": np.zeros(n),
            "ax_deck_mps2": np.sin(3 * t),
            "gyro_trunk_y_radps": np.sin(7 * t),
            "gyro_thigh_z_radps": t.copy(),
            "gyro_shank_z_radps": np.cos(5 * t),
            "gyro_trunk_x_radps": np.zeros(n),
        }
    )
    if with_az:
        frame["az_deck_mps2"] = G + 0.2 * np.cos(4 * t)
    return frame


def measure(name, frame, **values):
    cls = registry()[name]
    return cls().measure(frame, cls.validate(values), SimulationConfig())


def test_imu_misalignment_rotates_the_specific_force():
    frame = sensor_frame(with_az=True)
    out = measure("imu_misalignment", frame, pitch_rad=0.04)
    c, s = math.cos(0.04), math.sin(0.04)
    np.testing.assert_allclose(out.ax_deck_mps2, c * frame.ax_deck_mps2 - s * frame.az_deck_mps2)
    np.testing.assert_allclose(out.az_deck_mps2, s * frame.ax_deck_mps2 + c * frame.az_deck_mps2)
    # without az, at rest on level ground: reads as a deck pitched by delta, -g sin(delta)
    rest = sensor_frame().assign(ax_deck_mps2=0.0, speed_mps=0.0)
    out = measure("imu_misalignment", rest, pitch_rad=0.04)
    np.testing.assert_allclose(out.ax_deck_mps2, -SimulationConfig().gravity_mps2 * s)
    assert imu_misalignment.deck_z_specific_force(rest, G)[0] == pytest.approx(G)


def test_gyro_bias_adds_to_the_three_signals():
    frame = sensor_frame()
    out = measure("gyro_bias", frame, trunk_y_radps=0.01, shank_z_radps=-0.02)
    np.testing.assert_allclose(out.gyro_trunk_y_radps, frame.gyro_trunk_y_radps + 0.01)
    np.testing.assert_allclose(out.gyro_shank_z_radps, frame.gyro_shank_z_radps - 0.02)
    pd.testing.assert_series_equal(out.gyro_thigh_z_radps, frame.gyro_thigh_z_radps)
    pd.testing.assert_series_equal(out.gyro_trunk_x_radps, frame.gyro_trunk_x_radps)
    lumped = frame.drop(columns=[c for c in frame if c.startswith("gyro_")])
    assert measure("gyro_bias", lumped, trunk_y_radps=0.01) is lumped


def test_time_offset_shifts_the_body_signals():
    """t_body = t_vehicle + offset: the gyro at stamp t is the true one at t - offset; the run
    format's alignment undoes it; ends held, no NaN; vehicle columns unchanged."""
    frame = sensor_frame()
    out = measure("time_offset", frame, offset_s=0.02)
    t = frame.time_s
    inner = (t > 0.03) & (t < t.iloc[-1] - 0.03)
    np.testing.assert_allclose(out.gyro_thigh_z_radps[inner], (t - 0.02)[inner], atol=1e-12)
    assert out.gyro_thigh_z_radps.iloc[0] == 0.0 and not out.isna().any().any()
    pd.testing.assert_series_equal(out.ax_deck_mps2, frame.ax_deck_mps2)
    back = align_body_to_vehicle(out, 0.02)
    inner = (back.time_s > 0.03) & (back.time_s < t.iloc[-1] - 0.03)
    truth = np.interp(back.time_s, t, frame.gyro_trunk_y_radps)
    np.testing.assert_allclose(back.gyro_trunk_y_radps[inner], truth[inner], atol=2e-3)


def test_road_grade_measure_adds_the_along_road_gravity():
    frame = sensor_frame(with_az=True)
    out = measure("road_grade", frame, grade_rad=-0.03)  # downhill: reads -g sin
    np.testing.assert_allclose(out.ax_deck_mps2 - frame.ax_deck_mps2, G * math.sin(-0.03))
    np.testing.assert_allclose(out.az_deck_mps2 - frame.az_deck_mps2, G * (math.cos(0.03) - 1))


def test_measure_does_not_modify_its_input():
    frame = sensor_frame(with_az=True)
    copy_before = copy.deepcopy(frame)
    for name, values in (
        ("imu_misalignment", {"pitch_rad": 0.02}),
        ("gyro_bias", {"thigh_z_radps": 0.01}),
        ("time_offset", {"offset_s": -0.01}),
        ("road_grade", {"grade_rad": 0.02}),
    ):
        measure(name, frame, **values)
    pd.testing.assert_frame_equal(frame, copy_before)


def test_all_effects_together_with_the_anatomical_rider():
    """Every effect on at once (both spatial-force effects, the command filter, the rider's
    torques, the sensor transforms): a finite run with the documented columns."""
    config = short_config(rider="anatomical")
    m = config.maneuver
    m.standstill_s, m.throttle_ramp_s, m.acceleration_s, m.braking_s = 0.3, 0.3, 0.7, 0.4
    config.effects = {
        "aero_drag": {"cda_m2": 0.6},
        "rolling_resistance": {"crr": 0.01},
        "road_grade": {"grade_rad": 0.03},
        "brake_actuation": {"dead_time_s": 0.03, "time_constant_s": 0.05},
        "tyre_relaxation": {"sigma_m": 0.1},
        "road_friction": {"level": 0.8},
        "neuromuscular_delay": {"delay_s": 0.05},
        "imu_misalignment": {"pitch_rad": 0.02},
        "gyro_bias": {"trunk_y_radps": 0.01},
        "time_offset": {"offset_s": 0.012},
    }
    frame = simulate(config)
    assert np.isfinite(frame.to_numpy()).all()
    assert "gyro_shank_z_radps" in frame and frame.time_s.iloc[-1] == pytest.approx(1.4, abs=0.006)


AFTER_ONSET = sorted(n for n, cls in registry().items() if not cls.acts_before_onset)
PLANT_COLUMNS = ("speed_mps", "omega_front_radps", "omega_rear_radps", "ax_deck_mps2")


def _before_onset(effects) -> pd.DataFrame:
    config = short_config(effects)
    config.maneuver.braking_s = 0.05
    frame = simulate(config)
    return frame[frame.time_s < T_B - 0.005]


@pytest.fixture(scope="module")
def base_launch():
    return _before_onset({})


def _off_neutral(cls) -> dict:
    """A plausible value of every parameter, away from its neutral one (the far end)."""
    values = {}
    for p in cls.parameters:
        low, high = p.plausible_range
        values[p.name] = high if abs(high - p.neutral) >= abs(low - p.neutral) else low
    return values


@pytest.mark.parametrize("name", AFTER_ONSET)
def test_an_effect_declared_after_the_onset_leaves_the_motion_before_it(
    base_launch, name, monkeypatch
):
    """``acts_before_onset = False`` lets the diagnosis fit the effect on the braking window
    alone, restarted from the base model's cruise: the plant's motion before the onset (the
    launch included) must then be the base model's. Its sensor reading (``measure``) may
    differ: a sensor effect is judged by the whole record. (Road friction and tyre relaxation
    failed this: both change the traction-limited launch; and the lever rate faded the
    throttle from the ramp's end to t_b.)"""
    cls = registry()[name]
    if name == "neuromuscular_delay":  # its hook runs only with the anatomical rider
        pytest.skip("a no-op on the lumped rider this test simulates")
    monkeypatch.setattr(cls, "measure", lambda self, frame, values, config: frame)
    frame = _before_onset({name: _off_neutral(cls)})
    tolerance = {"ax_deck_mps2": 1e-3}  # m/s^2; speeds 1e-4 m/s, rad/s: far below the noise
    for column in PLANT_COLUMNS:
        difference = np.max(np.abs(frame[column].to_numpy() - base_launch[column].to_numpy()))
        assert difference <= tolerance.get(column, 1e-4), (name, column, difference)


def test_road_friction_changes_the_launch(base_launch):
    """Why road friction is declared to act before the onset: the driven front wheel's launch
    is traction limited, and a wet road (0.7) lets it spin up far faster than the base model's
    (the wheel-speed noise is 0.02 rad/s)."""
    frame = _before_onset({"road_friction": {"level": 0.7}})
    front = frame.omega_front_radps.to_numpy() - base_launch.omega_front_radps.to_numpy()
    assert np.max(front) > 1.0
    assert registry()["road_friction"].acts_before_onset
