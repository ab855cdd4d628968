"""The exact zero-flux steady state of a binary mixture.

Zero flux, f v_H = D df/dy, with 1/eta = gdot / (mu P_s) and steady mu P = g sin(theta) M,
M(y) = int_y^h rho_b, gives (feseg.reference.analytic.steady_segregation, times P / P_s for the
segregation pressure floor)

    df/dy = -Delta_rho f (1 - f) / (6 c b tan(theta) M) * P / P_s,   P = (1 - a tan) g cos M.

g, d and mu(I) drop out. With the floor the right side stays finite at the surface, so the
profile is found by integrating in M from the surface (f = f_top) and shooting f_top until the
layer has its thickness h; without it (P_s = P) it is the implicit solution
ln f - R ln(1 - f) = kappa ln M + C0 of :func:`feseg.reference.analytic.steady_segregation_binary`.
"""

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
from helpers import run

from feseg.params import DEFAULTS
from feseg.reference import analytic

R, C, B, THETA = 2.0, 3.0, 0.041, math.radians(25.0)


def floored_exact(h, fbar, phi, a, floor):
    """f(y) of the floored model on a fine grid: returns (y, f)."""
    rho_l, rho_h = 6 / math.pi, 6 / math.pi * R
    drho, k = rho_h - rho_l, (1 - a * math.tan(THETA)) * math.cos(THETA)
    m_total = phi * h * (rho_l + drho * fbar)

    def rhs(M, z):
        f, _ = z
        P = k * M
        Ps = (P**4 + floor**4) ** 0.25
        rho = rho_l + drho * f
        dfdM = drho * f * (1 - f) * (P / Ps) / (6 * C * B * math.tan(THETA) * phi * rho * M) \
            if M > 0 else drho * f * (1 - f) * k / (6 * C * B * math.tan(THETA) * phi * rho * floor)
        return [dfdM, 1.0 / (phi * rho)]  # (df/dM, d(depth)/dM)

    def depth(ftop, dense=False):
        s = scipy.integrate.solve_ivp(rhs, (0, m_total), [ftop, 0.0], rtol=1e-11, atol=1e-13,
                                      dense_output=dense)
        return s if dense else s.y[1, -1] - h

    ftop = scipy.optimize.brentq(depth, 1e-12, fbar, xtol=1e-14)
    s = depth(ftop, dense=True)
    M = np.linspace(0, m_total, 4001)
    f, d = s.sol(M)
    return (h - d)[::-1], f[::-1]


@pytest.fixture(scope="module")
def steady_runs():
    base = {"mixture": {"names": ["light", "heavy"], "density_ratios": [1.0, R],
                        "composition": [0.5, 0.5]}, "output": {"progress_every_s": 0.0}}
    out = {}  # on COMM_WORLD: under mpiexec -n 2 the same runs are made in parallel
    for n in (25, 50, 100):
        out[n] = run(base, numerics__cells=n, numerics__t_end=40000.0, output__every=1000.0,
                     output__profile_times=[], output__xdmf_every=1e5, prefix=f"steady{n}_")
    return out


@pytest.mark.mpi
def test_steady_profile_converges_to_exact(steady_runs):
    """max |f_H - exact| and |y_com,H - exact| against the floored model's own exact state
    (the model's pressure floor) on 25, 50, 100 P2 cells: measured 7.5e-5, 3.5e-5, 1.7e-5 and
    2.9e-4, 1.4e-4, 7.1e-5 d, both first order (the automatic floor is the weight of the top
    cell, so the exact state it is compared with changes with the mesh, and the surface layer
    where 1/eta ~ (h - y)^(-1/2) limits P2 to first order). Bounds: about twice the measured
    errors, and a rate between 0.9 and 1.3."""
    rh = DEFAULTS["rheology"]
    I = analytic.steady_inertial_number(THETA, rh["mu_s"], rh["mu_m"], rh["I0"])
    phi, a = rh["phi_max"] - rh["beta"] * I, (0.35 - 0.27 * I) / 3
    errs = []
    for res in steady_runs.values():
        model = res.model
        prof = model.profiles(model.w.x.array)  # collective: the gathered profile on rank 0
        prof = model.comm.bcast(prof, root=0)
        f_heavy, y = prof["f_heavy"], prof["y"]
        ye, fe = floored_exact(model.h, 0.5, phi, a, model.pressure_floor)
        err = np.max(np.abs(f_heavy - np.interp(y, ye, fe)))
        ycom_e = np.trapezoid(ye * fe, ye) / np.trapezoid(fe, ye)
        errs.append((err, abs(res.rows[-1]["ycom_heavy"] - ycom_e)))
    errs = np.array(errs)
    print("max |f - f_exact|, |ycom_H - exact|:", errs)
    assert np.all(np.diff(errs, axis=0) < 0)
    assert errs[-1, 0] < 4e-5
    assert errs[-1, 1] < 1.5e-4  # in d
    rates = np.log2(errs[-2] / errs[-1])
    assert np.all((0.9 < rates) & (rates < 1.3)), rates


@pytest.mark.mpi
def test_floor_changes_centre_of_mass_little(steady_runs):
    """Against the floor-free closed form (feseg.reference.analytic: y_cm,H / h = 0.287 at c = 3).

    The automatic floor shrinks with the top cell, so the error must fall under refinement:
    |y_com,H/h - exact| = 1.5e-5, 4.0e-6, 2.7e-6 on 25, 50, 100 cells (docs/numerics-1d.md);
    bounded by about twice the 100-cell value. The light and heavy centres of mass of a 50/50
    mixture sum to h (measured: to -1.5e-5 relative on 100 cells; bounded by twice that).
    """
    res = steady_runs[100]
    h = res.model.h
    rh = DEFAULTS["rheology"]
    I = analytic.steady_inertial_number(THETA, rh["mu_s"], rh["mu_m"], rh["I0"])
    phi = rh["phi_max"] - rh["beta"] * I
    y = np.linspace(0, h, 20001)
    f = analytic.steady_segregation_binary(y, h, 0.5, R, C, B, phi, THETA)
    ycom = analytic.centre_of_mass(y, f)  # 0.287 h: tests/test_analytic.py checks it
    errs = [abs(r.rows[-1]["ycom_heavy"] / r.model.h - ycom / h) for r in steady_runs.values()]
    print("|ycom_H/h - exact|, floor-free:", errs)
    assert np.all(np.diff(errs) < 0)
    assert errs[-1] < 6e-6
    # light and heavy centres of mass mirror each other for a 50/50 mixture
    ysum = res.rows[-1]["ycom_light"] + res.rows[-1]["ycom_heavy"]
    assert ysum == pytest.approx(h, rel=3e-5)
