"""Linearised modes: finite-difference step map against hand formulas, eigenvalue conversion,
spectral peak of a synthetic signal, and the cruise modes of both riders."""

import math

import numpy as np
import pytest
import scipy.linalg
from pydrake.multibody.tree import BodyIndex

from scooter_drake import modes
from scooter_drake.config import SimulationConfig, resolve_model_path
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import cruise_state, set_initial_state
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal


def test_discrete_to_continuous_recovers_a_damped_oscillator():
    dt = 0.002
    for f_n, zeta in [(2.0, 0.05), (7.5, 0.3), (25.0, 0.7)]:
        w = 2 * math.pi * f_n
        A_c = np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]])
        z = np.linalg.eigvals(scipy.linalg.expm(A_c * dt))
        s = modes.discrete_to_continuous(z, dt)
        frequency, damping = modes.modal_parameters(s)
        f_d = f_n * math.sqrt(1 - zeta**2)  # |Im s| / 2 pi is the damped frequency
        np.testing.assert_allclose(frequency, [f_d, f_d], rtol=1e-10)
        np.testing.assert_allclose(damping, [zeta, zeta], rtol=1e-10)
        np.testing.assert_allclose(np.abs(s), [w, w], rtol=1e-10)
    # A real decaying eigenvalue: zero frequency, damping ratio 1; a neutral one: s = 0.
    s = modes.discrete_to_continuous([math.exp(-3.0 * dt), 1.0], dt)
    np.testing.assert_allclose(s, [-3.0, 0.0], atol=1e-12)
    frequency, damping = modes.modal_parameters(s[:1])
    assert frequency[0] == 0.0 and damping[0] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        modes.discrete_to_continuous([0.5], 0.0)


def test_dominant_frequency_of_a_synthetic_sine():
    fs = 200.0
    t = np.arange(0.0, 1.7, 1.0 / fs)
    rng = np.random.default_rng(0)
    signal = (
        -3.0
        + 0.8 * t  # deceleration trend, removed by the detrend
        + 0.5 * np.sin(2 * np.pi * 3.7 * t + 0.3)
        + 0.1 * np.sin(2 * np.pi * 11.0 * t)
        + 0.02 * rng.standard_normal(t.size)
    )
    assert modes.dominant_frequency(signal, fs) == pytest.approx(3.7, abs=0.05)
    assert modes.dominant_frequency(signal, fs, f_min=6.0) == pytest.approx(11.0, abs=0.1)
    with pytest.raises(ValueError):
        modes.dominant_frequency(signal[:4], fs)


def _hand_formula(plant, plant_context, tyre, gravity):
    """Rigid body (scooter + welded rider) on two vertical tyre springs and dampers at the hubs,
    wheels rolling without slip, coordinates (x_cm, z_cm, pitch about the CoM). Returns the
    continuous eigenvalues of M q'' + C q' + K q = 0 for the two oscillatory modes."""
    bodies = [BodyIndex(i) for i in range(1, plant.num_bodies())]
    inertia = plant.CalcSpatialInertia(plant_context, plant.world_frame(), bodies)
    m = inertia.get_mass()
    p_cm = inertia.get_com()
    I_cm = inertia.Shift(p_cm).CalcRotationalInertia().CopyToFullMatrix3()[1, 1]
    k, c = tyre.VERTICAL_STIFFNESS, tyre.VERTICAL_DAMPING
    M = np.diag([m, m, I_cm])
    K = np.zeros((3, 3))
    loads = []
    for wheel in ("front", "rear"):
        hub = plant.GetBodyByName(f"{wheel}_tyre").EvalPoseInWorld(plant_context).translation()
        x_i, z_i = hub[0] - p_cm[0], hub[2] - p_cm[2]
        # Pitch theta about +y moves the hub by (z_i theta, -x_i theta): vertical spring row g,
        # rolling wheel spins at (hub forward speed) / (rolling radius = hub height).
        g = np.array([0.0, 1.0, -x_i])
        K += k * np.outer(g, g)
        # the wheel's effective spin inertia, 1 / (M^-1)_jj of its joint
        j = plant.GetJointByName(f"{wheel}_wheel_spin").velocity_start()
        I_w = 1.0 / np.linalg.inv(plant.CalcMassMatrix(plant_context))[j, j]
        roll = np.array([1.0, 0.0, z_i])
        M[2, 2] -= I_w  # the wheel's spin inertia does not pitch with the deck when it rolls
        M += I_w / hub[2] ** 2 * np.outer(roll, roll)
        loads.append(z_i)  # hub height relative to the CoM (negative)
    C = (c / k) * K  # dampers beside the springs
    # The springs carry the weight below the CoM (height h above the hubs): pitching tilts the
    # CoM over them, a negative pitch stiffness -m g h (inverted pendulum).
    K[2, 2] -= m * gravity * -np.mean(loads)
    state = np.block(
        [[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]]
    )
    s = np.linalg.eigvals(state)
    return np.sort_complex(s[s.imag > 1e-6])


