"""Tests of feseg.reference.analytic against published and independently derived numbers: steady
chute flow and start-up of the paper's model (Kumawat, Sahu & Tripathi, arXiv:2407.13412, §3), its
exact steady segregation state, and Gray & Chugunov (2006, J. Fluid Mech. 569) (see
feseg/reference/analytic.py).

Tolerances follow the digits quoted: a number given with k decimals is checked to 0.51 * 10^-k.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from feseg.reference import analytic

DEG = math.pi / 180.0
MU_S, MU_M, I0 = math.tan(20.16 * DEG), math.tan(37.65 * DEG), 0.434  # seed paper, table 1
PHI_MAX, BETA, B = 0.59, 0.16, 0.041
H = 24.0


def close(value: float, decimals: int) -> pytest.approx:
    """Match ``value`` as printed with ``decimals`` decimals."""
    return pytest.approx(value, abs=0.51 * 10.0**-decimals)


def seed_state(theta_deg: float) -> tuple[float, float, float]:
    """(I_theta, a(I_theta), phi) of steady seed-model flow."""
    I_th = analytic.steady_inertial_number(theta_deg * DEG, MU_S, MU_M, I0)
    return I_th, float(analytic.anisotropy(I_th)), PHI_MAX - BETA * I_th


def graded_gauss(h: float, n_uniform: int = 24, y0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Composite 16-point Gauss rule on [y0, h], geometrically graded towards y = h.

    Near the surface f ~ (h - y)^kappa (non-integer kappa), so the top is refined down to 1e-18 h.
    """
    x, w = np.polynomial.legendre.leggauss(16)
    top = h - (h - y0) * 0.5 ** np.arange(60, -1, -1)
    edges = np.unique(np.concatenate([np.linspace(y0, h, n_uniform + 1), top]))
    mid, half = 0.5 * (edges[:-1] + edges[1:]), 0.5 * np.diff(edges)
    return (mid[:, None] + half[:, None] * x).ravel(), (half[:, None] * w).ravel()


# --------------------------------------------------------------------------------------------
# Rheology (§2)
# --------------------------------------------------------------------------------------------


def test_jfp_friction_limits():
    mu = analytic.jfp_friction(np.array([0.0, I0, 1e12]), MU_S, MU_M, I0)
    np.testing.assert_allclose(mu, [MU_S, 0.5 * (MU_S + MU_M), MU_M], rtol=1e-10)


def test_anisotropy_kinds():
    I_th = np.array([0.0, 1.0])
    np.testing.assert_allclose(analytic.anisotropy(I_th), [0.35 / 3, 0.08 / 3], rtol=1e-14)
    np.testing.assert_allclose(analytic.anisotropy(I_th, "constant", a_const=0.2), [0.2, 0.2])
    np.testing.assert_array_equal(analytic.anisotropy(I_th, "off"), [0.0, 0.0])
    with pytest.raises(ValueError, match="variable"):
        analytic.anisotropy(I_th, "bogus")


@pytest.mark.parametrize(
    ("theta_deg", "I_a", "I_no_a", "a", "one_minus_atan", "phi", "mu"),
    [
        (25.0, 0.1874, 0.1410, 0.0998, 0.9535, 0.5600, 0.4891),
        (29.0, 0.4732, 0.3740, 0.0741, 0.9589, 0.5143, 0.5780),
    ],
)
def test_steady_inertial_number_table(theta_deg, I_a, I_no_a, a, one_minus_atan, phi, mu):
    """Uniform steady flow of the paper's model: mu(I) = tan(theta) / (1 - a(I) tan(theta))."""
    theta = theta_deg * DEG
    I_th = analytic.steady_inertial_number(theta, MU_S, MU_M, I0)
    a_I = float(analytic.anisotropy(I_th))
    assert close(I_a, 4) == I_th
    assert close(I_no_a, 4) == analytic.steady_inertial_number(theta, MU_S, MU_M, I0, "off")
    assert close(a, 4) == a_I
    assert close(one_minus_atan, 4) == 1.0 - a_I * math.tan(theta)
    assert close(phi, 4) == PHI_MAX - BETA * I_th
    assert close(mu, 4) == float(analytic.jfp_friction(I_th, MU_S, MU_M, I0))
    # the root satisfies the balance to round-off
    assert float(analytic.jfp_friction(I_th, MU_S, MU_M, I0)) == pytest.approx(
        math.tan(theta) / (1.0 - a_I * math.tan(theta)), rel=1e-13
    )


