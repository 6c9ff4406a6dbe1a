"""The forward step's ranking of candidates fitted on different samples (attribution.py).

Hand-made fit scores, no simulation. A delta BIC grows with the samples it is taken on; the
rank is by delta BIC per sample, so a candidate that removes most of a short window's residual
outranks one that removes a sliver of a long record's, and a record twice as long (the same
fit per sample) does not move a candidate up.
"""

import math

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis.attribution import CandidateResult, candidate_table
from scooter_drake.diagnosis.likelihood import ResidualScore

WINDOW, RECORD = (False, False), (True, True)


def score(j, n, rho=0.0):
    """A score with -2 ln L = ``j`` on ``n`` samples of lag-1 autocorrelation ``rho``."""
    return ResidualScore(rss_w=float(j), n=int(n), rho=rho, per_signal=pd.DataFrame(), j=float(j))


def result(name, fit, mode, k=1):
    return CandidateResult(
        name=name,
        x=np.zeros(k),
        names=[f"{name}.p{i}" for i in range(k)],
        units=["1"] * k,
        fit=fit,
        held_out=None,
        evaluations=10,
        wall_time_s=0.0,
        uncertainty=np.zeros(k),
        record=mode[0],
        through_braking=mode[1],
    )


def delta_bic(base_j, j, n, k):
    """The hand formula: (J - J_base) + k ln N for a white residual (N_eff = N)."""
    return (j - base_j) + k * math.log(n)


def test_a_large_share_of_a_short_window_outranks_a_sliver_of_a_long_record():
    # the braking window: 1 800 samples, the candidate takes J from 2 000 to 1 900
    # the record through the braking: 27 000 samples, J from 40 000 to 39 700
    base = {WINDOW: (score(2000, 1800), None), RECORD: (score(40000, 27000), None)}
    brake = result("brake_actuation", score(1900, 1800), WINDOW, k=2)
    friction = result("road_friction", score(39700, 27000), RECORD, k=1)
    table = candidate_table([friction, brake], base)
    by_name = table.set_index("effect")
    d_brake = delta_bic(2000, 1900, 1800, 2)  # -85.0
    d_friction = delta_bic(40000, 39700, 27000, 1)  # -289.8
    assert by_name.loc["brake_actuation", "delta BIC"] == pytest.approx(d_brake)
    assert by_name.loc["road_friction", "delta BIC"] == pytest.approx(d_friction)
    assert d_friction < d_brake  # by delta BIC alone the record's candidate would lead
    assert list(table["effect"]) == ["brake_actuation", "road_friction"]
    assert table.loc[1, "delta BIC per sample"] == pytest.approx(d_brake / 1800)
    assert bool(by_name.loc["road_friction", "significant"])  # both stay significant


def test_a_longer_record_with_the_same_fit_per_sample_does_not_move_a_candidate_up():
    base = {WINDOW: (score(2000, 1800), None), RECORD: (score(40000, 27000), None)}
    brake = result("brake_actuation", score(1900, 1800), WINDOW, k=2)
    friction = result("road_friction", score(39000, 27000), RECORD, k=1)
    first = candidate_table([friction, brake], base)["effect"].tolist()
    # the same record twice over: N and J double, so does its delta BIC (but not per sample)
    base[RECORD] = (score(80000, 54000), None)
    longer = result("road_friction", score(78000, 54000), RECORD, k=1)
    table = candidate_table([longer, brake], base)
    assert table["effect"].tolist() == first
    per_sample = table.set_index("effect")["delta BIC per sample"]
    assert per_sample["road_friction"] == pytest.approx((-2000 + math.log(54000)) / 54000)


def test_within_one_fit_mode_the_order_is_the_delta_bic_order():
    base = {RECORD: (score(40000, 27000), None)}
    names = {"aero_drag": 39500, "rolling_resistance": 39800, "road_grade": 39900}
    results = [result(n, score(j, 27000), RECORD) for n, j in names.items()]
    table = candidate_table(results[::-1], base)
    assert table["effect"].tolist() == ["aero_drag", "rolling_resistance", "road_grade"]
    assert table["delta BIC"].is_monotonic_increasing
