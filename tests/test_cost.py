"""Tests of the paper's peak-based error measure (Eq. 4-9) and the Table 2 agreement measures.

Signals are built on exact sample grids (``time = index * dt`` plus an offset) with impulses at
chosen samples, so every expected value below is computed by hand from the definitions.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scooter_drake.evaluation.cost import (
    DEFAULT_SIGNALS,
    PeakFeatures,
    agreement_table,
    cost,
    peak_features,
    pearson_r,
    rms_error,
    saturated_ratio,
    signal_error,
)

DT = 0.01


def impulses(t_b: float, spikes: dict[int, float], n: int = 300, pre: int = 50):
    """Time base starting ``pre`` samples before ``t_b``; zero signal with ``spikes``.

    ``spikes`` maps a sample index relative to ``t_b`` (index 0 is at ``t_b``) to a value.
    """
    idx = np.arange(-pre, n - pre)
    t = t_b + idx * DT
    s = np.zeros_like(t)
    for k, value in spikes.items():
        s[pre + k] = value
    return t, s


# --------------------------------------------------------------------------------------------
# peak_features (Eq. 6-9)


def test_peak_features_hand_values_and_window_bounds():
    t = np.arange(11) * 0.1
    s = np.array([5.0, 0.0, 1.0, -3.0, 2.0, 4.0, -1.0, 0.0, 9.0, 0.0, 0.0])
    # Window [0.2, 0.7] holds samples 2..7 = [1, -3, 2, 4, -1, 0]; the 5 at t=0 and the 9 at
    # t=0.8 are outside. Sample 7 (t = 0.7000000000000001) lies on the boundary and is kept.
    f = peak_features(t, s, 0.2, 0.7)
    assert f.u == 4.0
    assert f.v == -3.0
    assert f.m == 4.0
    assert f.t_u == pytest.approx(0.5)
    assert f.t_v == pytest.approx(0.3)
    assert f.tau == pytest.approx(0.2)  # max after min -> positive
    assert f.n_samples == 6


def test_peak_features_m_from_negative_peak_and_negative_tau():
    t = np.arange(5) * 0.1
    s = np.array([1.0, 2.0, 0.5, -3.0, 0.0])
    f = peak_features(t, s, 0.0, 0.4)
    # max 2 at 0.1, min -3 at 0.3: m = |min| = 3, tau = 0.1 - 0.3 = -0.2 (max before min)
    assert f.m == 3.0
    assert f.tau == pytest.approx(-0.2)


def test_peak_features_ties_take_first_occurrence():
    t = np.arange(4) * 0.5
    s = np.array([1.0, 1.0, 0.0, 0.0])
    f = peak_features(t, s, 0.0, 1.5)
    assert (f.t_u, f.t_v) == (0.0, 1.0)


def test_peak_features_errors():
    t = np.arange(10) * 0.1
    s = np.zeros(10)
    with pytest.raises(ValueError, match="0 sample"):
        peak_features(t, s, 5.0, 6.0)
    with pytest.raises(ValueError, match="1 sample"):
        peak_features(t, s, 0.85, 0.95)
    with pytest.raises(ValueError, match="t_start < t_end"):
        peak_features(t, s, 0.5, 0.5)
    s_nan = s.copy()
    s_nan[3] = np.nan
    with pytest.raises(ValueError, match="1 NaN"):
        peak_features(t, s_nan, 0.0, 0.5, name="gyro_trunk_y_radps")
    with pytest.raises(ValueError, match="same length"):
        peak_features(t, s[:-1], 0.0, 0.5)
    with pytest.raises(ValueError, match="non-decreasing"):
        peak_features(t[::-1], s, 0.0, 0.5)


# --------------------------------------------------------------------------------------------
# saturated_ratio


def test_saturated_ratio_definition():
    assert saturated_ratio(0.5, 2.0) == 0.25
    assert saturated_ratio(-0.5, -2.0) == 0.25
    assert saturated_ratio(3.0, 2.0) == 1.0
    assert saturated_ratio(0.0, 0.0) == 0.0
    assert saturated_ratio(1e-12, 0.0) == 1.0
    with pytest.raises(ValueError, match="finite"):
        saturated_ratio(np.nan, 1.0)


# --------------------------------------------------------------------------------------------
# signal_error (Eq. 5)


def test_signal_error_hand_computed_with_different_time_bases():
    # measured: u_e = 2.0 at +0.10 s, v_e = -1.0 at +0.30 s -> m_e = 2, tau_e = -0.20 s
    tm, sm = impulses(3.0, {10: 2.0, 30: -1.0})
    # simulated (its own t_b = 30.0 s): u_n = 1.5 at +0.15 s, v_n = -1.2 at +0.30 s
    # -> tau_n = -0.15 s
    ts, ss = impulses(30.0, {15: 1.5, 30: -1.2})
    e = signal_error(ts, ss, tm, sm, t_b_sim=30.0, t_b_meas=3.0)
    assert e.eps_u == pytest.approx(0.5 / 2.0)  # |1.5 - 2.0| / 2
    assert e.eps_v == pytest.approx(0.2 / 2.0)  # |-1.2 + 1.0| / 2
    assert e.eps_tau == pytest.approx(0.05 / 0.2)  # |-0.15 + 0.20| / 0.20
    assert e.total == pytest.approx(0.25 + 0.10 + 0.25)
    assert e.experimental.m == 2.0
    assert e.numerical.tau == pytest.approx(-0.15)


def test_identical_signals_give_zero():
    t, s = impulses(1.0, {5: 0.7, 12: -0.4, 40: 0.1})
    e = signal_error(t, s, t, s, 1.0, 1.0)
    assert (e.eps_u, e.eps_v, e.eps_tau, e.total) == (0.0, 0.0, 0.0, 0.0)


def test_identical_shapes_shifted_in_absolute_time_give_zero():
    t1, s1 = impulses(1.0, {5: 0.7, 12: -0.4})
    t2, s2 = impulses(7.5, {5: 0.7, 12: -0.4})
    assert signal_error(t2, s2, t1, s1, 7.5, 1.0).total == pytest.approx(0.0, abs=1e-12)


def test_m_from_negative_experimental_peak():
    # measured u_e = 0.5 (+0.1 s), v_e = -2.0 (+0.2 s): m_e = 2 (from the negative peak)
    tm, sm = impulses(0.0, {10: 0.5, 20: -2.0})
    # simulated u_n = 1.0 (+0.1 s), v_n = -1.0 (+0.2 s): tau equal
    ts, ss = impulses(0.0, {10: 1.0, 20: -1.0})
    e = signal_error(ts, ss, tm, sm, 0.0, 0.0)
    assert e.eps_u == pytest.approx(0.5 / 2.0)  # would be 1 (saturated) with m = u_e = 0.5
    assert e.eps_v == pytest.approx(1.0 / 2.0)
    assert e.eps_tau == 0.0


def test_saturation_of_u_term():
    tm, sm = impulses(0.0, {10: 2.0, 20: -1.0})
    ts, ss = impulses(0.0, {10: 7.0, 20: -1.0})  # |7 - 2| / 2 = 2.5 -> 1
    e = signal_error(ts, ss, tm, sm, 0.0, 0.0)
    assert (e.eps_u, e.eps_v, e.eps_tau) == (1.0, 0.0, 0.0)


def test_saturation_of_v_term():
    tm, sm = impulses(0.0, {10: 2.0, 20: -1.0})
    ts, ss = impulses(0.0, {10: 2.0, 20: -6.0})  # |-6 + 1| / 2 = 2.5 -> 1
    e = signal_error(ts, ss, tm, sm, 0.0, 0.0)
    assert (e.eps_u, e.eps_v, e.eps_tau) == (0.0, 1.0, 0.0)


def test_tau_term_sign_matters_and_saturates():
    # measured: max at +0.1, min at +0.3 -> tau_e = -0.2 s
    tm, sm = impulses(0.0, {10: 2.0, 30: -1.0})
    # simulated: same peaks but order reversed (min at +0.1, max at +0.3) -> tau_n = +0.2 s;
    # |tau_n - tau_e| / |tau_e| = 0.4 / 0.2 = 2 -> 1, although |tau_n| == |tau_e|
    ts, ss = impulses(0.0, {10: -1.0, 30: 2.0})
    e = signal_error(ts, ss, tm, sm, 0.0, 0.0)
    assert (e.eps_u, e.eps_v) == (0.0, 0.0)
    assert e.numerical.tau == pytest.approx(0.2)
    assert e.experimental.tau == pytest.approx(-0.2)
    assert e.eps_tau == 1.0


def test_tau_term_partial():
    tm, sm = impulses(0.0, {10: 2.0, 30: -1.0})  # tau_e = -0.20
    ts, ss = impulses(0.0, {10: 2.0, 40: -1.0})  # tau_n = -0.30 -> 0.1 / 0.2 = 0.5
    assert signal_error(ts, ss, tm, sm, 0.0, 0.0).eps_tau == pytest.approx(0.5)


def test_all_three_terms_saturated_gives_three():
    tm, sm = impulses(0.0, {10: 1.0, 30: -1.0})  # m_e = 1, tau_e = -0.2
    ts, ss = impulses(0.0, {10: -5.0, 30: 5.0})  # eps_u = 4 -> 1, eps_v = 4 -> 1, tau 2 -> 1
    assert signal_error(ts, ss, tm, sm, 0.0, 0.0).total == 3.0


def test_window_excludes_later_peaks_and_default_is_half_second():
    tm, sm = impulses(0.0, {10: 2.0, 30: -1.0})
    # simulated has a large peak at +0.60 s, outside T0 = 0.5 s, and one at -0.1 s (before t_b)
    ts, ss = impulses(0.0, {-10: 50.0, 10: 2.0, 30: -1.0, 60: 9.0})
    assert signal_error(ts, ss, tm, sm, 0.0, 0.0).total == 0.0
    # with a 1 s window the +0.6 s peak counts: u_n = 9 -> |9 - 2| / 2 -> 1; t_u moves to
    # +0.6 -> tau_n = 0.3 vs tau_e = -0.2 -> 0.5 / 0.2 -> 1
    e = signal_error(ts, ss, tm, sm, 0.0, 0.0, window_s=1.0)
    assert (e.eps_u, e.eps_v, e.eps_tau) == (1.0, 0.0, 1.0)


def test_zero_experimental_scale_and_zero_tau_conventions():
    t = np.arange(100) * DT
    zeros = np.zeros_like(t)
    # m_e = 0 and tau_e = 0: identical -> 0
    e0 = signal_error(t, zeros, t, zeros, 0.0, 0.0)
    assert e0.total == 0.0
    # m_e = 0, simulated non-zero: u and tau terms saturate (u_n = 1 != 0; tau_n = 0.1 - 0 != 0)
    s = zeros.copy()
    s[10] = 1.0
    e1 = signal_error(t, s, t, zeros, 0.0, 0.0)
    assert (e1.eps_u, e1.eps_v, e1.eps_tau) == (1.0, 0.0, 1.0)
    # constant non-zero measured signal: m_e = 2, tau_e = 0 (both extremes at the first sample)
    const = np.full_like(t, 2.0)
    e2 = signal_error(t, const, t, const, 0.0, 0.0)
    assert e2.total == 0.0
    s2 = const.copy()
    s2[20] = 3.0  # u_n = 3 -> 1/2; t_u = 0.2, t_v = 0 -> tau_n = 0.2 != 0 -> 1
    e3 = signal_error(t, s2, t, const, 0.0, 0.0)
    assert (e3.eps_u, e3.eps_v, e3.eps_tau) == (0.5, 0.0, 1.0)


def test_signal_error_rejects_bad_window():
    t, s = impulses(0.0, {1: 1.0})
    with pytest.raises(ValueError, match="window_s"):
        signal_error(t, s, t, s, 0.0, 0.0, window_s=0.0)
    with pytest.raises(ValueError, match="measured"):
        signal_error(t, s, t, s, 0.0, 100.0)


# --------------------------------------------------------------------------------------------
# cost (Eq. 4)


def _frame(t_b: float, spikes_by_column: dict[str, dict[int, float]]) -> pd.DataFrame:
    cols = {}
    for col, spikes in spikes_by_column.items():
        t, s = impulses(t_b, spikes)
        cols[col] = s
    return pd.DataFrame({"time_s": t, **cols})


def test_cost_sums_signals_and_reports_table():
    meas = _frame(
        2.0,
        {
            "ax_deck_mps2": {5: 1.0, 20: -4.0},  # m_e = 4, tau_e = -0.15
            "gyro_trunk_y_radps": {10: 0.8, 40: -0.2},  # m_e = 0.8, tau_e = -0.3
            "gyro_thigh_z_radps": {10: -0.35, 30: 0.32},  # m_e = 0.35, tau_e = +0.2
            "gyro_shank_z_radps": {10: -0.44, 30: 0.23},
        },
    )
    sim = _frame(
        12.0,
        {
            "ax_deck_mps2": {5: 1.0, 20: -3.0},  # eps_v = 1/4
            "gyro_trunk_y_radps": {10: 0.4, 40: -0.2},  # eps_u = 0.4 / 0.8 = 0.5
            "gyro_thigh_z_radps": {10: -0.35, 40: 0.32},  # tau_n = 0.3 -> 0.1 / 0.2 = 0.5
            "gyro_shank_z_radps": {10: -0.44, 30: 0.23},  # identical -> 0
        },
    )
    c = cost(sim, meas, t_b_sim=12.0, t_b_meas=2.0)
    assert list(c.table.index) == list(DEFAULT_SIGNALS)
    assert c.table.loc["ax_deck_mps2", "eps_v"] == pytest.approx(0.25)
    assert c.table.loc["gyro_trunk_y_radps", "eps_u"] == pytest.approx(0.5)
    assert c.table.loc["gyro_thigh_z_radps", "eps_tau"] == pytest.approx(0.5)
    assert c.table.loc["gyro_shank_z_radps", "eps"] == pytest.approx(0.0, abs=1e-12)
    assert c.table.loc["ax_deck_mps2", "m_e"] == 4.0
    assert c.total == pytest.approx(0.25 + 0.5 + 0.5 + 0.0)
    assert set(c.table.columns) >= {"eps_u", "eps_v", "eps_tau", "eps"}


def test_cost_missing_column_named():
    meas = _frame(0.0, {"ax_deck_mps2": {1: -1.0}})
    sim = _frame(0.0, {col: {1: -1.0} for col in DEFAULT_SIGNALS})
    with pytest.raises(ValueError, match="measured DataFrame has no column 'gyro_trunk_y_radps'"):
        cost(sim, meas, 0.0, 0.0)
    with pytest.raises(ValueError, match="simulated DataFrame has no column 'time_s'"):
        cost(sim.drop(columns="time_s"), meas, 0.0, 0.0, signals=["ax_deck_mps2"])
    with pytest.raises(ValueError, match="at least one"):
        cost(sim, meas, 0.0, 0.0, signals=[])


def test_cost_nan_in_window_is_an_error():
    meas = _frame(0.0, {"ax_deck_mps2": {1: -1.0, 3: np.nan}})
    sim = _frame(0.0, {"ax_deck_mps2": {1: -1.0}})
    with pytest.raises(ValueError, match="NaN"):
        cost(sim, meas, 0.0, 0.0, signals=["ax_deck_mps2"])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-10, 10), min_size=60, max_size=60),
    st.lists(st.floats(-10, 10), min_size=60, max_size=60),
)
def test_terms_bounded_and_self_error_zero(a, b):
    t = np.arange(60) * DT
    sa, sb = np.array(a), np.array(b)
    e = signal_error(t, sa, t, sb, 0.0, 0.0)
    for term in (e.eps_u, e.eps_v, e.eps_tau):
        assert 0.0 <= term <= 1.0
    assert signal_error(t, sa, t, sa, 0.0, 0.0).total == 0.0


# --------------------------------------------------------------------------------------------
# pearson_r / rms_error (Table 2)


def test_pearson_r_hand_value_with_interpolation_and_own_t_b():
    # measured at +0, +0.5, +1.0 s after t_b = 4: [1, 2, 3]
    tm = np.array([3.5, 4.0, 4.5, 5.0, 5.5])
    sm = np.array([9.0, 1.0, 2.0, 3.0, -9.0])
    # simulated with t_b = 10, sampled every 0.25 s; at +0, +0.5, +1.0 it takes 1, 3, 2
    ts = np.array([9.5, 9.75, 10.0, 10.25, 10.5, 10.75, 11.0, 11.5])
    ss = np.array([0.0, 0.0, 1.0, 2.0, 3.0, 2.5, 2.0, 7.0])
    # x = [1,2,3], y = [1,3,2]: dx = [-1,0,1], dy = [-1,1,0], R = 1 / (sqrt2 sqrt2) = 0.5
    assert pearson_r(ts, ss, tm, sm, 10.0, 4.0) == pytest.approx(0.5)
    # differences [0, 1, -1] -> rms = sqrt(2/3)
    assert rms_error(ts, ss, tm, sm, 10.0, 4.0) == pytest.approx(np.sqrt(2.0 / 3.0))


def test_pearson_r_affine_and_negated_and_rms_of_offset():
    tm = np.arange(0.0, 2.0, 0.005)  # 200 Hz, t_b = 0.5
    rel_m = tm - 0.5
    sm = np.sin(2 * np.pi * rel_m)
    ts = 20.0 + np.arange(-0.5, 1.5, 0.0001)
    rel_s = ts - 20.0
    ss = np.sin(2 * np.pi * rel_s)
    assert pearson_r(ts, 3.0 * ss + 1.0, tm, sm, 20.0, 0.5) == pytest.approx(1.0, abs=1e-6)
    assert pearson_r(ts, -ss, tm, sm, 20.0, 0.5) == pytest.approx(-1.0, abs=1e-6)
    # linear signals interpolate exactly: sim = rel, meas = rel - 0.1 -> rms 0.1
    assert rms_error(ts, rel_s, tm, rel_m - 0.1, 20.0, 0.5) == pytest.approx(0.1, abs=1e-9)


def test_pearson_errors():
    t = np.arange(0.0, 2.0, 0.01)
    s = np.sin(t)
    with pytest.raises(ValueError, match="constant"):
        pearson_r(t, np.ones_like(t), t, s, 0.0, 0.0)
    with pytest.raises(ValueError, match="does not contain"):
        pearson_r(t[:50], s[:50], t, s, 0.0, 0.0)  # simulation stops at 0.49 s
    with pytest.raises(ValueError, match="at least 3"):
        pearson_r(t, s, t, s, 0.0, 5.0)


def test_agreement_table():
    tm = np.arange(0.0, 3.0, 0.01)
    meas = pd.DataFrame({"time_s": tm, "a": np.sin(3 * tm), "b": np.zeros_like(tm)})
    sim = pd.DataFrame({"time_s": tm + 1.0, "a": np.sin(3 * tm), "b": np.ones_like(tm)})
    tab = agreement_table(sim, meas, 1.5, 0.5, signals=["a", "b"])
    assert tab.loc["a", "pearson_r"] == pytest.approx(1.0)
    assert tab.loc["a", "rms_error"] == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(tab.loc["b", "pearson_r"])  # constant signals
    assert tab.loc["b", "rms_error"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="no column 'c'"):
        agreement_table(sim, meas, 1.5, 0.5, signals=["c"])


def test_peak_features_is_frozen_dataclass():
    f = PeakFeatures(u=1.0, v=-1.0, m=1.0, t_u=0.2, t_v=0.1, n_samples=3)
    assert f.tau == pytest.approx(0.1)
    with pytest.raises(AttributeError):
        f.u = 2.0  # type: ignore[misc]
