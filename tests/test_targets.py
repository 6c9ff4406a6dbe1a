"""Tests of summary targets: the shipped paper peaks, scoring (Eq. 5 u/v/tau terms), features."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from scooter_drake.evaluation.targets import (
    LEVELS,
    SummaryTarget,
    TargetSet,
    features_from_simulation,
    load_target_sets,
    load_targets,
    score_targets,
)

TRUNK, THIGH, SHANK = "gyro_trunk_y_radps", "gyro_thigh_z_radps", "gyro_shank_z_radps"


# --------------------------------------------------------------------------------------------
# shipped data


def test_shipped_file_has_two_sets_of_18():
    sets = load_target_sets()
    assert set(sets) == {"measured", "paper_model"}
    for ts in sets.values():
        assert len(ts) == 18
        assert ts.levels == LEVELS
        for level in LEVELS:
            sub = ts.for_level(level)
            assert len(sub) == 6
            assert {(t.signal, t.statistic) for t in sub.targets} == {
                (s, st) for s in (TRUNK, THIGH, SHANK) for st in ("max", "min")
            }
        assert all(t.source.startswith("Sec. 4") for t in ts.targets)


def test_shipped_values_as_read_from_section_4():
    meas, model = load_targets("measured"), load_targets("paper_model")
    # heavy braking, section 4 text next to Fig. 8
    assert meas.get("heavy", TRUNK, "max").value == 0.8
    assert meas.get("heavy", TRUNK, "min").value == -0.2
    assert model.get("heavy", TRUNK, "max").value == 0.33
    assert model.get("heavy", TRUNK, "min").value == -0.2
    assert (meas.get("heavy", THIGH, "min").value, meas.get("heavy", THIGH, "max").value) == (
        -0.35,
        0.32,
    )
    assert (model.get("heavy", THIGH, "min").value, model.get("heavy", THIGH, "max").value) == (
        -0.53,
        0.23,
    )
    assert (meas.get("heavy", SHANK, "min").value, meas.get("heavy", SHANK, "max").value) == (
        -0.44,
        0.23,
    )
    assert (model.get("heavy", SHANK, "min").value, model.get("heavy", SHANK, "max").value) == (
        -0.50,
        0.23,
    )
    # medium and light (text next to Fig. 10)
    assert meas.get("medium", TRUNK, "max").value == 0.47
    assert model.get("light", TRUNK, "max").value == 0.14
    assert meas.get("light", SHANK, "max").value == 0.08
    assert model.get("light", SHANK, "max").value == 0.04
    assert meas.get("medium", SHANK, "min").value == -0.34
    # positive 'max' targets are >= 0 and negative 'min' targets <= 0 throughout
    for ts in (meas, model):
        for t in ts.targets:
            assert (t.value >= 0) if t.statistic == "max" else (t.value <= 0)
    frame = meas.to_frame()
    assert list(frame.columns) == [
        "name",
        "signal",
        "level",
        "statistic",
        "value",
        "uncertainty",
        "source",
    ]
    assert frame["uncertainty"].isna().all()


def test_paper_model_against_measured_gives_4_57():
    """Acceptance: the paper's own model peaks scored against the measured ones.

    eps = |n - e| / m_e per peak, m_e = max(|u_e|, |v_e|) of each signal and level:

    heavy:  trunk  m=0.80: |0.33-0.80|/0.80 = 0.5875,  |-0.20+0.20| = 0
            thigh  m=0.35: |0.23-0.32|/0.35 = 0.2571,  |-0.53+0.35|/0.35 = 0.5143
            shank  m=0.44: |0.23-0.23| = 0,            |-0.50+0.44|/0.44 = 0.1364
            sum 1.4953
    medium: trunk  m=0.47: 0.25/0.47 = 0.5319, 0
            thigh  m=0.36: 0.07/0.36 = 0.1944, 0.09/0.36 = 0.2500
            shank  m=0.34: 0.03/0.34 = 0.0882, 0.08/0.34 = 0.2353
            sum 1.2999
    light:  trunk  m=0.24: 0.10/0.24 = 0.4167, 0
            thigh  m=0.27: 0.09/0.27 = 0.3333, 0.12/0.27 = 0.4444
            shank  m=0.24: 0.04/0.24 = 0.1667, 0.10/0.24 = 0.4167
            sum 1.7778
    total 4.5730; no term saturates.
    """
    score = score_targets(load_targets("paper_model"), load_targets("measured"))
    assert score.total == pytest.approx(4.57, abs=0.01)
    assert score.by_level.loc["heavy", "eps"] == pytest.approx(1.50, abs=0.01)
    assert score.by_level.loc["medium", "eps"] == pytest.approx(1.30, abs=0.01)
    assert score.by_level.loc["light", "eps"] == pytest.approx(1.78, abs=0.01)
    assert (score.by_level["n_terms"] == 6).all()
    assert (score.by_level["eps_tau"] == 0.0).all()  # the paper reports no peak times
    tab = score.table.set_index("name")
    assert tab.loc["heavy_thigh_wz_min", "eps"] == pytest.approx(0.18 / 0.35)
    assert tab.loc["heavy_thigh_wz_min", "scale"] == pytest.approx(0.35)
    assert tab.loc["heavy_trunk_wy_max", "term"] == "eps_u"


def test_measured_against_itself_is_zero():
    meas = load_targets("measured")
    assert score_targets(meas, meas).total == 0.0


# --------------------------------------------------------------------------------------------
# scoring details


def _pair(level="heavy", signal=TRUNK, u=0.1, v=-0.4, extra=()):
    return TargetSet(
        name="t",
        targets=(
            SummaryTarget(f"{level}_u", signal, level, "max", u),
            SummaryTarget(f"{level}_v", signal, level, "min", v),
            *extra,
        ),
    )


def test_scale_from_negative_peak_and_saturation():
    targets = _pair(u=0.1, v=-0.4)  # m_e = 0.4 from the negative peak
    s = score_targets({"heavy_u": 0.3, "heavy_v": -1.4}, targets)
    tab = s.table.set_index("name")
    assert tab.loc["heavy_u", "eps"] == pytest.approx(0.2 / 0.4)  # not 0.2 / 0.1 -> 1
    assert tab.loc["heavy_v", "eps"] == 1.0  # 1.0 / 0.4 = 2.5 saturates
    assert s.total == pytest.approx(1.5)


def test_predictions_by_key_tuple_frame_and_level_free():
    targets = _pair(u=0.5, v=-0.5)
    by_tuple = {("heavy", TRUNK, "max"): 0.25, ("heavy", TRUNK, "min"): -0.5}
    assert score_targets(by_tuple, targets).total == pytest.approx(0.5)
    frame = pd.DataFrame(
        {"signal": [TRUNK, TRUNK], "statistic": ["max", "min"], "value": [0.25, -0.5]}
    )
    assert score_targets(frame, targets).total == pytest.approx(0.5)  # single level: ok
    level_free = {(TRUNK, "max"): 0.25, (TRUNK, "min"): -0.5}
    assert score_targets(level_free, targets).total == pytest.approx(0.5)
    with pytest.raises(ValueError, match="single-level"):
        score_targets(level_free, load_targets("measured"))


def test_missing_prediction_raises_or_saturates():
    targets = _pair()
    with pytest.raises(ValueError, match="heavy_v"):
        score_targets({"heavy_u": 0.1}, targets)
    s = score_targets({"heavy_u": 0.1}, targets, missing="saturate")
    assert s.total == 1.0
    assert np.isnan(s.table.set_index("name").loc["heavy_v", "predicted"])
    with pytest.raises(ValueError, match="missing"):
        score_targets({}, targets, missing="ignore")


def test_tau_target_explicit_and_derived():
    explicit = _pair(
        u=1.0, v=-1.0, extra=(SummaryTarget("heavy_tau", TRUNK, "heavy", "tau", -0.2),)
    )
    pred = {"heavy_u": 1.0, "heavy_v": -1.0, "heavy_tau": -0.25}
    s = score_targets(pred, explicit)
    assert s.by_level.loc["heavy", "eps_tau"] == pytest.approx(0.05 / 0.2)
    # predicted tau from predicted peak times when no tau is given: 0.1 - 0.4 = -0.3
    pred_times = {"heavy_u": 1.0, "heavy_v": -1.0, ("heavy", TRUNK, "time_of_max"): 0.1}
    pred_times[("heavy", TRUNK, "time_of_min")] = 0.4
    assert score_targets(pred_times, explicit).by_level.loc["heavy", "eps_tau"] == pytest.approx(
        0.1 / 0.2
    )
    # target tau derived from time_of_max / time_of_min targets: 0.15 - 0.35 = -0.2
    derived = _pair(
        u=1.0,
        v=-1.0,
        extra=(
            SummaryTarget("heavy_tmax", TRUNK, "heavy", "time_of_max", 0.15),
            SummaryTarget("heavy_tmin", TRUNK, "heavy", "time_of_min", 0.35),
        ),
    )
    s2 = score_targets(pred_times, derived)
    row = s2.table[s2.table["term"] == "eps_tau"].iloc[0]
    assert row["target"] == pytest.approx(-0.2)
    assert row["predicted"] == pytest.approx(-0.3)
    assert row["eps"] == pytest.approx(0.5)
    # sign of tau matters: +0.2 against -0.2 -> 0.4 / 0.2 saturates at 1
    flipped = {"heavy_u": 1.0, "heavy_v": -1.0, "heavy_tmax": 0.35, "heavy_tmin": 0.15}
    assert score_targets(flipped, derived).by_level.loc["heavy", "eps_tau"] == 1.0


# --------------------------------------------------------------------------------------------
# validation of target data


def test_target_validation():
    with pytest.raises(ValueError, match="level"):
        SummaryTarget("a", TRUNK, "extreme", "max", 1.0)
    with pytest.raises(ValueError, match="statistic"):
        SummaryTarget("a", TRUNK, "heavy", "mean", 1.0)
    with pytest.raises(ValueError, match="finite"):
        SummaryTarget("a", TRUNK, "heavy", "max", float("nan"))
    with pytest.raises(ValueError, match="duplicate names"):
        TargetSet("s", (SummaryTarget("a", TRUNK, "heavy", "max", 1.0),) * 2)
    with pytest.raises(ValueError, match="duplicate \\(level"):
        TargetSet(
            "s",
            (
                SummaryTarget("a", TRUNK, "heavy", "max", 1.0),
                SummaryTarget("b", TRUNK, "heavy", "max", 2.0),
            ),
        )


def test_yaml_loading_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "target_sets:\n  x:\n    targets:\n      - {name: a, signal: s, level: heavy, "
        "statistic: max, value: 1.0, colour: red}\n"
    )
    with pytest.raises(ValueError, match="unknown field"):
        load_target_sets(bad)
    bad.write_text("target_sets:\n  x:\n    targets:\n      - {name: a, signal: s, level: heavy}\n")
    with pytest.raises(ValueError, match="missing field"):
        load_target_sets(bad)
    bad.write_text("targets: []\n")
    with pytest.raises(ValueError, match="target_sets"):
        load_target_sets(bad)
    good = tmp_path / "good.yaml"
    good.write_text(
        "target_sets:\n  x:\n    description: d\n    targets:\n      - {name: a, signal: s, "
        "level: light, statistic: min, value: -2, uncertainty: 0.1, source: here}\n"
    )
    ts = load_targets("x", good)
    assert ts.targets[0] == SummaryTarget("a", "s", "light", "min", -2.0, 0.1, "here")
    with pytest.raises(ValueError, match="no target set 'y'"):
        load_targets("y", good)


# --------------------------------------------------------------------------------------------
# features from a run


def _run(t_b: float = 2.0) -> pd.DataFrame:
    t = np.round(np.arange(0.0, 5.0, 0.005), 6)
    rel = t - t_b

    def bumps(*spec):
        out = np.zeros_like(t)
        for centre, amp in spec:
            out += amp * np.exp(-(((rel - centre) / 0.03) ** 2))
        return out

    return pd.DataFrame(
        {
            "time_s": t,
            # trunk: +0.5 at 0.20 s, -0.15 at 0.60 s, and a 3.0 spike at 1.5 s (outside 1 s)
            TRUNK: bumps((0.2, 0.5), (0.6, -0.15), (1.5, 3.0), (-0.5, 2.0)),
            THIGH: bumps((0.1, -0.3), (0.45, 0.2)),
            SHANK: bumps((0.1, -0.4), (0.5, 0.1)),
        }
    )


def test_features_from_simulation_window_and_values():
    f = features_from_simulation(_run(), 2.0, level="heavy")
    assert list(f.columns) == ["level", "signal", "statistic", "value"]
    assert len(f) == 15
    v = f.set_index(["signal", "statistic"])["value"]
    # peaks of the bumps lie on samples (0.005 s grid), so extremes are exact
    assert v[(TRUNK, "max")] == pytest.approx(0.5, abs=1e-6)
    assert v[(TRUNK, "min")] == pytest.approx(-0.15, abs=1e-6)
    assert v[(TRUNK, "time_of_max")] == pytest.approx(0.2)
    assert v[(TRUNK, "time_of_min")] == pytest.approx(0.6)
    assert v[(TRUNK, "tau")] == pytest.approx(-0.4)
    assert v[(SHANK, "tau")] == pytest.approx(0.4)
    # a 2 s window sees the 3.0 rad/s bump at +1.5 s
    f2 = features_from_simulation(_run(), 2.0, window_s=2.0).set_index(["signal", "statistic"])
    assert f2.loc[(TRUNK, "max"), "value"] == pytest.approx(3.0, abs=1e-6)


def test_features_scored_against_targets():
    f = features_from_simulation(_run(), 2.0, level="medium")
    targets = TargetSet(
        "m",
        (
            SummaryTarget("tr_u", TRUNK, "medium", "max", 0.4),
            SummaryTarget("tr_v", TRUNK, "medium", "min", -0.15),
            SummaryTarget("th_v", THIGH, "medium", "min", -0.3),
        ),
    )
    s = score_targets(f, targets)
    tab = s.table.set_index("name")
    assert tab.loc["tr_u", "eps"] == pytest.approx(0.1 / 0.4, abs=1e-5)
    assert tab.loc["tr_v", "eps"] == pytest.approx(0.0, abs=1e-5)
    # a single peak target uses its own magnitude as m_e
    assert tab.loc["th_v", "scale"] == pytest.approx(0.3)
    assert tab.loc["th_v", "eps"] == pytest.approx(0.0, abs=1e-5)


def test_features_errors():
    run = _run()
    with pytest.raises(ValueError, match="'gyro_forearm_z_radps'"):
        features_from_simulation(run, 2.0, signals=["gyro_forearm_z_radps"])
    with pytest.raises(ValueError, match="level"):
        features_from_simulation(run, 2.0, level="hard")
    with pytest.raises(ValueError, match="'time_s'"):
        features_from_simulation(run.drop(columns="time_s"), 2.0)
