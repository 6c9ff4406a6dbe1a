"""The diagnosis on data like real measurements: run-to-run scatter and sensor biases on, and a
truth that is structurally different from the model that diagnoses it.

The rig's default variation (``RunVariation()``: lever level sd 0.01, onset time sd 0.2 s,
cruise speed sd 0.3 m/s, trigger offset) and default sensors (noise, per-run biases,
quantisation) on a campaign of 3 levels x 3 repetitions; the model is the base lumped model,
the onsets come from the metadata (a lever switch); the cruise speed is fitted per run as a
nuisance (``match_speeds``, the default). Expected values are the injected ones; the size
tolerance is the issue's 20 %. One library case runs by default, the others with ``-m slow``
(about three minutes each).
"""

import pytest
from truth_rigs import short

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
DEFAULT_RUN = ("drag",)


def campaign(tmp_path_factory, truth, hooks=()):
    rig = RigConfig(truth=truth, repetitions=3, seed=11)  # default variation and sensors
    folder = tmp_path_factory.mktemp("campaign")
    run_rig(rig, folder, progress=False, extra_systems=hooks)
    return folder


def run_diagnosis(tmp_path_factory, truth, **kwargs):
    data = campaign(tmp_path_factory, truth)
    out = tmp_path_factory.mktemp("report")
    kwargs.setdefault("candidates", CANDIDATES)
    return diagnose(data, out, model=short(), progress=False, workers=2, max_effects=1, **kwargs)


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
    library effect may be claimed as the explanation (road_friction scales the peak only).

    Not yet passing, so not asserted here: with drag also injected, the tyre mismatch biases
    the drag fit to its bound (C_d A 1.5 m^2, rejected as implausible); the issue's model-
    discrepancy baseline is what it needs (docs/results/diagnosis-proofs.md)."""
    truth = short()
    truth.model.tyre_file = str(other_tyre_file(tmp_path_factory.mktemp("tyre")))
    diagnosis = run_diagnosis(tmp_path_factory, truth)
    assert diagnosis.verdict != "explained", (diagnosis.chosen, diagnosis.record_after)
    assert not diagnosis.adequate