def test_steady_inertial_number_constant_a_and_errors():
    theta = 25.0 * DEG
    I_th = analytic.steady_inertial_number(theta, MU_S, MU_M, I0, "constant", a_const=0.35 / 3)
    r = math.tan(theta) / (1.0 - 0.35 / 3 * math.tan(theta))
    assert float(analytic.jfp_friction(I_th, MU_S, MU_M, I0)) == pytest.approx(r, rel=1e-13)
    with pytest.raises(ValueError, match="mu_s, mu_m"):
        analytic.steady_inertial_number(15.0 * DEG, MU_S, MU_M, I0)  # does not flow
    with pytest.raises(ValueError, match="mu_s, mu_m"):
        analytic.steady_inertial_number(40.0 * DEG, MU_S, MU_M, I0, "off")  # accelerates


def test_basilisk_bagnold_check():
    """The Basilisk `bagnold_periodic.c` set (Lagree, Staron & Popinet 2011): alpha = 0.43 rad,
    d = 0.04, h = 1, mu = 0.38 + 0.26 I/(I + 0.3)."""
    I_th = analytic.steady_inertial_number(0.43, 0.38, 0.64, 0.3, "off")
    assert close(0.130039, 6) == I_th
    u_s = analytic.bagnold_velocity(25.0, 25.0, 0.43, 1.0, 1.0, I_th, 0.0)  # h = 25 d, phi = 1
    assert close(2.06631, 5) == float(u_s) * math.sqrt(0.04)  # back to sqrt(g) units, d = 0.04


@pytest.mark.parametrize(
    ("theta_deg", "u_model", "u_bulk", "u_no_a"),
    [(25.0, 10.22, 13.65, 7.93), (29.0, 24.36, 33.97, 19.96)],
)
def test_bagnold_surface_velocity(theta_deg, u_model, u_bulk, u_no_a):
    """Bagnold surface velocities of the paper's model for h = 24 d (docs/validation-1d.md)."""
    theta = theta_deg * DEG
    I_th, a, phi = seed_state(theta_deg)
    rho = analytic.RHO_LIGHT
    u = analytic.bagnold_velocity(np.array([0.0, H]), H, theta, rho, phi, I_th, a)
    assert u[0] == 0.0
    assert close(u_model, 2) == u[1]
    u_b = analytic.bagnold_velocity(H, H, theta, rho, phi, I_th, a, rho_inertial=phi * rho)
    assert close(u_bulk, 2) == float(u_b)
    I_off = analytic.steady_inertial_number(theta, MU_S, MU_M, I0, "off")
    u_n = analytic.bagnold_velocity(H, H, theta, rho, PHI_MAX - BETA * I_off, I_off, 0.0)
    assert close(u_no_a, 2) == float(u_n)
    # depth average = (3/5) u_s, and the profile has the Bagnold shear rate
    y, w = graded_gauss(H)
    prof = analytic.bagnold_velocity(y, H, theta, rho, phi, I_th, a)
    assert (w @ prof) / H == pytest.approx(0.6 * u[1], rel=1e-12)
    eps = 1e-5
    yy = np.array([2.0, 12.0, 20.0])
    gdot = (
        analytic.bagnold_velocity(yy + eps, H, theta, rho, phi, I_th, a)
        - analytic.bagnold_velocity(yy - eps, H, theta, rho, phi, I_th, a)
    ) / (2 * eps)
    P = math.cos(theta) * (1.0 - a * math.tan(theta)) * phi * rho * (H - yy)
    np.testing.assert_allclose(gdot / np.sqrt(P / rho), I_th, rtol=1e-8)


def test_plug_acceleration():
    """Start-up plug acceleration g (sin(theta) - mu_s cos(theta) (1 - a(0) tan(theta)))
    (docs/numerics-1d.md)."""
    assert close(0.1080, 4) == analytic.plug_acceleration(25.0 * DEG, MU_S, 0.35 / 3)
    assert close(0.1845, 4) == analytic.plug_acceleration(29.0 * DEG, MU_S, 0.35 / 3)
    # Basilisk set: sin(0.43) - 0.38 cos(0.43) = 0.0714638
    assert close(0.07146, 5) == analytic.plug_acceleration(0.43, 0.38, 0.0)


