"""The numpy Savitzky-Golay filter: exact on polynomials and equal to scipy's savgol_filter (mode='interp')."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from groundstation.ingest.savgol import savgol


@pytest.mark.parametrize(
    ("window", "order", "deriv"), [(5, 2, 0), (5, 2, 1), (7, 3, 2), (25, 2, 0), (25, 2, 1), (9, 4, 3)]
)
def test_equals_scipy_on_noise(window, order, deriv):
    x = np.random.default_rng(window + order).normal(size=(120, 3))
    expected = savgol_filter(x, window, order, deriv=deriv, delta=0.02, axis=0, mode="interp")
    np.testing.assert_allclose(savgol(x, window, order, deriv, delta=0.02), expected, rtol=1e-9, atol=1e-9)


def test_a_polynomial_of_the_filter_order_is_reproduced_with_its_derivatives_everywhere():
    t = np.arange(40) * 0.05
    x = 1.0 - 2.0 * t + 0.7 * t**2
    np.testing.assert_allclose(savgol(x, 7, 2), x, atol=1e-12)
    np.testing.assert_allclose(savgol(x, 7, 2, deriv=1, delta=0.05), -2.0 + 1.4 * t, atol=1e-10)
    np.testing.assert_allclose(savgol(x, 7, 2, deriv=2, delta=0.05), 1.4, atol=1e-8)


def test_bad_windows_are_refused():
    for window, order in [(4, 2), (5, 5), (101, 2)]:
        with pytest.raises(ValueError, match="odd window"):
            savgol(np.zeros(50), window, order)
