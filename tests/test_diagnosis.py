"""Closing the loop on data whose truth is known: lumped-rider rig data, vehicle signals.

The rig's truth has an effect the fitting model does not declare (at a realistic size), a pair
of them, or none (null control). The sensors add noise; their biases and the run-to-run
variation of the lever and of the cruise speed are off, so the residual of the right model is
the sensor noise. The runs' metadata give the lever onset (a brake-lever switch), which makes a
brake dead time observable (with detected onsets it is absorbed in the alignment).

Every case offers the diagnosis the same five candidates, among them the ones an injected
effect is most easily confused with (drag, rolling resistance and grade all slow the scooter;
friction and brake lag both change the onset). The expected values are the injected ones.
Four single-effect cases run only with ``-m slow`` (one to two minutes each); their figures
are in docs/results/diagnosis-proofs.md. The default pair (brake lag on a wet road) is offered
three candidates to keep the default run short; the drag + brake pair is offered all five
(``-m slow``).
"""

import json

import pytest
from truth_rigs import braking_drag, controlled_rig, lever_drag, proof_line, short, viscous

from scooter_drake.diagnosis.report import diagnose

CANDIDATES = ["aero_drag", "rolling_resistance", "road_grade", "brake_actuation", "road_friction"]
DRAG = {"aero_drag": {"cda_m2": 0.6}}  # standing rider + scooter: C_d A 0.5-0.7 m^2
BRAKE = {"brake_actuation": {"dead_time_s": 0.04, "time_constant_s": 0.08}}  # cable + caliper
CASES = {
    "drag": DRAG,
    "brake": BRAKE,
    "rolling": {"rolling_resistance": {"crr": 0.015}},  # small solid tyres: 0.01-0.02
    "grade": {"road_grade": {"grade_rad": 0.02}},  # a 2 % slope
    "friction": {"road_friction": {"level": 0.7}},  # a wet road (WET below)
}
SLOW = ("brake", "rolling", "grade", "friction")  # the pair test finds the brake lag too


def run_case(tmp_path_factory, effects, candidates=CANDIDATES, **kwargs):
    truth = short()
    truth.effects = effects
    data = controlled_rig(truth, tmp_path_factory.mktemp("data"))
    out = tmp_path_factory.mktemp("report")
    kwargs.setdefault("workers", 2)
    kwargs.setdefault("max_effects", 1)  # one forward step (the pair test takes two)
    result = diagnose(data, out, model=short(), candidates=candidates, progress=False, **kwargs)
    proof_line(f"controlled {'+'.join(effects) or 'null'} ({len(candidates)} candidates)", result)
    return result, out


_cache = {}


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    def get(name):
        if name not in _cache:
            _cache[name] = run_case(tmp_path_factory, CASES[name])
        return _cache[name]

    return get


def _check_found(diagnosis, effects):
    for name, values in effects.items():
        assert name in diagnosis.chosen, diagnosis.table.to_string()
        for parameter, injected in values.items():
            fitted = diagnosis.augmented.effects[name][parameter]
            assert fitted == pytest.approx(injected, rel=0.20), (name, parameter, fitted)


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in CASES]
)
def test_injected_effect_is_ranked_first_sized_and_improves(case, name):
    diagnosis, _ = case(name)
    top = diagnosis.table.iloc[0]
    (injected,) = CASES[name]
    assert top["effect"] == injected and diagnosis.chosen == (injected,), diagnosis.table
    _check_found(diagnosis, CASES[name])
    assert top["fit error drop [%]"] >= 50.0
    assert top["held-out error drop [%]"] > 0.0
    # the paper's Eq. 4-9 totals on the held-out levels improve too (on the fitting level both
    # are near the noise floor, where peak times scatter: not compared)
    before = diagnosis.before["totals"].set_index("level")["total_eps"]
    after = diagnosis.after["totals"].set_index("level")["total_eps"]
    assert after["medium"] + after["light"] < before["medium"] + before["light"]
    # the right model explains the whole record: every signal and phase at its floor
    assert diagnosis.verdict == "explained" and diagnosis.adequate, diagnosis.record_after
    assert diagnosis.remaining_over_floor <= 2.0 < diagnosis.before_over_floor


