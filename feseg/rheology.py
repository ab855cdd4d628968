"""The mu(I) mixture rheology, written once in UFL for every dimension.

* inertial number       I = gdot d / sqrt(P / rho_mix)
* JFP friction          mu(I) = mu_s + (mu_m - mu_s) I / (I + I0)
* dilatancy             phi(I) = phi_max - beta I
* stress anisotropy     a(I) = (0.35 - 0.27 I) / 3   (or a constant, or 0)

The functions accept UFL expressions or numpy arrays alike (only arithmetic and ``sqrt``).
"""

from __future__ import annotations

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


def smooth_max(x: Any, floor: float) -> Any:
    """max(x, floor) smoothed: (x + sqrt(x^2 + floor^2)) / 2 (> 0, smooth, ~x for x >> floor)."""
    return 0.5 * (x + _sqrt(x * x + floor * floor))


def pressure_from_normal_stress(
    sigma: Any, shear_rate: Any, rho_mix: Any, tan_theta: float, kind: str, a_constant: float,
    pressure_min: float, iterations: int = 3,
) -> Any:
    """P = (1 - a(I) tan(theta)) sigma_yy, with I = gdot d sqrt(rho_mix / P) itself.

    For a(I) = (0.35 - 0.27 I)/3 the relation is implicit in P; it is a contraction with factor
    0.09 tan(theta) I sigma / (2 P) < 0.02 for I < 1, so ``iterations`` fixed-point sweeps from
    P = (1 - a(0) tan(theta)) sigma are exact to ~1e-8 relative, and remain a closed-form
    expression that UFL differentiates for the Newton Jacobian. Constant or zero a: exact at once.
    """
    P = (1.0 - anisotropy(0.0 * sigma, kind, a_constant) * tan_theta) * sigma
    if kind != "variable":
        return P
    for _ in range(iterations):
        I = inertial_number(shear_rate, smooth_max(P, pressure_min), rho_mix)
        P = (1.0 - anisotropy(I, kind, a_constant) * tan_theta) * sigma
    return P
