"""Tests of the Magic Formula tyre, the slip ratio (Eq. 10), the .tir parser, the implicit wheel
step and the TyreSystem leaf system.

Expected values are computed here from the equations (Pacejka 2005 Eq. 4.E9-4.E18, Vella et al.
2026 Eq. 10), from physical balances, or from parameters injected by the test; the shipped tyre
coefficients are read from sdf/scooter_tyre.tir by the small parser below, not by the code under
test.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import BodyIndex

from scooter_drake.systems.magic_formula import (
    MagicFormulaLongitudinal,
    TyreFileError,
    fx_and_slope,
    implicit_low_speed,
    slip_ratio,
)
from scooter_drake.systems.tyre import (
    TYRE_FORCE_FIELDS,
    DeckIndices,
    TyreSystem,
    WheelGeometry,
    solve_wheel_spin,
)
from scooter_drake.systems.tyre_symbolic import SymbolicTyres

TIR = Path(__file__).resolve().parent.parent / "sdf" / "scooter_tyre.tir"


def read_tir_numbers(path: Path) -> dict[str, float]:
    """Independent reader: every `KEY = number` line of a .tir file (comments after $ or !)."""
    values = {}
    for line in path.read_text().splitlines():
        match = re.match(r"\s*(\w+)\s*=\s*([-+0-9.eE]+)\s*(?:[$!].*)?$", line)
        if match:
            values[match.group(1).upper()] = float(match.group(2))
    return values


P = read_tir_numbers(TIR)


def mf_fx(kappa: float, fz: float, p: dict[str, float] = P) -> float:
    """MF-Tyre 6.2 pure longitudinal force, Pacejka (2005) 4.E9-4.E18, zero camber, no shifts."""
    fz0 = p["FNOMIN"]
    dfz = (fz - fz0) / fz0
    c = p["PCX1"]
    mu = p["PDX1"] + p["PDX2"] * dfz
    d = mu * fz
    e = (p["PEX1"] + p["PEX2"] * dfz + p["PEX3"] * dfz**2) * (1 - p["PEX4"] * np.sign(kappa))
    k = fz * (p["PKX1"] + p["PKX2"] * dfz) * math.exp(p["PKX3"] * dfz)
    b = k / (c * d)
    bk = b * kappa
    sv = fz * (p["PVX1"] + p["PVX2"] * dfz)
    return d * math.sin(c * math.atan(bk - e * (bk - math.atan(bk)))) + sv


SHIPPED = MagicFormulaLongitudinal.from_tir(TIR)


@pytest.fixture(scope="module")
def tyre() -> MagicFormulaLongitudinal:
    return SHIPPED


# --------------------------------------------------------------------------------------------
# Magic Formula


def test_independent_reader_sees_the_shipped_coefficients():
    # Guards the test's own parser: the values the file's header documents.
    assert P["FNOMIN"] == 400.0 and P["PCX1"] == 1.6 and P["PDX2"] == -0.08
    assert P["PKX1"] == 21.0 and P["PKX3"] == 0.2 and P["UNLOADED_RADIUS"] == 0.108


@pytest.mark.parametrize(
    "kappa, fz", [(0.05, 200.0), (0.129, 400.0), (-1.0, 600.0), (-0.08, 250.0), (0.4, 550.0)]
)
def test_fx_matches_hand_magic_formula(tyre, kappa, fz):
    assert tyre.fx(kappa, fz) == pytest.approx(mf_fx(kappa, fz), rel=1e-12, abs=1e-9)


def test_fx_load_effect_of_pdx2_at_a_literal_point(tyre):
    # Hand calculation, Fz = 600 N, kappa = -1 with PDX2 = -0.08, PKX3 = 0.2 written out:
    dfz = (600 - 400) / 400  # 0.5
    d = (1.0 - 0.08 * dfz) * 600  # 576 N: mu = 0.96 < PDX1
    k = 600 * 21.0 * math.exp(0.2 * dfz)
    b = k / (1.6 * d)
    phi = -b - 0.3 * (-b - math.atan(-b))
    expected = d * math.sin(1.6 * math.atan(phi))
    assert tyre.fx(-1.0, 600.0) == pytest.approx(expected, rel=1e-12)
    # The load effect is real: PDX2 = 0 would give a different (larger) force.
    no_load_effect = dict(P, PDX2=0.0)
    assert abs(mf_fx(-1.0, 600.0, no_load_effect)) > abs(expected) * 1.03


def test_pex4_and_shifts_follow_the_formula(tmp_path):
    # Non-zero PEX2/PEX3/PEX4/PKX2/PHX/PVX injected: E (1 - PEX4 sgn kx), kx = kappa + SHx,
    # SVx = Fz (PVX1 + PVX2 dfz).
    params = dict(P, PEX2=0.1, PEX3=-0.05, PEX4=0.2, PKX2=1.5, PHX1=0.01, PHX2=0.002, PVX1=0.02)
    params["PVX2"] = -0.01
    tyre = MagicFormulaLongitudinal(
        **{k: v for k, v in params.items() if k in MagicFormulaLongitudinal.__dataclass_fields__}
    )
    for kappa, fz in [(0.08, 300.0), (-0.2, 500.0)]:
        dfz = (fz - 400) / 400
        sh = 0.01 + 0.002 * dfz
        kx = kappa + sh
        fx_no_sv = mf_fx(kx, fz, dict(params, PVX1=0.0, PVX2=0.0))
        sv = fz * (0.02 - 0.01 * dfz)
        assert tyre.fx(kappa, fz) == pytest.approx(fx_no_sv + sv, rel=1e-12)


@pytest.mark.parametrize("fz, mu_expected", [(200.0, 1.04), (400.0, 1.00), (600.0, 0.96)])
def test_shipped_tyre_peak_position_and_friction(tyre, fz, mu_expected):
    kappa = np.linspace(0.0, 0.5, 5001)
    fx = np.array([tyre.fx(k, fz) for k in kappa])
    i = int(np.argmax(fx))
    assert 0.10 <= kappa[i] <= 0.15  # Fig. 14 shape
    mu_peak = fx[i] / fz
    assert 0.9 <= mu_peak <= 1.1
    assert mu_peak == pytest.approx(mu_expected, abs=1e-3)  # PDX1 + PDX2 dfz (C > 1 reaches D)
    # Braking side: the peak is at about the mirrored slip, and a locked wheel has lower friction.
    braking = np.array([tyre.fx(-k, fz) for k in kappa])
    assert -braking.min() / fz == pytest.approx(mu_expected, abs=1e-3)
    assert 0.0 < -tyre.fx(-1.0, fz) / fz < mu_peak


def test_fx_zero_without_load_and_at_zero_slip(tyre):
    assert tyre.fx(-0.5, 0.0) == 0.0
    assert tyre.fx(-0.5, -10.0) == 0.0
    assert tyre.fx(0.0, 400.0) == 0.0


def test_slip_stiffness_is_initial_slope(tyre):
    # K = Fz PKX1 exp(PKX3 dfz), and the force's slope at kappa = 0.
    assert tyre.slip_stiffness(400.0) == pytest.approx(400 * 21.0)
    assert tyre.slip_stiffness(600.0) == pytest.approx(600 * 21.0 * math.exp(0.2 * 0.5))
    h = 1e-7
    slope = (mf_fx(h, 600.0) - mf_fx(-h, 600.0)) / (2 * h)
    assert tyre.slip_stiffness(600.0) == pytest.approx(slope, rel=1e-6)
    assert tyre.slip_stiffness(0.0) == 0.0


@pytest.mark.parametrize("kappa", [-1.0, -0.3, -0.12, -0.01, 0.0, 0.02, 0.13, 0.6])
@pytest.mark.parametrize("fz", [200.0, 450.0])
def test_fx_and_slope_slope_is_central_difference(tyre, kappa, fz):
    coefficients = tyre.coefficients(fz)
    h = 1e-6
    fd = (mf_fx(kappa + h, fz) - mf_fx(kappa - h, fz)) / (2 * h)
    fx, slope = fx_and_slope(kappa, coefficients)
    assert fx == pytest.approx(mf_fx(kappa, fz), rel=1e-12, abs=1e-9)
    assert slope == pytest.approx(fd, rel=1e-5, abs=1e-3)


def test_peak_fx_bound_bounds_the_force(tyre):
    for fz in (150.0, 400.0, 700.0):
        bound = tyre.peak_fx_bound(fz)
        assert bound == pytest.approx((1.0 - 0.08 * (fz - 400) / 400) * fz)
        assert max(abs(mf_fx(k, fz)) for k in np.linspace(-1, 1, 2001)) <= bound * (1 + 1e-12)


# --------------------------------------------------------------------------------------------
# slip ratio, Eq. 10


def test_slip_ratio_driving_branch():
    # Omega r_e >= V: kappa = 1 - V / (Omega r_e)
    assert slip_ratio(6.0, 5.0, 1.0) == pytest.approx(1 - 5.0 / 6.0)


def test_slip_ratio_braking_branch():
    # Omega r_e < V: kappa = Omega r_e / V - 1
    assert slip_ratio(4.0, 5.0, 1.0) == pytest.approx(4.0 / 5.0 - 1)


def test_slip_ratio_free_rolling_and_locked():
    assert slip_ratio(5.0, 5.0, 1.0) == 0.0
    assert slip_ratio(0.0, 5.0, 1.0) == -1.0


def test_slip_ratio_finite_at_standstill():
    assert slip_ratio(0.0, 0.0, 1.0) == 0.0
    value = slip_ratio(0.3, 0.0, 1.0)
    assert math.isfinite(value)


def test_slip_ratio_regularised_below_vxlow():
    # Below VXLOW the denominator is VXLOW: kappa = (Omega r - V) / VXLOW.
    assert slip_ratio(0.2, 0.5, 1.0) == pytest.approx((0.2 - 0.5) / 1.0)
    assert slip_ratio(0.3, 0.0, 1.0) == pytest.approx(0.3)
    assert slip_ratio(0.0, 0.4, 2.0) == pytest.approx(-0.2)
    # Continuous with Eq. 10 where V reaches VXLOW.
    assert slip_ratio(0.0, 1.0, 1.0) == -1.0


def test_implicit_low_speed_hand_value():
    # 1.0 + 0.002 * 16800 / 120 = 1.28 m/s
    assert implicit_low_speed(1.0, 16800.0, 120.0, 0.002) == pytest.approx(1.28)
    # It is the backward-Euler damper law: C / v_eff = c / (1 + dt c / m), c = C / VXLOW.
    c_kappa, m, dt, vx_low = 8400.0, 45.0, 0.004, 0.5
    c = c_kappa / vx_low
    v_eff = implicit_low_speed(vx_low, c_kappa, m, dt)
    assert c_kappa / v_eff == pytest.approx(c / (1 + dt * c / m))


# --------------------------------------------------------------------------------------------
# .tir parser


def _write_tir(tmp_path: Path, replace: dict[str, str | None]) -> Path:
    lines = []
    for line in TIR.read_text().splitlines():
        match = re.match(r"\s*(\w+)\s*=", line)
        if match and match.group(1) in replace:
            new = replace[match.group(1)]
            if new is None:
                continue
            line = f"{match.group(1)} = {new}   $changed"
        lines.append(line)
    path = tmp_path / "bad_tyre.tir"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_parser_reads_the_shipped_values(tyre):
    for key in ("FNOMIN", "UNLOADED_RADIUS", "VERTICAL_STIFFNESS", "VERTICAL_DAMPING", "VXLOW"):
        assert getattr(tyre, key) == P[key]
    for key in ("PCX1", "PDX1", "PDX2", "PEX1", "PKX1", "PKX3"):
        assert getattr(tyre, key) == P[key]


def test_parser_missing_required_key(tmp_path):
    path = _write_tir(tmp_path, {"PKX1": None})
    with pytest.raises(TyreFileError, match="PKX1") as info:
        MagicFormulaLongitudinal.from_tir(path)
    assert str(path) in str(info.value)


def test_parser_non_numeric_value(tmp_path):
    path = _write_tir(tmp_path, {"PDX1": "'abc'"})
    with pytest.raises(TyreFileError, match="PDX1") as info:
        MagicFormulaLongitudinal.from_tir(path)
    assert str(path) in str(info.value)
    assert "abc" in str(info.value)


@pytest.mark.parametrize("key", ["VERTICAL_STIFFNESS", "VERTICAL_DAMPING", "UNLOADED_RADIUS"])
def test_parser_negative_value(tmp_path, key):
    path = _write_tir(tmp_path, {key: "-100.0"})
    with pytest.raises(TyreFileError, match=key) as info:
        MagicFormulaLongitudinal.from_tir(path)
    assert str(path) in str(info.value)


def test_parser_missing_file(tmp_path):
    path = tmp_path / "nope.tir"
    with pytest.raises(TyreFileError, match="nope.tir"):
        MagicFormulaLongitudinal.from_tir(path)


def test_parser_negative_slip_stiffness(tmp_path):
    path = _write_tir(tmp_path, {"PKX1": "-21.0"})
    with pytest.raises(TyreFileError, match="PKX1"):
        MagicFormulaLongitudinal.from_tir(path)


# --------------------------------------------------------------------------------------------
# implicit wheel step

R, INERTIA, DT = 0.104, 0.012, 0.002


def test_locked_wheel_stays_locked_when_brake_can_hold(tyre):
    fz, speed = 400.0, 5.0
    capacity = 100.0  # > r * D = 0.104 * 400 = 41.6 N m
    step = solve_wheel_spin(
        tyre,
        omega_rel=0.0,
        pitch_rate=0.0,
        forward_speed=speed,
        fz=fz,
        rolling_radius=R,
        lever_arm=R,
        spin_inertia=INERTIA,
        time_step=DT,
        drive_torque=0.0,
        brake_capacity=capacity,
    )
    assert step.omega_rel_next == 0.0
    assert step.slip == -1.0
    fx_locked = mf_fx(-1.0, fz)
    assert step.fx == pytest.approx(fx_locked, rel=1e-12)
    assert fx_locked < 0
    # Held wheel: brake torque balances the tyre torque, I * 0 = T_brake - r Fx.
    assert step.brake_torque == pytest.approx(R * fx_locked, rel=1e-12)
    assert abs(step.brake_torque) <= capacity


def test_weak_brake_slides_at_full_capacity(tyre):
    speed, fz, capacity = 6.0, 400.0, 3.0
    w0 = speed / R
    step = solve_wheel_spin(
        tyre,
        omega_rel=w0,
        pitch_rate=0.0,
        forward_speed=speed,
        fz=fz,
        rolling_radius=R,
        lever_arm=R,
        spin_inertia=INERTIA,
        time_step=DT,
        drive_torque=0.0,
        brake_capacity=capacity,
    )
    assert step.brake_torque == -capacity
    assert 0.0 < step.omega_rel_next < w0
    # Quasi-static small step: r Fx is about -capacity (the inertia term is bounded by
    # I * |dw| / dt), and Fx is evaluated at the returned spin.
    assert step.slip == pytest.approx(slip_ratio(step.omega_rel_next * R, speed, 1.0), abs=1e-12)
    assert step.fx == pytest.approx(mf_fx(step.slip, fz), rel=1e-9, abs=1e-9)
    lhs = INERTIA * (step.omega_rel_next - w0) / DT
    assert lhs == pytest.approx(-capacity - R * step.fx, abs=1e-6)


def test_free_wheel_off_the_road_keeps_spin(tyre):
    step = solve_wheel_spin(
        tyre,
        omega_rel=30.0,
        pitch_rate=0.0,
        forward_speed=3.0,
        fz=0.0,
        rolling_radius=R,
        lever_arm=R,
        spin_inertia=INERTIA,
        time_step=DT,
        drive_torque=0.6,
        brake_capacity=0.0,
    )
    # No tyre force: I dw/dt = T_drive.
    assert step.fx == 0.0
    assert step.omega_rel_next == pytest.approx(30.0 + DT * 0.6 / INERTIA, rel=1e-9)


def test_negative_brake_capacity_rejected(tyre):
    with pytest.raises(ValueError, match="brake_capacity"):
        solve_wheel_spin(
            tyre,
            omega_rel=0.0,
            pitch_rate=0.0,
            forward_speed=1.0,
            fz=400.0,
            rolling_radius=R,
            lever_arm=R,
            spin_inertia=INERTIA,
            time_step=DT,
            drive_torque=0.0,
            brake_capacity=-1.0,
        )


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    omega=st.floats(1e-6, 120.0),
    speed=st.floats(0.0, 12.0),
    fz=st.floats(0.0, 900.0),
    capacity=st.floats(0.0, 80.0),
    dt=st.floats(1e-4, 0.01),
    inertia=st.floats(0.002, 0.05),
)
def test_brake_never_reverses_wheel_and_residual_holds(omega, speed, fz, capacity, dt, inertia):
    step = solve_wheel_spin(
        SHIPPED,
        omega_rel=omega,
        pitch_rate=0.0,
        forward_speed=speed,
        fz=fz,
        rolling_radius=R,
        lever_arm=R,
        spin_inertia=inertia,
        time_step=dt,
        drive_torque=0.0,
        brake_capacity=capacity,
    )
    # Forward-spinning wheel, scooter not rolling backward, no drive: the brake only slows it.
    assert step.omega_rel_next >= 0.0
    assert abs(step.brake_torque) <= capacity * (1 + 1e-12)
    if step.omega_rel_next > 0.0:
        assert step.brake_torque == -capacity  # sliding friction opposes the spin
    # Fx is the Magic Formula force at the returned spin.
    expected_fx = mf_fx(slip_ratio(step.omega_rel_next * R, speed, 1.0), fz) if fz > 0 else 0.0
    assert step.fx == pytest.approx(expected_fx, rel=1e-9, abs=1e-9)
    # Backward-Euler residual I (w - w0) / dt = T_drive + T_brake - r Fx.
    lhs = inertia * (step.omega_rel_next - omega) / dt
    rhs = 0.0 + step.brake_torque - R * step.fx
    # Relative to the torque scale of the problem: inertia term, brake capacity and the peak tyre
    # torque r D, D = (PDX1 + PDX2 dfz) Fz (a near-standstill step has tiny terms but the solver
    # still converges to a fraction of the torques that could act).
    peak_tyre_torque = R * abs((1.0 - 0.08 * (fz - 400.0) / 400.0) * fz)
    scale = 1.0 + abs(lhs) + capacity + peak_tyre_torque
    assert abs(lhs - rhs) <= 1e-6 * scale


# --------------------------------------------------------------------------------------------
# TyreSystem, plant-free

# Made-up plant layout: q = [x, z, pitch, spin_front, spin_rear], v in the same order.
DECK = DeckIndices(x=0, z=1, pitch=2, num_positions=5, num_velocities=5)
FRONT = WheelGeometry("front", 0.45, -0.05, 0.011, BodyIndex(3), 3)
REAR = WheelGeometry("rear", -0.40, -0.052, 0.013, BodyIndex(4), 4)


def make_system(tyre, time_step=0.002, implementation=TyreSystem):
    system = implementation(tyre=tyre, wheels=(FRONT, REAR), deck=DECK, time_step=time_step)
    context = system.CreateDefaultContext()
    return system, context


def set_inputs(system, context, q, v, commands):
    system.GetInputPort("plant_state").FixValue(context, np.concatenate([q, v]))
    system.GetInputPort("wheel_torque_commands").FixValue(context, np.asarray(commands, float))


def hub_world(q, v, wheel):
    """Hub position and velocity in world (x, z) from the planar deck state, via Drake's R_y."""
    R_WD = RotationMatrix.MakeYRotation(q[2]).matrix()
    r = R_WD @ np.array([wheel.hub_in_deck_x_m, 0.0, wheel.hub_in_deck_z_m])
    p = np.array([q[0], 0.0, q[1]]) + r
    vel = np.array([v[0], 0.0, v[1]]) + np.cross([0.0, v[2], 0.0], r)
    return p, vel


