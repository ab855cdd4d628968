"""Exact linear growth rates of Rayleigh-Taylor configurations, for verification.

Ramberg (1968) (also Gerya 2010, *Introduction to Numerical Geodynamic Modelling*, ch. 14):
Stokes flow of fluid 1 (rho_1, eta_1, thickness h_1) above fluid 2 (rho_2, eta_2, h_2) between
no-slip walls, an interface displacement ~ cos(2 pi x / lambda). With phi_j = 2 pi h_j / lambda,
E_j = cosh(2 phi_j) - 1 - 2 phi_j^2 and r = eta_1 / eta_2,

    gamma = -K (rho_1 - rho_2) h_2 g / (2 eta_2),   K = -d12 / (c11 j22 - d12 i21),
    c11 = 2 r phi_1^2 / E_1 - 2 phi_2^2 / E_2,
    d12 = r (sinh 2phi_1 - 2 phi_1) / E_1 + (sinh 2phi_2 - 2 phi_2) / E_2,
    i21 = r phi_2 (sinh 2phi_1 + 2 phi_1) / E_1 + phi_2 (sinh 2phi_2 + 2 phi_2) / E_2,
    j22 = 2 r phi_1^2 phi_2 / E_1 - 2 phi_2^3 / E_2.

For the van Keken et al. (1997) box (h_1 = 0.8, h_2 = 0.2, lambda = 2 x 0.9142, Delta rho g h /
eta_top = 1) it gives 0.010940 (case 1a, equal viscosities), the exact value the benchmark's
codes approach.

Chandrasekhar (1961), *Hydrodynamic and Hydromagnetic Stability*, ch. X: the same two layers
with inertia, densities rho_l below rho_u, viscosities mu_l, mu_u, thicknesses h_l, h_u between
no-slip walls, no surface tension. With perturbations ~ exp(i k x + n t), w(z) the vertical
velocity and z measured from the interface, each layer has (D^2 - k^2)(D^2 - q_j^2) w = 0,
q_j^2 = k^2 + n / nu_j, so w_j is a sum of cosh, sinh of k z and of q_j z; w = Dw = 0 on the
walls; w, Dw and mu (D^2 + k^2) w are continuous at z = 0, and the normal stress balances the
weight of the displaced interface zeta = w / n:

    Delta[delta_p - 2 mu Dw] = (g / n) (rho_u - rho_l) w,
    delta_p = (mu / k^2) (D^2 - q^2) Dw = (1 / k^2) [mu (D^2 - k^2) Dw - rho n Dw],

Delta the upper minus the lower value. The growth rate is the largest real root n of the
determinant, below the inviscid n_0^2 = g k (rho_u - rho_l) / (rho_l coth k h_l +
rho_u coth k h_u) (the mu -> 0 limit), and tends to Ramberg's Stokes rate as mu -> infinity.
"""

from __future__ import annotations

import math


def ramberg_growth_rate(h1: float, h2: float, wavelength: float, eta1: float, eta2: float,
                        drho_g: float) -> float:
    """gamma of the two-layer Stokes RT instability (see the module docstring);
    ``drho_g`` = (rho_1 - rho_2) g > 0 for heavy (1) over light (2)."""
    p1, p2 = 2.0 * math.pi * h1 / wavelength, 2.0 * math.pi * h2 / wavelength
    E1 = math.cosh(2 * p1) - 1 - 2 * p1**2
    E2 = math.cosh(2 * p2) - 1 - 2 * p2**2
    r = eta1 / eta2
    c11 = 2 * r * p1**2 / E1 - 2 * p2**2 / E2
    d12 = r * (math.sinh(2 * p1) - 2 * p1) / E1 + (math.sinh(2 * p2) - 2 * p2) / E2
    i21 = r * p2 * (math.sinh(2 * p1) + 2 * p1) / E1 + p2 * (math.sinh(2 * p2) + 2 * p2) / E2
    j22 = 2 * r * p1**2 * p2 / E1 - 2 * p2**3 / E2
    K = -d12 / (c11 * j22 - d12 * i21)
    return K * drho_g * h2 / (2.0 * eta2)


