"""Monodisperse flow: the steady Bagnold state and the plug acceleration at t = 0+.

Steady uniform flow has a uniform inertial number I_theta solving
mu(I) = tan(theta) / (1 - a(I) tan(theta)), phi = phi_max - beta I_theta, h = h_min phi_max / phi,
and v(y) = (2/3) I_theta sqrt(phi g cos(theta) (1 - a tan(theta))) [h^1.5 - (h - y)^1.5].
"""

import math

import numpy as np
import pytest
from helpers import run

from feseg.params import DEFAULTS
from feseg.reference import analytic


def _steady(mono, cells, degree, theta_deg=25.0):
    # a steady state by backward Euler with a huge step from the Bagnold guess
    return run(mono, chute__theta_deg=theta_deg, numerics__cells=cells,
               numerics__degree=degree, numerics__integrator="bdf1", numerics__adaptive=False,
               numerics__dt=1e5, numerics__t_end=5e5, output__every=1e5,
               output__xdmf_every=1e6, mixture__initial_velocity="rest",
               prefix=f"bagnold_{cells}_{degree}_")


def _exact(theta_deg, y):
    rh = DEFAULTS["rheology"]
    th = math.radians(theta_deg)
    I = analytic.steady_inertial_number(th, rh["mu_s"], rh["mu_m"], rh["I0"])
    phi = rh["phi_max"] - rh["beta"] * I
    a = (0.35 - 0.27 * I) / 3
    h = 24.0 * rh["phi_max"] / phi
    return I, phi, h, analytic.bagnold_velocity(y * h, h, th, 1.0, phi, I, a)


@pytest.mark.parametrize("theta_deg", [25.0, 29.0])
def test_steady_state_matches_bagnold(mono, theta_deg):
    res = _steady(mono, 40, 2, theta_deg)
    prof = res.model.profiles(res.model.w.x.array)
    xi = prof["y"] / res.model.h
    I, phi, h, v = _exact(theta_deg, xi)
    # h comes from mean(phi), which the under-resolved top cell (gdot ~ sqrt(h - y)) perturbs
    assert res.model.h == pytest.approx(h, rel=3e-4)
    inner = (xi > 0.05) & (xi < 0.75)  # away from the sqrt(h - y) surface layer
    np.testing.assert_allclose(prof["I"][inner], I, rtol=2e-3)
    np.testing.assert_allclose(prof["phi"][inner], phi, rtol=1e-4)
    assert np.max(np.abs(prof["v_x"] - v)) / v.max() < 2e-3
    # Bagnold surface velocity of the paper's model: 10.22 (25 deg), 24.36 (29 deg) for h = 24
    us = {25.0: 10.22, 29.0: 24.36}[theta_deg] * (h / 24.0) ** 1.5
    assert prof["v_x"][-1] == pytest.approx(us, rel=2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("degree", [1, 2])
def test_bagnold_converges_under_refinement(mono, degree):
    """L2 error of v(y) against the closed form, cells 10..80.

    Expected rate: 1. In the top cell gdot ~ sqrt(h - y) and P ~ (h - y) are both
    under-resolved, so I = gdot / sqrt(P / rho) and hence phi(I) are O(1) wrong over a
    length O(dy): the weight of the layer, P below it, and v ~ sqrt(P) carry an O(dy) error
    (measured: the relative P error is uniform in depth and halves with dy).
    """
    errs, sizes = [], [10, 20, 40, 80]
    for n in sizes:
        res = _steady(mono, n, degree)
        prof = res.model.profiles(res.model.w.x.array)
        _, _, _, v = _exact(25.0, prof["y"] / res.model.h)
        errs.append(np.sqrt(np.trapezoid((prof["v_x"] - v) ** 2, prof["y"])) / v.max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print(f"degree {degree}: L2 errors {errs}, rates {rates}")
    assert np.all(np.diff(errs) < 0)
    assert 0.9 < rates[-1] < 1.5, rates
    assert errs[-1] < {1: 5e-4, 2: 1e-4}[degree]


def test_plug_acceleration(mono):
    """Away from the base the layer starts as a rigid plug: dv/dt = sin - mu_s cos (1 - a0 tan).

    The plug is rigid only as the shear-rate regularisation eps -> 0 (tau = mu P needs
    gdot >> eps), so eps = 1e-6 here; with eps = 1e-4 the plug shears and its
    surface runs ahead of the rigid-plug value by ~9 % at t = 1.
    """
    res = run(mono, rheology__shear_rate_eps=1e-6, numerics__t_end=1.0,
              numerics__adaptive=False, numerics__dt=0.01,
              numerics__integrator="bdf2", numerics__cells=60, output__every=0.5,
              prefix="plug_")
    th = math.radians(25.0)
    acc = analytic.plug_acceleration(th, DEFAULTS["rheology"]["mu_s"], 0.35 / 3)
    assert acc == pytest.approx(0.1080, abs=1e-4)
    prof = res.model.profiles(res.model.w.x.array)
    upper = prof["y"] > 8.0  # outside the basal shear layer at t = 1
    np.testing.assert_allclose(prof["v_x"][upper], acc * 1.0, rtol=5e-3)