def test_ports_have_the_documented_sizes(tyre):
    system, context = make_system(tyre)
    assert system.GetInputPort("plant_state").size() == 10
    assert system.GetInputPort("wheel_torque_commands").size() == 4
    assert system.GetOutputPort("axle_torques").size() == 2
    assert system.GetOutputPort("tyre_forces").size() == 2 * len(TYRE_FORCE_FIELDS) == 10
    q = np.array([0.0, 0.158, 0.0, 0.0, 0.0])
    set_inputs(system, context, q, np.zeros(5), [0, 0, 0, 0])
    forces = system.GetOutputPort("spatial_forces").Eval(context)
    assert len(forces) == 2
    assert [int(f.body_index) for f in forces] == [3, 4]


def test_vertical_load_is_spring_and_damper(tyre):
    system, context = make_system(tyre)
    q = np.array([1.0, 0.155, 0.01, 0.7, -0.4])
    v = np.array([4.0, -0.05, 0.2, 4.0 / 0.104, 4.0 / 0.104])
    set_inputs(system, context, q, v, [0.0, 0.0, 0.0, 0.0])
    out = system.GetOutputPort("tyre_forces").Eval(context).reshape(2, 5)
    k, c, r0 = 1.0e5, 1.0e3, 0.108  # from the .tir file
    for i, wheel in enumerate((FRONT, REAR)):
        p, vel = hub_world(q, v, wheel)
        deflection = r0 - p[2]
        assert deflection > 0
        assert out[i, 1] == pytest.approx(k * deflection - c * vel[2], rel=1e-9)


