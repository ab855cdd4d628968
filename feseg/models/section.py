"""The 2D (y-z) cross-section of the periodic chute: invariant along x (downslope), periodic in z
(cross-slope, width W), 0 <= y <= h(t) normal to the base.

Unknowns in ONE mixed space on a structured quadrilateral mesh:

* u = (u_x, u_y, u_z)    Q2 (u_x carries the downslope shear, u_y and u_z the overturning),
* p                      Q1 (Taylor-Hood: inf-sup stable),
* f = (f_1..f_{N-1})     Q2 (f_N = 1 - sum f_i), the degree of the velocity, as in 1D.

With L = grad u (3x3, x-derivatives zero, :mod:`feseg.physics.kinematics`), D = sym L,
gdot = sqrt(2 D:D + eps^2), I = gdot d sqrt(rho_mix / p_eff), p_eff = smooth max(p, p_min):

    rho_b (du/dt + L u - g) = div sigma,          g = g (sin theta, -cos theta, 0),
    sigma = -p (I + beta e_y e_y) + mu(I) p_eff D / (gdot / 2),
    div u = 0,
    df_i/dt + div(u f_i + (f_i v_i) e_y - D grad f_i) = 0,

with rho_b = phi(I) rho_mix, beta = a tan(theta) / (1 - a tan(theta)) (the stress anisotropy
as an extra normal stress on planes parallel to the base: in x-, z-invariant flow the normal
stress there is p / (1 - a tan(theta)), which is the 1D closure P = (1 - a tan(theta)) sigma_yy
exactly), and the segregation flux and diffusivity of :mod:`feseg.physics.segregation`.

Boundaries: no slip at the base; a flat free-slip lid (u_y = 0, zero tangential traction), or
(``domain.surface = "free"``) a traction-free surface y = h + eta whose relief eta is one more
field of the mixed space, the forms written with the graph map of
:mod:`feseg.physics.free_surface` (ALE);
periodic sides (:mod:`feseg.fem.periodic`) or side walls: free-slip (u_z = 0), no-slip (u = 0) or
Coulomb friction (u_z = 0 and a tangential traction mu_w P against the slip). Zero total species
flux through every boundary (natural). The pressure gauge is one global multiplier: the mean of p
over the lid is zero, so the lid carries no mean normal load and the z-invariant state is the
1D column's (p = 0 at the surface).

The layer height h(t) = h_min phi_max / <phi> is applied by rescaling the mesh in y, as in 1D.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator

from mpi4py import MPI
from petsc4py import PETSc

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem, la, mesh

from feseg.fem.linear_solvers import attach_splits
from feseg.fem.newton import newton_options, reason_name
from feseg.fem.periodic import PeriodicMap, PeriodicNonlinearProblem
from feseg.models import initial
from feseg.models.base import (
    ModelBase,
    core_columns,
    core_integrands,
    core_scalars,
    grade_towards_surface,
)
from feseg.params import Config
from feseg.physics import rheology
from feseg.physics.closures import Closures
from feseg.physics.entropy_viscosity import EntropyViscosity
from feseg.physics.fluctuations import Fluctuations
from feseg.physics.free_surface import FlatLid, GraphMap
from feseg.physics.interface_sharpening import InterfaceSharpening
from feseg.physics.mixture import GranularMixture, Mixture, Tests, mesh_jet

MESH_AXES = ("y", "z")
VELOCITY_AXES = ("x", "y", "z")
#: the in-plane speed below which numerics.plane_rtol measures absolutely (sqrt(g d))
PLANE_FLOOR = 1.0e-6

__all__ = ["CrossSectionModel", "reason_name", "section_mesh"]


def section_mesh(comm: MPI.Comm, ny: int, nz: int, h: float, width: float,
                 grading: float) -> mesh.Mesh:
    """Quadrilaterals on [0, h] x [0, W] (coordinates x[0] = y, x[1] = z), graded toward the
    surface in y with the map of :func:`feseg.models.column.interval_mesh`."""
    msh = mesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([h, width])], [ny, nz],
                                mesh.CellType.quadrilateral,
                                ghost_mode=mesh.GhostMode.shared_facet)
    grade_towards_surface(msh, 0, h, grading)
    return msh


def cells_along(cfg: Config, axis: str) -> int:
    """numerics.cells_<axis> (z across, x downslope), or (0) cells of aspect ~1 at the mean y
    spacing over domain.width (z) or domain.length (x)."""
    n = cfg[f"numerics.cells_{axis}"]
    if n:
        return n
    extent = cfg["domain.width"] if axis == "z" else cfg["domain.length"]
    return max(2, round(extent / (cfg["chute.h_min"] / cfg["numerics.cells"])))


class CrossSectionModel(ModelBase):
    """Spaces, closures, residual and solver of the cross-section, built once and reused.

    The geometry enters only through :attr:`MESH_AXES` (the axes the mesh spans, in the order of
    its coordinates), :meth:`make_mesh`, :meth:`periodic_directions` and
    :meth:`interface_displacement`: :class:`feseg.models.box.BoxModel` is this model on a 3D
    mesh."""

    captures_overturning = True
    MESH_AXES = MESH_AXES
    #: SUPG on the free surface's kinematic condition (with SUPG species transport)? An
    #: experiment, off: on the demo case at 24 x 20 (p_min 0.5) it took 566 steps (256
    #: rejected) to the bounds stop at t = 508.8, against 168 (42) to t = 499.8 without it
    #: (docs/model-2d.md, "Free surface")
    surface_supg = False
    #: the frames in ParaView: X = z, Y = y (the base at the bottom of the default view),
    #: Z = -x (right-handed: the viewer looks downslope), u written as (u_z, u_y, -u_x)
    paraview_frame = ((1, 0), (2, 1, 0), (1.0, 1.0, -1.0))

    def __init__(self, cfg: Config, comm: MPI.Comm = MPI.COMM_WORLD,
                 prefix: str = "feseg_section_", source=None,
                 physics: Callable[..., Mixture] = GranularMixture):
        """``source(model, tests) -> ufl.Form`` is added to the residual (manufactured
        solutions); None for the physical model. ``physics(msh, cfg, mesh_axes)`` builds the
        closures (:mod:`feseg.physics.mixture`): the granular mixture of the paper by default."""
        self.cfg, self.comm, self.prefix = cfg, comm, prefix
        self.N = cfg.n_species
        self.masses = [float(m) for m in cfg.masses]
        nu = cfg.sections["numerics"]
        self.k = k = nu["degree"]
        self.h_ref = self.h = cfg["chute.h_min"]
        self.width = cfg["domain.width"]
        self.iy, self.iz = self.MESH_AXES.index("y"), self.MESH_AXES.index("z")
        self.nz = cells_along(cfg, "z")
        self.msh = self.make_mesh(nu)
        self._x_ref = self.msh.geometry.x[:, self.iy].copy()
        cell = self.msh.basix_cell()
        elems = [basix.ufl.element("Lagrange", cell, k, shape=(3,)),
                 basix.ufl.element("Lagrange", cell, max(k - 1, 1))]
        if self.N > 1:
            elems.append(basix.ufl.element("Lagrange", cell, k, shape=(self.N - 1,)))
        #: a free surface: its relief eta in the mixed space (:mod:`feseg.physics.free_surface`)
        self.free_surface = cfg["domain.surface"] == "free"
        if self.free_surface:
            elems.append(basix.ufl.element("Lagrange", cell, k))
        self.i_eta = len(elems) - 1 if self.free_surface else None
        self.W = fem.functionspace(self.msh, basix.ufl.mixed_element(elems))
        self.w = fem.Function(self.W, name="state")
        self.w_n, self.w_nm1, self.w_tmp = (fem.Function(self.W) for _ in range(3))
        self.physics = physics(self.msh, cfg, self.MESH_AXES)
        self.one = self.physics.one
        self.alpha = [fem.Constant(self.msh, PETSc.ScalarType(c)) for c in (1.0, -1.0, 0.0)]
        self.idx_u = np.asarray(self.W.sub(0).collapse()[1]).ravel()
        self.idx_p = np.asarray(self.W.sub(1).collapse()[1]).ravel()
        self.idx_f = np.asarray(self.W.sub(2).collapse()[1]).ravel() if self.N > 1 else None
        self.idx_eta = (np.asarray(self.W.sub(self.i_eta).collapse()[1]).ravel()
                        if self.free_surface else None)
        # the mesh's height and those of the two BDF levels (the map of the free surface)
        self.h_mesh, self.h_levels = (fem.Constant(self.msh, PETSc.ScalarType(self.h)),
                                      [fem.Constant(self.msh, PETSc.ScalarType(self.h))
                                       for _ in range(2)])
        self.par, self.mass_c = self.physics.par, self.physics.mass_c
        self.I_window = self.physics.I_window
        self.tan = math.tan(cfg.theta)
        fdim = self.msh.topology.dim - 1
        top = mesh.locate_entities_boundary(self.msh, fdim,
                                            lambda x: np.isclose(x[self.iy], self.h_ref))
        walls = (mesh.locate_entities_boundary(
            self.msh, fdim, lambda x: np.isclose(x[self.iz], 0.0) | np.isclose(x[self.iz],
                                                                                self.width))
            if cfg["domain.sides"] != "periodic" else np.zeros(0, dtype=np.int32))
        ids = np.concatenate([np.full(top.size, 2), np.full(walls.size, 3)]).astype(np.int32)
        facets = np.concatenate([top, walls]).astype(np.int32)
        order = np.argsort(facets)
        tags = mesh.meshtags(self.msh, fdim, facets[order], ids[order])
        self.ds_top = ufl.Measure("ds", domain=self.msh, subdomain_data=tags, subdomain_id=2)
        self.ds_walls = ufl.Measure("ds", domain=self.msh, subdomain_data=tags, subdomain_id=3)
        # the closures (mu(I), phi(I), 1/gdot) are not polynomials: 3k + 2 by default
        qdeg = nu["quadrature_degree"] or 3 * k + 2
        self.dx = ufl.Measure("dx", domain=self.msh, metadata={"quadrature_degree": qdeg})
        self._maps = {}
        #: the physical measure of the diagnostics (det F dX on a free surface)
        self.dx_phys = self.surface_map(self.w_tmp).dx
        self.stabilised = cfg["numerics.stabilisation"] in ("auto", "supg")
        self.ev = (EntropyViscosity(self) if cfg["numerics.stabilisation"] ==
                   "entropy-viscosity" else None)
        self.sharpening = (InterfaceSharpening(self) if cfg["numerics.stabilisation"] ==
                           "interface-sharpening" else None)
        self.F = self._residual()
        if source is not None:
            self.F += source(self, ufl.TestFunctions(self.W))
        self.bcs = self._boundary_conditions(top, walls)
        self._build_solver(nu)
        self._build_diagnostics()
        self.fluctuations = (Fluctuations(self) if cfg["fluctuations.enabled"] else None)

    # ------------------------------------------------------------------ geometry
    def make_mesh(self, nu: dict) -> mesh.Mesh:
        """The (y, z) quadrilateral mesh of :func:`section_mesh`, or (``numerics.mesh =
        "gmsh"``) the same built by gmsh (:func:`feseg.fem.gmsh_mesh.section`), optionally graded
        toward the side walls (``numerics.wall_grading``)."""
        if nu["mesh"] == "gmsh":
            from feseg.fem import gmsh_mesh

            return gmsh_mesh.section(self.comm, nu["cells"], self.nz, self.h_ref, self.width,
                                     nu["surface_grading"], nu["wall_grading"])[0]
        return section_mesh(self.comm, nu["cells"], self.nz, self.h_ref, self.width,
                            nu["surface_grading"])

    @property
    def lid_area(self) -> float:
        """The measure of the lid (its length W in the section)."""
        return self.width

    def periodic_directions(self) -> list[tuple[int, float, float]]:
        """(coordinate, lo, hi) of the periodic directions: z with periodic sides."""
        if self.cfg["domain.sides"] != "periodic":
            return []
        return [(self.iz, 0.0, self.width)]

    def interface_displacement(self, x: np.ndarray) -> np.ndarray:
        """eta at the points x (3, n) (:func:`feseg.models.initial.interface_displacement` of z)."""
        return initial.interface_displacement(self.cfg, x[self.iz])

    # ------------------------------------------------------------------ physics
    def surface_map(self, w: fem.Function) -> FlatLid:
        """The layer's geometry for the state ``w`` (:mod:`feseg.physics.free_surface`): the
        identity map of the flat lid, or the graph map of w's relief eta (one per state
        function, cached)."""
        if w not in self._maps:
            self._maps[w] = (GraphMap(self.msh, self.iy, self.dx, ufl.split(w)[self.i_eta],
                                      self.h_mesh, self.k)
                             if self.free_surface else FlatLid(self.msh, self.iy, self.dx))
        return self._maps[w]

    def closures(self, w: fem.Function, u_mesh: object = None) -> Closures:
        """Every derived field of ``w`` (see the module docstring) as UFL expressions, with the
        physical gradients of its geometry (:meth:`surface_map`) and, in the residual, the
        mesh points' velocity ``u_mesh`` (a free surface)."""
        parts = ufl.split(w)
        fu = [parts[2][i] for i in range(self.N - 1)] if self.N > 1 else []
        return self.closures_of(parts[0], parts[1], fu, self.surface_map(w).grad, u_mesh)

    def closures_of(self, u: object, p: object, fu: list, grad: Callable = ufl.grad,
                    u_mesh: object = None) -> Closures:
        """The closures of given fields u (3-vector), p and f_1..f_{N-1} (UFL expressions of
        the state, or of SpatialCoordinate for a manufactured solution)."""
        return self.physics.closures(mesh_jet(u, p, fu, grad=grad, u_mesh=u_mesh))

    def _residual(self) -> ufl.Form:
        """Momentum + continuity + species residual of the BDF-q step
        (:meth:`feseg.physics.mixture.Mixture.residual`)."""
        geo = self.surface_map(self.w)
        parts, parts_n, parts_nm1 = (ufl.split(s) for s in (self.w, self.w_n, self.w_nm1))
        a0, a1, a2 = self.alpha
        eta_t = u_mesh = None
        if self.free_surface:
            i = self.i_eta
            eta_t = a0 * parts[i] + a1 * parts_n[i] + a2 * parts_nm1[i]
            u_mesh = geo.mesh_velocity(eta_t, VELOCITY_AXES)
        cl = self.closures(self.w, u_mesh)
        w_u, q, *rest = ufl.TestFunctions(self.W)
        w_f = [rest[0][i] for i in range(self.N - 1)] if self.N > 1 else []
        tests = Tests(w_u, geo.grad(w_u), q, w_f, [geo.grad(v) for v in w_f])
        u_t = a0 * cl.u + a1 * parts_n[0] + a2 * parts_nm1[0]
        f_t = self._species_rates(geo, cl, parts_n, parts_nm1)
        h = ufl.CellDiameter(self.msh) / self.k
        rate = 2.0 * a0 if self.stabilised else None
        gamma_gd = self.cfg["numerics.grad_div"]
        F = self.physics.residual(cl, u_t, f_t, tests, geo.dx, supg_rate=rate, cell_size=h,
                                  div=geo.div, grad_div=fem.Constant(
                                      self.msh, PETSc.ScalarType(gamma_gd))
                                  if gamma_gd > 0 else None)
        if self.free_surface:
            F += self._surface_rows(geo, cl, eta_t, rest[-1], w_f, rate)
            gamma = self.cfg["domain.surface_tension"]
            if gamma > 0:
                F += geo.capillary_residual(w_u, fem.Constant(self.msh, PETSc.ScalarType(
                    gamma)), self.ds_top, VELOCITY_AXES, self.MESH_AXES)
        if self.cfg["domain.sides"] == "friction":
            F += self.wall_friction(cl, tests.w_u)
        grad_f = [ufl.grad(fi) for fi in cl.f[: self.N - 1]]
        if self.ev is not None:
            F += self.ev.term(grad_f, tests.grad_w_f, self.dx)
        if self.sharpening is not None:
            F += self.sharpening.term(cl.f[: self.N - 1], grad_f, tests.grad_w_f, self.dx)
        return F

    def _surface_rows(self, geo: GraphMap, cl: Closures, eta_t: object, psi: object,
                      w_f: list, rate: object) -> object:
        """The free surface's rows and the species' flux through it.

        K(psi) = int_surface (eta_t - u . N) psi dA (+ a surface diffusion
        numerics.surface_diffusion; + a SUPG term with :attr:`surface_supg`, an experiment;
        :meth:`GraphMap.kinematic_residual`) is the kinematic condition, and eta is constant
        in Y below the surface (:meth:`GraphMap.extension`). The condition holds only in its
        Q_k test space, so the
        fluid still crosses the discrete surface, at the rate u . N - eta_t, most where the
        surface steepens; the zero-flux condition of the species would pile them up there
        (f > 1 at a surface cusp). Each species therefore gets the flux the discrete surface
        lets through, -K(f_i w_i): with the test psi = f_i (w_i = 1) it is the condition
        itself, -lambda int f_i dA with the multiplier lambda of the mean relief (zero to
        round-off), so the inventory is kept whatever the stabilisation."""
        kappa = self.cfg["numerics.surface_diffusion"]
        diff = fem.Constant(self.msh, PETSc.ScalarType(kappa)) if kappa > 0 else None

        def K(test: object) -> object:
            return geo.kinematic_residual(eta_t, cl.u, test, self.ds_top, VELOCITY_AXES,
                                          self.MESH_AXES, diffusion=diff,
                                          supg_rate=rate if self.surface_supg else None)

        F = K(psi) + geo.extension(psi, 1.0)
        for i in range(self.N - 1):
            F -= K(cl.f[i] * w_f[i])
        return F

    def _species_rates(self, geo: FlatLid, cl: Closures, parts_n: tuple,
                       parts_nm1: tuple) -> list:
        """BDF f_t of the unknown species at fixed mesh points; on a free surface the
        conservative ALE rate BDF(J f) / J with each level's J_k
        (:meth:`feseg.physics.free_surface.GraphMap.volume_factor`), which keeps the inventory
        int f J dX / (h W) to round-off."""
        a0, a1, a2 = self.alpha
        n = self.N - 1
        if not self.free_surface:
            return [a0 * cl.f[i] + a1 * parts_n[2][i] + a2 * parts_nm1[2][i] for i in range(n)]
        i = self.i_eta
        J1 = geo.volume_factor(parts_n[i], self.h_levels[0])
        J2 = geo.volume_factor(parts_nm1[i], self.h_levels[1])
        return [(a0 * geo.J * cl.f[k] + a1 * J1 * parts_n[2][k] + a2 * J2 * parts_nm1[2][k])
                / geo.J for k in range(n)]

    def wall_friction(self, cl: Closures, w_u: object) -> object:
        """Coulomb friction on the side walls (``domain.sides = "friction"``): the tangential
        traction -mu_w P u_t / |u_t|_delta opposes the slip, with P the effective pressure of
        the closures, mu_w = ``domain.wall_friction`` and |u_t|_delta = sqrt(u.u + delta^2),
        delta = 1e-3 (u_z = 0 there, so u_t = u):

            + int_walls mu_w P (u . w) / |u|_delta ds."""
        u = cl.u
        P = cl.P if cl.P is not None else cl.p
        mu_w = fem.Constant(self.msh, PETSc.ScalarType(self.cfg["domain.wall_friction"]))
        slip = ufl.sqrt(ufl.dot(u, u) + 1e-6)
        return mu_w * P * ufl.dot(u, w_u) / slip * self.ds_walls

    def error_norm(self, e: np.ndarray, new: np.ndarray) -> float:
        """The stepper's scaled error (:meth:`feseg.models.base.ModelBase.error_norm`), and
        with ``numerics.plane_rtol`` = r > 0 the in-plane velocity's against its own size,

            |e_plane|_inf / (r max(|u_plane|_inf, PLANE_FLOOR)),   u_plane = (u_y, u_z),

        so that the step follows the instability while it is small beside the downslope
        shear (:meth:`plane_error`). With fluctuations, the species error is seen through
        their filter (:meth:`feseg.physics.fluctuations.Fluctuations.smoothed_error`), in the box by
        its x-mean (:meth:`controlled_species_error`), and the in-plane
        term is off: the velocity answers each kick at once, a jump the steps need not
        follow (they land on the kicks, every ``fluctuations.interval``)."""
        fl = self.fluctuations
        if fl is None:
            return self.iterate_error(e, new)
        e = e.copy()
        e[fl.f_dofs] = self.controlled_species_error(fl.smoothed_error(e[fl.f_dofs]))
        return super().error_norm(e, new)

    def iterate_error(self, d: np.ndarray, new: np.ndarray) -> float:
        """A Newton step (or, without fluctuations, the step's error) in the stepper's scaled
        norm with the in-plane term of ``numerics.plane_rtol`` (no fluctuation filter: this is
        the solve's error, not the noise's)."""
        err = ModelBase.error_norm(self, d, new)
        r = self.cfg["numerics.plane_rtol"]
        err = max(err, self.plane_error(d, new) / r) if r > 0.0 else err
        return max(err, self.relief_error(d)) if self.free_surface else err

    def relief_error(self, d: np.ndarray) -> float:
        """|e_eta|_inf / f_atol over all ranks: the free surface's relief to f_atol grain
        diameters (a free surface only)."""
        e = np.abs(d[self.idx_eta]).max(initial=0.0)
        return self.comm.allreduce(float(e), op=MPI.MAX) / self.cfg["numerics.f_atol"]

    def controlled_species_error(self, e_f: np.ndarray) -> np.ndarray:
        """The species error (filtered, on the species space's dofs) that the step control
        judges with fluctuations: e_f itself, the section being already the x-average over
        ``fluctuations.length_x`` (the box overrides this)."""
        return e_f

    def plane_error(self, e: np.ndarray, new: np.ndarray) -> float:
        """|e_plane|_inf / max(|u_plane|_inf, PLANE_FLOOR) over all ranks (the in-plane
        components u_y, u_z of the velocity dofs)."""
        ep = np.abs(e[self.idx_u].reshape(-1, 3)[:, 1:]).max(initial=0.0)
        up = np.abs(new[self.idx_u].reshape(-1, 3)[:, 1:]).max(initial=0.0)
        glob = np.empty(2)
        self.comm.Allreduce(np.array([ep, up], dtype=float), glob, op=MPI.MAX)
        return float(glob[0] / max(glob[1], PLANE_FLOOR))

    def begin_attempt(self, hist: object) -> None:
        """Before each step attempt: the entropy viscosity from the last two accepted states
        (:mod:`feseg.physics.entropy_viscosity`), the sharpening speed from the last one
        (:mod:`feseg.physics.interface_sharpening`); nothing without them."""
        if self.sharpening is not None:
            self.sharpening.update(hist.states[0].x)
        st = hist.states
        for c, s in zip(self.h_levels, [st[0], st[1] if len(st) > 1 else st[0]], strict=True):
            c.value = s.h  # the BDF levels' heights (a free surface's volume factors)
        if self.ev is None:
            return
        prev = st[1] if len(st) > 1 else None
        self.ev.update(st[0].x, prev.x if prev else None, st[0].t - prev.t if prev else None)

    def _boundary_conditions(self, top: np.ndarray,
                             walls: np.ndarray) -> list[fem.DirichletBC]:
        """No slip at the base, u_y = 0 on the lid facets ``top`` (u = 0 for a no-slip lid); on
        the side-wall facets ``walls`` (none with periodic sides) u_z = 0 (free-slip and
        friction walls) or u = 0 (no-slip walls)."""
        fdim = self.msh.topology.dim - 1
        base = mesh.locate_entities_boundary(self.msh, fdim,
                                             lambda x: np.isclose(x[self.iy], 0.0))
        Vu = self.W.sub(0)
        V0, _ = Vu.collapse()
        bcs = [fem.dirichletbc(fem.Function(V0), fem.locate_dofs_topological((Vu, V0), fdim,
                                                                                base), Vu)]

        def component(c: int, facets: np.ndarray) -> fem.DirichletBC:
            sub = Vu.sub(c)
            Vc, _ = sub.collapse()
            dofs = fem.locate_dofs_topological((sub, Vc), fdim, facets)
            return fem.dirichletbc(fem.Function(Vc), dofs, sub)

        if self.free_surface:
            pass  # the traction-free surface: natural
        elif self.physics.top == "no-slip":
            bcs.append(fem.dirichletbc(fem.Function(V0), fem.locate_dofs_topological(
                (Vu, V0), fdim, top), Vu))
        else:
            bcs.append(component(1, top))
        sides = self.cfg["domain.sides"]
        if sides == "no-slip":
            bcs.append(fem.dirichletbc(fem.Function(V0), fem.locate_dofs_topological(
                (Vu, V0), fdim, walls), Vu))
        elif sides != "periodic":  # free-slip and friction walls: no penetration
            bcs.append(component(2, walls))
        return bcs

    def _build_solver(self, nu: dict) -> None:
        """One SNES on the periodic (reduced) space with the lid-pressure multiplier."""
        self.pm = PeriodicMap(self.W, self.periodic_directions())
        # auto: MUMPS, which pivots through the saddle point's zero pressure block (PETSc's LU
        # does not); the block preconditioners get their splits [u, f | p, lambda]
        opts = newton_options(nu, self.comm, saddle_point=True)
        # the global multiplier: the lid's mean pressure zero (the gauge), or the free
        # surface's mean relief zero (the dilatancy law keeps the mean height)
        q = ufl.TestFunctions(self.W)[self.i_eta if self.free_surface else 1]
        self.problem = PeriodicNonlinearProblem(
            self.F, self.w, self.bcs, self.pm, petsc_options_prefix=self.prefix,
            petsc_options=opts, multiplier=q * self.ds_top)
        self.snes = self.problem.solver
        self.install_newton_rules()
        attach_splits(self.snes, self.W, self.pm, multiplier=True)

    # ------------------------------------------------------------------ stepper interface
    def set_height(self, h: float) -> None:
        """Rescale the mesh to [0, h] in y keeping nodal values (the paper's h update)."""
        self.msh.geometry.x[:, self.iy] = self._x_ref * (h / self.h_ref)
        self.h = h
        self.h_mesh.value = h

    def set_initial_state(self, cfg: Config, profile: initial.Profile | None = None) -> float:
        """u_x at rest, Bagnold or from a CSV (:func:`feseg.models.initial.initial_velocity`)
        or ``profile``, lithostatic p, f_i(y - eta(z)) with the perturbation eta; returns the
        initial layer height."""
        h = initial.initial_height(cfg, profile)
        self.set_height(h)
        arr = self.w.x.array
        Vu, mu = self.W.sub(0).collapse()
        fu = fem.Function(Vu)
        fu.interpolate(lambda x: np.vstack([initial.initial_velocity(cfg, x[self.iy], h, profile),
                                            0 * x[0], 0 * x[0]]))
        arr[mu] = fu.x.array
        comp = np.asarray(cfg["mixture.composition"])
        if self.comm.rank == 0:
            initial.check_profile_inventory(cfg, profile)
        rho = 6.0 / math.pi * float(np.dot(comp, self.masses))
        a0 = float(rheology.anisotropy(0.0, cfg["rheology.anisotropy"],
                                       cfg["rheology.a_constant"]))
        c = (1 - a0 * self.tan) * math.cos(cfg.theta) * cfg["rheology.phi_max"] * rho
        Vp, mp = self.W.sub(1).collapse()
        fp = fem.Function(Vp)
        fp.interpolate(lambda x: c * (h - x[self.iy]))
        arr[mp] = fp.x.array
        if self.N > 1:
            Vf, mf = self.W.sub(2).collapse()
            ff = fem.Function(Vf)
            ff.interpolate(lambda x: initial.concentrations(
                cfg, np.clip(x[self.iy] - self.interface_displacement(x), 0.0, h), h,
                profile)[:-1])
            arr[mf] = ff.x.array
        self.w.x.scatter_forward()
        return h

    # ------------------------------------------------------------------ diagnostics
    def _build_diagnostics(self) -> None:
        """Scalar forms, width-averaged profile machinery and the XDMF output functions."""
        cl = self.closures(self.w_tmp)
        forms = self.scalar_integrals(cl)
        self._keys = list(forms)
        self._scalar_forms = [fem.form(F) for F in forms.values()]
        self._build_profiles(cl)
        V1v = fem.functionspace(self.msh, ("Lagrange", 1, (3,)))
        V1 = fem.functionspace(self.msh, ("Lagrange", 1))
        pts = V1.element.interpolation_points
        xd = {"u": (V1v, cl.u), "p": (V1, cl.p), "I": (V1, cl.I),
              "phi": (V1, cl.phi)}
        for name, fi in zip(self.cfg.names, cl.f, strict=True):
            xd[f"f_{name}"] = (V1, fi)
        self.out_funcs = {n: fem.Function(V, name=n) for n, (V, _) in xd.items()}
        self._xdmf_exprs = {n: fem.Expression(e, pts, comm=self.comm) for n, (_, e) in xd.items()}

    def scalar_integrals(self, cl: Closures) -> dict[str, ufl.Form]:
        """{name: integral} of the diagnostics row (:meth:`scalars_of`) on the closures of
        ``w_tmp``: measures, velocities, the in-plane energy, the species' moments, lid values
        and z-modes. A model on this one adds its own (the box: the mean bulk density)."""
        dx = self.dx_phys
        X = ufl.SpatialCoordinate(self.msh)
        y, z = self.surface_map(self.w_tmp).height(), X[self.iz]
        up2 = cl.u[1] ** 2 + cl.u[2] ** 2
        forms = {k: g * dx for k, g in core_integrands(
            cl, y, self.physics.illposed_indicator(cl), self.cfg.names).items()}
        forms.update({"ke": 0.5 * cl.rho_b * up2 * dx, "up2": up2 * dx,
                      "ux_top": cl.u[0] * self.ds_top})
        for name, fi in zip(self.cfg.names, cl.f, strict=True):
            forms[f"top_{name}"] = fi * self.ds_top
            for n in (1, 2):
                arg = 2.0 * math.pi * n * z / self.width
                forms[f"c{n}_{name}"] = fi * ufl.cos(arg) * dx
                forms[f"s{n}_{name}"] = fi * ufl.sin(arg) * dx
        if self.free_surface:  # the relief's mean square and its z-mode 1 on the surface
            eta = ufl.split(self.w_tmp)[self.i_eta]
            arg = 2.0 * math.pi * z / self.width
            forms.update({"eta2": eta**2 * self.ds_top, "eta_c1": eta * ufl.cos(arg) * self.ds_top,
                          "eta_s1": eta * ufl.sin(arg) * self.ds_top})
        return forms

    def _build_profiles(self, cl: Closures) -> None:
        """Width averages on the Q1 nodes: y levels, trapezoid weights in z, gathered once."""
        self.V1 = V1 = fem.functionspace(self.msh, ("Lagrange", 1))
        pts = V1.element.interpolation_points
        fields = {"v_x": cl.u[0], "P": cl.p, "tau": cl.tau[0, 1], "I": cl.I,
                  "phi": cl.phi, "rho_mix": cl.rho_mix}
        for name, fi in zip(self.cfg.names, cl.f, strict=True):
            fields[f"f_{name}"] = fi
        self._prof_funcs = {n: fem.Function(V1) for n in fields}
        self._exprs = {n: fem.Expression(e, pts, comm=self.comm) for n, e in fields.items()}
        self.n_owned = n_owned = V1.dofmap.index_map.size_local
        X = V1.tabulate_dof_coordinates()[:n_owned]
        allX = self.comm.gather(X.copy(), root=0)
        self._bins = self._weights = self.xi = None
        if self.comm.rank == 0:
            X = np.concatenate(allX)
            key = np.round(X[:, self.iy] / self.h_ref, 9)
            self.xi, self._bins = np.unique(key, return_inverse=True)
            self._weights = self._plane_weights(X)
            self._wsum = np.bincount(self._bins, self._weights)
        top = np.flatnonzero(np.isclose(V1.tabulate_dof_coordinates()[:n_owned, self.iy],
                                        self.h_ref))
        self._top = top

    def gather_fields(self, funcs: dict, fields: list[str] | None = None) -> dict | None:
        """Interpolate the profile expressions (all, or ``fields``) into ``funcs`` and gather
        their owned values on rank 0: {name: [array per rank]} there, None elsewhere."""
        data = {}
        for n, e in self._exprs.items():
            if fields is not None and n not in fields:
                continue
            fn = funcs[n]
            fn.interpolate(e)
            data[n] = self.gather_owned(fn.x.array[: self.n_owned])
        return data if self.comm.rank == 0 else None

    def _plane_weights(self, X: np.ndarray) -> np.ndarray:
        """Trapezoid weights of the Q1 node rows across the section, per horizontal axis:
        1/2 at z = 0 and z = W and 1 inside for uniform rows (and per further horizontal axis
        of the mesh likewise); for graded rows (a wall-graded flume) half the sum of the two
        neighbouring spacings."""
        w = np.ones(X.shape[0])
        for axis, (lo, hi) in self.horizontal_extent().items():
            levels, inv = np.unique(np.round(X[:, axis], 9), return_inverse=True)
            gaps = np.diff(levels)
            if np.allclose(gaps, gaps[0], rtol=1e-6):
                face = np.isclose(X[:, axis], lo) | np.isclose(X[:, axis], hi)
                w *= np.where(face, 0.5, 1.0)
            else:
                w *= (0.5 * (np.r_[0.0, gaps] + np.r_[gaps, 0.0]))[inv.ravel()]
        return w

    def horizontal_extent(self) -> dict[int, tuple[float, float]]:
        """{coordinate: (lo, hi)} of the horizontal (uniformly meshed) axes: z."""
        return {self.iz: (0.0, self.width)}

    def diagnostic_columns(self) -> list[str]:
        """The diagnostics.csv columns filled by :meth:`scalars`."""
        names = self.cfg.names
        core = core_columns(names)
        i = core.index("illposed_fraction") + 1
        cols = [*core[:i], "ke_plane", "v_rms_plane", "umax_plane", "f_min", "f_max", *core[i:]]
        cols += [f"amp_{n}_{m}" for n in names for m in (1, 2)]
        cols += [f"surface_f_{n}" for n in names]
        return cols + (["relief_rms", "relief_max", "relief_1"] if self.free_surface else [])

    def _integrals(self, keys: tuple[str, ...] | None = None) -> dict[str, float]:
        """The scalar integrals (all, or ``keys``) of ``w_tmp``, summed over ranks."""
        keys = tuple(self._keys) if keys is None else keys
        vals = np.array([fem.assemble_scalar(self._scalar_forms[self._keys.index(k)])
                         for k in keys], dtype=float)
        glob = np.empty_like(vals)
        self.comm.Allreduce(vals, glob, op=MPI.SUM)
        return dict(zip(keys, glob, strict=True))

    def mean_packing_fraction(self, state: np.ndarray) -> float:
        """<phi> = int phi dA / (h W) of a state (collective; called at every height iterate,
        so only these two integrals are assembled)."""
        self.w_tmp.x.array[:] = state
        v = self._integrals(("area", "phi"))
        return float(v["phi"] / v["area"])

    def scalars(self, state: np.ndarray | None = None) -> dict[str, float]:
        """Width-averaged 1D columns plus the in-plane flow and mode amplitudes (``w_tmp``)."""
        if state is not None:
            self.w_tmp.x.array[:] = state
        return self.scalars_of(self._integrals())

    def scalars_of(self, v: dict[str, float]) -> dict[str, float]:
        """The diagnostics row of ``w_tmp`` from its summed integrals ``v``
        (:meth:`scalar_integrals`). Collective."""
        area = v["area"]
        out = core_scalars(v, self.h, self.cfg.names)
        out.update({"v_surface": v["ux_top"] / self.lid_area, "ke_plane": v["ke"],
                    "v_rms_plane": math.sqrt(max(v["up2"], 0.0) / area)})
        arr = self.w_tmp.x.array
        up = arr[self.idx_u].reshape(-1, 3)[:, 1:]
        out["umax_plane"] = self.comm.allreduce(
            float(np.sqrt((up**2).sum(axis=1)).max(initial=0.0)), op=MPI.MAX)
        b = self.bounds(arr)
        out["f_min"], out["f_max"] = b if b is not None else (1.0, 1.0)
        if self.free_surface:  # the relief eta = y_surface - h: rms, max |eta|, z-mode 1
            out["relief_rms"] = math.sqrt(max(v["eta2"], 0.0) / self.lid_area)
            out["relief_max"] = self.comm.allreduce(
                float(np.abs(arr[self.idx_eta]).max(initial=0.0)), op=MPI.MAX)
            out["relief_1"] = 2.0 / self.lid_area * math.hypot(v["eta_c1"], v["eta_s1"])
        for name in self.cfg.names:
            out[f"surface_f_{name}"] = v[f"top_{name}"] / self.lid_area
            for n in (1, 2):
                out[f"amp_{name}_{n}"] = 2.0 / area * math.hypot(v[f"c{n}_{name}"],
                                                                 v[f"s{n}_{name}"])
        return out

    def profiles(self, state: np.ndarray | None = None,
                 fields: list[str] | None = None) -> dict[str, np.ndarray] | None:
        """Width-averaged profiles at the Q1 node levels (trapezoid in z), plus y; on rank 0
        (None elsewhere). Collective."""
        if state is not None:
            self.w_tmp.x.array[:] = state
        data = self.gather_fields(self._prof_funcs, fields)
        if data is None:
            return None
        res = {n: np.bincount(self._bins, self._weights * np.concatenate(v)) / self._wsum
               for n, v in data.items()}
        res["y"] = self.xi * self.h
        return res

    def nodal_width_average(self, state: np.ndarray | None = None) -> dict | None:
        """The exact width averages of u_x and f_1..f_N at the y levels of the state's own Q_k
        nodes, on rank 0 (None elsewhere); collective. At a node level the z-average of a
        tensor-product field is sum_i M_i f_i / sum_i M_i over the level's nodes, M_i = int v_i
        (the z-integrals of the basis functions), and the average as a function of y is the
        degree-k interpolant of these values: a column on the same cells in y with these nodal
        values has exactly the section's inventory (the hand-off, :mod:`feseg.handoff`)."""
        if state is not None:
            self.w_tmp.x.array[:] = state
        fields = {"v_x": (0, 0)}
        fields.update({f"f_{n}": (2, i) for i, n in enumerate(self.cfg.names[:-1])})
        arr, out, levels = self.w_tmp.x.array, {}, None
        for name, (sub, comp) in fields.items():
            levels, idx, m, dofs = self._level_weights(sub, comp)
            vals = self.comm.gather(arr[dofs].copy(), root=0)
            if self.comm.rank == 0:
                out[name] = np.bincount(idx, m * np.concatenate(vals)) / np.bincount(idx, m)
        if self.comm.rank != 0:
            return None
        if self.N > 1:
            out[f"f_{self.cfg.names[-1]}"] = 1.0 - sum(out[f"f_{n}"] for n in self.cfg.names[:-1])
        out["y"] = levels * self.h
        return out

    def _level_weights(self, sub: int, comp: int) -> tuple:
        """(levels, level of each gathered node, M_i, owned dofs in the state array) of the
        scalar field ``W.sub(sub).sub(comp)``; the levels and M on rank 0 (cached)."""
        cache = self.__dict__.setdefault("_level_cache", {})
        if (sub, comp) not in cache:
            space = self.W.sub(sub)
            space = space.sub(comp) if space.num_sub_spaces else space  # f of 2 species: (1,)
            V, dofs = space.collapse()
            n = V.dofmap.index_map.size_local
            v = ufl.TestFunction(V)
            v = v[0] if v.ufl_shape else v
            M = fem.assemble_vector(fem.form(v * ufl.dx(domain=self.msh)))
            M.scatter_reverse(la.InsertMode.add)  # the ghosts' contributions to owned nodes
            key = np.round(V.tabulate_dof_coordinates()[:n, self.iy] / self.h, 9)
            allk = self.comm.gather(key, root=0)
            allm = self.comm.gather(M.array[:n].copy(), root=0)
            levels = idx = m = None
            if self.comm.rank == 0:
                levels, idx = np.unique(np.concatenate(allk), return_inverse=True)
                m = np.concatenate(allm)
            cache[(sub, comp)] = (levels, idx, m, np.asarray(dofs).ravel()[:n])
        return cache[(sub, comp)]

    def relief_at_q1_nodes(self) -> np.ndarray:
        """The relief eta of ``w_tmp`` at the Q1 nodes (owned and ghost), zero on a flat lid."""
        if not self.free_surface:
            return np.zeros(self.V1.dofmap.index_map.size_local
                            + self.V1.dofmap.index_map.num_ghosts)
        if not hasattr(self, "_eta_q1"):
            self._eta_q1 = fem.Function(self.V1)
            self._eta_expr = fem.Expression(ufl.split(self.w_tmp)[self.i_eta],
                                            self.V1.element.interpolation_points,
                                            comm=self.comm)
            gdm = np.asarray(self.msh.geometry.dofmaps[0])
            node = np.empty(self.msh.geometry.x.shape[0], dtype=np.int64)
            node[gdm.ravel()] = np.asarray(self.V1.dofmap.list).ravel()
            self._q1_of_node = node
        self._eta_q1.interpolate(self._eta_expr)
        return self._eta_q1.x.array

    @contextlib.contextmanager
    def true_geometry(self) -> Iterator[None]:
        """The mesh nodes at y = Y (1 + eta / h) (a free surface) while the frames are written,
        then back on the mesh of height h."""
        if not self.free_surface:
            yield
            return
        eta = self.relief_at_q1_nodes()[self._q1_of_node]
        x = self.msh.geometry.x
        saved = x[:, self.iy].copy()
        x[:, self.iy] = saved * (1.0 + eta / self.h)
        try:
            yield
        finally:
            x[:, self.iy] = saved

    def xdmf_fields(self) -> list[fem.Function]:
        """u (3 components), p, I, phi and f_i on the Q1 nodes, evaluated on ``w_tmp``."""
        for name, fn in self.out_funcs.items():
            fn.interpolate(self._xdmf_exprs[name])
        return list(self.out_funcs.values())

    def snapshot_planes(self, X: np.ndarray) -> list[tuple[str, np.ndarray, tuple[str, str]]]:
        """(key prefix, which of the owned Q1 nodes ``X`` lie on it, its two axes) of each plane
        of the snapshot pictures: the whole (y, z) section."""
        return [("", np.ones(X.shape[0], dtype=bool), ("y", "z"))]

    def snapshot(self, state: np.ndarray | None = None) -> dict[str, np.ndarray] | None:
        """On each plane of :meth:`snapshot_planes`: its two coordinates, the velocity
        components along them (u_<axis>), f_i and (a free surface) the relief eta at the Q1
        nodes, on the true geometry, the keys behind the plane's prefix, gathered on rank 0
        (None elsewhere): the cross-section pictures of the paper's DEM snapshots.
        Collective."""
        if state is not None:
            self.w_tmp.x.array[:] = state
        n = self.n_owned
        X = self.V1.tabulate_dof_coordinates()[:n]  # the current geometry: y in [0, h]
        eta = self.relief_at_q1_nodes()[:n].copy() if self.free_surface else None
        if eta is not None:  # the true geometry: y (1 + eta / h)
            X[:, self.iy] *= 1.0 + eta / self.h
        u = self.out_funcs["u"]
        u.interpolate(self._xdmf_exprs["u"])
        uv = u.x.array.reshape(-1, 3)[:n]
        f = {}
        for name in self.cfg.names:
            fn = self._prof_funcs[f"f_{name}"]
            fn.interpolate(self._exprs[f"f_{name}"])
            f[name] = fn.x.array[:n]
        data = {}
        for prefix, keep, axes in self.snapshot_planes(X):
            for a in axes:
                data[prefix + a] = X[keep, self.MESH_AXES.index(a)]
            for a in axes:
                data[f"{prefix}u_{a}"] = uv[keep, VELOCITY_AXES.index(a)]
            for name in self.cfg.names:
                data[f"{prefix}f_{name}"] = f[name][keep]
            if eta is not None:  # the free surface's relief (constant along y)
                data[f"{prefix}eta"] = eta[keep]
        gathered = {k: self.comm.gather(np.ascontiguousarray(v), root=0) for k, v in data.items()}
        if self.comm.rank != 0:
            return None
        return {k: np.concatenate(v) for k, v in gathered.items()}