# --------------------------------------------------------------------------------------------
# Exact steady segregation (§3)
# --------------------------------------------------------------------------------------------

# (theta, R): kappa, f(0), y_cm,H/h for c = 2.5, 3.0, 3.7 (the exact zero-flux steady state of the
# paper's species equation, derived independently of feseg.reference.analytic.steady_segregation)
SEG_TABLE = {
    (25, 1.5): ((3.11, 2.59, 2.10), (0.900, 0.867, 0.826), (0.316, 0.330, 0.347)),
    (25, 2.0): ((6.23, 5.19, 4.21), (0.975, 0.957, 0.930), (0.277, 0.287, 0.300)),
    (25, 3.0): ((12.45, 10.38, 8.41), (0.997, 0.993, 0.984), (0.258, 0.262, 0.269)),
    (29, 1.5): ((2.85, 2.38, 1.93), (0.884, 0.850, 0.809), (0.322, 0.337, 0.355)),
    (29, 2.0): ((5.70, 4.75, 3.85), (0.967, 0.947, 0.916), (0.281, 0.292, 0.306)),
    (29, 3.0): ((11.41, 9.51, 7.71), (0.996, 0.990, 0.978), (0.260, 0.265, 0.273)),
}
# f(0) = 0.983479 (25 deg) and 0.977478 (29 deg) for R = 3, c = 3.7, confirmed by an independent
# quadrature of the implicit relation; the table's 0.984 / 0.978 look double-rounded (0.9835).
DOUBLE_ROUNDED = {(25, 3.0, 3.7), (29, 3.0, 3.7)}


@pytest.mark.parametrize("key", list(SEG_TABLE))
def test_steady_segregation_table(key):
    theta_deg, R = key
    _, _, phi = seed_state(theta_deg)
    theta = theta_deg * DEG
    yq, wq = graded_gauss(H)
    for c, kappa, f0, ycm in zip((2.5, 3.0, 3.7), *SEG_TABLE[key], strict=True):
        assert close(kappa, 2) == analytic.segregation_exponent(R, c, B, phi, theta)
        f = analytic.steady_segregation_binary(np.r_[0.0, yq], H, 0.5, R, c, B, phi, theta)
        tol = 6e-4 if (theta_deg, R, c) in DOUBLE_ROUNDED else 5.1e-4
        assert f[0] == pytest.approx(f0, abs=tol)
        fq = f[1:]
        assert (wq @ fq) / H == pytest.approx(0.5, abs=1e-10)
        assert close(ycm, 3) == (wq @ (yq * fq)) / (wq @ fq) / H


def test_steady_segregation_profile_and_centre_of_mass():
    """R = 2, c = 3, 25 deg, fbar = 1/2, phi = 0.5600: the exact steady profile, derived by hand."""
    theta = 25.0 * DEG
    y = np.array([0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 22.0])
    f = analytic.steady_segregation_binary(y, H, 0.5, 2.0, 3.0, B, 0.56, theta)
    np.testing.assert_allclose(f[:6], [0.957, 0.921, 0.832, 0.593, 0.171, 0.006], atol=5.1e-4)
    assert f[6] == pytest.approx(2e-4, abs=0.51e-4)
    yy = np.linspace(0.0, H, 4001)
    ff = analytic.steady_segregation(yy, H, [0.5, 0.5], [1.0, 2.0], 3.0, B, 0.56, theta)
    ycm = analytic.centre_of_mass(yy, ff)
    assert close(0.287, 3) == ycm[1] / H
    assert ycm[0] + ycm[1] == pytest.approx(H, rel=1e-8)  # fbar = 1/2: y_L + y_H = h
    assert analytic.centre_of_mass(yy, ff[1], phi=0.56) == pytest.approx(ycm[1], rel=1e-14)