def test_no_load_off_the_road(tyre):
    system, context = make_system(tyre)
    q = np.array([0.0, 0.30, 0.0, 0.0, 0.0])  # hubs 0.25 m and 0.24 m up, radius 0.108 m
    v = np.array([3.0, -2.0, 0.0, 0.0, 0.0])  # falling fast: the damper alone must not load it
    set_inputs(system, context, q, v, [0.0, 30.0, 0.0, 30.0])
    out = system.GetOutputPort("tyre_forces").Eval(context).reshape(2, 5)
    np.testing.assert_array_equal(out[:, 1], [0.0, 0.0])
    np.testing.assert_array_equal(out[:, 0], [0.0, 0.0])
    for force in system.GetOutputPort("spatial_forces").Eval(context):
        np.testing.assert_array_equal(force.F_Bq_W.translational(), np.zeros(3))


def test_contact_point_is_below_the_hub_on_the_road(tyre):
    system, context = make_system(tyre)
    spin_front, spin_rear, pitch = 2.1, -0.9, 0.006
    q = np.array([0.5, 0.155, pitch, spin_front, spin_rear])
    set_inputs(system, context, q, np.zeros(5), [0, 0, 0, 0])
    forces = system.GetOutputPort("spatial_forces").Eval(context)
    for force, wheel, spin in zip(forces, (FRONT, REAR), (spin_front, spin_rear), strict=True):
        p_hub, _ = hub_world(q, np.zeros(5), wheel)
        # Tyre body frame B: rotated about y by pitch + spin angle; rotate the point to world.
        R_WB = RotationMatrix.MakeYRotation(pitch + spin).matrix()
        p_W = R_WB @ np.asarray(force.p_BoBq_B)
        radius = p_hub[2]  # deflected radius: the hub's height over the road
        np.testing.assert_allclose(p_W, [0.0, 0.0, -radius], atol=1e-12)
        np.testing.assert_allclose((p_hub + p_W)[2], 0.0, atol=1e-12)


