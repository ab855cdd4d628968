"""The closures and the weak form of an incompressible mixture flow with N transported species,
written once for every geometry that resolves the flow (the y-z cross-section now, the box
later) and for the linear stability analysis, which evaluates the same residual on Fourier jets.

A *jet* is a field together with its derivatives along the mesh axes: the value u (3-vector,
(u_x, u_y, u_z)), its gradient G_u (3 x n_mesh), p, the unknown concentrations f_1..f_{N-1} and
their gradients. On a mesh they come from ``ufl.grad``; for a Fourier mode e^{ikz} on a 1D
profile the z-derivative is k times the partner of a cos/sin pair
(:mod:`feseg.analysis.linear_stability`).

With L = grad u (3x3, derivatives off the mesh are zero; :mod:`feseg.physics.kinematics`):

    rho_b (u_t + L u - g) = div sigma,        div u = tr L = 0,
    f_t + div(u_plane f + J_i) = 0,           J_i = (f_i v_i) e_y - D grad f_i,

with the constitutive closures of a :class:`Mixture` subclass: :class:`GranularMixture` (the
mu(I) mixture of :mod:`feseg.physics.rheology` and :mod:`feseg.physics.segregation`, the model of
the paper) or :class:`NewtonianMixture` (constant viscosity per species, no segregation or
diffusion: the Rayleigh-Taylor benchmarks of geodynamics, run through the same forms).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from petsc4py import PETSc

import ufl
from dolfinx import fem, mesh

from feseg.params import Config, warn_low_pressure_floor
from feseg.physics import kinematics, rheology, segregation
from feseg.physics.closures import friction, illposed_indicator, model_constants
from feseg.physics.forms import (
    cauchy_stress,
    continuity_residual,
    convective_acceleration,
    momentum_residual,
    species_residual,
    supg_residual,
)

VELOCITY_AXES = ("x", "y", "z")


@dataclass
class Jet:
    """A state and its derivatives along the mesh axes: u (3), grad_u (3 x n_mesh), p, the
    unknown concentrations fu and their gradients grad_f (each an n_mesh vector)."""

    u: Any
    grad_u: Any
    p: Any
    fu: list
    grad_f: list


@dataclass
class Tests:
    """The test functions of one residual, as jets: w_u (3), grad_w_u (3 x n_mesh), q, w_f,
    grad_w_f."""

    w_u: Any
    grad_w_u: Any
    q: Any
    w_f: list
    grad_w_f: list


def mesh_jet(u: Any, p: Any, fu: Sequence[Any]) -> Jet:
    """The jet of fields defined on the mesh (their gradients from ``ufl.grad``)."""
    return Jet(u, ufl.grad(u), p, list(fu), [ufl.grad(fi) for fi in fu])


class Mixture:
    """The closures common to every mixture: kinematics, mixture density, gravity, and the
    residual; subclasses supply :meth:`constitutive` and :meth:`transport`."""

    #: the lid condition the model's boundary conditions use: "free-slip" or "no-slip"
    top = "free-slip"

    def __init__(self, msh: mesh.Mesh, cfg: Config, mesh_axes: Sequence[str]):
        """Constants on ``msh`` (one compiled form serves every parameter value)."""
        self.msh, self.cfg, self.mesh_axes = msh, cfg, tuple(mesh_axes)
        self.N = cfg.n_species
        self.par, self.mass_c, self.I_window = model_constants(msh, cfg)
        self.one = fem.Constant(msh, PETSc.ScalarType(1.0))
        self.e_n = kinematics.in_mesh_plane((0.0, 1.0, 0.0), self.mesh_axes)  # e_y on the mesh

    def gravity(self) -> Any:
        """g = g (sin theta, -cos theta, 0) (g = 1)."""
        return ufl.as_vector([self.par["sin"], -self.par["cos"], 0.0])

    def closures(self, jet: Jet) -> dict:
        """Every derived field of a jet as UFL expressions."""
        f = [*jet.fu, 1.0 - sum(jet.fu)] if self.N > 1 else [self.one]
        L = kinematics.velocity_gradient(jet.u, self.mesh_axes, VELOCITY_AXES, grad=jet.grad_u)
        D = kinematics.strain_rate(L)
        cl = {"u": jet.u, "p": jet.p, "f": f, "L": L, "D": D,
              "rho_mix": segregation.mixture_density(f, self.mass_c),
              "u_plane": kinematics.in_mesh_plane(jet.u, self.mesh_axes)}
        cl.update(self.constitutive(cl))
        cl["rho_b"] = cl["phi"] * cl["rho_mix"]
        cl["fluxes"], cl["speeds"] = self.transport(cl, jet.grad_f)
        # a_i = u_plane + v_i e_n: the velocity that carries species i (SUPG, entropy
        # viscosity, interface sharpening)
        cl["species_velocity"] = [cl["u_plane"] + v * self.e_n for v in cl["speeds"]]
        return cl

    def constitutive(self, cl: dict) -> dict:
        """{"sigma", "tau", "phi", "gdot", ...} from the kinematics in ``cl``."""
        raise NotImplementedError

    def transport(self, cl: dict, grad_f: list) -> tuple[list, list]:
        """The species fluxes J_i and the speeds v_i (along e_n) of the N - 1 unknowns."""
        raise NotImplementedError

    def residual(self, cl: dict, u_t: Any, f_t: Sequence[Any], tests: Tests, dx: Any,
                 supg_rate: Any = None, cell_size: Any = None) -> Any:
        """Momentum + continuity + species residual:

            int rho_b (u_t + L u - g) . w + sigma : grad w - q tr L
              + sum_i [f_t,i w_i - (u_plane f_i + J_i) . grad w_i] dx   (+ SUPG if supg_rate).
        """
        acc = u_t + convective_acceleration(cl["L"], cl["u"])
        grad_w = kinematics.velocity_gradient(tests.w_u, self.mesh_axes, VELOCITY_AXES,
                                              grad=tests.grad_w_u)
        F = momentum_residual(cl["rho_b"], acc, self.gravity(), tests.w_u, cl["sigma"], grad_w,
                              dx)
        F += continuity_residual(cl["L"], tests.q, dx)
        for i in range(self.N - 1):
            fi = cl["f"][i]
            F += species_residual(f_t[i], fi, tests.w_f[i], cl["fluxes"][i], cl["u_plane"], dx,
                                  grad_w=tests.grad_w_f[i])
            if supg_rate is not None:
                total = cl["u_plane"] * fi + cl["fluxes"][i]
                F += supg_residual(f_t[i], total, cl["species_velocity"][i], cl["D_f"],
                                   tests.w_f[i], supg_rate, cell_size, dx)
        return F


class GranularMixture(Mixture):
    """The mu(I) mixture of the paper: dilatancy phi(I), stress anisotropy, particle-force
    segregation along e_y and shear-driven diffusion.

        gdot = sqrt(2 D:D + eps^2),  P = smooth max(p, p_min),  I = gdot d sqrt(rho_mix / P),
        tau = mu(I) P D / (gdot / 2),  sigma = -p (I + beta e_y e_y) + tau,
        beta = a tan(theta) / (1 - a tan(theta)),  D_f = b gdot d^2.
    """

    def __init__(self, msh: mesh.Mesh, cfg: Config, mesh_axes: Sequence[str]):
        super().__init__(msh, cfg, mesh_axes)
        warn_low_pressure_floor(cfg)

    def constitutive(self, cl: dict) -> dict:
        """mu(I) stress with the anisotropic normal stress (see the class docstring)."""
        k = self.par
        gdot = kinematics.shear_rate(cl["D"], k["shear_rate_eps"])
        P = rheology.smooth_max(cl["p"], k["pressure_min"])
        I = rheology.inertial_number(gdot, P, cl["rho_mix"])
        mu = friction(I, k, self.cfg)
        phi = rheology.packing_fraction(I, k["phi_max"], k["beta"])
        a = rheology.anisotropy(I, self.cfg["rheology.anisotropy"], k["a_constant"])
        beta = a * k["tan"] / (1.0 - a * k["tan"])
        tau = 2.0 * mu * P / gdot * cl["D"]
        e_y = ufl.as_vector([0.0, 1.0, 0.0])
        return {"gdot": gdot, "P": P, "I": I, "mu": mu, "phi": phi, "tau": tau,
                "sigma": cauchy_stress(cl["p"], tau, beta, e_y)}

    def illposed_indicator(self, cl: dict) -> Any:
        """1 where mu(I) is ill-posed (Barker et al. 2015): outside (I_1^N, I_2^N) for the JFP
        law, above I_2^N with the Barker-Gray (2017) regularisation; else 0."""
        return illposed_indicator(cl["I"], self.I_window, self.cfg["rheology.regularisation"])

    def transport(self, cl: dict, grad_f: list) -> tuple[list, list]:
        """J_i = f_i^+ v_i e_y - b gdot d^2 grad f_i with v_i of
        :mod:`feseg.physics.segregation`."""
        k, f = self.par, cl["f"]
        inv_eta = segregation.inverse_viscosity(cl["gdot"], cl["mu"], cl["P"],
                                                k["pressure_floor"])
        cl["D_f"] = segregation.diffusivity(cl["gdot"], k["b"])
        fluxes, speeds = [], []
        for i in range(self.N - 1):
            seg = segregation.segregation_flux(i, f, self.mass_c, inv_eta, k["cos"], k["c"])
            fluxes.append(segregation.species_flux(seg, cl["D_f"], self.e_n, grad_f[i]))
            speeds.append(segregation.segregation_velocity(i, f, self.mass_c, inv_eta,
                                                           k["cos"], k["c"]))
        return fluxes, speeds


class NewtonianMixture(Mixture):
    """A viscous mixture of N fluids: eta = sum_i eta_i f_i (arithmetic mean), rho = rho_mix,
    phi = 1, tau = 2 eta D, sigma = -p I + tau; species advected by the mixture only (no
    segregation, no diffusion). Gravity is a given vector, by default g = (0, -1, 0): vertical,
    along -e_y (the Rayleigh-Taylor set-ups have no chute slope). With the lid no-slip
    (``top = "no-slip"``) and free-slip walls this is the set-up of van Keken et al. (1997) and
    of the Rayleigh-Taylor growth rates:

        rho_mix (u_t + L u - g) = div(-p I + 2 eta(f) D),   div u = 0,   f_t + u . grad f = 0.
    """

    top = "no-slip"

    def __init__(self, msh: mesh.Mesh, cfg: Config, mesh_axes: Sequence[str],
                 viscosities: Sequence[float] = (1.0,),
                 gravity: Sequence[float] = (0.0, -1.0, 0.0), bounded: bool = False,
                 diffusivity: float = 0.0):
        """``viscosities``: eta_i per species (one value: all equal).

        ``gravity``: the vector g in the velocity axes (x, y, z), in units of the g of feseg's
        scales. Its magnitude sets the body force against the inertia rho u_t: a large |g|
        with the eta_i scaled by the same factor keeps the time scale eta / (delta rho |g| h)
        and makes the flow Stokes-like.

        ``bounded``: the viscosity sees the concentrations clipped to [0, 1],
        eta = sum_i eta_i min(max(f_i, 0), 1), so that the over- and undershoots of an
        unlimited advection scheme at a sharp front cannot take eta out of
        [min eta_i, max eta_i] (or below 0). Off by default: the clip has no derivative at
        f = 0 and 1 (linearisations about pure layers).

        ``diffusivity``: a constant D >= 0 in J_i = -D grad f_i (0: pure advection, the
        benchmark's physics; a small D is a numerical regularisation of unresolved fronts).
        """
        super().__init__(msh, cfg, mesh_axes)
        eta = list(viscosities) * (self.N if len(viscosities) == 1 else 1)
        if len(eta) != self.N or min(eta) <= 0:
            raise ValueError(f"viscosities must be {self.N} positive values (got {viscosities})")
        g = [float(c) for c in gravity]
        if len(g) != 3:
            raise ValueError(f"gravity must be a 3-vector (x, y, z) (got {gravity})")
        self.eta = [fem.Constant(msh, PETSc.ScalarType(e)) for e in eta]
        self.g = [fem.Constant(msh, PETSc.ScalarType(c)) for c in g]
        self.bounded = bounded
        if diffusivity < 0:
            raise ValueError(f"diffusivity must be >= 0 (got {diffusivity})")
        self.diffusivity = float(diffusivity)
        self.D = fem.Constant(msh, PETSc.ScalarType(diffusivity))

    def gravity(self) -> Any:
        """The constant vector g of the constructor (default (0, -1, 0))."""
        return ufl.as_vector(self.g)

    def constitutive(self, cl: dict) -> dict:
        """tau = 2 eta(f) D, sigma = -p I + tau, phi = 1."""
        f = cl["f"]
        if self.bounded:
            f = [ufl.min_value(ufl.max_value(fi, 0.0), 1.0) for fi in f]
        eta = sum(e * fi for e, fi in zip(self.eta, f, strict=True))
        tau = 2.0 * eta * cl["D"]
        return {"eta": eta, "tau": tau, "phi": 1.0 + 0.0 * cl["p"],
                "sigma": -cl["p"] * ufl.Identity(3) + tau,
                "gdot": kinematics.shear_rate(cl["D"], 1e-12), "I": 0.0 * cl["p"]}

    def illposed_indicator(self, cl: dict) -> Any:
        """A Newtonian fluid is well posed everywhere: 0."""
        return 0.0 * cl["p"]

    def transport(self, cl: dict, grad_f: list) -> tuple[list, list]:
        """No segregation: J_i = -D grad f_i (D = 0 by default: advection by the mixture only,
        J_i = 0 exactly, as before the diffusivity existed)."""
        speeds = [0.0 * cl["p"]] * (self.N - 1)
        if self.diffusivity == 0.0:
            cl["D_f"] = 0.0 * cl["p"]
            zero = ufl.as_vector([0.0] * len(self.mesh_axes))
            return [zero] * (self.N - 1), speeds
        cl["D_f"] = self.D + 0.0 * cl["p"]
        return [-self.D * g for g in grad_f], speeds


__all__ = ["GranularMixture", "Jet", "Mixture", "NewtonianMixture", "Tests", "mesh_jet"]