WET = {"road_friction": {"level": 0.7}}


@pytest.mark.parametrize(
    ("effects", "candidates"),
    [
        # brake lag on a wet road: the brake acts after the onset, the friction in the launch
        # and the braking (fitted through the braking since session 9, it enters first: 0.6997,
        # then 40.18 + 79.76 ms). Slow: about 5 minutes on 2 cores
        pytest.param({**BRAKE, **WET}, ["aero_drag", "brake_actuation", "road_friction"],
                     id="brake+friction", marks=pytest.mark.slow),
        pytest.param({**DRAG, **BRAKE}, CANDIDATES, id="drag+brake", marks=pytest.mark.slow),
    ],
)  # fmt: skip
def test_pair_of_effects_both_found(tmp_path_factory, effects, candidates):
    diagnosis, out = run_case(tmp_path_factory, effects, candidates=candidates, max_effects=2)
    assert set(diagnosis.chosen) == set(effects), diagnosis.tables
    _check_found(diagnosis, effects)
    assert diagnosis.joint is not None  # refitted together
    assert diagnosis.deletion.significant.all()
    assert "Step 2" in (out / "report.md").read_text()
    assert diagnosis.verdict == "explained", diagnosis.record_after


def test_report_files_and_augmented_model(case):
    from scooter_drake.config import load_config

    diagnosis, out = case("drag")
    text = (out / "report.md").read_text()
    assert "aero_drag" in text and "Chosen" in text
    augmented = load_config(out / "augmented.yaml")  # loadable by simulate / tune / validate
    assert augmented.effects["aero_drag"]["cda_m2"] == pytest.approx(
        diagnosis.augmented.effects["aero_drag"]["cda_m2"]
    )
    assert (out / "residuals_before_after.png").stat().st_size > 0
    assert (out / "residual_laws.csv").stat().st_size > 0
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["verdict"] == "explained" and verdict["adequate"] is True
    assert verdict["chosen"] == [
        {"effect": "aero_drag", "parameters": diagnosis.augmented.effects["aero_drag"]}
    ]
    assert verdict["remaining_residual_over_floor"] <= 2.0
    for law in verdict["laws"]:
        assert set(law) >= {"target", "terms", "coefficients", "significant", "interpretation"}
    assert set(verdict["error_by_level"]) == {"heavy", "medium", "light"}
    assert text.startswith("# Diagnosis") and "**Verdict: explained**" in text.split("##")[0]


def test_null_control_reports_nothing_significant(tmp_path_factory):
    diagnosis, _ = run_case(tmp_path_factory, {})
    assert not diagnosis.table.significant.any(), diagnosis.table.to_string()
    assert diagnosis.chosen == ()
    # nor does the data-driven path find a law in any residual
    assert diagnosis.laws and not any(law.significant for law in diagnosis.laws)
    # and the model is adequate: nothing is missing
    assert diagnosis.verdict == "nothing_found" and diagnosis.adequate, diagnosis.record_before


@pytest.mark.slow  # the default run keeps the lever-gated truth-only case (below)
def test_effect_left_out_of_the_library_shows_its_form(tmp_path_factory):
    """Drag injected, aero_drag not offered: the residual force must follow -c v^2 with
    c = rho C_d A / 2 = 1.2 * 0.6 / 2 = 0.36 N/(m/s)^2 (the model's speed is used, so within
    20 %)."""
    diagnosis, out = run_case(
        tmp_path_factory, DRAG, candidates=["brake_actuation", "road_friction"], max_effects=1
    )
    (force,) = [law for law in diagnosis.laws if law.unit == "N"]
    assert force.significant and force.terms in (("v^2",), ("v|v|",)), force.describe()
    assert -force.coef[force.terms[0]] == pytest.approx(0.5 * 1.2 * 0.6, rel=0.20)
    assert "behaves like -" in (out / "report.md").read_text()
    # no offered effect may be taken for it: the residual stays above its floor
    assert diagnosis.verdict != "explained" and not diagnosis.adequate
    assert diagnosis.remaining_over_floor > 2.0


