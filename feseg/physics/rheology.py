"""The mu(I) mixture rheology, written once in UFL for every dimension.

* inertial number       I = gdot d / sqrt(P / rho_mix)
* JFP friction          mu(I) = mu_s + (mu_m - mu_s) I / (I + I0)
* dilatancy             phi(I) = phi_max - beta I
* stress anisotropy     a(I) = (0.35 - 0.27 I) / 3   (or a constant, or 0)

The functions accept UFL expressions or numpy arrays alike (only arithmetic and ``sqrt``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import ufl


def _sqrt(x: Any) -> Any:
    return np.sqrt(x) if isinstance(x, (float, int, np.ndarray)) else ufl.sqrt(x)


def inertial_number(shear_rate: Any, pressure: Any, rho_mix: Any, d: float = 1.0) -> Any:
    """I = gdot d / sqrt(P / rho_mix)  (written as gdot d sqrt(rho_mix / P))."""
    return shear_rate * d * _sqrt(rho_mix / pressure)


def friction_coefficient(I: Any, mu_s: float, mu_m: float, I0: float) -> Any:
    """JFP law mu(I) = mu_s + (mu_m - mu_s) / (1 + I0 / I), written without dividing by I."""
    return mu_s + (mu_m - mu_s) * I / (I + I0)


def packing_fraction(I: Any, phi_max: float, beta: float) -> Any:
    """Dilatancy law phi(I) = phi_max - beta I."""
    return phi_max - beta * I


def anisotropy(I: Any, kind: str = "variable", a_constant: float = 0.35 / 3.0) -> Any:
    """Normal-stress anisotropy a(I) = (0.35 - 0.27 I)/3 ('variable'), a const, or 0 ('off')."""
    if kind == "variable":
        return (0.35 - 0.27 * I) / 3.0
    if kind == "constant":
        return a_constant + 0.0 * I
    if kind == "off":
        return 0.0 * I
    raise ValueError(f"rheology.anisotropy must be variable, constant or off (got {kind!r})")


def held_inertial_number(I: Any, I_max: float) -> Any:
    """I held at I_max above it (0: I as it is), smoothly: I_h = I / (1 + (I / I_max)^8)^(1/8),
    which rises monotonically to I_max, differs from I by the fraction (I / I_max)^8 / 8 below
    it (with I_max = 1.2: 3e-10 at the bulk's I = 0.1, 1.1e-4 at I = 0.5) and is
    2^(-1/8) I_max at I = I_max.
    The argument of the linear fits phi(I) and a(I) and of the segregation drag with
    ``rheology.fit_I_max``: beyond their range (I of order 1) the fits would give phi < 0 and
    a large negative a at a free surface, where P -> 0 and I -> infinity."""
    if I_max <= 0:
        return I
    return I / (1.0 + (I / I_max) ** 8) ** 0.125


def smooth_max(x: Any, floor: float) -> Any:
    """max(x, floor) smoothed: (x + sqrt(x^2 + floor^2)) / 2 (> 0, smooth, ~x for x >> floor)."""
    return 0.5 * (x + _sqrt(x * x + floor * floor))


def pressure_from_normal_stress(
    sigma: Any, shear_rate: Any, rho_mix: Any, tan_theta: float, kind: str, a_constant: float,
    pressure_min: float, iterations: int = 3, I_max: float = 0.0,
) -> Any:
    """P = (1 - a(I) tan(theta)) sigma_yy, with I = gdot d sqrt(rho_mix / P) itself.

    For a(I) = (0.35 - 0.27 I)/3 the relation is implicit in P; it is a contraction with factor
    0.09 tan(theta) I sigma / (2 P) < 0.02 for I < 1, so ``iterations`` fixed-point sweeps from
    P = (1 - a(0) tan(theta)) sigma are exact to ~1e-8 relative, and remain a closed-form
    expression that UFL differentiates for the Newton Jacobian. Constant or zero a: exact at once.
    ``I_max``: a(I) of :func:`held_inertial_number` (``rheology.fit_I_max``; 0: off).
    """
    P = (1.0 - anisotropy(0.0 * sigma, kind, a_constant) * tan_theta) * sigma
    if kind != "variable":
        return P
    for _ in range(iterations):
        I = inertial_number(shear_rate, smooth_max(P, pressure_min), rho_mix)
        P = (1.0 - anisotropy(held_inertial_number(I, I_max), kind, a_constant)
             * tan_theta) * sigma
    return P


# ---------------------------------------------------------------- well-posedness (Barker et al.)
#: Barker & Gray (2017) exponent of the low-I branch (it must stay below 2 for well-posedness)
BG_ALPHA = 1.9


def _jfp_slope(I: Any, mu_s: float, mu_m: float, I0: float) -> Any:
    """mu'(I) = (mu_m - mu_s) I0 / (I + I0)^2 for the JFP law."""
    return (mu_m - mu_s) * I0 / (I + I0) ** 2


def wellposedness_coefficient(I: Any, mu_s: float, mu_m: float, I0: float) -> Any:
    """Barker et al. (2015) C(I) = 4 nu^2 - 4 nu + mu^2 (1 - nu/2)^2 with nu = I mu'(I) / mu(I);
    incompressible mu(I) flow is ill-posed where C > 0 (very low and very high I)."""
    mu = friction_coefficient(I, mu_s, mu_m, I0)
    nu = I * _jfp_slope(I, mu_s, mu_m, I0) / mu
    return 4.0 * nu * nu - 4.0 * nu + mu * mu * (1.0 - nu / 2.0) ** 2


def wellposed_window(mu_s: float, mu_m: float, I0: float) -> tuple[float, float]:
    """(I_1^N, I_2^N): the JFP mu(I) is well-posed (C < 0) for I_1^N < I < I_2^N.

    Both roots of C(I) = 0 are bracketed on a log grid and refined by bisection to 1e-14 in ln I.
    For the paper's parameters: (0.01603, 1.3065).
    """
    C = lambda s: float(wellposedness_coefficient(math.exp(s), mu_s, mu_m, I0))
    grid = np.linspace(math.log(1e-9), math.log(1e3), 2001)
    vals = np.array([C(s) for s in grid])
    flips = np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))
    if flips.size != 2:
        raise ValueError(f"mu(I) (mu_s={mu_s}, mu_m={mu_m}, I0={I0}) has no well-posed window")
    lo, hi = (math.exp(_bisect(C, grid[k], grid[k + 1], 1e-14)) for k in flips)
    return lo, hi


