"""The diagnosis on data like real measurements: run-to-run scatter and sensor biases on, and a
truth that is structurally different from the model that diagnoses it.

The rig's default variation (``RunVariation()``: lever level sd 0.01, onset time sd 0.2 s,
cruise speed sd 0.3 m/s, trigger offset) and default sensors (noise, per-run biases,
quantisation) on a campaign of 3 levels x 3 repetitions; the model is the base lumped model,
the onsets come from the metadata (a lever switch); the cruise speed is fitted per run as a
nuisance (``match_speeds``, the default). Expected values are the injected ones; the size
tolerance is the issue's 20 %. Every case runs with ``-m slow`` (4-5 minutes each on 2
cores; the default suite keeps the controlled-rig cases of tests/test_diagnosis.py).
"""

import pytest
from truth_rigs import proof_line, short

from scooter_drake.diagnosis.report import diagnose
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal

CANDIDATES = ["aero_drag", "rolling_resistance", "road_grade", "brake_actuation", "road_friction"]
LIBRARY_CASES = {
    "drag": {"aero_drag": {"cda_m2": 0.6}},
    "grade": {"road_grade": {"grade_rad": 0.02}},
    "rolling": {"rolling_resistance": {"crr": 0.015}},
    "brake": {"brake_actuation": {"dead_time_s": 0.04, "time_constant_s": 0.08}},
    "friction": {"road_friction": {"level": 0.7}},
}
DEFAULT_RUN = ()  # each case takes 4-5 min on 2 cores: all behind the slow marker


def campaign(tmp_path_factory, truth, hooks=()):
    rig = RigConfig(truth=truth, repetitions=3, seed=11)  # default variation and sensors
    folder = tmp_path_factory.mktemp("campaign")
    run_rig(rig, folder, progress=False, extra_systems=hooks)
    return folder


def run_diagnosis(tmp_path_factory, truth, label="", **kwargs):
    data = campaign(tmp_path_factory, truth)
    out = tmp_path_factory.mktemp("report")
    kwargs.setdefault("candidates", CANDIDATES)
    diagnosis = diagnose(
        data, out, model=short(), progress=False, workers=2, max_effects=1, **kwargs
    )
    tyre = "other tyre " if "other_tyre" in truth.model.tyre_file else ""
    injected = [e for e in truth.effects if e != "lumbar_compliance" or not label]
    proof_line(f"default variation {label}{tyre}{'+'.join(injected) or 'null'}", diagnosis)
    return diagnosis


@pytest.mark.parametrize(
    "name",
    [n if n in DEFAULT_RUN else pytest.param(n, marks=pytest.mark.slow) for n in LIBRARY_CASES],
)
def test_library_effect_found_and_sized_despite_scatter(tmp_path_factory, name):
    truth = short()
    truth.effects = LIBRARY_CASES[name]
    diagnosis = run_diagnosis(tmp_path_factory, truth)
    (effect,) = LIBRARY_CASES[name]
    assert diagnosis.chosen == (effect,), diagnosis.table
    for parameter, injected in LIBRARY_CASES[name][effect].items():
        fitted = diagnosis.augmented.effects[effect][parameter]
        assert fitted == pytest.approx(injected, rel=0.20), (parameter, fitted)
    assert diagnosis.verdict == "explained" and diagnosis.adequate, diagnosis.record_after


def other_tyre_file(folder):
    """A tyre of another slip curve: flatter shape (C 1.6 -> 1.2), softer slip stiffness
    (K/Fz 21 -> 12), curvature E 0.3 -> -0.5; the same peak friction. No library effect is
    this tyre (road_friction scales the peak, LMUX, and keeps the slip stiffness)."""
    from scooter_drake.config import resolve_model_path

    text = resolve_model_path("package://scooter_drake/scooter_tyre.tir").read_text()
    lines = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        new = {"PCX1": "1.2", "PKX1": "12.0", "PEX1": "-0.5"}.get(key)
        lines.append(f"{key:<25}= {new}" if new else line)
    path = folder / "other_tyre.tir"
    path.write_text("\n".join(lines) + "\n")
    tyre = MagicFormulaLongitudinal.from_tir(path)
    assert (tyre.PCX1, tyre.PKX1, tyre.PEX1) == (1.2, 12.0, -0.5)
    return path


@pytest.mark.slow
def test_structurally_different_tyre_truth_is_not_explained(tmp_path_factory):
    """The truth's tyre follows another slip curve than the model's, nothing else injected: no
    library effect may be claimed as the explanation (road_friction scales the peak only)."""
    truth = short()
    truth.model.tyre_file = str(other_tyre_file(tmp_path_factory.mktemp("tyre")))
    diagnosis = run_diagnosis(tmp_path_factory, truth)
    assert diagnosis.verdict != "explained", (diagnosis.chosen, diagnosis.record_after)
    assert not diagnosis.adequate