def test_steady_segregation_satisfies_zero_flux_ode():
    """Finite-difference residual of the N-species ODE and dM/dy = -phi rho_mix; sum f = 1."""
    theta, c, phi = 25.0 * DEG, 3.0, 0.56
    comp, ratios = np.array([0.3, 0.3, 0.4]), np.array([1.0, 2.0, 3.0])
    rho = analytic.RHO_LIGHT * ratios
    y = np.linspace(0.5, 23.5, 47)
    eps = 1e-3
    f, M = analytic.steady_segregation(y, H, comp, ratios, c, B, phi, theta, return_mass=True)
    fp, Mp = analytic.steady_segregation(y + eps, H, comp, ratios, c, B, phi, theta, True)
    fm, Mm = analytic.steady_segregation(y - eps, H, comp, ratios, c, B, phi, theta, True)
    dfdy, dMdy = (fp - fm) / (2 * eps), (Mp - Mm) / (2 * eps)
    rho_mix = rho @ f
    rhs = -f * (rho[:, None] - rho_mix) / (6.0 * c * B * math.tan(theta) * M)
    assert np.max(np.abs(dfdy - rhs)) < 1e-6 * np.max(np.abs(rhs))
    np.testing.assert_allclose(dMdy, -phi * rho_mix, rtol=1e-7)
    np.testing.assert_allclose(f.sum(axis=0), 1.0, atol=1e-14)
    # M(y) = int_y^h phi rho_mix dy' by quadrature
    for i in (0, 20, 46):
        yq, wq = graded_gauss(H, y0=y[i])
        fq = analytic.steady_segregation(yq, H, comp, ratios, c, B, phi, theta)
        assert M[i] == pytest.approx(phi * wq @ (rho @ fq), rel=1e-12)


def test_binary_implicit_relation_and_independent_ode():
    """ln f - R ln(1 - f) - kappa ln M is constant; an IVP from the base reproduces f(y)."""
    theta, R, c, phi, fbar = 29.0 * DEG, 1.5, 3.0, 0.5143, 0.35
    y = np.linspace(0.0, 22.0, 12)
    f, M = analytic.steady_segregation(y, H, [1 - fbar, fbar], [1, R], c, B, phi, theta, True)
    fh = f[1]
    np.testing.assert_allclose(
        fh, analytic.steady_segregation_binary(y, H, fbar, R, c, B, phi, theta), rtol=1e-14
    )
    kappa = analytic.segregation_exponent(R, c, B, phi, theta)
    c0 = np.log(fh) - R * np.log1p(-fh) - kappa * np.log(M)
    np.testing.assert_allclose(c0, c0[0], atol=1e-9)
    rho_l, drho = analytic.RHO_LIGHT, analytic.RHO_LIGHT * (R - 1.0)
    assert M[0] == pytest.approx(phi * H * (rho_l + drho * fbar), rel=1e-13)

    def rhs(_, s):
        ff, mm = s
        return [
            -drho * ff * (1 - ff) / (6 * c * B * math.tan(theta) * mm),
            -phi * (rho_l + drho * ff),
        ]

    ivp = solve_ivp(
        rhs, (0.0, 22.0), [fh[0], M[0]], t_eval=y, method="DOP853", rtol=1e-12, atol=1e-14
    )
    np.testing.assert_allclose(ivp.y[0], fh, rtol=1e-7)


def test_mean_composition_exact_n_species():
    theta, c, phi = 25.0 * DEG, 2.5, 0.56
    yq, wq = graded_gauss(H, n_uniform=48)
    for comp, ratios in [
        ([0.25, 0.25, 0.25, 0.25], [4.0, 3.0, 2.0, 1.0]),
        ([1 / 3, 1 / 3, 1 / 3], [3.0, 2.0, 1.0]),
        ([0.2, 0.8], [1.0, 2.0]),
        ([0.1, 0.2, 0.3, 0.4], [1.0, 10.0, 3.0, 1.0001]),  # widely spread and near-equal densities
    ]:
        f = analytic.steady_segregation(yq, H, comp, ratios, c, B, phi, theta)
        np.testing.assert_allclose(f @ wq / H, comp, atol=1e-8)
        np.testing.assert_allclose(f.sum(axis=0), 1.0, atol=1e-14)
        # centres of mass ordered by density, the heaviest lowest
        ycm = (f * yq) @ wq / (f @ wq)
        np.testing.assert_array_equal(np.argsort(ycm), np.argsort(-np.asarray(ratios)))


