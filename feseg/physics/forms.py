"""Weak forms shared by every dimension.

Momentum (in 1D, where P comes from a column integral, the pressure and advection terms are
absent; in 2D/3D sigma = -p (I + beta n n) + tau, see :func:`cauchy_stress`):

    int rho_b (du/dt - g) . w dx + int tau : grad(w) dx = 0,   tau = mu(I) P D / (gdot / 2)

Species i (advection by the in-plane mixture velocity plus segregation and diffusion, no flux
through any boundary):

    int (df_i/dt) w_i dx - int (u f_i + J_i) . grad(w_i) dx = 0

Lithostatic normal stress (the 1D closure of the y-momentum balance): sigma = sigma_yy obeys
d sigma/dn = -rho_b g cos(theta) with sigma = 0 at the free surface (Dirichlet). It is a first-
order ODE; its least-squares Galerkin form

    int (d sigma/dn + rho_b g cos(theta)) dq/dn dx = 0   for all q with q(h) = 0

makes, for continuous P1, every cell balance exact: sigma_j - sigma_{j+1} = int_K rho_b g cos(theta)
(no odd-even decoupling, unlike the plain Galerkin form of a first-order equation).
"""

from __future__ import annotations

from typing import Any

import ufl


def momentum_residual(
    rho_b: Any, u_t: Any, gravity: Any, w: Any, tau: Any, grad_w: Any, dx: Any
) -> Any:
    """R_u(w) = int rho_b (u_t - g) . w dx + int tau : grad(w) dx."""
    return ufl.inner(rho_b * (u_t - gravity), w) * dx + ufl.inner(tau, grad_w) * dx


def species_residual(f_t: Any, f: Any, w: Any, flux: Any, u_plane: Any | None, dx: Any,
                     grad_w: Any = None) -> Any:
    """R_f(w) = int f_t w dx - int (u f + J) . grad(w) dx  (zero total flux on the boundary);
    ``grad_w`` replaces ``ufl.grad(w)`` (Fourier jets)."""
    total = flux if u_plane is None else flux + u_plane * f
    grad_w = ufl.grad(w) if grad_w is None else grad_w
    return f_t * w * dx - ufl.inner(total, grad_w) * dx


def lithostatic_residual(sigma: Any, q: Any, weight: Any, normal_up: Any, dx: Any) -> Any:
    """Least-squares residual of d sigma/dn = -weight: int (sigma_n + weight) q_n dx."""
    dn = lambda z: ufl.dot(ufl.grad(z), normal_up)
    return (dn(sigma) + weight) * dn(q) * dx


def continuity_residual(L: Any, q: Any, dx: Any) -> Any:
    """R_p(q) = -int q div(u) dx with div(u) = tr(L) (incompressible mixture velocity)."""
    return -q * ufl.tr(L) * dx


def grad_div_residual(L: Any, L_w: Any, gamma: Any, dx: Any) -> Any:
    """Grad-div stabilisation gamma int div(u) div(w) dx (div = tr L): consistent (div u = 0
    for the exact flow), it penalises the pointwise divergence that the Taylor-Hood pair
    leaves (div u is zero only against the Q_{k-1} pressure space). That divergence is a
    source of the species carried in conservative form, largest in the fluidised skin of a
    free surface (``numerics.grad_div``; Olshanskii & Reusken 2004, John et al. 2017)."""
    return gamma * ufl.tr(L) * ufl.tr(L_w) * dx


def cauchy_stress(p: Any, tau: Any, beta: Any, normal3: Any) -> Any:
    """sigma = -p (I + beta n n) + tau: the isotropic pressure, the extra normal stress on planes
    parallel to the base (beta = a tan(theta) / (1 - a tan(theta)), so that the normal stress
    there is p / (1 - a tan(theta)), the 1D closure P = (1 - a tan(theta)) sigma_yy), and the
    deviatoric mu(I) stress."""
    return -p * (ufl.Identity(3) + beta * ufl.outer(normal3, normal3)) + tau


def convective_acceleration(L: Any, u3: Any) -> Any:
    """(u . grad) u = L u for the 3x3 velocity gradient L (derivatives off the mesh are 0)."""
    return L * u3


def supg_residual(f_t: Any, total_flux: Any, velocity: Any, D: Any, w: Any, rate: Any,
                  h: Any, dx: Any, grad_w: Any = None, div: Any = ufl.div) -> Any:
    """SUPG term int tau (a . grad w) R dx of the species equation (Brooks & Hughes 1982).

    R = df/dt + div(u f + J) is the strong residual (zero for the exact solution, so the term is
    consistent), a = u + v_i e_n the velocity of the species (mixture plus segregation), and
    tau = (rate^2 + (2|a|/h)^2 + 9 (4 D / h^2)^2)^(-1/2) with ``rate`` = 2/dt (the BDF weight)
    and h the element length over the degree. ``grad_w`` and ``div`` replace ``ufl.grad(w)``
    and ``ufl.div`` (a mapped mesh's physical derivatives).
    """
    R = f_t + div(total_flux)
    amag = ufl.sqrt(ufl.dot(velocity, velocity) + 1e-30)
    tau = 1.0 / ufl.sqrt(rate**2 + (2.0 * amag / h) ** 2 + 9.0 * (4.0 * D / h**2) ** 2)
    grad_w = ufl.grad(w) if grad_w is None else grad_w
    return tau * ufl.dot(velocity, grad_w) * R * dx
