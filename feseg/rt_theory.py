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


__all__ = ["ramberg_growth_rate"]
