"""The layer's geometry as the forms see it: a flat lid, or a free surface y = h(t) + eta(., t).

Every model mesh spans 0 <= Y <= h(t) (the mesh is rescaled in y to the dilatant height, nodal
values kept, as in the column). With ``domain.surface = "free"`` the physical layer is the graph

    x(X) = X + Yhat eta(X) e_y,      Yhat = Y / h,      0 <= Y <= h,

so the surface Y = h sits at y = h + eta. The relief eta is an unknown of the mixed space, a
function of the horizontal coordinates extended constantly in Y (:meth:`GraphMap.extension`);
its mean over the surface is held at zero by a global multiplier, so the dilatancy law keeps the
mean height, h = h_min phi_max / <phi>, and eta carries the relief about it.

The forms are written on the mesh with the map's Jacobian F = dx/dX = I + e_y grad_X(Yhat eta)
(the ALE forms on a fixed reference; UFL differentiates through the map, so Newton keeps its
exact Jacobian):

    grad_x v = grad_X v F^{-1},     dx = det(F) dX,     u_mesh = Yhat eta_t e_y,

with eta_t the BDF derivative at fixed X. The momentum balance is advected by u - u_mesh; the
species are written in the conservative ALE form

    int BDF(J f_i) w dX - int ((u - u_mesh) f_i + J_i) . grad_x w J dX = 0,   J = det F,

with J_k = 1 + (eta_k + Y d_Y eta_k) / h_k at each BDF level (its own height: the inventory
int f_i J dX / (h W), the column's mean f_i, is then kept to round-off), and the surface moves
by the kinematic condition

    eta_t = u . N,     N = e_y - grad_h eta   (the unnormalised normal of the graph),

imposed on the surface facets. The traction sigma . n = 0 there is natural. :class:`FlatLid` is
the same interface for the flat lid: the identity map (the forms are then those of the lid model
exactly).
"""

from __future__ import annotations

from typing import Any

from petsc4py import PETSc

import ufl
from dolfinx import fem, mesh

from feseg.physics.kinematics import AXES


class WeightedMeasure:
    """``integrand * WeightedMeasure(weight, dx)`` = ``(integrand * weight) * dx``: the physical
    measure det(F) dX written where the forms expect a measure."""

    def __init__(self, weight: Any, measure: ufl.Measure):
        self.weight, self.measure = weight, measure

    def __rmul__(self, integrand: Any) -> ufl.Form:
        return (integrand * self.weight) * self.measure


class FlatLid:
    """The identity map: the mesh is the layer (the flat lid at Y = h)."""

    free = False

    def __init__(self, msh: mesh.Mesh, iy: int, dx: ufl.Measure):
        self.msh, self.iy, self.dx_ref = msh, iy, dx
        self.dx = dx
        self.J = 1.0

    def grad(self, v: Any) -> Any:
        """The gradient on the mesh."""
        return ufl.grad(v)

    def div(self, v: Any) -> Any:
        """The divergence on the mesh."""
        return ufl.div(v)

    def height(self) -> Any:
        """The physical y of a mesh point: Y."""
        return ufl.SpatialCoordinate(self.msh)[self.iy]