def truth_only_case(tmp_path_factory, hook):
    data = controlled_rig(short(), tmp_path_factory.mktemp("data"), extra_systems=(hook,))
    out = tmp_path_factory.mktemp("report")
    diagnosis = diagnose(
        data, out, model=short(), candidates=CANDIDATES, progress=False, workers=2, max_effects=1
    )
    proof_line(f"truth-only {hook.__name__}", diagnosis)
    return diagnosis, json.loads((out / "verdict.json").read_text())


def assert_law_closes(verdict, terms, coefficient):
    """A significant force law of the right terms and size, and the loop closed on it."""
    (force,) = [law for law in verdict["laws"] if law["target"].startswith("the longitudinal")]
    assert force["significant"] and force["terms"] == list(terms), force
    assert force["coefficients"][0] == pytest.approx(coefficient, rel=0.30)
    loop = verdict["law_effect"]
    assert loop["closed"] and loop["terms"] == list(terms), loop
    assert loop["fit_error_drop_percent"] >= 50.0 and loop["held_out_error_drop_percent"] >= 50.0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("hook", "terms", "coefficient"),
    [(viscous, ("v",), -3.0), (braking_drag, ("brake*v^2",), -0.5)],
    ids=["viscous", "braking_drag"],
)
def test_more_truth_only_effects(tmp_path_factory, hook, terms, coefficient):
    """No library effect is named, not even as a partial cause."""
    diagnosis, verdict = truth_only_case(tmp_path_factory, hook)
    assert diagnosis.verdict == "nothing_found" and not diagnosis.adequate, diagnosis.chosen
    assert diagnosis.chosen == (), diagnosis.table
    assert_law_closes(verdict, terms, coefficient)


@pytest.mark.slow
def test_viscous_force_is_not_taken_for_drag_by_its_form(tmp_path_factory):
    """The viscous truth-only force with only the before-onset candidates offered: a drag area
    of about 0.94 m^2 fits it in part (significant, plausible, refuting no phase; sized on the
    accelerometer before the onset since session 18, delta BIC -3476, the rank's first). The
    form test rejects it: the residual's force law is v, and v^2 fits it worse."""
    data = controlled_rig(short(), tmp_path_factory.mktemp("data"), extra_systems=(viscous,))
    diagnosis = diagnose(
        data, tmp_path_factory.mktemp("report"), model=short(), progress=False, workers=2,
        candidates=["aero_drag", "rolling_resistance", "road_grade"], max_effects=1,
    )  # fmt: skip
    proof_line("truth-only viscous, before-onset candidates", diagnosis)
    assert diagnosis.chosen == () and diagnosis.verdict == "nothing_found", diagnosis.table
    drag = diagnosis.table.set_index("effect").loc["aero_drag"]
    assert drag["significant"], diagnosis.table  # the case the form test is for
    reasons = {r["effect"]: r["reason"] for r in diagnosis.rejected}
    assert reasons.get("aero_drag") == "of another form", diagnosis.rejected


def test_truth_only_effect_is_not_explained_by_a_library_effect(tmp_path_factory):
    """An effect no library file describes, acting only while the lever is pulled: grade, drag
    and rolling resistance are sized on the record before the onset, where it does not act, so
    none of them can take it for itself (fitted on the braking window, a road grade did, and
    only the phases before refuted it); the verdict says a residual remains."""
    diagnosis, verdict = truth_only_case(tmp_path_factory, lever_drag)
    assert diagnosis.verdict != "explained" and not diagnosis.adequate
    assert diagnosis.remaining_over_floor > 2.0
    assert diagnosis.chosen == ()
    before_onset = diagnosis.table.set_index("effect").loc[
        ["road_grade", "aero_drag", "rolling_resistance"]
    ]
    assert not before_onset.significant.any(), before_onset
    assert verdict["verdict"] == diagnosis.verdict and verdict["adequate"] is False
    assert verdict["worst_phase"] == "braking"  # where the lever-gated force acts
    # what the library lacks, as a law of the right form and size, closed in the simulator
    assert_law_closes(verdict, ("brake*v",), -5.0)