@pytest.mark.slow
def test_library_effect_found_under_a_structurally_different_tyre_truth(tmp_path_factory):
    """The same tyre truth with a drag area of 0.6 m^2: drag is to be found within 20 %, and
    the verdict does not call the record explained (the tyre law stays unexplained). Sized on
    the record before the onset without the wheel speeds, which carry the launch under the
    other tyre law (effect_model.RECORD_CUT_EXCLUDED): 0.6605 m^2 (+10 %); with them it was
    0.7559 m^2 (+26 %)."""
    truth = short()
    truth.model.tyre_file = str(other_tyre_file(tmp_path_factory.mktemp("tyre")))
    truth.effects = LIBRARY_CASES["drag"]
    diagnosis = run_diagnosis(tmp_path_factory, truth)
    assert diagnosis.chosen == ("aero_drag",), diagnosis.table
    fitted = diagnosis.augmented.effects["aero_drag"]["cda_m2"]
    assert fitted == pytest.approx(0.6, rel=0.20), fitted
    assert diagnosis.verdict == "partly_explained" and not diagnosis.adequate


@pytest.mark.slow
def test_null_control_with_scatter_reports_nothing(tmp_path_factory):
    """Nothing injected, scatter and sensor biases on: nothing found, and the model adequate
    (the run-to-run scatter is the floor, not an effect)."""
    diagnosis = run_diagnosis(tmp_path_factory, short())
    assert diagnosis.chosen == () and diagnosis.verdict == "nothing_found", diagnosis.table
    assert diagnosis.adequate, diagnosis.record_before


# The anatomical rider with a compliant, damped lumbar joint as the truth (32 rider DoFs,
# SAP with the hand loops and sole contact), diagnosed with the base lumped model (one rigid
# body welded on the deck) on the vehicle's signals: a structurally different rider, as the
# tyre law above is a structurally different tyre. The compliance is the one the paper's
# peaks chose (docs/results/paper-peaks.md, 0.0281 rad/(N m)).
VEHICLE_SIGNALS = ("ax_deck_mps2", "omega_front_radps", "omega_rear_radps")
LUMBAR = {"lumbar_compliance": {"compliance_rad_per_Nm": 0.0281, "damping_ratio": 0.7}}


def lumbar_rider_truth(**effects):
    truth = short()
    truth.model.rider = "anatomical"
    truth.effects = {**LUMBAR, **effects}
    return truth


@pytest.mark.slow
def test_structurally_different_rider_truth_claims_no_library_effect(tmp_path_factory):
    """The compliant-lumbar anatomical rider as the truth, nothing injected: the lumped model
    misses the rider's own motion, and no library effect may be named for it."""
    diagnosis = run_diagnosis(
        tmp_path_factory, lumbar_rider_truth(), signals=VEHICLE_SIGNALS, label="lumbar rider "
    )
    assert diagnosis.chosen == () and diagnosis.verdict == "nothing_found", diagnosis.table


LUMBAR_BRAKE_OPEN = pytest.mark.xfail(
    strict=True,
    reason="issue 15, open (session 13): under the compliant-lumbar rider a brake lag of "
    "40 + 80 ms is named ('partly explained by brake_actuation', 29.6 -> 13.7 x the floor, "
    "a_x in the braking) but split 9.7 + 98 ms: the total delay within 10 %, the dead time "
    "76 % short. The report says the sensors disagree (the wheel speeds alone give 48.8 + "
    "77.8 ms, the deck accelerometer alone 57 + 99 ms, each rejecting the all-signal values; "
    "the test below); the all-signal fit itself stops in a pocket of a rough objective "
    "(from a coarse grid it reaches 61 + 68 ms, lower by 0.74 in J / N): no fit of this "
    "model gets the split: docs/results/diagnosis-proofs.md",
)
_lumbar_cache = {}


def lumbar_case(tmp_path_factory, name):
    """The compliant-lumbar truth with ``LIBRARY_CASES[name]`` injected, diagnosed once."""
    if name not in _lumbar_cache:
        truth = lumbar_rider_truth(**LIBRARY_CASES[name])
        _lumbar_cache[name] = run_diagnosis(
            tmp_path_factory, truth, signals=VEHICLE_SIGNALS, label="lumbar rider "
        )
    return _lumbar_cache[name]


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        "drag",
        pytest.param("brake", marks=LUMBAR_BRAKE_OPEN),
    ],
)
def test_library_effect_found_under_a_structurally_different_rider_truth(tmp_path_factory, name):
    """The same rider truth with a library effect injected: found, sized within 20 %, and the
    record not called explained (the rider's own motion is no library effect)."""
    diagnosis = lumbar_case(tmp_path_factory, name)
    (effect,) = LIBRARY_CASES[name]
    assert diagnosis.chosen == (effect,), diagnosis.table
    for parameter, injected in LIBRARY_CASES[name][effect].items():
        fitted = diagnosis.augmented.effects[effect][parameter]
        assert fitted == pytest.approx(injected, rel=0.20), (parameter, fitted)
    assert diagnosis.verdict == "partly_explained", diagnosis.record_after


@pytest.mark.slow
def test_a_split_the_sensors_disagree_on_is_named(tmp_path_factory):
    """The lumbar truth's brake lag, split wrongly on all signals: the report must not give the
    split as a measurement. Refitted on each sensor alone, the wheel speeds (the brake's own
    signature) reject the all-signal values, and the report and verdict.json say so."""
    diagnosis = lumbar_case(tmp_path_factory, "brake")
    assert diagnosis.chosen == ("brake_actuation",) and diagnosis.verdict == "partly_explained"
    check = diagnosis.sensor_check.set_index("sensors")
    assert check.loc["wheel speeds", "disagrees"], check
    assert any("wheel speeds alone reject" in note for note in diagnosis.notes), diagnosis.notes
