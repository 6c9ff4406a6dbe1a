"""The verdict's pieces on synthetic records (no simulation): floors, whole-record residuals,
refutation by a phase, adequacy, plausibility of fitted values.

Every expected value is a known injected one: noise of a given standard deviation, an offset
of a given size in a given phase.
"""

import math

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis.attribution import NoiseFloor
from scooter_drake.diagnosis.verdict import (
    ADEQUATE_RATIO,
    Floors,
    implausible_values,
    record_residuals,
    refutation,
    scatter_floor,
    support,
    verdict_of,
    worst_cell,
)
from scooter_drake.effects import registry
from scooter_drake.evaluation.prepared import PreparedRun

DT = 0.005
T_B = 10.0
SIGMA = 0.05  # injected sensor noise [m/s^2]


def phases_of(t):
    """standstill < 2 s, acceleration < 6 s, cruise < t_b, braking < t_b + 3 s, stop after."""
    return np.select(
        [t < 2.0, t < 6.0, t < T_B, t < T_B + 3.0],
        ["standstill", "acceleration", "cruise", "braking"],
        "stop",
    ).astype(object)


def truth(t):
    return np.where(t < T_B, 0.0, -4.0)


def measured_runs(n=3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 15.0, DT)
    return [
        PreparedRun(
            f"heavy_{i}",
            1.0,
            T_B,
            pd.DataFrame({"time_s": t, "ax_deck_mps2": truth(t) + rng.normal(0, SIGMA, len(t))}),
        )
        for i in range(n)
    ]


def floors_of(runs):
    noise = NoiseFloor({(r.run_id, "ax_deck_mps2"): SIGMA for r in runs})
    phases = {r.run_id: phases_of(r.data.time_s.to_numpy()) for r in runs}
    return Floors(noise, {}, phases)


def model_frames(runs, offset=None):
    """The true signal as a model would simulate it, with ``offset`` {phase: value} added."""
    t = np.arange(0.0, 15.0, 0.002)
    signal = truth(t).astype(float)
    for phase, value in (offset or {}).items():
        signal[phases_of(t) == phase] += value
    frame = pd.DataFrame({"time_s": t, "ax_deck_mps2": signal})
    return {r.run_id: frame for r in runs}


def test_right_model_is_at_its_floor_in_every_phase():
    runs = measured_runs()
    table = record_residuals(model_frames(runs), runs, ["ax_deck_mps2"], floors_of(runs))
    assert set(table.phase) == {"standstill", "acceleration", "cruise", "braking", "stop"}
    # RMS of white noise over its own sd: 1 within sampling error (n >= 1000 per cell)
    assert table.ratio.to_numpy() == pytest.approx(1.0, abs=0.1)
    verdict, adequate, ratio, _, _ = verdict_of((), table)
    assert verdict == "nothing_found" and adequate and ratio < ADEQUATE_RATIO


def test_offset_at_standstill_refutes_the_candidate_there():
    """A candidate that reads 0.14 m/s^2 at standstill (a 1.4 % grade) where the record reads
    zero adds (0.14 / 0.05)^2 = 7.8 floor variances there, and nothing elsewhere."""
    runs = measured_runs()
    floors = floors_of(runs)
    base = record_residuals(model_frames(runs), runs, ["ax_deck_mps2"], floors)
    grade = record_residuals(
        model_frames(runs, {"standstill": 0.14}), runs, ["ax_deck_mps2"], floors
    )
    worse = refutation(grade, base)
    assert list(worse.phase) == ["standstill"]
    assert worse.rise_in_floor_variances.iloc[0] == pytest.approx((0.14 / SIGMA) ** 2, rel=0.1)
    # a candidate that changes nothing measurable is not refuted
    assert refutation(base, base).empty


def test_residual_far_above_floor_is_not_adequate():
    runs = measured_runs()
    table = record_residuals(
        model_frames(runs, {"braking": 0.5}), runs, ["ax_deck_mps2"], floors_of(runs)
    )
    ratio, signal, phase = worst_cell(table)
    # sqrt(sigma^2 + 0.5^2) / sigma = 10.05
    assert (signal, phase) == ("ax_deck_mps2", "braking")
    assert ratio == pytest.approx(math.hypot(SIGMA, 0.5) / SIGMA, rel=0.05)
    assert verdict_of(("road_grade",), table)[:2] == ("partly_explained", False)
    assert verdict_of((), table)[:2] == ("nothing_found", False)


def test_diverged_model_is_infinitely_far_from_its_floor():
    runs = measured_runs(n=2)
    frames = dict.fromkeys((r.run_id for r in runs), None)
    table = record_residuals(frames, runs, ["ax_deck_mps2"], floors_of(runs))
    assert np.isinf(table.ratio).all()
    assert verdict_of(("aero_drag",), table)[:2] == ("partly_explained", False)


def test_scatter_floor_is_the_spread_between_repetitions():
    """Runs differing by a per-run constant of sd 0.2 (a lever-level scatter) on top of the
    noise: the floor is sqrt(0.2^2 + 0.05^2) in every phase, at the accuracy of 8 draws."""
    rng = np.random.default_rng(3)
    runs = measured_runs(n=8, seed=1)
    shifted = [
        PreparedRun(r.run_id, 1.0, T_B, r.data.assign(ax_deck_mps2=r.data.ax_deck_mps2 + d))
        for r, d in zip(runs, rng.normal(0, 0.2, len(runs)), strict=True)
    ]
    phases = {r.run_id: phases_of(r.data.time_s.to_numpy()) for r in shifted}
    floor = scatter_floor(shifted, ["ax_deck_mps2"], phases)
    expected = math.hypot(0.2, SIGMA)
    for phase in ("standstill", "cruise", "braking"):
        assert floor[(1.0, "ax_deck_mps2", phase)] == pytest.approx(expected, rel=0.5)
    assert scatter_floor(shifted[:1], ["ax_deck_mps2"], phases) == {}  # one run: no scatter


