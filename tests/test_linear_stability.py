"""Linear stability of z-invariant states (:mod:`feseg.analysis.linear_stability`) against exact
growth rates, a dense eigen-solve, and the granular light- and heavy-near-base columns.

Exact cases (Newtonian mixtures through the same closures and weak form):

* Ramberg (1968): two-layer Stokes Rayleigh-Taylor between no-slip walls; the van Keken et al.
  (1997) box, h_1 = 0.8 over h_2 = 0.2, lambda = 2 x 0.9142: gamma = 0.010940 (case 1a, equal
  viscosities) and 0.047055 (1b, eta_bottom / eta_top = 0.1), in units Delta rho g h / eta_top.
* Chandrasekhar (1961, ch. X): inertial viscous RT between no-slip walls a distance 1 apart,
  rho = 1 below 3, g = 1, equal mu; the root of the dispersion relation,
  :func:`feseg.reference.rt_theory.chandrasekhar_growth_rate`, at mu = 0.01, k = pi is n = 1.024601
  and at mu = 0.1, k = 2 pi n = 0.603311. The function itself is checked against its inviscid
  (mu -> 0) and Stokes (mu -> infinity, Ramberg) limits and against the plain 8 x 8
  determinant of the interface and wall conditions.
"""

from __future__ import annotations

import math

from mpi4py import MPI

import numpy as np
import pytest
from dolfinx import mesh
from helpers import BINARY

from feseg.analysis.linear_stability import FourierStability
from feseg.analysis.stability_scan import refine_maximum, scan
from feseg.params import load_config
from feseg.physics.mixture import NewtonianMixture
from feseg.reference.rt_theory import chandrasekhar_growth_rate, ramberg_growth_rate

RHO = 6.0 / math.pi  # feseg's density of a species of mass ratio 1 (d = 1)


def two_fluids(n: int, interface: float, ratio: float, viscosities: list[float],
               tag: str) -> FourierStability:
    """Light fluid (mass 1) below ``interface``, heavy (mass ``ratio``) above, on n cells of
    [0, 1]; the base at rest with the interface on a node."""
    cfg = load_config({"mixture": {"names": ["light", "heavy"], "density_ratios": [1.0, ratio],
                                   "composition": [interface, 1.0 - interface]},
                       "chute": {"h_min": 1.0}})
    msh = mesh.create_interval(MPI.COMM_SELF, n, [0.0, 1.0])
    phys = lambda m, c, ax: NewtonianMixture(m, c, ax, viscosities=viscosities)
    st = FourierStability(cfg, msh, physics=phys, prefix=f"lsa_{tag}{n}_")
    st.set_base(lambda x: 0 * x[0], lambda x: 0 * x[0],
                lambda x: (x[0] < interface) + 0.5 * np.isclose(x[0], interface))
    return st


def test_ramberg_van_keken_1a_and_1b():
    """Stokes limit: eta = 1 and Delta rho = 0.01 rho make the inertia rho gamma L^2 / eta
    ~ 4e-4. Measured: 1a -1.7e-5 relative on 100 cells; 1b -1.42e-3, -4.3e-4 on 100, 200
    (the viscosity jump, averaged over the interface cells, converges at first order or better).
    """
    lam = 2 * 0.9142
    drho = RHO * 0.01
    st = two_fluids(100, 0.2, 1.01, [1.0], "r1a")
    g1a = st.growth_rates(lam, target=0.05 * drho)[0].sigma.real / drho
    exact = ramberg_growth_rate(0.8, 0.2, lam, 1.0, 1.0, 1.0)
    assert exact == pytest.approx(0.010940, abs=5e-7)
    assert abs(g1a / exact - 1) < 1e-4, g1a
    errs = []
    for n in (100, 200):
        st = two_fluids(n, 0.2, 1.01, [0.1, 1.0], "r1b")
        g = st.growth_rates(lam, target=0.2 * drho)[0].sigma.real / drho
        errs.append(abs(g / ramberg_growth_rate(0.8, 0.2, lam, 1.0, 0.1, 1.0) - 1))
    assert errs[1] < 1e-3 and errs[0] / errs[1] > 1.9, errs


