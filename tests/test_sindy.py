"""Tests of the sparse residual regression (scooter_drake.diagnosis.sindy), synthetic, seeded.

The library is built from a synthetic maneuver (standstill, acceleration to 6.94 m/s, cruise,
3 m/s^2 braking at t_b = 25 s with a rear-wheel lock); targets are known sparse combinations
of library terms plus Gaussian noise.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis.features import feature_library
from scooter_drake.diagnosis.residual_regression import (
    describe_residuals,
    longitudinal_force_residual,
    wheel_force_residual,
)
from scooter_drake.diagnosis.sindy import SparseResidualModel, describe
from scooter_drake.diagnosis.sparse_lstsq import stlsq

FS = 200.0
T_B = 25.0


def maneuver(reverse: bool = False) -> pd.DataFrame:
    """Synthetic simulation frame at 200 Hz (``reverse``: a backward roll before the start)."""
    t = np.arange(0.0, 32.0, 1 / FS)
    tb = t - T_B
    v = np.where(t < 10, 0.0, np.minimum(6.94, 1.0 * (t - 10)))
    v = np.where(t >= T_B, np.maximum(0.0, 6.94 - 3.0 * tb), v)
    if reverse:
        v = v - 1.5 * np.exp(-(((t - 5.0) / 2.0) ** 2))
    braking = t >= T_B
    lock = (tb >= 0.6) & (tb < 1.9)
    decay = np.exp(-np.maximum(tb, 0.0))
    rng = np.random.default_rng(321)
    return pd.DataFrame(
        {
            "time_s": t,
            "throttle": np.where((t >= 10) & (t < T_B), 1.0, 0.0),
            "brake": braking.astype(float),
            "speed_mps": v,
            "pitch_deck_rad": 0.01 * braking * np.exp(-3 * np.maximum(tb, 0)) * np.sin(12 * tb),
            "slip_front": -0.05 * braking * (v > 0) + 0.002 * np.sin(0.7 * t),
            "slip_rear": np.where(lock, -1.0, 0.0) + 0.001 * rng.standard_normal(len(t)),
            "fz_front_N": 400 + 150 * braking * decay + 5 * np.sin(0.3 * t),
            "fz_rear_N": 500 - 150 * braking * decay + 5 * np.cos(0.45 * t),
            "fx_front_N": -200 * braking * (v > 0) + 3 * np.sin(1.1 * t),
            "fx_rear_N": -300 * braking * (v > 0) + 3 * np.cos(0.9 * t),
        }
    )


@pytest.fixture(scope="module")
def sim() -> pd.DataFrame:
    return maneuver()


@pytest.fixture(scope="module")
def library(sim) -> pd.DataFrame:
    return feature_library(sim)


def test_stlsq_recovers_sparse_coefficients():
    rng = np.random.default_rng(0)
    theta = rng.standard_normal((2000, 8))
    xi_true = np.array([0.0, 1.5, 0.0, 0.0, -0.7, 0.0, 0.0, 0.3])
    y = theta @ xi_true + 0.05 * rng.standard_normal(2000)
    xi = stlsq(theta, y, threshold=0.1)
    np.testing.assert_array_equal(xi != 0, xi_true != 0)
    np.testing.assert_allclose(xi, xi_true, atol=0.01)


@pytest.mark.parametrize("criterion", ["bic", "aic", "cv"])
def test_constant_plus_v2_recovered(sim, library, criterion):
    v = sim["speed_mps"].to_numpy()
    y = 0.3 + 0.02 * v**2 + np.random.default_rng(1).normal(0.0, 0.05, len(v))
    model = SparseResidualModel(criterion=criterion, n_bootstrap=20).fit(library, y)
    assert model.active_features_ == ["1", "v^2"]
    assert model.coef_["1"] == pytest.approx(0.3, rel=0.1)
    assert model.coef_["v^2"] == pytest.approx(0.02, rel=0.1)
    assert model.score_ > 0.9
    assert model.aliases_["v|v|"] == "v^2"  # never reversing: v|v| = v^2
    assert model.path_["selected"].sum() == 1
    assert model.stability_["1"] >= 0.9 and model.stability_["v^2"] == 1.0
    assert model.stable_features_ == ["1", "v^2"]
    np.testing.assert_allclose(model.predict(library), 0.3 + 0.02 * v**2, atol=0.01)
    assert model.score(library, y) == pytest.approx(model.score_)


def test_pure_noise_selects_empty_model(library):
    y = np.random.default_rng(2).normal(0.0, 0.05, len(library))
    model = SparseResidualModel(n_bootstrap=0).fit(library, y)
    assert model.active_features_ == []
    assert (model.coef_ == 0).all()
    assert describe(model, "residual force", "N").startswith("no candidate term explains")


def test_noise_with_a_mean_selects_constant_only(library):
    y = 0.5 + np.random.default_rng(3).normal(0.0, 0.05, len(library))
    model = SparseResidualModel(n_bootstrap=0).fit(library, y)
    assert model.active_features_ == ["1"]
    assert model.coef_["1"] == pytest.approx(0.5, rel=0.01)


def test_autocorrelated_errors_need_the_effective_sample_size(sim, library):
    """AR(1) errors (phi = 0.95): plain BIC keeps spurious terms, the n_eff-corrected one not."""
    v = sim["speed_mps"].to_numpy()
    e = np.random.default_rng(10).standard_normal(len(v))
    ar = np.zeros_like(e)
    for k in range(1, len(e)):
        ar[k] = 0.95 * ar[k - 1] + e[k]
    y = 0.02 * v**2 + 0.05 * ar
    model = SparseResidualModel(n_bootstrap=0).fit(library, y)
    assert model.active_features_ == ["v^2"]
    naive = SparseResidualModel(n_bootstrap=0, effective_n=False).fit(library, y)
    assert len(naive.active_features_) > 3


def test_describe_names_v2_for_drag(sim, library):
    v = sim["speed_mps"].to_numpy()
    force = -0.31 * v * np.abs(v) + np.random.default_rng(4).normal(0.0, 0.3, len(v))
    model = SparseResidualModel(n_bootstrap=20).fit(library, force)
    text = describe(model, "longitudinal residual force", "N")
    assert model.active_features_ == ["v^2"]
    assert text.startswith("the longitudinal residual force behaves like -0.31 * v^2")
    assert "[N per (m/s)^2]" in text and "v|v|" in text  # the alias is named
    assert "R^2 = " in text and "BIC" in text and "v^2 100 %" in text


def test_v_abs_v_selected_when_the_scooter_reverses():
    sim = maneuver(reverse=True)
    library = feature_library(sim)
    v = sim["speed_mps"].to_numpy()
    force = -0.31 * v * np.abs(v) + np.random.default_rng(5).normal(0.0, 0.3, len(v))
    model = SparseResidualModel(n_bootstrap=0).fit(library, force)
    assert "v|v|" not in model.aliases_
    assert model.active_features_ == ["v|v|"]
    assert model.coef_["v|v|"] == pytest.approx(-0.31, rel=0.05)


def test_tyre_force_and_gyro_targets(sim, library):
    """A slip*load force and a gyro-like residual driven by the deck pitch rate."""
    rng = np.random.default_rng(6)
    force = 0.03 * sim["slip_rear"] * sim["fz_rear_N"] + rng.normal(0.0, 0.3, len(sim))
    model = SparseResidualModel(n_bootstrap=0).fit(library, force)
    assert model.active_features_ == ["slip_rear*Fz_rear"]
    assert model.coef_["slip_rear*Fz_rear"] == pytest.approx(0.03, rel=0.1)
    gyro = 0.4 * library["pitch_rate"] + rng.normal(0.0, 0.007, len(sim))
    model = SparseResidualModel(n_bootstrap=0).fit(library, gyro)
    assert model.active_features_ == ["pitch_rate"]
    text = describe(model, "trunk gyro residual", "rad/s")
    assert model.coef_["pitch_rate"] == pytest.approx(0.4, rel=0.05)
    assert "* pitch_rate [rad/s per rad/s]" in text


def test_fixed_threshold_and_bootstrap_stability(library):
    """Threshold 0 keeps every (de-aliased) term; at a fixed threshold a weak term flickers."""
    rng = np.random.default_rng(7)
    y = rng.normal(0.0, 1.0, len(library))
    model = SparseResidualModel(threshold=0.0, n_bootstrap=0).fit(library, y)
    assert model.threshold_ == 0.0 and model.path_.empty
    assert len(model.active_features_) == len(library.columns) - len(model.aliases_)
    # v: scaled coefficient ~0.14 against a threshold 0.1; its bootstrap sd is ~0.1
    v = library["v"].to_numpy()
    y = 1.0 * (v - v.mean()) / v.std() * 0.14 + rng.normal(0.0, 1.0, len(v))
    model = SparseResidualModel(threshold=0.1, n_bootstrap=40, block_length=400).fit(library, y)
    assert 0.0 < model.stability_["v"] < 1.0 or "v" not in model.stable_features_
    assert model.coef_sd_.notna().any()


def test_feature_library_terms_and_units(sim):
    lib = feature_library(sim, brake_delays_s=(0.02, 0.1))
    for name in ("1", "v", "v^2", "v|v|", "Fx_front", "brake(t-20ms)", "brake(t-100ms)"):
        assert name in lib.columns
    assert lib.attrs["units"]["v^2"] == "(m/s)^2"
    assert lib.attrs["units"]["dbrake/dt"] == "1/s"
    assert lib.attrs["units"]["slip_front*Fz_front"] == "N"
    t = sim["time_s"].to_numpy()
    assert t[np.argmax(lib["brake(t-100ms)"].to_numpy() > 0.5)] == pytest.approx(T_B + 0.1)
    sub = feature_library(sim[["time_s", "speed_mps"]])
    assert list(sub.columns) == ["1", "v", "v^2", "v|v|"]
    assert list(feature_library(sim, columns=["v", "pitch_rate"]).columns) == ["v", "pitch_rate"]


def test_feature_library_errors(sim):
    with pytest.raises(ValueError, match="unknown library term"):
        feature_library(sim, columns=["v^3"])
    with pytest.raises(ValueError, match="needs simulated column"):
        feature_library(sim[["time_s", "speed_mps"]], columns=["brake"])
    with pytest.raises(ValueError, match="time_s"):
        feature_library(sim.drop(columns="time_s"))
    with pytest.raises(ValueError, match="NaN"):
        feature_library(sim.assign(speed_mps=np.nan))
    with pytest.raises(ValueError, match="delays"):
        feature_library(sim, brake_delays_s=(-0.1,))


def test_fit_errors(library):
    y = np.zeros(len(library))
    with pytest.raises(ValueError, match="DataFrame"):
        SparseResidualModel().fit(library.to_numpy(), y)
    with pytest.raises(ValueError, match="rows"):
        SparseResidualModel().fit(library, y[:-1])
    with pytest.raises(ValueError, match="NaN"):
        SparseResidualModel().fit(library, np.where(np.arange(len(y)) == 3, np.nan, y))
    with pytest.raises(ValueError, match="criterion"):
        SparseResidualModel(criterion="mdl").fit(library, y)
    with pytest.raises(ValueError, match="not fitted"):
        SparseResidualModel().predict(library)


def test_force_targets():
    t = np.arange(0.0, 2.0, 1 / FS)
    res = pd.DataFrame(
        {"time_s": t, "ax_deck_mps2": np.full(len(t), 0.1), "omega_front_radps": 2 * t}
    )
    f = longitudinal_force_residual(res, 100.0)
    np.testing.assert_allclose(f, 10.0)
    assert f.name == "F_res_N"
    fw = wheel_force_residual(res, 100.0, 0.11)
    np.testing.assert_allclose(fw, 100.0 * 0.11 * 2.0, rtol=1e-9)
    with pytest.raises(ValueError, match="total_mass_kg"):
        longitudinal_force_residual(res, -1.0)
    with pytest.raises(ValueError, match="lacks"):
        wheel_force_residual(res, 100.0, 0.11, column="omega_rear_radps")


def test_describe_residuals_one_call(sim):
    """Force target from a drag-like a_x residual, gyro target from a pitch-rate residual."""
    t = sim["time_s"].to_numpy()
    v = sim["speed_mps"].to_numpy()
    lib = feature_library(sim)
    full = sim.assign(ax_deck_mps2=np.gradient(v, t), gyro_trunk_y_radps=np.zeros(len(t)))
    rng = np.random.default_rng(12)
    meas = full[["time_s", "ax_deck_mps2", "gyro_trunk_y_radps"]].copy()
    meas["ax_deck_mps2"] += -0.004 * v**2 + rng.normal(0.0, 0.03, len(t))
    meas["gyro_trunk_y_radps"] += 0.5 * lib["pitch_rate"] + rng.normal(0.0, 0.007, len(t))
    table = describe_residuals((meas, T_B), full, T_B, total_mass_kg=100.0, n_bootstrap=0)
    rows = table.set_index("target")
    assert rows.loc["F_res", "terms"] == "v^2"
    assert rows.loc["F_res", "description"].startswith("the F_res behaves like -0.4 * v^2")
    assert rows.loc["gyro_trunk_y_radps residual", "terms"] == "pitch_rate"


# --------------------------------------------------------------------------------------------
# pooled braking-phase law (best subset, leave-one-run-out)
# --------------------------------------------------------------------------------------------
MASS_KG = 90.0


def braking_runs(force, seed=5, noise_mps2=0.05):
    """Three runs braking at 3, 2 and 0.8 m/s^2 from 7 m/s, the measured a_x holding an extra
    force ``force(v)`` [N] on a mass of 90 kg, plus white noise; the simulation lacks it."""
    from types import SimpleNamespace

    rng = np.random.default_rng(seed)
    runs, frames = [], {}
    for i, (level, decel) in enumerate(((1.0, 3.0), (0.5, 2.0), (0.2, 0.8))):
        t = np.arange(0.0, 4.0, 1 / FS)
        tb = t - 1.0
        v = np.where(tb < 0, 7.0, np.maximum(0.0, 7.0 - decel * tb))
        braking = (tb >= 0).astype(float)
        ax = -decel * braking * (v > 0)
        sim = pd.DataFrame(
            {
                "time_s": t,
                "brake": level * braking,
                "speed_mps": v,
                "ax_deck_mps2": ax,
                "pitch_deck_rad": 0.01 * braking * np.exp(-2 * np.maximum(tb, 0)),
                "slip_front": -0.05 * braking * (v > 0),
                "slip_rear": -0.04 * braking * (v > 0),
                "fz_front_N": 450 + 100 * decel * braking,
                "fz_rear_N": 450 - 100 * decel * braking,
            }
        )
        measured = ax + force(v) / MASS_KG * (v > 0) + noise_mps2 * rng.standard_normal(len(t))
        data = pd.DataFrame({"time_s": t, "ax_deck_mps2": measured})
        run_id = f"run{i}"
        runs.append(SimpleNamespace(run_id=run_id, data=data, t_brake_s=1.0, braking_level=level))
        frames[run_id] = sim
    return runs, frames


def law_of(force, **kwargs):
    from scooter_drake.diagnosis.laws import best_subset_residual_law

    runs, frames = braking_runs(force, **kwargs)
    return best_subset_residual_law(runs, frames, 1.0, scale=MASS_KG, target="F_res", unit="N")


def test_pooled_law_finds_a_quadratic_drag_force():
    law = law_of(lambda v: -0.36 * v**2)  # rho C_d A / 2 with C_d A = 0.6 m^2
    assert law.significant and law.terms == ("v^2",), law.describe()
    assert law.coef["v^2"] == pytest.approx(-0.36, rel=0.05)
    # the drag area it implies: C_d A = -2 c / rho, within 5 % of the injected 0.6 m^2 as c is
    assert f"a drag-like force, C_d A = {-2 * law.coef['v^2'] / 1.2:.3g} m^2" in law.describe()


def test_pooled_law_finds_a_constant_force():
    law = law_of(lambda v: np.full_like(v, -15.0))  # a 1.7 % slope for 90 kg
    assert law.significant and law.terms == ("1",), law.describe()
    assert law.coef["1"] == pytest.approx(-15.0, rel=0.05)


def test_pooled_law_reports_nothing_in_white_noise():
    law = law_of(lambda v: np.zeros_like(v))
    assert not law.significant, law.describe()
    assert "no term explains" in law.describe()
