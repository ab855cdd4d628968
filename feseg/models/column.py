"""The periodic inclined chute: the x- and z-invariant (1D, depth-resolved) model.

Unknowns on the interval [0, h] (y normal to the base), in ONE mixed space:

* u = (v_x,)            continuous Lagrange of degree k,
* f = (f_1..f_{N-1})     continuous Lagrange of degree k (f_N = 1 - sum f_i),
* sigma                  continuous Lagrange of degree k, the lithostatic normal stress
                         sigma_yy (the weight of the layer above, times g cos(theta)).

All closures are implicit and enter one Newton system with the exact (UFL-derived) Jacobian:

* gdot = sqrt(2 D:D + eps^2), D = sym(grad u) (the x-z-invariant kinematics of
  :mod:`feseg.physics.kinematics`), I = gdot d sqrt(rho_mix / P), mu(I), phi(I), a(I);
* deviatoric stress tau = mu(I) P D / (gdot / 2), i.e. tau_xy = mu P v'/sqrt(v'^2 + eps^2);
* sigma solves the lithostatic balance d sigma/dy = -phi(I) rho_mix g cos(theta), sigma(h) = 0
  (least squares, :func:`feseg.physics.forms.lithostatic_residual`), and P = (1 - a(I) tan(theta))
  sigma (:func:`feseg.physics.rheology.pressure_from_normal_stress`), so that P, I and phi are
  consistent at every Newton iterate (nothing is lagged). The cost is one extra scalar field (k
  cells + 1 unknowns) whose column coupling the direct solver handles; the Jacobian stays exact;
* segregation velocity and diffusivity of :mod:`feseg.physics.segregation`.

The layer height h(t) = h_min phi_max / mean(phi) is applied, as in the paper, by rescaling the
grid (the nodal values are kept): the geometry is scaled before each step to the h of the
predicted state, so species volume sum_nodes ~ int f dy / h is conserved exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mpi4py import MPI
from petsc4py import PETSc

import basix.ufl
import dolfinx
import dolfinx.fem.petsc
import numpy as np
import ufl
from dolfinx import fem, mesh

from feseg.fem.newton import newton_options
from feseg.models import initial
from feseg.models.base import (
    ModelBase,
    core_columns,
    core_integrands,
    core_scalars,
    grade_towards_surface,
)
from feseg.params import Config
from feseg.physics.closures import Closures, segregation_pressure_floor, set_constants
from feseg.physics.mixture import GranularMixture, Tests, mesh_jet

MESH_AXES = ("y",)
VELOCITY_AXES = ("x",)
#: the config keys whose values reach the column's forms only through fem.Constants (or the
#: initial state and the run's own settings): :meth:`ChuteModel.retarget` changes them in
#: place; any other key needs a model of its own (the well-posed I window of mu_s, mu_m and I0
#: is compiled in as numbers)
RETARGETABLE = frozenset({
    "chute.theta_deg", "chute.h_min", "mixture.density_ratios", "mixture.composition",
    "mixture.initial", "mixture.interface_width", "mixture.initial_velocity",
    "segregation.c", "segregation.b", "rheology.phi_max", "rheology.beta",
    "rheology.a_constant", "rheology.pressure_min", "numerics.t_start", "numerics.t_end",
    "numerics.dt", "numerics.dt_max", "numerics.dt_min", "numerics.v_rtol", "numerics.f_atol",
    "numerics.h_rtol", "numerics.bounds_tolerance", "numerics.max_rejections"})


@dataclass
class _PointTerms:
    """A vector form whose entries are the quadrature-point terms of n functionals
    (:meth:`ChuteModel._build_scalar_vector`), with its vector and the terms' order."""

    form: fem.Form
    b: np.ndarray
    idx: np.ndarray | None  # (terms, n) indices into b, None: b is already in that order
    n: int
    terms: int  # quadrature points of this rank's owned cells

    def integrals(self) -> np.ndarray:
        """The n local (this rank's) integrals: the terms summed in order."""
        b, n = self.b, self.n
        b[:] = 0.0
        fem.assemble_vector(b, self.form)  # into the array b
        if not self.terms:
            return np.zeros(n)
        terms = b[: self.terms * n].reshape(-1, n) if self.idx is None else b[self.idx]
        # the running sum of assemble_scalar, term after term: a reduction along the slow axis
        # of a C-ordered array adds row by row (no pairwise summation), and starting from -0.0
        # keeps the first term as it is (as np.cumsum(terms, axis=0)[-1], bit for bit, also the
        # sign of a zero; half the time)
        return np.add.reduce(terms, axis=0, initial=-0.0)


