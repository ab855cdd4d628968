"""The relaxation of a free surface on a viscous layer in the Stokes limit: the reference of the
free-surface model (:mod:`feseg.physics.free_surface`).

A Newtonian layer (density rho, viscosity mu) of depth H on a no-slip base, its surface at
y = H + eta, eta = A cos(k z), under gravity -g e_y, with no inertia (Stokes flow) and a
traction-free surface. With the stream function psi = Phi(y) sin(k z) (u_z = d psi/dy,
u_y = -d psi/dz), the biharmonic equation gives

    Phi = (a + b y) cosh(k y) + (c + e y) sinh(k y),

and the linearised conditions are

    Phi(0) = Phi'(0) = 0                                    (no slip at the base),
    Phi''(H) + k^2 Phi(H) = 0                               (no shear stress at the surface),
    rho g A + (mu / k) (Phi''' - k^2 Phi')(H) - 2 mu k Phi'(H) = 0   (no normal stress: the
                                                            relief's weight against p' and
                                                            2 mu du_y/dy).

The kinematic condition dA/dt = u_y(H) / cos(kz) = -k Phi(H) then gives the decay rate
gamma = k Phi(H) / A. For a deep layer (kH -> infinity) gamma -> rho g / (2 mu k), the classical
rate of viscous gravity waves (Lamb 1932, art. 349).
"""

from __future__ import annotations

import math

import numpy as np


def _basis(k: float, y: float) -> np.ndarray:
    """Rows: Phi, Phi', Phi'', Phi''' of the four basis functions cosh(ky), y cosh(ky),
    sinh(ky), y sinh(ky) at y (columns)."""
    c, s = math.cosh(k * y), math.sinh(k * y)
    return np.array([
        [c, y * c, s, y * s],
        [k * s, c + k * y * s, k * c, s + k * y * c],
        [k**2 * c, 2 * k * s + k**2 * y * c, k**2 * s, 2 * k * c + k**2 * y * s],
        [k**3 * s, 3 * k**2 * c + k**3 * y * s, k**3 * c, 3 * k**2 * s + k**3 * y * c],
    ])


def relaxation_rate(k: float, depth: float, rho: float, g: float, mu: float) -> float:
    """gamma, with eta(t) = eta(0) e^{-gamma t}, of a surface mode of wavenumber k on a Stokes
    layer of the given depth on a no-slip base (the module docstring)."""
    if min(k, depth, rho, g, mu) <= 0:
        raise ValueError("k, depth, rho, g and mu must be positive")
    b0, bH = _basis(k, 0.0), _basis(k, depth)
    M = np.vstack([b0[0], b0[1], bH[2] + k**2 * bH[0],
                   (mu / k) * (bH[3] - k**2 * bH[1]) - 2 * mu * k * bH[1]])
    rhs = np.array([0.0, 0.0, 0.0, -rho * g * 1.0])  # A = 1
    coef = np.linalg.solve(M, rhs)
    return float(k * bH[0] @ coef)


def deep_layer_rate(k: float, rho: float, g: float, mu: float) -> float:
    """rho g / (2 mu k): the deep-layer limit of :func:`relaxation_rate`."""
    return rho * g / (2.0 * mu * k)


__all__ = ["deep_layer_rate", "relaxation_rate"]