@pytest.mark.parametrize("mu, k, quoted", [(0.01, math.pi, 1.024601),
                                           (0.1, 2 * math.pi, 0.603311)])
def test_chandrasekhar_inertial_viscous_rt_between_walls(mu, k, quoted):
    """rho = 1 below 3 (times RHO, and mu times RHO: the same nu), walls at 0 and 1, the
    interface at 0.5. Measured at mu = 0.01, k = pi on 64 / 128 cells: -1.2e-4 / -1.5e-5;
    at mu = 0.1, k = 2 pi on 128: -9.0e-6.
    ``quoted`` is the root as docs/instability-2d.md gives it, to 6 decimals."""
    exact = chandrasekhar_growth_rate(k, 1.0, 3.0, mu, mu, 0.5, 0.5)
    assert exact == pytest.approx(quoted, abs=5e-7)
    st = two_fluids(128, 0.5, 3.0, [mu * RHO], f"ch{int(1 / mu)}_")
    modes = st.growth_rates(2 * math.pi / k, target=3.0)
    # the cos/sin pair: the eigenvalue is double, and real
    assert modes[0].sigma.real == pytest.approx(modes[1].sigma.real, rel=1e-8)
    assert abs(modes[0].sigma.imag) < 1e-8
    assert abs(modes[0].sigma.real / exact - 1) < 1e-4, modes[0].sigma


def test_chandrasekhar_growth_rate_inviscid_limit():
    """mu -> 0: n rises to the inviscid n_0 from below, the deficit 1 - n / n_0 falling as
    sqrt(mu) (the interface's viscous boundary layer). Measured for the test's column (k = pi):
    3.695e-3, 1.163e-3, 3.673e-4 at mu = 1e-5, 1e-6, 1e-7, ratios 3.177 and 3.167 against
    sqrt(10) = 3.162."""
    k = math.pi
    n0 = math.sqrt(k * 2.0 / (1.0 / math.tanh(k / 2) + 3.0 / math.tanh(k / 2)))
    deficit = [1 - chandrasekhar_growth_rate(k, 1.0, 3.0, mu, mu, 0.5, 0.5) / n0
               for mu in (1e-5, 1e-6, 1e-7)]
    assert 0 < deficit[2] < deficit[1] < deficit[0], deficit
    assert deficit[2] < 5e-4, deficit
    assert deficit[0] / deficit[1] == pytest.approx(math.sqrt(10), rel=0.01), deficit
    assert deficit[1] / deficit[2] == pytest.approx(math.sqrt(10), rel=0.01), deficit


def test_chandrasekhar_growth_rate_stokes_limit():
    """mu -> infinity: n approaches the inertia-free rate of :func:`ramberg_growth_rate`
    (dimensional: heights, wavelength, viscosities and (rho_u - rho_l) g as given), the
    relative gap shrinking as mu^-2 (inertia rho n h^2 / mu ~ mu^-2). Measured, equal mu,
    k = pi: -3.18e-5, -3.18e-7 at mu = 10, 100; the van Keken 1b box (upper 0.8, lower 0.2,
    eta_lower / eta_upper = 0.1, Delta rho = 0.01) at eta_upper = 100: -2.3e-9."""
    gaps = [chandrasekhar_growth_rate(math.pi, 1.0, 3.0, mu, mu, 0.5, 0.5)
            / ramberg_growth_rate(0.5, 0.5, 2.0, mu, mu, 2.0) - 1 for mu in (10.0, 100.0)]
    assert -1e-6 < gaps[1] < 0 and gaps[0] / gaps[1] == pytest.approx(100, rel=0.01), gaps
    lam = 2 * 0.9142
    n = chandrasekhar_growth_rate(2 * math.pi / lam, 1.0, 1.01, 10.0, 100.0, 0.2, 0.8)
    assert n == pytest.approx(ramberg_growth_rate(0.8, 0.2, lam, 100.0, 10.0, 0.01), rel=1e-7)
    with pytest.raises(ValueError, match="no root"):  # n / n_0 ~ 5e-15: below the scan
        chandrasekhar_growth_rate(math.pi, 1.0, 3.0, 1e13, 1e13, 0.5, 0.5)


