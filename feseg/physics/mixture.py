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
from feseg.physics.closures import Closures, friction, illposed_indicator, model_constants
from feseg.physics.forms import (
    cauchy_stress,
    continuity_residual,
    convective_acceleration,
    grad_div_residual,
    lithostatic_residual,
    momentum_residual,
    species_residual,
    supg_residual,
)

VELOCITY_AXES = ("x", "y", "z")


@dataclass
class Jet:
    """A state and its derivatives along the mesh axes: u (the model's velocity components),
    grad_u (n_velocity x n_mesh), the pressure p, the unknown concentrations fu and their
    gradients grad_f (each an n_mesh vector). The column's state has no pressure unknown but
    its lithostatic normal stress ``sigma_yy`` (then p is None)."""

    u: Any
    grad_u: Any
    p: Any
    fu: list
    grad_f: list
    sigma_yy: Any = None
    u_mesh: Any = None  # the mesh points' velocity (3-vector; None: a fixed mesh)


@dataclass
class Tests:
    """The test functions of one residual, as jets: w_u, grad_w_u (n_velocity x n_mesh), q (of
    the pressure, or of the column's sigma_yy), w_f, grad_w_f."""

    w_u: Any
    grad_w_u: Any
    q: Any
    w_f: list
    grad_w_f: list


def mesh_jet(u: Any, p: Any, fu: Sequence[Any], sigma_yy: Any = None, grad: Any = ufl.grad,
             u_mesh: Any = None) -> Jet:
    """The jet of fields defined on the mesh (their gradients from ``grad``: ``ufl.grad``, or
    the physical gradient of a mapped mesh, :meth:`feseg.physics.free_surface.GraphMap.grad`,
    whose points move at ``u_mesh``)."""
    return Jet(u, grad(u), p, list(fu), [grad(fi) for fi in fu], sigma_yy, u_mesh)