def _bisect(g: Any, a: float, b: float, xtol: float) -> float:
    """A root of g in [a, b] (a sign change) to within xtol, by bisection (no scipy import:
    scipy.optimize costs 0.3 s of every run's start-up)."""
    ga = g(a)
    while b - a > xtol:
        m = 0.5 * (a + b)
        gm = g(m)
        if gm == 0.0:
            return m
        if (gm < 0.0) == (ga < 0.0):
            a, ga = m, gm
        else:
            b = m
    return 0.5 * (a + b)


def barker_gray_constant(I1: float, mu_s: float, mu_m: float, I0: float,
                         alpha: float = BG_ALPHA) -> float:
    """A_- = I_1 exp(alpha / mu(I_1)^2), so that sqrt(alpha / ln(A_- / I)) = mu(I) at I = I_1
    (Barker & Gray 2017, eq. 6.4, with mu_inf = 0)."""
    mu1 = float(friction_coefficient(I1, mu_s, mu_m, I0))
    return I1 * math.exp(alpha / mu1**2)


def friction_coefficient_regularised(I: Any, mu_s: float, mu_m: float, I0: float, I1: float,
                                     A: float, alpha: float = BG_ALPHA) -> Any:
    """Barker & Gray (2017) partial regularisation: mu = sqrt(alpha / ln(A_- / I)) for I < I_1
    (well-posed down to I -> 0, no yield stress: the material creeps), JFP mu(I) above.

    UFL or numpy; continuous at I_1 by the choice of A_-.
    """
    if isinstance(I, (float, int, np.ndarray)):
        Ic = np.maximum(I, 1e-300)
        low = np.sqrt(alpha / np.log(A / Ic))
        return np.where(I < I1, low, friction_coefficient(I, mu_s, mu_m, I0))
    low = ufl.sqrt(alpha / ufl.ln(A / ufl.max_value(I, 1e-300)))
    return ufl.conditional(ufl.lt(I, I1), low, friction_coefficient(I, mu_s, mu_m, I0))