def _layer_columns(k: float, e: float, h: float) -> list[tuple[float, float, float, float]]:
    """The two solutions of (D^2 - k^2)(D^2 - q^2) w = 0, q^2 = k^2 + e (e = n / nu passed
    as such: q - k = e / (q + k) keeps its digits as e -> 0), with w = w' = 0 at the wall s = 0,
    s the distance from the wall (h at the interface), as (w, w', w'' + k^2 w, w''' - q^2 w')
    at s = h.

    g+ = [e^{qs} - cosh ks - (q/k) sinh ks] / e and g- = [e^{-qs} - cosh ks
    + (q/k) sinh ks] / e, scaled by e e^{-qh} and e k / q: both stay finite and independent
    as q -> k (the Stokes limit) and as q -> infinity (the inviscid limit, where g+ is the
    interface boundary layer). For (q - k) h <= 1 they are built from the divided differences
    P = [cosh qh - cosh kh] / e and Q = [sinh(qh) / q - sinh(kh) / k] / e, written without
    the cancellation of their numerators."""
    q = math.sqrt(k * k + e)
    d = e / (q + k)  # q - k
    ck, sk, eq = math.cosh(k * h), math.sinh(k * h), math.exp(-q * h)
    # (D^2 - q^2) g' keeps only the k-part: k sinh kh +- q cosh kh
    pi_p, pi_m = k * sk + q * ck, k * sk - q * ck
    if d * h > 1.0:
        gp = (1.0 - eq * (ck + q / k * sk), q - eq * (k * sk + q * ck),
              q * q + k * k - eq * 2.0 * k * (k * ck + q * sk), eq * e * pi_p)
        r = k / q
        gm = (r * (eq - ck) + sk, -k * eq - k * r * sk + k * ck,
              r * ((q * q + k * k) * eq - 2.0 * k * k * ck) + 2.0 * k * k * sk, e * r * pi_m)
        return [gp, gm]
    x = 0.5 * d * h
    shc = math.sinh(x) / x if x > 0.0 else 1.0
    a = 0.5 * (q + k) * h
    P = h * math.sinh(a) * shc / (q + k)
    Q = (k * h * math.cosh(a) * shc - sk) / (q * k * (q + k))
    Cq, Sq = math.cosh(q * h), math.sinh(q * h) / q
    w, dw, tw = (P, Q), (Sq + k * k * Q, P), (Cq + 2 * k * k * P, Sq + 2 * k * k * Q)
    sp, sm = e * eq, e * k / q
    gp = (sp * (w[0] + q * w[1]), sp * (dw[0] + q * dw[1]), sp * (tw[0] + q * tw[1]), sp * pi_p)
    gm = (sm * (w[0] - q * w[1]), sm * (dw[0] - q * dw[1]), sm * (tw[0] - q * tw[1]), sm * pi_m)
    return [gp, gm]


def _chandrasekhar_matrix(n: float, k: float, rho_l: float, rho_u: float, mu_l: float,
                          mu_u: float, h_l: float, h_u: float, g: float) -> list[list[float]]:
    """The 4 x 4 interface conditions on the amplitudes of the wall-satisfying solutions
    (two per layer), columns then rows normalised (positive factors: the determinant keeps its
    sign, and neither under- nor overflows when k h is large); the lower layer's s = z + h_l,
    the upper's s = h_u - z (D = -d/ds there)."""
    rows: list[list[float]] = [[], [], [], []]
    for sign, rho, mu, h in ((-1.0, rho_l, mu_l, h_l), (1.0, rho_u, mu_u, h_u)):
        for w, ws, t, pi in _layer_columns(k, n * rho / mu, h):
            dw = ws if sign < 0 else -ws  # Dw
            dp = (mu * pi if sign < 0 else -mu * pi) / k**2  # delta_p
            # upper minus lower of w, Dw, mu (D^2 + k^2) w, n (delta_p - 2 mu Dw); - g Delta rho w
            rows[0].append(sign * w)
            rows[1].append(sign * dw)
            rows[2].append(sign * mu * t)
            rows[3].append(sign * n * (dp - 2.0 * mu * dw)
                           - (g * (rho_u - rho_l) * w if sign < 0 else 0.0))
    cols = [max(abs(row[j]) for row in rows) for j in range(4)]
    rows = [[v / c for v, c in zip(row, cols, strict=True)] for row in rows]
    return [[v / max(abs(c) for c in row) for v in row] for row in rows]


def chandrasekhar_growth_rate(k: float, rho_lower: float, rho_upper: float, mu_lower: float,
                              mu_upper: float, h_lower: float, h_upper: float,
                              g: float = 1.0) -> float:
    """Growth rate n > 0 of the fastest Rayleigh-Taylor mode of wavenumber ``k`` of two viscous
    fluids between no-slip walls, heavy (``rho_upper``) over light (see the module docstring):
    the largest real root in (0, n_0) of the 4 x 4 interface determinant, n_0 the inviscid
    rate, by a scan down from n_0 and brentq. For k h_j <= 700 (cosh k h overflows beyond)."""
    import numpy as np
    from scipy.optimize import brentq

    if not rho_upper > rho_lower:
        raise ValueError(f"rho_upper = {rho_upper} <= rho_lower = {rho_lower}: stably "
                         "stratified, no growing mode")
    if k * max(h_lower, h_upper) > 700.0:
        raise ValueError(f"k h = {k * max(h_lower, h_upper):.4g} > 700: cosh k h overflows")
    n0 = math.sqrt(g * k * (rho_upper - rho_lower)
                   / (rho_lower / math.tanh(k * h_lower) + rho_upper / math.tanh(k * h_upper)))
    args = (k, rho_lower, rho_upper, mu_lower, mu_upper, h_lower, h_upper, g)

    def det(n: float) -> float:
        return float(np.linalg.det(np.array(_chandrasekhar_matrix(n, *args))))

    # from n_0 down: fine near n_0 (the inviscid limit), geometric towards 0 (the Stokes limit)
    ns = np.unique(np.concatenate([n0 * (1.0 - np.geomspace(1e-12, 0.5, 120)),
                                   n0 * np.geomspace(1e-12, 0.5, 241)]))[::-1]
    hi, d_hi = ns[0], det(ns[0])
    for lo in ns[1:]:
        d_lo = det(lo)
        if d_lo == 0.0:
            return float(lo)
        if (d_lo < 0.0) != (d_hi < 0.0):
            return float(brentq(det, lo, hi, xtol=1e-15 * lo, rtol=1e-15, maxiter=200))
        hi, d_hi = lo, d_lo
    raise ValueError(f"no root of the Chandrasekhar determinant bracketed in "
                     f"[{ns[-1]:.3e}, {n0:.6e}] (k = {k}, mu = {mu_lower}, {mu_upper})")


__all__ = ["chandrasekhar_growth_rate", "ramberg_growth_rate"]