def test_equal_density_species_reduce_to_binary():
    theta, c, phi = 25.0 * DEG, 3.0, 0.56
    y = np.linspace(0.0, H, 25)
    fb = analytic.steady_segregation_binary(y, H, 0.5, 2.0, 3.0, B, phi, theta)
    f3 = analytic.steady_segregation(y, H, [0.5, 0.2, 0.3], [1.0, 2.0, 2.0], c, B, phi, theta)
    np.testing.assert_allclose(f3[1] + f3[2], fb, atol=1e-12)
    np.testing.assert_allclose(f3[1, :-1] / f3[2, :-1], 0.2 / 0.3, rtol=1e-12)
    f3 = analytic.steady_segregation(y, H, [0.25, 0.25, 0.5], [1.0, 1.0, 2.0], c, B, phi, theta)
    np.testing.assert_allclose(f3[2], fb, atol=1e-12)
    f2 = analytic.steady_segregation(y, H, [0.5, 0.0, 0.5], [1.0, 5.0, 2.0], c, B, phi, theta)
    np.testing.assert_allclose(f2[2], fb, atol=1e-12)
    np.testing.assert_array_equal(f2[1], 0.0)
    # all densities equal: uniform
    fu = analytic.steady_segregation(y, H, [0.3, 0.7], [1.5, 1.5], c, B, phi, theta)
    np.testing.assert_allclose(fu, np.array([[0.3], [0.7]]) * np.ones_like(y), atol=1e-14)
    with pytest.raises(ValueError, match="sum to 1"):
        analytic.steady_segregation(y, H, [0.3, 0.3], [1.0, 2.0], c, B, phi, theta)


# --------------------------------------------------------------------------------------------
# Gray & Chugunov (§4)
# --------------------------------------------------------------------------------------------

Z6 = np.linspace(0.0, 1.0, 6)


def test_gray_chugunov_steady():
    phi = analytic.gray_chugunov_steady(Z6, 0.5, 10.0)
    ref = [0.993307, 0.952574, 0.731059, 0.268941, 0.047426, 0.006693]
    np.testing.assert_allclose(phi, ref, atol=0.51e-6)
    p = analytic.gray_chugunov_steady(np.array([0.0, 0.3, 1.0]), 0.3, 20.0)
    assert close(0.9975213, 7) == p[0]
    assert close(0.4993798, 7) == p[1]
    assert p[2] == pytest.approx(8.29e-7, abs=0.51e-9)
    # the printed (unsimplified) formula, mean phi0 and zero flux S phi (1 - phi) + D phi_z = 0
    z = np.linspace(0.0, 1.0, 11)
    phi0, Pe = 0.3, 20.0
    e = math.exp
    printed = (1 - e(-phi0 * Pe)) / (
        1 - e(-phi0 * Pe) + np.exp(-Pe * (phi0 - z)) - np.exp(-Pe * (1 - z))
    )
    np.testing.assert_allclose(analytic.gray_chugunov_steady(z, phi0, Pe), printed, rtol=1e-13)
    mean = quad(lambda s: float(analytic.gray_chugunov_steady(s, phi0, Pe)), 0, 1, epsabs=1e-14)
    assert mean[0] == pytest.approx(phi0, abs=1e-12)
    eps = 1e-6
    zz = np.array([eps, 0.5, 1.0 - eps])
    p = analytic.gray_chugunov_steady(zz, phi0, Pe)
    dp = (
        analytic.gray_chugunov_steady(zz + eps, phi0, Pe)
        - analytic.gray_chugunov_steady(zz - eps, phi0, Pe)
    ) / (2 * eps)
    np.testing.assert_allclose(Pe * p * (1 - p) + dp, 0.0, atol=1e-7)


@pytest.mark.parametrize(
    ("t", "ref"),
    [
        (0.05, [0.69146, 0.50435, 0.5, 0.5, 0.49565, 0.30854]),
        (0.2, [0.84134, 0.59251, 0.50901, 0.49099, 0.40749, 0.15866]),
        (0.5, [0.94285, 0.77864, 0.58114, 0.41886, 0.22136, 0.05715]),
    ],
)
def test_gray_chugunov_transient_table(t, ref):
    """Gray & Chugunov (2006) Cole-Hopf transient: phi_init = 0.5, S = 1, D = 0.1."""
    phi = analytic.gray_chugunov_transient(Z6, t, 1.0, 0.1)
    np.testing.assert_allclose(phi, ref, atol=0.51e-5)  # 5 decimals: rounding within 0.5e-5


