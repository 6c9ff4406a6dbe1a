"""The form test of the diagnosis' evidence (diagnosis/evidence.py): an effect whose force has
another form than the residual's force law is rejected.

The residual laws come from synthetic braking runs whose measured force is a known law
(tests/test_sindy.py, ``law_of``): -3 v (a viscous force outside the library) or -0.36 v^2
(drag of C_d A = 0.6 m^2). Over a braking at constant deceleration (v uniform in 0..6 m/s)
a constant, a linear and a quadratic force are far apart: the least-squares fit of c v^2 to v
leaves 1 - (int v^3)^2 / (int v^2 int v^4) = 1/16 of its mean square (a quarter of its RMS),
of a constant to v 1/4, of a constant to v^2 4/9; with hundreds of samples at a noise far below
the force, the wrong form fits worse by far more than the threshold of 10 in BIC.
"""

import math

import numpy as np
import pytest
from test_sindy import law_of

from scooter_drake.diagnosis.evidence import Evidence


def evidence_with(law):
    return Evidence([], [], None, None, None, None, force_law=law)


def test_viscous_residual_rejects_drag_and_rolling_resistance():
    law = law_of(lambda v: -3.0 * v)
    assert law.significant and law.terms == ("v",), law.describe()
    evidence = evidence_with(law)
    drag = evidence.form_conflict("aero_drag")
    assert drag is not None and "v^2" in drag and "follows v " in drag
    assert law.form_gap(("v^2",)) > 10.0
    # a grade declares no form (the accelerometer does not read it), nor does a brake lag,
    # nor rolling resistance (a constant in a law also stands for sensor biases)
    assert evidence.form_conflict("road_grade") is None
    assert evidence.form_conflict("rolling_resistance") is None
    assert evidence.form_conflict("brake_actuation") is None


def test_drag_residual_keeps_drag():
    law = law_of(lambda v: -0.36 * v**2)
    assert law.terms == ("v^2",)
    evidence = evidence_with(law)
    assert evidence.form_conflict("aero_drag") is None


@pytest.mark.parametrize("law", [None, "not significant"])
def test_no_significant_law_rejects_nothing(law):
    if law is not None:
        law = law_of(lambda v: 0.0 * v)
        assert not law.significant
    assert evidence_with(law).form_conflict("aero_drag") is None


def test_the_law_constant_stays_beside_the_form():
    """Drag plus a constant force (a sensor bias, a lever level off its nominal value): the
    law may take it as 1 + v or 1 + v^2; drag is tested as 1 + v^2, so it is not rejected."""
    law = law_of(lambda v: -0.36 * v**2 + 8.0)
    assert "1" in law.terms
    assert evidence_with(law).form_conflict("aero_drag") is None
    viscous = law_of(lambda v: -3.0 * v + 8.0)
    assert viscous.terms == ("1", "v")
    assert "1 + v^2" in evidence_with(viscous).form_conflict("aero_drag")


# --- the form at the fitted size --------------------------------------------------------------
# Under a structurally different truth the braking residual is mostly another fault's (the
# compliant lumbar rider's own motion), and its law need not hold v^2 while a drag is there.
# Then the drag area fitted on the record before the onset is tested at its size: taken off the
# residual, its force must not make the law's fit worse.
SIGMA_N = 4.5  # noise of the residual force [N] (0.05 m/s^2 on 90 kg)
TERMS = ("1", "v", "v^2", "brake")


def law_beside_another_fault(drag_coef, seed=3):
    """Three runs of 400 samples, lever levels 1, 0.5, 0.2, speeds uniform in 0.5-7 m/s; the
    residual force [N] is another fault's -60 x S_b plus ``drag_coef`` v^2 plus white noise.
    The law is stated as 1 + brake, as the search states it when a drag is below what it
    resolves beside the other fault (its subsets scored on these samples)."""
    from scooter_drake.diagnosis.laws import ResidualLaw, _Pool, _subset_table

    rng = np.random.default_rng(seed)
    ys, xs = [], []
    for level in (1.0, 0.5, 0.2):
        v = rng.uniform(0.5, 7.0, 400)
        xs.append(np.column_stack([np.ones_like(v), v, v**2, np.full_like(v, level)]))
        ys.append(-60.0 * level + drag_coef * v**2 + SIGMA_N * rng.standard_normal(400))
    pool = _Pool(np.concatenate(ys), np.vstack(xs), np.array([0, 400, 800, 1200]))
    table, _ = _subset_table(pool, TERMS, 3, float(pool.n))
    stated = table[table.terms == "1 + brake"].iloc[0]
    return ResidualLaw(
        target="F_res", unit="N", terms=("1", "brake"), coef={}, units={}, r2=0.9,
        delta_bic=float(stated.delta_bic), loro_rmse=0.0, empty_rmse=0.0, n=pool.n,
        n_runs=3, window="", subsets=table.drop(columns=["cols", "beta"]), n_eff=float(pool.n),
        pool=pool, library_terms=TERMS,
    )  # fmt: skip


def drag_result(cda_m2):
    from types import SimpleNamespace

    return SimpleNamespace(names=["aero_drag.cda_m2"], x=np.array([cda_m2]))


def test_a_drag_beside_another_fault_is_kept_at_its_size():
    law = law_beside_another_fault(drag_coef=-0.36)  # the truth holds C_d A = 0.6 m^2
    assert law.form_gap(("1", "v^2")) > 10.0  # the form alone would reject it
    evidence = evidence_with(law)
    assert evidence.form_conflict("aero_drag") is not None
    # taken off, the fitted drag leaves -60 S_b + noise, which 1 + brake fits to its noise
    assert law.fixed_force_gap({"v^2": -0.36}) < 0.0
    assert evidence.form_conflict("aero_drag", drag_result(0.6)) is None
    (note,) = evidence.notes  # the report says why it was kept
    assert note.startswith("aero_drag kept by the form test at its fitted size")


def test_a_drag_the_residual_does_not_hold_is_rejected_at_its_size():
    """No drag in the truth: taking 0.36 v^2 off adds it to the residual; 1 + brake leaves its
    variance about the runs' means, 0.36^2 var(v^2) = 0.13 x 208 = 27 N^2 against the noise's
    20 N^2, so the RSS grows about 2.3-fold over 1 200 white samples: delta BIC ~ 1 000."""
    law = law_beside_another_fault(drag_coef=0.0)
    assert law.fixed_force_gap({"v^2": -0.36}) == pytest.approx(1200 * math.log(2.3), rel=0.15)
    detail = evidence_with(law).form_conflict("aero_drag", drag_result(0.6))
    assert detail is not None and "at its fitted size" in detail


def test_the_viscous_force_rejects_the_drag_fitted_to_it_at_its_size():
    """The viscous truth-only force's drag area (0.95 m^2, session 6): -0.57 v^2 taken off the
    -3 v residual leaves v^2's part that v cannot fit, 1/16 of its mean square (module
    docstring): 0.57^2 x E[v^4] / 16, several N^2 against the noise's 20 N^2."""
    law = law_of(lambda v: -3.0 * v)
    assert law.fixed_force_gap({"v^2": -0.5 * 1.2 * 0.95}) > 10.0
    assert evidence_with(law).form_conflict("aero_drag", drag_result(0.95)) is not None