@pytest.mark.parametrize("implementation", [TyreSystem, SymbolicTyres])
def test_braking_gives_negative_fx_and_brake_holds_locked_wheels(tyre, implementation):
    system, context = make_system(tyre, implementation=implementation)
    speed = 5.0
    q = np.array([0.0, 0.155, 0.0, 0.0, 0.0])
    v = np.array([speed, 0.0, 0.0, 0.0, 0.0])  # both wheels locked, deck moving forward
    set_inputs(system, context, q, v, [0.0, 200.0, 0.0, 200.0])
    out = system.GetOutputPort("tyre_forces").Eval(context).reshape(2, 5)
    axle = system.GetOutputPort("axle_torques").Eval(context)
    python = implementation is TyreSystem  # the C++ path applies generalized forces instead
    forces = system.GetOutputPort("spatial_forces").Eval(context) if python else None
    for i, wheel in enumerate((FRONT, REAR)):
        p, _ = hub_world(q, v, wheel)
        fz = 1.0e5 * (0.108 - p[2])
        assert out[i, 0] < 0  # braking pushes the scooter backward
        assert out[i, 0] == pytest.approx(mf_fx(-1.0, fz), rel=1e-9)
        assert out[i, 2] == -1.0
        assert out[i, 3] == 0.0
        # Held wheel: axle (brake) torque balances the tyre torque about the hub, radius = hub z.
        assert axle[i] == pytest.approx(p[2] * out[i, 0], rel=1e-9)
        assert out[i, 4] == pytest.approx(axle[i])
        if not python:
            continue
        np.testing.assert_allclose(
            forces[i].F_Bq_W.translational(), [out[i, 0], 0.0, out[i, 1]], rtol=1e-12
        )
        np.testing.assert_array_equal(forces[i].F_Bq_W.rotational(), np.zeros(3))