class GraphMap(FlatLid):
    """x = X + (Y / h) eta e_y (the module docstring) for the relief ``eta`` (a scalar UFL
    field of the mesh) and the mesh height ``h_mesh`` (a Constant kept at the mesh's h)."""

    free = True

    def __init__(self, msh: mesh.Mesh, iy: int, dx: ufl.Measure, eta: Any,
                 h_mesh: fem.Constant, degree: int = 2):
        super().__init__(msh, iy, dx)
        self.eta, self.h_mesh, self.degree = eta, h_mesh, degree
        n = msh.topology.dim
        X = ufl.SpatialCoordinate(msh)
        self.Y, self.Yhat = X[iy], X[iy] / h_mesh
        self.e_y = ufl.as_vector([1.0 if b == iy else 0.0 for b in range(n)])
        self.F = ufl.Identity(n) + ufl.outer(self.e_y, ufl.grad(self.Yhat * eta))
        self.J = ufl.det(self.F)
        self.Finv = ufl.inv(self.F)
        self.dx = WeightedMeasure(self.J, dx)

    def grad(self, v: Any) -> Any:
        """grad_x v = grad_X v F^{-1} (a scalar's gradient as a vector, a vector's as a
        matrix)."""
        return ufl.dot(ufl.grad(v), self.Finv)

    def div(self, v: Any) -> Any:
        """div_x v = tr(grad_x v)."""
        return ufl.tr(self.grad(v))

    def height(self) -> Any:
        """The physical y = Y + Yhat eta of a mesh point."""
        return self.Y + self.Yhat * self.eta

    def volume_factor(self, eta_k: Any, h_k: Any) -> Any:
        """J_k = 1 + (eta_k + Y d_Y eta_k) / h_k: det F of a BDF level on its own height (the
        layer's thickness at fixed Yhat over the level's mean height)."""
        return 1.0 + (eta_k + self.Y * ufl.grad(eta_k)[self.iy]) / h_k

    def mesh_velocity(self, eta_t: Any, velocity_axes: tuple[str, ...]) -> Any:
        """u_mesh = Yhat eta_t e_y in the velocity's components (the mesh points' velocity at
        fixed X; the uniform dilatant stretch is not in it, as nodal values are kept when h
        changes)."""
        return ufl.as_vector([self.Yhat * eta_t if a == "y" else 0.0 for a in velocity_axes])

    def normal_flux(self, u: Any, velocity_axes: tuple[str, ...], mesh_axes: tuple[str, ...]
                    ) -> Any:
        """u . N on the surface, N = e_y - grad_h eta (the horizontal mesh axes' derivatives
        of eta at fixed Y, which on the surface are those along the graph)."""
        g = ufl.grad(self.eta)
        flux = u[velocity_axes.index("y")]
        for b, axis in enumerate(mesh_axes):
            if axis != "y" and axis in velocity_axes:
                flux = flux - u[velocity_axes.index(axis)] * g[b]
        return flux

    def kinematic_residual(self, eta_t: Any, u: Any, psi: Any, ds_top: ufl.Measure,
                           velocity_axes: tuple[str, ...], mesh_axes: tuple[str, ...],
                           supg_rate: Any = None, diffusion: Any = None) -> Any:
        """int_surface (eta_t - u . N) psi dA (the projected measure of the graph), plus

        * with ``supg_rate`` (2 / dt): the SUPG term of the surface's advection equation
          eta_t + u_h . grad_h eta = u_y, int tau (u_h . grad_h psi) R dA with its residual
          R = eta_t - u . N and tau = (rate^2 + (2 |u_h| / h_s)^2)^(-1/2), h_s the surface
          cell's diameter over the degree, as for the species (consistent: R = 0 for the exact
          surface);
        * with ``diffusion`` kappa_s: a surface diffusion int kappa_s grad_h eta . grad_h psi dA
          (keeps the mean relief; not consistent: it smooths the relief at the rate kappa_s k^2).
        """
        R = eta_t - self.normal_flux(u, velocity_axes, mesh_axes)
        F = R * psi * ds_top
        hor = [b for b, a in enumerate(mesh_axes) if a != "y"]
        if supg_rate is not None:
            a_h = ufl.as_vector([u[velocity_axes.index(mesh_axes[b])] for b in hor])
            g_psi = ufl.as_vector([ufl.grad(psi)[b] for b in hor])
            h_s = ufl.CellDiameter(self.msh) / self.degree
            amag = ufl.sqrt(ufl.dot(a_h, a_h) + 1e-30)
            tau = 1.0 / ufl.sqrt(supg_rate**2 + (2.0 * amag / h_s) ** 2)
            F += tau * ufl.dot(a_h, g_psi) * R * ds_top
        if diffusion is not None:
            g_eta, g_psi = ufl.grad(self.eta), ufl.grad(psi)
            F += diffusion * sum(g_eta[b] * g_psi[b] for b in hor) * ds_top
        return F

    def capillary_residual(self, w_u: Any, tension: Any, ds_top: ufl.Measure,
                           velocity_axes: tuple[str, ...], mesh_axes: tuple[str, ...]) -> Any:
        """int_Gamma gamma_s div_Gamma w dGamma: a surface tension gamma_s on the surface (the
        weak Laplace traction -gamma_s kappa n, integrated by parts on the closed periodic
        surface), div_Gamma w = tr((I - n n) grad_x w) of the test velocity's in-mesh
        components, n = N / |N|, dGamma = |N| dA."""
        g = ufl.grad(self.eta)
        slopes = {a: g[b] for b, a in enumerate(mesh_axes) if a != "y"}
        return tension * capillary_density(slopes, self.grad(w_u), velocity_axes,
                                           mesh_axes) * ds_top

    def extension(self, psi: Any, scale: Any) -> Any:
        """int scale d_Y eta d_Y psi dX: eta constant along Y below the surface (the rows of
        the nodes off the surface; on the structured meshes of feseg this makes eta exactly
        Y-invariant, since 1^T K_Y = 0 leaves the surface rows to the kinematic condition)."""
        return scale * ufl.grad(self.eta)[self.iy] * ufl.grad(psi)[self.iy] * self.dx_ref


def capillary_density(slopes: dict[str, Any], grad_w: Any, velocity_axes: tuple[str, ...],
                      mesh_axes: tuple[str, ...]) -> Any:
    """div_Gamma w |N| of the graph y = h + eta with the slopes {axis: d eta / d axis} along
    the horizontal mesh axes: N = e_y - grad_h eta, n = N / |N|, div_Gamma w =
    tr((I - n n) grad_x w) of the in-mesh rows of the physical gradient ``grad_w`` (rows:
    ``velocity_axes``, columns: ``mesh_axes``), times dGamma / dA = |N|. The mesh form
    (:meth:`GraphMap.capillary_residual`) and the Fourier-jet one of the linear theory share it."""
    N = ufl.as_vector([1.0 if a == "y" else -slopes[a] for a in mesh_axes])
    nN = ufl.sqrt(ufl.dot(N, N))
    n = N / nN
    Gm = ufl.as_matrix([[grad_w[velocity_axes.index(a), j] for j in range(len(mesh_axes))]
                        for a in mesh_axes])
    P = ufl.Identity(len(mesh_axes)) - ufl.outer(n, n)
    return ufl.tr(P * Gm) * nN


def surface_constant(msh: mesh.Mesh, value: float) -> fem.Constant:
    """A scalar Constant (a height of the map)."""
    return fem.Constant(msh, PETSc.ScalarType(value))


__all__ = ["AXES", "FlatLid", "GraphMap", "WeightedMeasure", "capillary_density",
           "surface_constant"]