class Mixture:
    """The closures common to every mixture: kinematics, mixture density, gravity, and the
    residual; subclasses supply :meth:`constitutive` and :meth:`transport`.

    One composition for every model: the geometry enters only through the axes the mesh spans
    (``mesh_axes``) and the velocity components the model carries (``velocity_axes``: (x,) in
    the column, (x, y, z) in the section and the box)."""

    #: the lid condition the model's boundary conditions use: "free-slip" or "no-slip"
    top = "free-slip"

    def __init__(self, msh: mesh.Mesh, cfg: Config, mesh_axes: Sequence[str],
                 velocity_axes: Sequence[str] = VELOCITY_AXES):
        """Constants on ``msh`` (one compiled form serves every parameter value)."""
        self.msh, self.cfg, self.mesh_axes = msh, cfg, tuple(mesh_axes)
        self.velocity_axes = tuple(velocity_axes)
        self.N = cfg.n_species
        self.par, self.mass_c, self.I_window = model_constants(msh, cfg)
        self.one = fem.Constant(msh, PETSc.ScalarType(1.0))
        self.e_n = kinematics.in_mesh_plane((0.0, 1.0, 0.0), self.mesh_axes)  # e_y on the mesh
        #: does the velocity move material within the mesh (advection, continuity)?
        self.in_plane = any(a in self.mesh_axes for a in self.velocity_axes)

    def gravity(self) -> Any:
        """g = g (sin theta, -cos theta, 0) (g = 1), its components along the velocity axes."""
        g3 = (self.par["sin"], -self.par["cos"], 0.0)
        return ufl.as_vector([g3[kinematics.AXES.index(a)] for a in self.velocity_axes])

    def closures(self, jet: Jet) -> Closures:
        """Every derived field of a jet as UFL expressions (:class:`Closures`)."""
        f = [*jet.fu, 1.0 - sum(jet.fu)] if self.N > 1 else [self.one]
        L = kinematics.velocity_gradient(jet.u, self.mesh_axes, self.velocity_axes,
                                         grad=jet.grad_u)
        # the velocity that advects, relative to the mesh points (ALE): u - u_mesh
        u_adv = jet.u if jet.u_mesh is None else jet.u - jet.u_mesh
        cl = Closures(u=jet.u, f=f, p=jet.p, L=L, D=kinematics.strain_rate(L),
                      rho_mix=segregation.mixture_density(f, self.mass_c),
                      u_plane=(kinematics.in_mesh_plane(u_adv, self.mesh_axes)
                               if self.in_plane else None), sigma_yy=jet.sigma_yy,
                      u_adv=u_adv)
        self.constitutive(cl)
        cl.rho_b = cl.phi * cl.rho_mix
        cl.fluxes, cl.speeds = self.transport(cl, jet.grad_f)
        # a_i = u_plane + v_i e_n: the velocity that carries species i (SUPG, entropy
        # viscosity, interface sharpening)
        cl.species_velocity = [(cl.u_plane + v * self.e_n) if self.in_plane else v * self.e_n
                               for v in cl.speeds]
        return cl

    def constitutive(self, cl: Closures) -> None:
        """Fill the stress (``gdot``, ``P``, ``tau``, ``stress``, ``phi``, ...) of ``cl`` from
        its kinematics."""
        raise NotImplementedError

    def transport(self, cl: Closures, grad_f: list) -> tuple[list, list]:
        """The species fluxes J_i and the speeds v_i (along e_n) of the N - 1 unknowns."""
        raise NotImplementedError

    def residual(self, cl: Closures, u_t: Any, f_t: Sequence[Any], tests: Tests, dx: Any,
                 supg_rate: Any = None, cell_size: Any = None, div: Any = ufl.div,
                 grad_div: Any = None) -> Any:
        """The weak form of every model, momentum + (continuity) + species (+ lithostatic):

            int rho_b (u_t + L u - g) . w + stress : grad w dx
              - int q tr L dx                                  (a pressure unknown)
              + sum_i int f_t,i w_i - (u_plane f_i + J_i) . grad w_i dx   (+ SUPG if supg_rate)
              + int (d sigma_yy/dy + rho_b g cos theta) dq/dy dx   (the column's sigma_yy)
              + gamma int tr(L) tr(L_w) dx                     (``grad_div`` = gamma).

        Without in-plane velocity (the column) L u and u_plane vanish and are left out. On a
        moving mesh (:mod:`feseg.physics.free_surface`) u_t and f_t are taken at fixed mesh
        points, L u is L (u - u_mesh), u_plane the relative velocity, ``dx`` the physical
        measure and ``div`` the physical divergence (of the SUPG residual)."""
        acc = u_t + convective_acceleration(cl.L, cl.u_adv) if self.in_plane else u_t
        grad_w = kinematics.velocity_gradient(tests.w_u, self.mesh_axes, self.velocity_axes,
                                              grad=tests.grad_w_u)
        F = momentum_residual(cl.rho_b, acc, self.gravity(), tests.w_u, cl.stress, grad_w, dx)
        if cl.sigma_yy is None:
            F += continuity_residual(cl.L, tests.q, dx)
        if grad_div is not None and self.in_plane:
            F += grad_div_residual(cl.L, grad_w, grad_div, dx)
        for i in range(self.N - 1):
            fi = cl.f[i]
            F += species_residual(f_t[i], fi, tests.w_f[i], cl.fluxes[i], cl.u_plane, dx,
                                  grad_w=tests.grad_w_f[i])
            if supg_rate is not None:
                total = cl.u_plane * fi + cl.fluxes[i]
                F += supg_residual(f_t[i], total, cl.species_velocity[i], cl.D_f,
                                   tests.w_f[i], supg_rate, cell_size, dx,
                                   grad_w=tests.grad_w_f[i], div=div)
        if cl.sigma_yy is not None:
            F += lithostatic_residual(cl.sigma_yy, tests.q, cl.rho_b * self.par["cos"],
                                      self.e_n, dx)
        return F