def _plain_determinant(n, k, rho, mu, h_l, h_u, g=1.0):
    """The 8 x 8 determinant of the wall and interface conditions in the raw basis cosh kz,
    sinh kz, cosh qz, sinh qz, z from the interface (fine for moderate q h)."""
    def rows(j, z):
        q = math.sqrt(k * k + n * rho[j] / mu[j])
        return np.array([[p**m * (math.cosh(p * z) if (m + i) % 2 == 0 else math.sinh(p * z))
                          for p in (k, q) for i in (0, 1)] for m in range(4)])
    M = np.zeros((8, 8))
    M[0:2, :4], M[2:4, 4:] = rows(0, -h_l)[:2], rows(1, h_u)[:2]
    for j, sl, sign in ((0, slice(0, 4), -1.0), (1, slice(4, 8), 1.0)):
        w, dw, d2w, d3w = rows(j, 0.0)
        dp = (mu[j] * (d3w - k * k * dw) - rho[j] * n * dw) / k**2
        M[4:, sl] = sign * np.array([w, dw, mu[j] * (d2w + k * k * w), dp - 2 * mu[j] * dw])
    M[7, :4] += g * (rho[1] - rho[0]) / n * M[4, :4]  # - (g / n) Delta rho w, w below
    return np.linalg.det(M)


def test_chandrasekhar_growth_rate_solves_the_plain_determinant():
    """The 4 x 4 of the wall-satisfying solutions (both of its evaluations of them) has the
    roots of the plain 8 x 8 determinant: unequal densities, viscosities and depths."""
    from scipy.optimize import brentq

    for k, rho, mu, h_l, h_u in ((2.0, (1.0, 2.5), (0.02, 0.05), 0.3, 0.7),
                                 (4.0, (0.5, 1.0), (0.05, 0.01), 0.6, 0.4)):
        n = chandrasekhar_growth_rate(k, *rho, *mu, h_l, h_u)
        root = brentq(_plain_determinant, 0.99 * n, 1.01 * n, args=(k, rho, mu, h_l, h_u))
        assert n == pytest.approx(root, rel=1e-10)


def _granular(initial: str):
    return load_config({"mixture": {**BINARY, "initial": initial},
                        "numerics": {"cells": 24}, "output": {"progress_every_s": 0.0}})


def test_rightmost_eigenvalue_matches_a_dense_solve():
    """The shift-and-invert search returns the eigenvalue of largest real part of the full
    (dense, scipy) generalised problem -A x = sigma M x of the granular LNB column at t = 100,
    at wavelengths below, near and above the most unstable one (a search that followed the
    previous wavelength's answer once returned a slower mode here)."""
    from scipy.linalg import eig

    lams = [10.0, 20.0, 40.0, 80.0]
    res = scan(_granular("light-near-base"), [100.0], lams, progress=False)
    st = res.stability
    for j, lam in enumerate(lams):
        st.assemble(lam)
        A, M = (m.copy().convert("dense").getDenseArray() for m in (st.A, st.M))
        w = eig(-A, M, right=False)
        w = w[np.isfinite(w) & (np.abs(w) < 1e3)]  # the singular M's infinite eigenvalues
        assert np.max(w.real) == pytest.approx(res.sigma[0, j], rel=1e-7, abs=1e-12), lam
    assert res.sigma[0, 1] > 0


