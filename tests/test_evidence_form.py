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