def interval_mesh(comm: MPI.Comm, cells: int, h: float, grading: float) -> mesh.Mesh:
    """Interval [0, h]; ``grading`` g in [0, 1) refines towards the free surface with the map
    y = h [(1 - g) xi + g (1 - (1 - xi)^2)] (cell size near y = h shrinks by 1 - g)."""
    msh = mesh.create_interval(comm, cells, [0.0, h], ghost_mode=mesh.GhostMode.shared_facet)
    grade_towards_surface(msh, 0, h, grading)
    return msh


class ChuteModel(ModelBase):
    """Spaces, closures, residual and solver for the 1D chute, built once and reused."""

    def __init__(self, cfg: Config, comm: MPI.Comm = MPI.COMM_WORLD, prefix: str = "feseg_chute_"):
        self.cfg = cfg
        self.comm = comm
        self.N = cfg.n_species
        self.masses = [float(m) for m in cfg.masses]
        nu = cfg.sections["numerics"]
        self.k = k = nu["degree"]
        self.h_ref = cfg["chute.h_min"]
        self.h = self.h_ref
        self.msh = interval_mesh(comm, nu["cells"], self.h_ref, nu["surface_grading"])
        self._x_ref = self.msh.geometry.x[:, 0].copy()
        cell = self.msh.basix_cell()
        elems = [basix.ufl.element("Lagrange", cell, k, shape=(1,))]
        if self.N > 1:
            elems.append(basix.ufl.element("Lagrange", cell, k, shape=(self.N - 1,)))
        elems.append(basix.ufl.element("Lagrange", cell, k))
        self.W = fem.functionspace(self.msh, basix.ufl.mixed_element(elems))
        self.w = fem.Function(self.W, name="state")
        self.w_n = fem.Function(self.W)  # u_n
        self.w_nm1 = fem.Function(self.W)  # u_{n-1}
        self.w_tmp = fem.Function(self.W)  # interpolated states for output
        # BDF weights: du/dt = a0 u + a1 u_n + a2 u_{n-1}
        self.alpha = [fem.Constant(self.msh, PETSc.ScalarType(c)) for c in (1.0, -1.0, 0.0)]

        # index maps of the sub-fields into the local (owned + ghost) array
        self.idx_u = self.W.sub(0).collapse()[1]
        self.idx_f = np.asarray(self.W.sub(1).collapse()[1]) if self.N > 1 else None
        self.idx_sigma = self.W.sub(self.W.num_sub_spaces - 1).collapse()[1]
        self.theta = cfg.theta
        self.tan = math.tan(self.theta)
        self.pressure_floor = segregation_pressure_floor(cfg)
        # the closures and the weak form of every model, on the column's axes
        self.physics = GranularMixture(self.msh, cfg, MESH_AXES, VELOCITY_AXES)
        self.par, self.mass_c = self.physics.par, self.physics.mass_c
        self.I_window, self.one = self.physics.I_window, self.physics.one

        dx = ufl.Measure("dx", domain=self.msh, metadata={
            "quadrature_degree": self.cfg["numerics.quadrature_degree"] or 3 * k + 2})
        self.F = self._residual(dx)

        self.bcs = self._boundary_conditions()
        self.prefix = prefix
        self.problem = dolfinx.fem.petsc.NonlinearProblem(
            self.F, self.w, bcs=self.bcs, petsc_options_prefix=prefix,
            petsc_options=newton_options(nu, comm, saddle_point=False))
        self.snes = self.problem.solver
        self._residual_without_lifting()
        self.install_newton_rules()
        self._build_diagnostics(dx)

    def _residual_without_lifting(self) -> None:
        """The SNES residual of DOLFINx's NonlinearProblem without its lifting: F(x) assembled,
        the Dirichlet rows set to x - g. The lifting adds J[:, bc] (g - x[bc]), exactly zero
        for an iterate that meets the (homogeneous) conditions, which every iterate here does
        (the predictor combines states that meet them, and a Newton step keeps them), and it
        was a quarter of the residual's cost in a column. An iterate that does not meet them
        gets DOLFINx's own residual."""
        b, (full, args, kargs) = self.snes.getFunction()
        F, bcs = kargs["residual"], kargs["bcs"]
        if any(np.any(bc.g.x.array != 0.0) for bc in bcs):
            return
        rows = np.concatenate([bc.dof_indices()[0] for bc in bcs])
        w = self.w

        def residual(snes: PETSc.SNES, x: PETSc.Vec, res: PETSc.Vec) -> None:
            x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            with x.localForm() as xl:
                xa = xl.array_r
                if np.any(xa[rows] != 0.0):
                    return full(snes, x, res, *args, **kargs)
                w.x.array[:] = xa
            with res.localForm() as rl:
                rl.set(0.0)
            dolfinx.fem.petsc.assemble_vector(res, F)
            res.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            dolfinx.fem.petsc.set_bc(res, bcs, x0=x, alpha=-1.0)
            res.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

        self.snes.setFunction(residual, b)

    def retarget(self, cfg: Config) -> None:
        """Make this model (its compiled forms, solver and mesh) the column of ``cfg``, a
        config that differs from the model's only in keys whose values are fem.Constants
        (:data:`RETARGETABLE`; the regime map's points reuse one model). The mesh keeps its
        reference height h_ref: :meth:`set_height` scales it to any h."""
        if self.N != cfg.n_species:
            raise ValueError(f"retarget: {cfg.n_species} species, the model has {self.N}")
        set_constants(self.par, self.mass_c, cfg)
        if self.jacobian_policy is not None:
            self.jacobian_policy.reset()
        self.cfg = self.physics.cfg = cfg
        self.masses = [float(m) for m in cfg.masses]
        self.theta = cfg.theta
        self.tan = math.tan(self.theta)
        self.pressure_floor = segregation_pressure_floor(cfg)

    def set_initial_state(self, cfg: Config, profile: initial.Profile | None = None) -> float:
        """Write the initial v, f, sigma into ``w`` (of the config, or of ``profile``); returns
        the initial layer height (a profile whose inventory differs from mixture.composition
        warns, InventoryWarning)."""
        W = self.W
        h = initial.initial_height(cfg, profile)
        self.set_height(h)
        arr = self.w.x.array
        Vu, mu = W.sub(0).collapse()
        fu = fem.Function(Vu)
        fu.interpolate(lambda x: initial.initial_velocity(cfg, x[0], h, profile)[None, :])
        arr[mu] = fu.x.array
        comp = np.asarray(cfg["mixture.composition"])
        if self.comm.rank == 0:
            initial.check_profile_inventory(cfg, profile)
        if self.N > 1:
            Vf, mf = W.sub(1).collapse()
            ff = fem.Function(Vf)
            ff.interpolate(lambda x: initial.concentrations(cfg, x[0], h, profile)[:-1])
            arr[mf] = ff.x.array
        Vp, mp = W.sub(W.num_sub_spaces - 1).collapse()
        fp = fem.Function(Vp)
        rho = 6.0 / math.pi * float(np.dot(comp, self.masses))
        c = math.cos(cfg.theta) * cfg["rheology.phi_max"] * rho
        fp.interpolate(lambda x: c * (h - x[0]))
        arr[mp] = fp.x.array
        self.w.x.scatter_forward()
        return h

    def _boundary_conditions(self) -> list[fem.DirichletBC]:
        """No slip at the base (v_x = 0) and sigma = 0 at the free surface."""
        fdim = self.msh.topology.dim - 1
        base = mesh.locate_entities_boundary(self.msh, fdim, lambda x: np.isclose(x[0], 0.0))
        V0, _ = self.W.sub(0).collapse()
        dofs = fem.locate_dofs_topological((self.W.sub(0), V0), fdim, base)
        top = mesh.locate_entities_boundary(self.msh, fdim,
                                            lambda x: np.isclose(x[0], self.h_ref))
        sub_s = self.W.sub(self.W.num_sub_spaces - 1)
        Vs, _ = sub_s.collapse()
        dofs_s = fem.locate_dofs_topological((sub_s, Vs), fdim, top)
        return [fem.dirichletbc(fem.Function(V0), dofs, self.W.sub(0)),
                fem.dirichletbc(fem.Function(Vs), dofs_s, sub_s)]

    # ------------------------------------------------------------------ closures
    def fields(self, w: fem.Function) -> tuple[object, list, object]:
        """(u, [f_1..f_{N-1}], sigma_yy) of a state as UFL expressions."""
        parts = ufl.split(w)
        fu = [parts[1][i] for i in range(self.N - 1)] if self.N > 1 else []
        return parts[0], fu, parts[-1]

    def closures(self, w: fem.Function) -> Closures:
        """Every derived field of the state ``w`` (see the module docstring), composed by
        :meth:`feseg.physics.mixture.Mixture.closures` as in every model."""
        u, fu, sigma_yy = self.fields(w)
        return self.physics.closures(mesh_jet(u, None, fu, sigma_yy=sigma_yy))

    def _residual(self, dx: ufl.Measure) -> ufl.Form:
        """The BDF step's residual (:meth:`feseg.physics.mixture.Mixture.residual`: momentum
        of u_x, species, and the lithostatic sigma_yy)."""
        cl = self.closures(self.w)
        (u_n, f_n, _), (u_nm1, f_nm1, _) = self.fields(self.w_n), self.fields(self.w_nm1)
        a0, a1, a2 = self.alpha
        tests = ufl.TestFunctions(self.W)
        w_u, q = tests[0], tests[-1]
        w_f = [tests[1][i] for i in range(self.N - 1)] if self.N > 1 else []
        u_t = a0 * cl.u + a1 * u_n + a2 * u_nm1
        f_t = [a0 * cl.f[i] + a1 * f_n[i] + a2 * f_nm1[i] for i in range(self.N - 1)]
        tj = Tests(w_u, ufl.grad(w_u), q, w_f, [ufl.grad(v) for v in w_f])
        return self.physics.residual(cl, u_t, f_t, tj, dx)

    # ------------------------------------------------------------------ geometry
    def set_height(self, h: float) -> None:
        """Rescale the grid to [0, h] keeping nodal values (the paper's h update)."""
        self.msh.geometry.x[:, 0] = self._x_ref * (h / self.h_ref)
        self.h = h

    # ------------------------------------------------------------------ solve
    # ------------------------------------------------------------------ diagnostics
    def _build_diagnostics(self, dx: ufl.Measure) -> None:
        """The output machinery on ``w_tmp``: the diagnostic functionals (one vector form,
        :meth:`_build_scalar_vector`), the profile fields (one Expression,
        :meth:`_build_profile_expression`) and the depth order of the gathered vertices."""
        cl = self.closures(self.w_tmp)
        y = ufl.SpatialCoordinate(self.msh)[0]
        integrands = core_integrands(cl, y, self.illposed_indicator(cl.I), self.cfg.names)
        self._scalar_names = list(integrands)
        self._scalar_vector = self._build_scalar_vector(list(integrands.values()), dx)
        # the layer height (mean_packing_fraction, in the step loop): the length and phi alone
        self._phi_vector = self._build_scalar_vector([1.0, cl.phi], dx)
        # vertex values of the profile fields
        self.V1 = fem.functionspace(self.msh, ("Lagrange", 1))
        fields = {"v_x": cl.u[0], "P": cl.p, "tau": cl.tau[0, 1], "I": cl.I, "phi": cl.phi,
                  "rho_mix": cl.rho_mix}
        for name, fi in zip(self.cfg.names, cl.f, strict=True):
            fields[f"f_{name}"] = fi
        self.out_funcs = {n: fem.Function(self.V1, name=n) for n in fields}
        self._build_profile_expression(fields)
        n_owned = self.V1.dofmap.index_map.size_local
        xi = self._x_ref_dofs = self.V1.tabulate_dof_coordinates()[:n_owned, 0] / self.h_ref
        all_xi = self.gather_owned(xi)
        self.n_owned = n_owned
        if self.comm.rank == 0:
            cat = np.concatenate(all_xi)
            self._order = np.argsort(cat, kind="stable")
            self.xi = cat[self._order]
        else:
            self._order, self.xi = None, None
        # one rank: the (cell, point) row of every vertex in depth order, so that a depth-sorted
        # profile is one fancy index into the evaluated Expression (no gather, no concatenate)
        self._depth_src = (self._prof_last[:n_owned][self._order] if self.comm.size == 1
                           else None)
        # the top velocity dof for v_surface: the cell and point whose value it holds
        top = np.flatnonzero(np.isclose(xi, 1.0))
        self._top = int(top[0]) if top.size else -1
        if self._top >= 0:
            cell, point = divmod(int(self._prof_last[self._top]), self._prof_npts)
            self._top_cell = self._prof_cells[cell: cell + 1]
            self._top_point = point

    def _build_scalar_vector(self, integrands: list, dx: ufl.Measure) -> _PointTerms:
        """The functionals int g_j dy of ``integrands`` as ONE linear form sum_j g_j v_j dx,
        v a vector test function of the quadrature element of ``dx``: its vector holds every
        quadrature-point term (weight, |J| and g_j), and summing them in order, cell by cell
        and point by point, repeats what ``assemble_scalar`` of each g_j dx adds up (the same
        numbers bit for bit; tests/test_diagnostics_paths.py)."""
        n, deg = len(integrands), dx.metadata()["quadrature_degree"]
        Q = fem.functionspace(self.msh, basix.ufl.quadrature_element(
            self.msh.basix_cell(), value_shape=(n,), degree=deg))
        v = ufl.TestFunction(Q)
        form = fem.form(sum(g * v[j] for j, g in enumerate(integrands)) * dx)
        im = Q.dofmap.index_map
        b = np.zeros((im.size_local + im.num_ghosts) * Q.dofmap.index_map_bs)
        n_cells = self.msh.topology.index_map(self.msh.topology.dim).size_local
        dm = np.asarray(Q.dofmap.list)[:n_cells]  # (owned cells, points), in assembly order
        idx = (dm[:, :, None] * n + np.arange(n)).reshape(-1, n)
        contiguous = np.array_equal(idx.ravel(), np.arange(idx.size))
        return _PointTerms(form, b, None if contiguous else idx, n, idx.shape[0])

    def _scalar_integrals(self) -> np.ndarray:
        """The local (this rank's) integrals of the diagnostics row (:meth:`scalars`)."""
        return self._scalar_vector.integrals()

    def _build_profile_expression(self, fields: dict) -> None:
        """ONE Expression of every profile field at the V1 interpolation points, and for every
        local V1 dof the (cell, point) value that ``Function.interpolate`` would leave in it
        (the last local cell that holds the dof; the cells in index order, ghosts included)."""
        pts = self.V1.element.interpolation_points
        self._prof_names = list(fields)
        self._prof_col = {n: j for j, n in enumerate(fields)}
        self._prof_expr = fem.Expression(ufl.as_vector(list(fields.values())), pts,
                                         comm=self.comm)
        # its values are kept per state of w_tmp (_profile_eval): w_tmp must be all it reads
        if ufl.algorithms.extract_coefficients(self._prof_expr.ufl_expression) != [self.w_tmp]:
            raise RuntimeError("the profile Expression reads a Function other than w_tmp")
        imap = self.msh.topology.index_map(self.msh.topology.dim)
        self._prof_cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
        self._prof_npts = pts.shape[0]
        dofs = np.asarray(self.V1.dofmap.list)[self._prof_cells].ravel()
        im = self.V1.dofmap.index_map
        last = np.full(im.size_local + im.num_ghosts, -1, dtype=np.int64)
        np.maximum.at(last, dofs, np.arange(dofs.size))
        if (last < 0).any():
            raise RuntimeError("a V1 dof in no local cell")
        self._prof_last = last
        self._prof_buf = np.empty((self._prof_cells.size, self._prof_npts, len(fields)))
        self._prof_flat = self._prof_buf.reshape(-1, len(fields))
        self._prof_key: tuple | None = None
        self._w_tmp_values = self.w_tmp.x.array  # a view of w_tmp's values (the same memory)
        # the scalar constants it reads (every model parameter is one: their values key it)
        self._prof_consts = ufl.algorithms.analysis.extract_constants(
            self._prof_expr.ufl_expression)
        if any(c.ufl_shape for c in self._prof_consts):
            raise RuntimeError("the profile Expression reads a non-scalar Constant")

    def _profile_key(self) -> tuple[float, bytes, np.ndarray]:
        """What the profile Expression's values depend on: the grid height (the geometry is
        x_ref h / h_ref, :meth:`set_height`), the bits of ``w_tmp`` and the packed constants."""
        consts = np.array([c.value for c in self._prof_consts], dtype=float)
        return self.h, self._w_tmp_values.tobytes(), consts

    def _profile_cached(self, key: tuple[float, bytes, np.ndarray]) -> bool:
        """Are the buffered Expression values those of ``key`` (the same bits)?"""
        old = self._prof_key
        return (old is not None and old[0] == key[0] and old[1] == key[1]
                and old[2] == key[2].tobytes())

    def _profile_eval(self) -> np.ndarray:
        """The profile Expression on every local cell of ``w_tmp``, shape (cells * points,
        fields). Evaluated once per state: a diagnostics row, an XDMF frame and a profile set
        at the same output time (and v_surface after them) share one evaluation."""
        key = self._profile_key()
        if not self._profile_cached(key):
            self._prof_key = None  # invalid while the buffer is overwritten
            self._prof_expr.eval(self.msh, self._prof_cells, values=self._prof_buf)
            self._prof_key = (key[0], key[1], key[2].tobytes())
        return self._prof_flat

    def _profile_values(self, owned: bool = False) -> np.ndarray:
        """Every profile field at every local (or ``owned``) V1 dof of ``w_tmp``, shape
        (dofs, fields): the values ``out_funcs[n].interpolate`` gives, from one evaluation."""
        src = self._prof_last[: self.n_owned] if owned else self._prof_last
        return self._profile_eval()[src]

    def diagnostic_columns(self) -> list[str]:
        """The diagnostics.csv columns this model's :meth:`scalars` fills (besides t and the
        step counters): those of every model (:func:`feseg.models.base.core_columns`)."""
        return core_columns(self.cfg.names)

    def xdmf_fields(self) -> list[fem.Function]:
        """The output functions, evaluated on ``w_tmp`` (for XDMF frames)."""
        vals = self._profile_values()
        for j, fn in enumerate(self.out_funcs.values()):
            fn.x.array[:] = vals[:, j]
        return list(self.out_funcs.values())

    def mean_packing_fraction(self, state: np.ndarray) -> float:
        """mean(phi) = int phi dy / h of a state (for the layer height h_min phi_max / mean phi):
        the length and phi integrals in one assembly (the numbers of one ``assemble_scalar``
        each, bit for bit). Collective."""
        self.w_tmp.x.array[:] = state
        glob = self._sum_ranks(self._phi_vector.integrals())
        return float(glob[1] / glob[0])

    def _sum_ranks(self, loc: np.ndarray) -> np.ndarray:
        """``loc`` summed over the ranks (Allreduce; on one rank the array itself)."""
        if self.comm.size == 1:
            return loc
        glob = np.empty_like(loc)
        self.comm.Allreduce(loc, glob, op=MPI.SUM)
        return glob

    def scalars(self, state: np.ndarray | None = None) -> dict[str, float]:
        """h, v_avg, v_surface, mean phi and for each species y_com and mean f (from ``w_tmp``).
        Collective: one assembly, one Allreduce, and v_surface from the profile Expression
        (already evaluated on this state, or on the top cell alone)."""
        if state is not None:
            self.w_tmp.x.array[:] = state
        vals = self._sum_ranks(self._scalar_integrals())
        out = core_scalars(dict(zip(self._scalar_names, vals, strict=True)), self.h,
                           self.cfg.names)
        vs = float(self._surface_velocity()) if self._top >= 0 else -math.inf
        # a Python float: mpi4py pickles a numpy scalar far more slowly (~50 us)
        out["v_surface"] = vs if self.comm.size == 1 else self.comm.allreduce(vs, op=MPI.MAX)
        return out

    def _surface_velocity(self) -> np.float64:
        """v_x at the top vertex (owned here), the value ``out_funcs["v_x"].interpolate``
        would give there: from the profile Expression's values if they are those of this
        state, else from the Expression on the top cell alone (each cell's values are its own
        kernel call, so both give the same bits)."""
        col = self._prof_col["v_x"]
        if self._profile_cached(self._profile_key()):
            return self._prof_flat[self._prof_last[self._top], col]
        vals = self._prof_expr.eval(self.msh, self._top_cell)
        return vals[0, self._top_point, col]

    def gather_fields(self, funcs: dict, fields: list[str] | None = None) -> dict | None:
        """As :meth:`ModelBase.gather_fields` ({name: [owned values per rank]} on rank
        0, None elsewhere, for the profile fields, all or ``fields``), from one evaluation of
        every field and, on several ranks, one gather. ``funcs`` is not filled
        (:meth:`xdmf_fields` fills ``out_funcs``)."""
        names = self._prof_names if fields is None else [n for n in self._prof_names
                                                          if n in fields]
        cols = [self._prof_col[n] for n in names]
        if self.comm.size == 1:  # no gather: one fancy index into the evaluated Expression
            flat, src = self._profile_eval(), self._prof_last[: self.n_owned]
            return {n: [flat[src, c]] for n, c in zip(names, cols, strict=True)}
        vals = self._profile_values(owned=True)
        blocks = self.gather_owned(vals if len(cols) == vals.shape[1] else vals[:, cols])
        if blocks is None:
            return None
        return {n: [blk[:, k] for blk in blocks] for k, n in enumerate(names)}

    def profiles(self, state: np.ndarray | None = None,
                 fields: list[str] | None = None) -> dict[str, np.ndarray] | None:
        """Gathered, depth-sorted vertex values of the profile fields (all, or ``fields``),
        plus y; on rank 0 (None elsewhere). Collective."""
        if state is not None:
            self.w_tmp.x.array[:] = state
        if self._depth_src is not None:  # one rank: straight from the Expression, depth-sorted
            flat, src = self._profile_eval(), self._depth_src
            names = self._prof_names if fields is None else [n for n in self._prof_names
                                                              if n in fields]
            res = {n: flat[src, self._prof_col[n]] for n in names}
        else:
            data = self.gather_fields(self.out_funcs, fields)
            if data is None:
                return None
            res = {n: np.concatenate(v)[self._order] for n, v in data.items()}
        res["y"] = self.xi * self.h
        return res