def test_light_near_base_is_unstable_and_heavy_near_base_stable():
    """Heavy over light grows at every wavelength 10-80 d once the flow is established, with a
    maximum inside the scan; heavy below light decays at every wavelength (the cross-section runs
    of tests/test_cross_section.py show the same growth and decay)."""
    lams = np.geomspace(10.0, 80.0, 7)
    lnb = scan(_granular("light-near-base"), [100.0], lams, progress=False)
    hnb = scan(_granular("heavy-near-base"), [100.0], lams, progress=False)
    assert np.all(lnb.sigma[0] > 0), lnb.sigma
    assert np.all(hnb.sigma[0] < 0), hnb.sigma
    lm, sm = lnb.lam_max[0], lnb.sigma_max[0]
    assert lams[0] < lm < lams[-1] and sm >= lnb.sigma[0].max()
    # the unstable mode displaces the interface: its f_light part peaks at mid-depth
    st = lnb.stability
    mode = st.growth_rates(lams[3], target=0.5)[0]
    c, s = st.species_part(mode)
    amp = np.hypot(c, s)
    V, _ = st.V.sub(2).collapse()
    y = V.tabulate_dof_coordinates()[:, 0]
    assert amp.size == y.size and 0.3 < y[np.argmax(amp)] / y.max() < 0.7


def test_growth_rate_of_a_base_time_does_not_depend_on_the_other_times():
    """Each base state is analysed on its own run's mesh at its own h(t): scanning t = 50 and
    100 gives at t = 100 what scanning t = 100 alone gives (an operator kept on the first run's
    mesh had the first h, and sigma(20 d) at t = 200 was 1.3 % off)."""
    both = scan(_granular("light-near-base"), [50.0, 100.0], [20.0], progress=False)
    alone = scan(_granular("light-near-base"), [100.0], [20.0], progress=False)
    assert both.heights[1] == pytest.approx(alone.heights[0], rel=1e-12)
    assert both.sigma[1, 0] == pytest.approx(alone.sigma[0, 0], rel=1e-9)
    assert both.heights[0] < both.heights[1]  # the layer dilates as the flow develops


def test_refine_maximum_of_a_parabola_in_log_wavelength():
    """A parabola in ln(lambda) is recovered exactly from a coarse grid."""
    lams = np.geomspace(5, 100, 9)
    sig = 0.04 - 0.01 * (np.log(lams) - np.log(37.0)) ** 2
    lm, sm = refine_maximum(lams, sig)
    assert lm == pytest.approx(37.0, rel=1e-10) and sm == pytest.approx(0.04, rel=1e-12)


def test_stability_cli_writes_the_dispersion_files(tmp_path):
    """`feseg stability CONFIG --times ...` writes dispersion.csv, most_unstable.csv and the
    PNG, and its numbers are those of :func:`scan`; bad input exits 2 naming the option."""
    from feseg.cli import main
    from feseg.io.output import read_csv

    cfg = tmp_path / "lnb.toml"
    cfg.write_text('[mixture]\nnames = ["light", "heavy"]\ndensity_ratios = [1.0, 2.0]\n'
                   'composition = [0.5, 0.5]\ninitial = "light-near-base"\n'
                   '[numerics]\ncells = 24\n')
    out = tmp_path / "out"
    assert main(["stability", str(cfg), "--times", "100", "--wavelengths", "20,40",
                 "--out", str(out)]) == 0
    disp = read_csv(out / "dispersion.csv")
    ref = scan(_granular("light-near-base"), [100.0], [20.0, 40.0], progress=False)
    assert np.allclose(disp["sigma"], ref.sigma[0], rtol=1e-8)
    assert np.allclose(disp["k"], 2 * np.pi / np.array([20.0, 40.0]))
    best = read_csv(out / "most_unstable.csv")
    assert best["sigma_max"][0] == pytest.approx(ref.sigma[0].max(), rel=1e-9)  # 10 digits
    assert (out / "dispersion.png").stat().st_size > 0 and (out / "base").is_dir()
    assert main(["stability", str(cfg), "--times", "-5"]) == 2
    assert main(["stability", str(cfg), "--times", "50", "--wavelengths", "0,10"]) == 2