def test_every_library_parameter_has_a_plausible_range_within_its_bounds():
    for name, effect in registry().items():
        for p in effect.parameters:
            low, high = p.plausible_range
            assert p.lower <= low <= high <= p.upper, (name, p.name)
            if p.plausible is not None:
                assert p.source, (name, p.name)  # a range says where it comes from
            assert p.is_plausible(p.neutral)  # the base model is never implausible


class _Result:
    def __init__(self, names, x):
        self.names, self.x = names, np.asarray(x, dtype=float)


def test_a_drag_area_no_standing_rider_has_is_implausible():
    """C_d A = 1.78 m^2 (the issue's data-driven misreading) is outside 0.3-1.0 m^2."""
    assert implausible_values(_Result(["aero_drag.cda_m2"], [0.6])) == []
    (text,) = implausible_values(_Result(["aero_drag.cda_m2"], [1.45]))
    assert "aero_drag.cda_m2 = 1.45" in text and "[0.3, 1]" in text
    assert implausible_values(_Result(["road_grade.grade_rad"], [0.09]))  # a 9 % slope


def test_only_cells_at_their_floor_can_refute():
    """Where the residual is already far above its floor (another missing effect at work), a
    candidate that makes it worse there is not refuted: no evidence either way."""
    runs = measured_runs()
    floors = floors_of(runs)
    missing = record_residuals(model_frames(runs, {"braking": 0.5}), runs, ["ax_deck_mps2"], floors)
    worse_there = record_residuals(
        model_frames(runs, {"braking": 0.8}), runs, ["ax_deck_mps2"], floors
    )
    assert refutation(worse_there, missing).empty
    worse_elsewhere = record_residuals(
        model_frames(runs, {"braking": 0.5, "cruise": 0.2}), runs, ["ax_deck_mps2"], floors
    )
    assert list(refutation(worse_elsewhere, missing).phase) == ["cruise"]


def test_support_is_the_fraction_of_the_excess_residual_a_candidate_removes():
    """The base model misses 0.5 m/s^2 in the braking (excess mean square 0.25 over the noise
    floor). A candidate that leaves 0.1 of it removes (0.25 - 0.01) / 0.25 = 96 % of the
    excess; one that leaves 0.49 removes (0.25 - 0.2401) / 0.25 = 4 %, too little to count as
    support however many samples make it "significant"; a model at its floor everywhere
    leaves nothing to explain."""
    runs = measured_runs()
    floors = floors_of(runs)

    def table(offset):
        return record_residuals(model_frames(runs, offset), runs, ["ax_deck_mps2"], floors)

    missing = table({"braking": 0.5})
    fraction, signal, phase, before, after = support(table({"braking": 0.1}), missing)
    assert (signal, phase) == ("ax_deck_mps2", "braking")
    assert fraction == pytest.approx(0.96, abs=0.02)
    assert after < before
    assert support(table({"braking": 0.49}), missing)[0] == pytest.approx(0.04, abs=0.01)
    assert support(table(None), table(None))[:3] == (0.0, "", "")


def test_the_model_follows_the_signals_present():
    """Without a model: no body signal -> the lumped rider; gyro channels -> the anatomical."""
    from types import SimpleNamespace

    from scooter_drake.diagnosis.report import choose_model

    vehicle = SimpleNamespace(data=pd.DataFrame(columns=["time_s", "ax_deck_mps2"]))
    body = SimpleNamespace(data=pd.DataFrame(columns=["time_s", "gyro_trunk_y_radps"]))
    model, why = choose_model([vehicle], None)
    assert model.model.rider == "lumped" and "no body signal" in why
    model, why = choose_model([vehicle, body], None)
    assert model.model.rider == "anatomical" and "gyro_trunk_y_radps" in why
    given = choose_model([body], model)
    assert given[0] is model and "given" in given[1]


def test_a_partly_explained_report_says_its_sizes_are_conditional_on_the_model():
    """A model still far above its floor misses an effect; the sizes fitted beside it are
    biased by it (Brynjarsdottir & O'Hagan 2014), and the report's opening must say so, as it
    must name the effect chosen, the remaining residual and where it is."""
    from scooter_drake.config import SimulationConfig
    from scooter_drake.diagnosis.report import Diagnosis
    from scooter_drake.diagnosis.report_writer import _verdict_lines

    d = Diagnosis(
        table=pd.DataFrame(), chosen=("brake_actuation",), augmented=SimulationConfig(),
        before={}, after={}, residual_summary=None, sparse_terms=None, wall_time_s=0.0,
        verdict="partly_explained", remaining_over_floor=13.7, worst=("ax_deck_mps2", "braking"),
    )  # fmt: skip
    opening = _verdict_lines(d)[2]
    assert opening.startswith("**Verdict: partly explained.** brake_actuation")
    assert "13.7 x its floor (ax_deck_mps2 in the braking)" in opening
    assert "not as measurements" in opening