def test_drive_torque_gives_positive_fx(tyre):
    system, context = make_system(tyre)
    speed = 3.0
    q = np.array([0.0, 0.155, 0.0, 0.0, 0.0])
    v = np.array([speed, 0.0, 0.0, speed / 0.105 * 1.02, speed / 0.103])
    set_inputs(system, context, q, v, [15.0, 0.0, 0.0, 0.0])
    out = system.GetOutputPort("tyre_forces").Eval(context).reshape(2, 5)
    axle = system.GetOutputPort("axle_torques").Eval(context)
    assert out[0, 0] > 0 and out[0, 2] > 0
    assert axle[0] == 15.0  # drive + zero brake


@pytest.mark.parametrize("implementation", [TyreSystem, SymbolicTyres])
def test_held_wheel_turns_with_the_deck(tyre, implementation):
    # Relative spin held at 0 by the brake: absolute spin = pitch rate (injected), and the hub
    # speed includes the pitch rate's contribution w x r.
    system, context = make_system(tyre, implementation=implementation)
    q = np.array([0.0, 0.155, 0.0, 0.0, 0.0])
    v = np.array([4.0, 0.0, 0.3, 0.0, 0.0])
    set_inputs(system, context, q, v, [0.0, 500.0, 0.0, 500.0])
    out = system.GetOutputPort("tyre_forces").Eval(context).reshape(2, 5)
    for i, wheel in enumerate((FRONT, REAR)):
        p, vel = hub_world(q, v, wheel)
        assert out[i, 3] == 0.3
        radius = p[2]
        expected_slip = slip_ratio(0.3 * radius, vel[0], 1.0)
        assert out[i, 2] == pytest.approx((0.3 * radius - vel[0]) / vel[0], rel=1e-12)
        assert out[i, 2] == pytest.approx(expected_slip, rel=1e-12)


@pytest.mark.parametrize("where", ["state", "command"])
def test_nan_input_raises_with_time(tyre, where):
    system, context = make_system(tyre)
    q = np.array([0.0, 0.155, 0.0, 0.0, 0.0])
    v = np.zeros(5)
    commands = [0.0, 0.0, 0.0, 0.0]
    if where == "state":
        v[0] = np.nan
    else:
        commands[3] = np.nan
    set_inputs(system, context, q, v, commands)
    context.SetTime(12.3456)
    with pytest.raises(RuntimeError, match=r"t = 12\.3456"):
        system.GetOutputPort("tyre_forces").Eval(context)