class GranularMixture(Mixture):
    """The mu(I) mixture of the paper: dilatancy phi(I), stress anisotropy, particle-force
    segregation along e_y and shear-driven diffusion.

        gdot = sqrt(2 D:D + eps^2),  P = smooth max(p, p_min),  I = gdot d sqrt(rho_mix / P),
        tau = mu(I) P D / (gdot / 2),  sigma = -p (I + beta e_y e_y) + tau,
        beta = a tan(theta) / (1 - a tan(theta)),  D_f = b gdot d^2.

    In the column the pressure is p = (1 - a(I) tan theta) sigma_yy of its lithostatic
    sigma_yy (:func:`feseg.physics.rheology.pressure_from_normal_stress`), and the momentum
    balance of u_x sees tau alone.
    """

    def __init__(self, msh: mesh.Mesh, cfg: Config, mesh_axes: Sequence[str],
                 velocity_axes: Sequence[str] = VELOCITY_AXES):
        super().__init__(msh, cfg, mesh_axes, velocity_axes)
        warn_low_pressure_floor(cfg)

    def pressure(self, cl: Closures, gdot: Any) -> Any:
        """The mechanical pressure p: the unknown, or (1 - a(I) tan theta) sigma_yy in the
        column."""
        if cl.sigma_yy is None:
            return cl.p
        k = self.par
        return rheology.pressure_from_normal_stress(
            cl.sigma_yy, gdot, cl.rho_mix, k["tan"], self.cfg["rheology.anisotropy"],
            k["a_constant"], k["pressure_min"], I_max=self.cfg["rheology.fit_I_max"])

    def constitutive(self, cl: Closures) -> None:
        """mu(I) stress with the anisotropic normal stress (see the class docstring)."""
        k = self.par
        cl.gdot = gdot = kinematics.shear_rate(cl.D, k["shear_rate_eps"])
        cl.p = self.pressure(cl, gdot)
        cl.P = P = rheology.smooth_max(cl.p, k["pressure_min"])
        cl.I = I = rheology.inertial_number(gdot, P, cl.rho_mix)
        cl.mu = friction(I, k, self.cfg)
        # the linear fits phi(I), a(I) within their range (rheology.fit_I_max; 0: as they are)
        I_fit = rheology.held_inertial_number(I, self.cfg["rheology.fit_I_max"])
        cl.phi = rheology.packing_fraction(I_fit, k["phi_max"], k["beta"])
        cl.a = a = rheology.anisotropy(I_fit, self.cfg["rheology.anisotropy"], k["a_constant"])
        cl.tau = 2.0 * cl.mu * P / gdot * cl.D
        if cl.sigma_yy is not None:
            cl.stress = cl.tau
            return
        beta = a * k["tan"] / (1.0 - a * k["tan"])
        cl.stress = cauchy_stress(cl.p, cl.tau, beta, ufl.as_vector([0.0, 1.0, 0.0]))

    def illposed_indicator(self, cl: Closures) -> Any:
        """1 where mu(I) is ill-posed (Barker et al. 2015): outside (I_1^N, I_2^N) for the JFP
        law, above I_2^N with the Barker-Gray (2017) regularisation; else 0."""
        return illposed_indicator(cl.I, self.I_window, self.cfg["rheology.regularisation"])

    def transport(self, cl: Closures, grad_f: list) -> tuple[list, list]:
        """J_i = f_i^+ v_i e_y - b gdot d^2 grad f_i with v_i of
        :mod:`feseg.physics.segregation`."""
        k, f = self.par, cl.f
        # the drag's shear rate at the held I (rheology.fit_I_max; 0: gdot as it is)
        gdot_drag = segregation.held_shear_rate(cl.gdot, cl.I, self.cfg["rheology.fit_I_max"])
        cl.inv_eta = segregation.inverse_viscosity(gdot_drag, cl.mu, cl.P, k["pressure_floor"])
        cl.D_f = segregation.diffusivity(cl.gdot, k["b"])
        fluxes, speeds = [], []
        for i in range(self.N - 1):
            seg = segregation.segregation_flux(i, f, self.mass_c, cl.inv_eta, k["cos"], k["c"])
            fluxes.append(segregation.species_flux(seg, cl.D_f, self.e_n, grad_f[i]))
            speeds.append(segregation.segregation_velocity(i, f, self.mass_c, cl.inv_eta,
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

    def constitutive(self, cl: Closures) -> None:
        """tau = 2 eta(f) D, stress = -p I + tau, phi = 1."""
        f = cl.f
        if self.bounded:
            f = [ufl.min_value(ufl.max_value(fi, 0.0), 1.0) for fi in f]
        cl.eta = sum(e * fi for e, fi in zip(self.eta, f, strict=True))
        cl.tau = 2.0 * cl.eta * cl.D
        cl.phi = 1.0 + 0.0 * cl.p
        cl.stress = -cl.p * ufl.Identity(3) + cl.tau
        cl.gdot = kinematics.shear_rate(cl.D, 1e-12)
        cl.I = 0.0 * cl.p

    def illposed_indicator(self, cl: Closures) -> Any:
        """A Newtonian fluid is well posed everywhere: 0."""
        return 0.0 * cl.p

    def transport(self, cl: Closures, grad_f: list) -> tuple[list, list]:
        """No segregation: J_i = -D grad f_i (D = 0 by default: advection by the mixture only,
        J_i = 0 exactly, as before the diffusivity existed)."""
        speeds = [0.0 * cl.p] * (self.N - 1)
        if self.diffusivity == 0.0:
            cl.D_f = 0.0 * cl.p
            zero = ufl.as_vector([0.0] * len(self.mesh_axes))
            return [zero] * (self.N - 1), speeds
        cl.D_f = self.D + 0.0 * cl.p
        return [-self.D * g for g in grad_f], speeds


__all__ = ["GranularMixture", "Jet", "Mixture", "NewtonianMixture", "Tests", "mesh_jet"]
