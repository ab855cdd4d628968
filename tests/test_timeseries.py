"""feseg.io.timeseries: the crossing of two diagnostics series and an e-folding rate, on series
whose answers are exact."""

import math

import numpy as np
import pytest

from feseg.io.timeseries import crossing, e_folding_rate


def test_crossing_of_two_lines_and_none():
    """Lines 7 + 0.02 t and 19 - 0.02 t meet at t = 300 (linear interpolation is exact); a
    pair that never changes sign from - to + gives inf, and so does one crossing downward."""
    t = np.arange(0.0, 501.0, 7.0)
    assert crossing(t, 7.0 + 0.02 * t, 19.0 - 0.02 * t) == pytest.approx(300.0, rel=1e-12)
    assert crossing(t, 1.0 + 0 * t, 0 * t) == math.inf
    assert crossing(t, 19.0 - 0.02 * t, 7.0 + 0.02 * t) == math.inf


def test_e_folding_rate_is_exact_for_an_exponential():
    """e = 3 e^{0.045 t} gives 0.045 over any window; zeros are left out; fewer than two
    points give nan."""
    t = np.linspace(0.0, 500.0, 51)
    e = 3.0 * np.exp(0.045 * t)
    assert e_folding_rate(t, e, 50.0, 150.0) == pytest.approx(0.045, rel=1e-12)
    e[10] = 0.0
    assert e_folding_rate(t, e, 50.0, 150.0) == pytest.approx(0.045, rel=1e-12)
    assert math.isnan(e_folding_rate(t, e, 101.0, 105.0))