def test_lumped_standstill_linearisation_matches_the_rigid_body_on_two_tyre_springs():
    config = SimulationConfig()
    config.numerics.time_step_s = 0.0005  # the discrete map's own error is O(dt)
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    tir = MagicFormulaLongitudinal.from_tir(resolve_model_path(config.model.tyre_file))
    assert tir.VERTICAL_STIFFNESS == 100000.0  # sdf/scooter_tyre.tir
    expected = _hand_formula(
        built.plant, built.plant.GetMyContextFromRoot(context), tir, config.gravity_mps2
    )
    f_hand, zeta_hand = modes.modal_parameters(expected)

    lin = modes.linearize_step(built, context)
    table = modes.modes_table(lin)
    assert list(table.columns[:3]) == ["frequency_Hz", "damping_ratio", "dominant_dofs"]
    assert len(table) == 2
    np.testing.assert_allclose(table["frequency_Hz"], np.sort(f_hand), rtol=0.01)
    order = np.argsort(f_hand)
    np.testing.assert_allclose(table["damping_ratio"], zeta_hand[order], rtol=0.03)
    assert table["label"].tolist() == [
        "deck + rigid rider pitch (tyres)",
        "deck + rigid rider bounce (tyres)",
    ]
    # Neutral x and cyclic wheel angles are removed: 5 velocities + 2 positions remain, and
    # at standstill the free-rolling forward speed is neutral (s = 0).
    assert lin.A.shape == (7, 7)
    s = modes.discrete_to_continuous(np.linalg.eigvals(lin.A), lin.time_step_s)
    assert np.min(np.abs(s)) < 1e-6


@pytest.fixture(scope="module")
def lumped_cruise():
    config = SimulationConfig()
    return config, cruise_state(config)


def test_lumped_cruise_modes_are_pitch_and_bounce(lumped_cruise):
    config, saved = lumped_cruise
    table = modes.cruise_modes(config, saved=saved)
    assert table["frequency_Hz"].is_monotonic_increasing
    assert len(table) == 2
    assert 4.0 < table["frequency_Hz"].iloc[0] < 6.5 and 6.5 < table["frequency_Hz"].iloc[1] < 9
    assert (table["damping_ratio"].between(0.1, 0.5)).all()
    assert "deck_pitch" in table["dominant_dofs"].iloc[0]
    assert table["dominant_dofs"].iloc[1].startswith("deck_z")
    assert modes.sway_mode(table) is None  # the lumped rider is welded: no sway of its own
    # The result does not hinge on the perturbation size.
    coarse = modes.modes_table(
        modes.cruise_linearization(config, saved, eps_position=1e-5, eps_velocity=1e-4)
    )
    np.testing.assert_allclose(coarse["frequency_Hz"], table["frequency_Hz"], rtol=1e-3)
    np.testing.assert_allclose(coarse["damping_ratio"], table["damping_ratio"], rtol=1e-3)


def test_anatomical_cruise_has_a_fore_aft_sway_mode():
    # About 16 s here (the cruise simulation is 14 of them): under the 30 s limit for the default
    # run, so not marked slow.
    config = SimulationConfig()
    config.model.rider = "anatomical"
    lin = modes.cruise_linearization(config)
    assert lin.constraint_leak < 1e-3
    table = modes.modes_table(lin)
    assert len(table) >= 4
    sway = modes.sway_mode(table)
    assert sway is not None and sway["label"] == "rider fore-aft sway"
    assert 1.5 < sway["frequency_Hz"] < 4.0
    assert sway["damping_ratio"] < 0.5
    assert "trunk_wy" in sway["dominant_dofs"] and "hip_flexion" in sway["dominant_dofs"]
    assert (table["in_plane_share"] > 0.5).all()