@pytest.mark.parametrize("phi_init", [0.3, 0.5, 0.8])
def test_gray_chugunov_transient_properties(phi_init):
    S, D = 1.0, 0.1
    z = np.linspace(0.0, 1.0, 2001)
    for t in (0.02, 0.3):
        phi = analytic.gray_chugunov_transient(z, t, S, D, phi_init)
        assert np.trapezoid(phi, z) == pytest.approx(phi_init, abs=1e-6)  # trapezoid error only
        # zero flux at both walls (one-sided 4th-order differences)
        for i, sgn in ((0, 1), (-1, -1)):
            dz = z[1] - z[0]
            idx = [i, i + sgn, i + 2 * sgn, i + 3 * sgn, i + 4 * sgn]
            d1 = sgn * np.dot([-25, 48, -36, 16, -3], phi[idx]) / (12 * dz)
            assert S * phi[i] * (1 - phi[i]) + D * d1 == pytest.approx(0.0, abs=1e-8)
    # the PDE itself, by central differences in z and t, at interior points
    zi, t, e = np.array([0.2, 0.5, 0.9]), 0.1, 1e-4
    tr = analytic.gray_chugunov_transient
    dphidt = (tr(zi, t + e, S, D, phi_init) - tr(zi, t - e, S, D, phi_init)) / (2 * e)

    def flux(zz):
        p = tr(zz, t, S, D, phi_init)
        dp = (tr(zz + e, t, S, D, phi_init) - tr(zz - e, t, S, D, phi_init)) / (2 * e)
        return S * p * (1 - p) + D * dp

    div = (flux(zi + e) - flux(zi - e)) / (2 * e)
    np.testing.assert_allclose(dphidt, div, atol=2e-5)
    # relaxes to the steady state at the slowest rate D pi^2 + S^2/(4 D)
    late = analytic.gray_chugunov_transient(z, 12.0, S, D, phi_init)
    np.testing.assert_allclose(late, analytic.gray_chugunov_steady(z, phi_init, S / D), atol=1e-13)
    np.testing.assert_array_equal(
        analytic.gray_chugunov_transient(z, 0.0, S, D, phi_init), phi_init
    )


def test_gray_chugunov_sine_coefficients_by_quadrature():
    """The closed-form b_n of the module against quadrature of Theta(z, 0) - Theta_s."""
    S, D, phi_init, t = 1.0, 0.1, 0.3, 0.05
    k = 0.5 * S / D
    q = k * (2 * phi_init - 1)

    def theta_s(z):
        return (math.sinh(k * (1 - z)) + math.exp(-q) * math.sinh(k * z)) / math.sinh(k)

    z = np.linspace(0.0, 1.0, 7)
    big, dbig = np.array([theta_s(s) for s in z]), np.zeros_like(z)
    dbig += k * (-np.cosh(k * (1 - z)) + math.exp(-q) * np.cosh(k * z)) / math.sinh(k)
    for n in range(1, 80):
        bn = (
            2
            * quad(
                lambda s, n=n: (math.exp(-q * s) - theta_s(s)) * math.sin(n * math.pi * s),
                0,
                1,
                epsabs=1e-15,
                limit=200,
            )[0]
        )
        amp = bn * math.exp(-(D * (n * math.pi) ** 2 + S**2 / (4 * D)) * t)
        big += amp * np.sin(n * math.pi * z)
        dbig += amp * n * math.pi * np.cos(n * math.pi * z)
    ref = 0.5 - (D / S) * dbig / big
    np.testing.assert_allclose(
        analytic.gray_chugunov_transient(z, t, S, D, phi_init), ref, atol=1e-10
    )


def test_strongly_segregated_ternary_and_quaternary_solve():
    """N > 2 at c = 3 needs the continuation in the density contrast (no amplitude failure)."""
    y = np.linspace(0.0, 25.0, 2001)
    for ratios in ([1.0, 2.0, 3.0], [1.0, 2.0, 3.0, 4.0]):
        n = len(ratios)
        f = analytic.steady_segregation(y, 25.0, [1.0 / n] * n, ratios, 3.0, 0.041, 0.56,
                                        math.radians(25.0))
        np.testing.assert_allclose(np.trapezoid(f, y, axis=1) / 25.0, 1.0 / n, atol=1e-8)
        assert np.all(np.diff(analytic.centre_of_mass(y, f)) < 0)  # ordered by density
