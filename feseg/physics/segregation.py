"""Particle-force segregation and shear-driven diffusion for N species of one size.

For species i with particle mass m_i (same diameter d, so m_i is proportional to rho_i),
Tripathi & Khakhar (2013) and Sahu et al. (2023) give the segregation velocity along the
upward normal e_n to the base

    v_i = -(g cos(theta) / (c pi eta d)) sum_j (m_i - m_j) f_j  e_n
        = -(g cos(theta) / (c pi eta d)) (m_i - m_mix) e_n,      m_mix = sum_j m_j f_j,

(the second form uses sum_j f_j = 1), so that sum_i f_i v_i = 0: the mixture does not move.
The diffusivity is D = b gdot d^2. Species flux: J_i = f_i v_i - D grad f_i.

In the discrete equations the segregation flux is written pairwise,

    f_i v_i = -(g cos(theta) / (c pi eta d)) sum_j (m_i - m_j) f_i^+ f_j^+,

with the smooth positive part f^+ = (f + sqrt(f^2 + delta^2)) / 2. It equals f_i v_i for
f >= 0 (up to delta = 1e-9), keeps sum_i f_i v_i = 0 exactly (the sum is antisymmetric), and
switches the flux off where a discrete f dips below zero, so a Galerkin undershoot at the
free surface cannot feed itself (without it the top node runs away below f = 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import ufl

from feseg.physics.rheology import held_inertial_number


def mixture_mass(f: Sequence[Any], masses: Sequence[float]) -> Any:
    """m_mix = sum_j m_j f_j (mean particle mass; rho_mix = (6/pi) m_mix for d = 1)."""
    return sum(m * fj for m, fj in zip(masses, f, strict=True))


def mixture_density(f: Sequence[Any], masses: Sequence[float], d: float = 1.0) -> Any:
    """rho_mix = sum_j rho_j f_j with rho_j = m_j / (pi d^3 / 6)."""
    return mixture_mass(f, masses) * 6.0 / (math.pi * d**3)


def positive_part(f: Any, delta: float = 1e-9) -> Any:
    """Smooth max(f, 0): (f + sqrt(f^2 + delta^2)) / 2."""
    return 0.5 * (f + ufl.sqrt(f * f + delta * delta))


def segregation_flux(
    i: int, f: Sequence[Any], masses: Sequence[float], inv_viscosity: Any, g_normal: float,
    c: float, d: float = 1.0, delta: float = 1e-9,
) -> Any:
    """f_i v_i = -(g cos(theta) / (c pi eta d)) sum_j (m_i - m_j) f_i^+ f_j^+ (along e_n)."""
    fi = positive_part(f[i], delta)
    s = sum((masses[i] - mj) * positive_part(fj, delta)
            for j, (mj, fj) in enumerate(zip(masses, f, strict=True)) if j != i)
    return -g_normal * inv_viscosity * fi * s / (c * math.pi * d)


def segregation_velocity(i: int, f: Sequence[Any], masses: Sequence[float], inv_viscosity: Any,
                         g_normal: float, c: float, d: float = 1.0, delta: float = 1e-9) -> Any:
    """v_i = -(g cos(theta) / (c pi eta d)) sum_j (m_i - m_j) f_j^+ (along e_n): the speed that
    carries species i, for stabilisation (the flux is f_i^+ v_i)."""
    s = sum((masses[i] - mj) * positive_part(fj, delta)
            for j, (mj, fj) in enumerate(zip(masses, f, strict=True)) if j != i)
    return -g_normal * inv_viscosity * s / (c * math.pi * d)


def diffusivity(shear_rate: Any, b: float, d: float = 1.0) -> Any:
    """D = b gdot d^2."""
    return b * shear_rate * d**2


def species_flux(seg_flux: Any, D: Any, normal: Any, grad_f_i: Any) -> Any:
    """J_i = (f_i v_i) e_n - D grad f_i (segregation plus diffusion)."""
    return seg_flux * normal - D * grad_f_i


def held_shear_rate(shear_rate: Any, I: Any, I_max: float) -> Any:
    """gdot I_h / I with I_h = :func:`feseg.physics.rheology.held_inertial_number` (I_max = 0:
    gdot as it is): the shear rate at the same P whose inertial number is held at I_max.

    The drag 1/eta = gdot / (mu P) of the intruder model is a dense-flow law. In the fluidised
    skin of a free surface over an overturn (P -> 0, I ~ 1.7e4) gdot is thirteen times that of
    the node below, and 1/eta, so the segregation velocity, 25 times: the heavy species is
    swept out of the top node faster than the mesh resolves and f goes below 0 within 0.1 time
    units (docs/model-2d.md, *Free surface*). Held at I_max (``rheology.fit_I_max``, which holds
    phi(I) and a(I) too), 1/eta there is bounded by I_max / (mu d sqrt(rho P_s))."""
    if I_max <= 0:
        return shear_rate
    return shear_rate * held_inertial_number(I, I_max) / I


def inverse_viscosity(shear_rate: Any, mu: Any, pressure: Any, floor: Any = 0.0) -> Any:
    """1/eta = gdot / (mu P_s), P_s = (P^4 + P_floor^4)^(1/4): never divides by gdot -> 0.

    At the free surface P -> 0 and the intruder model behind v_i (a grain dragged through a
    viscous continuum) no longer applies: within about one grain layer of the surface, 1/eta
    grows like (h - y)^(-1/2), and in the unresolved top cell the Galerkin solution drives the
    top node below f = 0. The floor (``segregation.pressure_floor``; default ``auto``, the
    weight of the top two node intervals, see
    :func:`feseg.physics.closures.segregation_pressure_floor`) bounds 1/eta there and changes P_s by
    < 1.5 % where P > 2 P_floor.
    """
    if not (isinstance(floor, (int, float)) and floor == 0):
        pressure = (pressure**4 + floor**4) ** 0.25
    return shear_rate / (mu * pressure)


__all__ = [
    "diffusivity",
    "held_shear_rate",
    "inverse_viscosity",
    "mixture_density",
    "mixture_mass",
    "positive_part",
    "segregation_flux",
    "segregation_velocity",
    "species_flux",
]
