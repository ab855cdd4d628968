"""The van Keken et al. (1997) Rayleigh-Taylor benchmark, case 1a, through the cross-section
model with constant-viscosity closures (``benchmarks/van_keken.py``, docs/model-2d.md
*Verification: van Keken*).

Box 0.9142 x 1, free-slip walls, no slip top and bottom, light fluid (0.2 thick) below heavy,
interface 0.2 + 0.02 cos(pi z / 0.9142), equal viscosities, delta rho g h / eta = 1; the
composition is advected without diffusion (SUPG). Published: the exact infinitesimal-amplitude
growth rate (Ramberg 1968) gamma = 0.010940; the first v_rms peak 0.00309 at t = 208.99 (van
Keken et al. 1997; the codes spread over about +-3 %).
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the benchmarks package lives next to tests/
    sys.path.insert(0, str(ROOT))

from benchmarks import van_keken as vk  # noqa: E402

#: the coarsest mesh that puts gamma and the first peak (time and value) within 3 %: 16^2 puts
#: the peak at t = 218.0 (+4.3 %)
CELLS = 24


def test_ramberg_rates_are_the_published_exact_ones():
    """The two-layer Stokes formula in the benchmark gives the exact rates quoted in the
    literature (1a: 0.01094019 in fieldstone) for the three viscosity ratios."""
    assert vk.ramberg_growth_rate(1.0) == pytest.approx(0.01094019, rel=1e-6)
    for case, lam in vk.CASES.items():
        assert vk.ramberg_growth_rate(lam) == pytest.approx(vk.GAMMA_EXACT[case], rel=1e-4)


def test_analyse_recovers_a_known_series():
    """gamma_fit, t_peak and the peak value of a synthetic v(t) = v0 exp(g t - c t^2), whose
    initial rate is g and whose maximum is at g / (2c)."""
    import numpy as np

    g, c, v0 = 0.011, 0.011 / (2 * 210.0), 1.8e-4
    t = np.arange(0.0, 260.0, 0.5)
    v = v0 * np.exp(g * t - c * t**2)
    a = vk.analyse(t, v)
    assert a["gamma_fit"] == pytest.approx(g, rel=1e-9)
    assert a["v0"] == pytest.approx(v0, rel=1e-9)
    assert a["t_peak"] == pytest.approx(210.0, abs=1e-3)
    assert a["vrms_peak"] == pytest.approx(v0 * np.exp(g * 105.0), rel=1e-6)


@pytest.mark.slow
def test_case_1a_growth_rate_and_first_peak():
    """gamma (d ln v_rms / dt at t = 0), the time and the value of the first v_rms peak within
    3 % of the published numbers, on 24^2 Q2 cells (the issue's test). Measured there (the
    benchmark, benchmarks/results/van_keken.md): gamma -0.36 %, peak value +0.36 %, both held
    to 1 % here; t_peak +2.44 %, which converges from above (+4.33, +2.44, +1.08, +0.07 % on
    16^2 to 64^2), so it is held to (0, 3 %)."""
    row = vk.run_case("1a", CELLS, comm=MPI.COMM_SELF, t_end=230.0)
    assert row["status"] == "ok", row["status"]
    assert row["gamma_fit"] == pytest.approx(0.010940, rel=0.01)
    assert 0.0 < row["t_peak"] / 208.99 - 1.0 < 0.03, row["t_peak"]
    assert row["vrms_peak"] == pytest.approx(0.00309, rel=0.01)
    # the mixture's inventory is kept (the transport is conservative)
    assert row["mass_drift"] < 1e-10
