"""The Student-t discrepancy cell of the likelihood (diagnosis/likelihood.t_cell_j): its
profiled scale and one sample's bounded share, against hand calculations."""

import math

import numpy as np
import pytest

from scooter_drake.diagnosis.likelihood import _cell_j, t_cell_j

NU = 4.0


def test_equal_magnitudes_profile_the_scale_to_that_magnitude():
    # |z| = c everywhere: the fixed point s^2 = (nu + 1) c^2 / (nu + c^2 / s^2) is s^2 = c^2,
    # so J = n (nu + 1) ln(1 + 1 / nu) + n ln c^2
    z = np.array([3.0, -3.0] * 50)
    expected = 100 * (NU + 1) * math.log(1 + 1 / NU) + 100 * math.log(9.0)
    assert t_cell_j(z, NU) == pytest.approx(expected, rel=1e-9)


def test_a_cell_below_the_noise_keeps_the_noise_as_its_scale():
    z = np.full(40, 0.5)  # s^2 would be 0.25: held at the sensor noise, 1
    assert t_cell_j(z, NU) == pytest.approx(40 * (NU + 1) * math.log1p(0.25 / NU), rel=1e-12)


def test_one_outlier_adds_at_most_its_own_bounded_share():
    # 400 samples of +/-1: s^2 = 1 (s^2 nu + 1 = nu + 1), J = 400 (nu + 1) ln(1.25). One more
    # sample of z = 1000 adds at most (nu + 1) ln(1 + 1e6 / nu) = 62.1 (J at s = 1 bounds the
    # profiled minimum); the Gaussian cell adds 401 ln((400 + 1e6) / 401) - 0 = 3137
    base = np.array([1.0, -1.0] * 200)
    with_outlier = np.append(base, 1000.0)
    assert t_cell_j(base, NU) == pytest.approx(400 * (NU + 1) * math.log(1.25), rel=1e-9)
    added = t_cell_j(with_outlier, NU) - t_cell_j(base, NU)
    assert 0.0 < added <= (NU + 1) * math.log1p(1e6 / NU) + 1e-9
    gaussian = _cell_j(with_outlier, None) - _cell_j(base, None)
    assert gaussian == pytest.approx(401 * math.log((400 + 1e6) / 401), rel=1e-9)


def test_cells_are_profiled_one_by_one():
    z = np.array([3.0, -3.0] * 10 + [1.0, -1.0] * 10)
    labels = np.array(["braking"] * 20 + ["lock"] * 20, dtype=object)
    expected = t_cell_j(z[:20], NU) + t_cell_j(z[20:], NU)
    assert _cell_j(z, labels, NU) == pytest.approx(expected, rel=1e-12)
    assert _cell_j(z, labels, NU) != pytest.approx(t_cell_j(z, NU), rel=1e-3)
