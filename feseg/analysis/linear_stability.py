"""Frozen-time linear stability of a z-invariant (1D column) state to cross-slope Fourier modes,
and to oblique ones.

A base state w0(y) = (u_x(y), 0, 0; p(y); f_i(y)) of the cross-section, which is the 1D column
(the z-invariant cross-section *is* the column), is perturbed by

    w = w0(y) + [w_c(y) cos(kz) + w_s(y) sin(kz)] e^{sigma t},

and the cross-section residual R(w; v) of :class:`feseg.physics.mixture.Mixture` (the same closures
and weak form as the time-stepping model, evaluated on *jets*: a field with its y- and
z-derivatives) is linearised about w0. With d/dz (w_c cos + w_s sin) = k (w_s cos - w_c sin), the
z-average of the linearised form over one wavelength is exactly the mean of its values at the two
phases kz = 0 and kz = pi/2 (every term is a product of two trigonometric factors):

    a(dw, v) = 1/2 [R'(w0)[(w_c, dz = k w_s); (v_c, dz = k v_s)]
                  + R'(w0)[(w_s, dz = -k w_c); (v_s, dz = -k v_c)]],

and the same with the time-derivative slot gives the mass form m(dw, v). The eigenproblem

    -A x = sigma M x          (real matrices; every eigenvalue is double: the cos/sin pair)

is solved with SLEPc (Krylov-Schur, shift-and-invert about a target to the right of the
spectrum, MUMPS). M is singular (pressure, Dirichlet rows): those eigenvalues are infinite and
shift-and-invert ignores them.

Oblique modes (``oblique=True``; docs/oblique-modes.md): the same pair with the phase
theta = k_x x + k_z z,

    w = w0(y) + [w_c(y) cos(theta) + w_s(y) sin(theta)] e^{sigma t},

on jets with the three axes (x, y, z): d/dx = k_x (w_s cos - w_c sin), d/dz = k_z (w_s cos -
w_c sin). The mode depends on (x, z) only through theta, so the average over the (x, z) plane
is again the mean of the phases theta = 0 (value w_c, d/dx = k_x w_s, d/dz = k_z w_s) and
pi/2 (w_s, -k_x w_c, -k_z w_c). The base's advection u_x(y) d/dx = k_x u_x (partner) couples the
cos and sin parts antisymmetrically: the pencil is non-normal and its eigenvalues come in pairs
(sigma, conj sigma), one mode e^{+i theta} and one e^{-i theta}. Reported is the first (the
dense solver's reduced pencil has only these; :meth:`FourierStability.orient` picks it from a
SLEPc pair): Re sigma is the growth rate, c = -Im sigma / k_x the phase speed down the slope.
A shift-and-invert search about a real target does not find a rightmost eigenvalue far off the
real axis; :meth:`FourierStability.rightmost_dense` (QZ) does. ``oblique=False`` builds the
forms of the (y, z) jets: the cross-slope problem as before (the same compiled forms and
numbers; at k_x = 0 the oblique forms assemble the same matrices).

The base is *frozen*: its own time derivative (the developing flow, the segregating interface)
is left out, and so is the change of h (a single mode leaves <phi> unchanged to first order).
The lid (free-slip or no-slip) and the no-slip base are the cross-section's; the sides do not
enter (a periodic mode, or a cos mode between free-slip walls a half wavelength apart).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from mpi4py import MPI
from petsc4py import PETSc

import basix.ufl
import dolfinx.fem.petsc
import numpy as np
import ufl
from dolfinx import fem, mesh

from feseg.params import Config
from feseg.physics.closures import set_constants
from feseg.physics.free_surface import WeightedMeasure, capillary_density
from feseg.physics.mixture import GranularMixture, Jet, Mixture, Tests

MESH_AXES = ("y", "z")
OBLIQUE_AXES = ("x", "y", "z")


@dataclass
class Mode:
    """One eigenpair: sigma (complex), the cross-slope wavelength 2 pi / k_z, the eigenvector
    (the cos/sin parts; complex for k_x != 0 and from :meth:`FourierStability.leading_dense`)
    and k_x."""

    sigma: complex
    wavelength: float
    vector: np.ndarray
    kx: float = 0.0


def _grad_vec(value: object, dz: object, dx: object = None) -> object:
    """Jet gradient of a 3-vector: (3 x 2) [d/dy value, dz], or (3 x 3) [dx, d/dy value, dz]
    with an x-derivative ``dx``."""
    if dx is None:
        return ufl.as_matrix([[value[i].dx(0), dz[i]] for i in range(3)])
    return ufl.as_matrix([[dx[i], value[i].dx(0), dz[i]] for i in range(3)])


def _grad_scalar(value: object, dz: object, dx: object = None) -> object:
    """Jet gradient of a scalar: (2,) [d/dy value, dz], or (3,) [dx, d/dy value, dz]."""
    if dx is None:
        return ufl.as_vector([value.dx(0), dz])
    return ufl.as_vector([dx, value.dx(0), dz])


@dataclass
class _Phase:
    """A cos/sin pair at one phase theta: values and their x- and z-derivatives (None for dx
    without the x axis): u, du/dx, du/dz, p, f_i, df_i/dx, df_i/dz."""

    u: object
    ux: object
    uz: object
    p: object
    f: list
    fx: list
    fz: list
    eta: object = None  # a free surface's relief (extended constantly in y), and its
    etax: object = None  # x- and z-derivatives
    etaz: object = None


class FourierStability:
    """The linearised cross-section operator of one Fourier mode on the column mesh ``msh``.

    ``physics(msh, cfg, mesh_axes)`` builds the closures (granular by default). The base state
    is set with :meth:`set_base` (u_x, p and f on this mesh); :meth:`growth_rates` solves for
    the rightmost eigenvalues at a wavelength.
    """

    def __init__(self, cfg: Config, msh: mesh.Mesh, degree: int = 2,
                 physics: Callable[..., Mixture] = GranularMixture,
                 prefix: str = "feseg_stability_", oblique: bool = False,
                 surface: str | None = None):
        """Spaces (Q_k velocity, Q_{k-1} pressure, Q_k concentrations, each as a cos/sin pair),
        the base-state function and the two bilinear forms, compiled once. ``oblique``: jets
        with the x axis too, modes e^{i(k_x x + k_z z)} (else k_x = 0 only). ``surface``:
        "lid" or "free" (None: ``domain.surface`` of cfg), the cross-section's surface."""
        if msh.comm.size != 1:
            raise ValueError("the Fourier stability problem is 1D and serial: build it on a "
                             "mesh of MPI.COMM_SELF")
        self.cfg, self.msh, self.N, self.prefix = cfg, msh, cfg.n_species, prefix
        self.oblique = bool(oblique)
        self.mesh_axes = OBLIQUE_AXES if self.oblique else MESH_AXES
        self.physics = physics(msh, cfg, self.mesh_axes)
        cell = msh.basix_cell()
        one = [basix.ufl.element("Lagrange", cell, degree, shape=(3,)),
               basix.ufl.element("Lagrange", cell, max(degree - 1, 1))]
        if self.N > 1:
            one.append(basix.ufl.element("Lagrange", cell, degree, shape=(self.N - 1,)))
        #: a free surface (domain.surface = "free"): the relief eta as one more part
        self.free_surface = (surface or cfg["domain.surface"]) == "free"
        if self.free_surface:
            one.append(basix.ufl.element("Lagrange", cell, degree))
        self.n_parts = len(one)
        self.B = fem.functionspace(msh, basix.ufl.mixed_element(one))
        self.V = fem.functionspace(msh, basix.ufl.mixed_element(one + one))
        self.base = fem.Function(self.B, name="base")
        self.k = fem.Constant(msh, PETSc.ScalarType(1.0))  # k_z
        self.kx = fem.Constant(msh, PETSc.ScalarType(0.0))
        self.dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 3 * degree + 2})
        # a free surface: the mesh's height (Yhat = Y / h; set_base keeps it at the mesh's)
        # and the surface tension
        self.h_top = fem.Constant(msh, PETSc.ScalarType(msh.geometry.x[:, 0].max()))
        self.tension = fem.Constant(msh, PETSc.ScalarType(
            cfg["domain.surface_tension"] if self.free_surface else 0.0))
        self._a, self._m = self._forms()
        self.bcs = self._boundary_conditions()
        self._pairs: tuple[np.ndarray, np.ndarray] | None = None
        self.A = dolfinx.fem.petsc.create_matrix(self._a)
        self.M = dolfinx.fem.petsc.create_matrix(self._m)

    def retarget(self, cfg: Config) -> None:
        """The operator of ``cfg``, a config that differs only in keys whose values are
        fem.Constants (:data:`feseg.models.column.RETARGETABLE`), in place."""
        set_constants(self.physics.par, self.physics.mass_c, cfg)
        self.cfg = self.physics.cfg = cfg

    # ------------------------------------------------------------------ forms
    def _parts(self, parts: Sequence, phase: int) -> _Phase:
        """A cos/sin pair at theta = 0 (phase 0: value c, d/dx = k_x s, d/dz = k_z s) or
        theta = pi/2 (phase 1: value s, d/dx = -k_x c, d/dz = -k_z c)."""
        n = self.n_parts
        c, s = parts[:n], parts[n:]
        val, partner, sign = (c, s, 1.0) if phase == 0 else (s, c, -1.0)
        k, kx = sign * self.k, sign * self.kx
        nf = self.N - 1
        fv = [val[2][i] for i in range(nf)] if nf else []
        fz = [k * partner[2][i] for i in range(nf)] if nf else []
        if not self.oblique:
            ph = _Phase(val[0], None, k * partner[0], val[1], fv, [None] * nf, fz)
        else:
            fx = [kx * partner[2][i] for i in range(nf)] if nf else []
            ph = _Phase(val[0], kx * partner[0], k * partner[0], val[1], fv, fx, fz)
        if self.free_surface:
            ph.eta, ph.etaz = val[-1], k * partner[-1]
            ph.etax = kx * partner[-1] if self.oblique else None
        return ph

    def _forms(self) -> tuple[fem.Form, fem.Form]:
        """a = d/d(dw) and m = d/d(dw_t) of the phase-averaged residual, at dw = dw_t = 0:
        F = 1/2 sum_{theta = 0, pi/2} R(jet(w0 + dw), dw_t; jet(v)); the base has no x- or
        z-derivatives."""
        delta, rate = fem.Function(self.V), fem.Function(self.V)  # zero placeholders
        b = ufl.split(self.base)
        nf = self.N - 1
        fb = [b[2][i] for i in range(nf)] if nf else []
        zero3, zero = ufl.as_vector([0.0, 0.0, 0.0]), 0.0
        ox = self.oblique  # the base's x-derivatives (zero) enter only with the x axis
        tests, dparts, rparts = (ufl.TestFunctions(self.V), ufl.split(delta), ufl.split(rate))
        F = 0
        for phase in (0, 1):
            d = self._parts(dparts, phase)
            w = self._parts(tests, phase)
            r = self._parts(rparts, phase)
            geo = _SurfaceJets(self, d, r) if self.free_surface else None
            G = (lambda g: g) if geo is None else geo.physical
            jet = Jet(b[0] + d.u,
                      G(_grad_vec(b[0] + d.u, zero3 + d.uz, zero3 + d.ux if ox else None)),
                      b[1] + d.p, [fb[i] + d.f[i] for i in range(nf)],
                      [G(_grad_scalar(fb[i] + d.f[i], zero + d.fz[i],
                                      zero + d.fx[i] if ox else None)) for i in range(nf)],
                      u_mesh=None if geo is None else geo.u_mesh)
            tj = Tests(w.u, G(_grad_vec(w.u, w.uz, w.ux)), w.p, w.f,
                       [G(_grad_scalar(w.f[i], w.fz[i], w.fx[i])) for i in range(nf)])
            cl = self.physics.closures(jet)
            if geo is None:
                F += 0.5 * self.physics.residual(cl, r.u, r.f, tj, self.dx)
                continue
            rates = [r.f[i] + cl.f[i] * geo.J_t / geo.J for i in range(nf)]
            F += 0.5 * self.physics.residual(cl, r.u, rates, tj, WeightedMeasure(geo.J, self.dx))
            F += 0.5 * geo.surface_rows(cl.u, w, self._ds_top(), self.dx)
            if self.cfg["domain.surface_tension"] > 0:
                F += 0.5 * geo.capillary_row(tj.grad_w_u, self.tension, self._ds_top())
        trial = ufl.TrialFunction(self.V)
        return (fem.form(ufl.derivative(F, delta, trial)),
                fem.form(ufl.derivative(F, rate, trial)))

    def _ds_top(self) -> ufl.Measure:
        """The measure of the surface point y = h of the column mesh (one for both phases)."""
        if getattr(self, "_ds", None) is not None:
            return self._ds
        x = self.msh.geometry.x[:, 0]
        top = mesh.locate_entities_boundary(self.msh, 0, lambda X: np.isclose(X[0], x.max()))
        tags = mesh.meshtags(self.msh, 0, np.sort(top).astype(np.int32),
                             np.full(top.size, 2, dtype=np.int32))
        self._ds = ufl.Measure("ds", domain=self.msh, subdomain_data=tags, subdomain_id=2)
        return self._ds

    def _boundary_conditions(self) -> list[fem.DirichletBC]:
        """No slip at the base; u_y = 0 (free-slip) or u = 0 (no-slip) on the lid; both of
        the cos and the sin part."""
        fdim = 0
        x = self.msh.geometry.x[:, 0]
        lo, hi = x.min(), x.max()
        base = mesh.locate_entities_boundary(self.msh, fdim, lambda X: np.isclose(X[0], lo))
        top = mesh.locate_entities_boundary(self.msh, fdim, lambda X: np.isclose(X[0], hi))
        bcs = []

        def zero_on(sub: fem.FunctionSpace, facets: np.ndarray) -> fem.DirichletBC:
            Vc, _ = sub.collapse()
            dofs = fem.locate_dofs_topological((sub, Vc), fdim, facets)
            return fem.dirichletbc(fem.Function(Vc), dofs, sub)

        for part in (0, self.n_parts):
            Vu = self.V.sub(part)
            bcs.append(zero_on(Vu, base))
            if self.free_surface:
                continue  # the traction-free surface: natural
            bcs.append(zero_on(Vu, top) if self.physics.top == "no-slip"
                       else zero_on(Vu.sub(1), top))
        return bcs

    # ------------------------------------------------------------------ base state
    def set_base(self, u_x: Callable | fem.Function, p: Callable | fem.Function | object,
                 f: Callable | fem.Function | None = None) -> None:
        """Interpolate the base state: u = (u_x, 0, 0), p, f_1..f_{N-1}. Each argument is a
        Function on this mesh, a callable of x (numpy), or (for p) a UFL expression."""
        arr = self.base.x.array
        self.h_top.value = self.msh.geometry.x[:, 0].max()  # the mesh at this base's h

        def put(sub: int, value: object, comp: int | None = None) -> None:
            space = self.B.sub(sub) if comp is None else self.B.sub(sub).sub(comp)
            Vc, idx = space.collapse()
            fn = fem.Function(Vc)
            if isinstance(value, ufl.core.expr.Expr) and not isinstance(value, fem.Function):
                fn.interpolate(fem.Expression(value, Vc.element.interpolation_points))
            else:
                fn.interpolate(value)
            arr[np.asarray(idx)] = fn.x.array

        arr[:] = 0.0
        put(0, u_x, comp=0)
        put(1, p)
        if self.N > 1 and f is not None:
            put(2, f)

    # ------------------------------------------------------------------ eigenproblem
    def assemble(self, wavelength: float, kx: float = 0.0) -> None:
        """A and M at k_z = 2 pi / wavelength (math.inf: k_z = 0) and k_x (Dirichlet rows: 1 in
        A, 0 in M). k_x != 0 needs ``oblique=True``."""
        if kx != 0.0 and not self.oblique:
            raise ValueError("k_x != 0 needs the oblique problem: FourierStability(..., "
                             "oblique=True)")
        self.k.value = 2.0 * math.pi / wavelength
        self.kx.value = float(kx)
        for mat, form, diag in ((self.A, self._a, 1.0), (self.M, self._m, 0.0)):
            mat.zeroEntries()
            dolfinx.fem.petsc.assemble_matrix(mat, form, bcs=self.bcs, diag=diag)
            mat.assemble()

    def growth_rates(self, wavelength: float, target: float = 1.0, nev: int = 6,
                     tol: float = 1e-10, kx: float = 0.0) -> list[Mode]:
        """The ``nev`` eigenvalues sigma of -A x = sigma M x nearest ``target`` (which should
        lie to the right of the spectrum: the nearest are then the rightmost, for eigenvalues
        near the real axis; for oblique modes of a sheared base, whose Im sigma may be large,
        use :meth:`rightmost_dense`), sorted by decreasing real part. Raises RuntimeError if SLEPc
        does not converge."""
        from slepc4py import SLEPc

        self.assemble(wavelength, kx)
        negA = self.A.copy()
        negA.scale(-1.0)
        eps = SLEPc.EPS().create(MPI.COMM_SELF)
        eps.setOptionsPrefix(self.prefix)
        eps.setOperators(negA, self.M)
        eps.setProblemType(SLEPc.EPS.ProblemType.GNHEP)
        eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
        eps.setDimensions(nev=nev)
        eps.setTolerances(tol=tol, max_it=500)
        eps.setTarget(target)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        st = eps.getST()
        st.setType(SLEPc.ST.Type.SINVERT)
        ksp = st.getKSP()
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        eps.setFromOptions()
        eps.solve()
        nconv = eps.getConverged()
        if nconv < min(nev, 2):
            reason = eps.getConvergedReason()
            eps.destroy()
            negA.destroy()
            raise RuntimeError(f"SLEPc converged {nconv} of {nev} eigenpairs at wavelength "
                               f"{wavelength} (reason {reason})")
        vr, vi = negA.createVecRight(), negA.createVecRight()
        modes = []
        for i in range(nconv):
            if kx == 0.0:
                sig = eps.getEigenpair(i, vr)
                modes.append(Mode(complex(sig), wavelength, vr.array.copy(), 0.0))
            else:  # the e^{+i theta} member of a complex pair (orient)
                sig = complex(eps.getEigenpair(i, vr, vi))
                sig, x = self.orient(sig, vr.array + 1j * vi.array)
                modes.append(Mode(sig, wavelength, x, float(kx)))
        eps.destroy()
        negA.destroy()
        vr.destroy()
        vi.destroy()
        return sorted(modes, key=lambda m: -m.sigma.real)

    def eigenvalues_dense(self, wavelength: float, kx: float = 0.0,
                          bound: float = 1e3) -> np.ndarray:
        """Every finite eigenvalue sigma of the e^{+i theta} modes with |sigma| < ``bound``,
        sorted by decreasing Re sigma: a dense QZ solve (scipy; the sizes of a 1D profile) of
        the complex pencil of :meth:`reduced_pencil`. M is singular (pressure and Dirichlet
        rows): its infinite eigenvalues, beta = 0 or |sigma| >> bound in sigma = alpha / beta,
        are dropped. The rightmost is certain whatever Im sigma, unlike the shift-and-invert
        search about a real target of :meth:`growth_rates`."""
        from scipy.linalg import eig

        negA, M = self.reduced_pencil(wavelength, kx)
        alpha, beta = eig(negA, M, right=False, homogeneous_eigvals=True)
        ok = np.abs(alpha) < bound * np.abs(beta)
        sig = alpha[ok] / beta[ok]
        return sig[np.argsort(-sig.real, kind="stable")]

    def rightmost_dense(self, wavelength: float, kx: float = 0.0,
                        bound: float = 1e3) -> Mode:
        """The e^{+i theta} mode of largest Re sigma (:meth:`eigenvalues_dense`) with its
        eigenvector (:meth:`leading_dense`)."""
        return self.leading_dense(wavelength, kx, 1, bound)[0]

    def leading_dense(self, wavelength: float, kx: float = 0.0, n: int = 10,
                      bound: float = 1e3) -> list[Mode]:
        """The n e^{+i theta} modes of largest Re sigma (:meth:`eigenvalues_dense`), each with
        its eigenvector (X_c, X_s = i X_c) on the cos/sin dofs by inverse iteration
        x <- (-A_r - sigma M_r)^{-1} M_r x (two steps: sigma is exact to round-off)."""
        from scipy.linalg import lu_factor, lu_solve

        sigs = self.eigenvalues_dense(wavelength, kx, bound)[:n]
        negA, M = self.reduced_pencil(wavelength, kx)
        c, s = self._pair_dofs()
        modes = []
        for sig in sigs:
            lu = lu_factor(negA - sig * M, check_finite=False)
            x = np.random.default_rng(0).standard_normal(negA.shape[0]).astype(complex)
            for _ in range(2):
                x = lu_solve(lu, M @ x, check_finite=False)
                x /= np.linalg.norm(x)
            X = np.zeros(2 * c.size, dtype=complex)
            X[c], X[s] = x, 1j * x
            modes.append(Mode(complex(sig), wavelength, X, float(kx)))
        return modes

    def reduced_pencil(self, wavelength: float, kx: float = 0.0
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(-A_r, M_r), A_r = A_cc + i A_cs (and M_r alike) on the cos dofs: the pencil of the
        e^{+i theta} modes X_s = i X_c. A translation in theta rotates (w_c, w_s) and commutes
        with A and M, so A_ss = A_cc and A_sc = -A_cs, and -A x = sigma M x with
        x = (X_c, i X_c) is -A_r X_c = sigma M_r X_c (the other member of each pair is
        X_s = -i X_c, the conjugate pencil)."""
        self.assemble(wavelength, kx)
        c, s = self._pair_dofs()
        A, M = (m.copy().convert("dense").getDenseArray() for m in (self.A, self.M))
        red = lambda X: X[np.ix_(c, c)] + 1j * X[np.ix_(c, s)]
        return -red(A), red(M)

    def _pair_dofs(self) -> tuple[np.ndarray, np.ndarray]:
        """The dofs of the cos parts and, in the same order, of the sin parts (cached)."""
        if self._pairs is None:
            def dofs(first: int) -> np.ndarray:
                """The dofs of parts first .. first + n_parts - 1, concatenated."""
                return np.concatenate([np.asarray(self.V.sub(first + j).collapse()[1]).ravel()
                                       for j in range(self.n_parts)])

            self._pairs = (dofs(0), dofs(self.n_parts))
        return self._pairs

    def orient(self, sigma: complex, X: np.ndarray) -> tuple[complex, np.ndarray]:
        """The real pencil's eigenpair (sigma, X) is the mode Re[X(y, theta) e^{sigma t}] with
        X_c cos theta + X_s sin theta = [(X_c - i X_s) e^{i theta} + (X_c + i X_s)
        e^{-i theta}] / 2; translation invariance in theta makes it one of the two. Returns the
        e^{+i theta} member (sigma, X) or (conj sigma, conj X): so that a mode
        e^{i(k_x x + k_z z) + sigma t} travels down the slope at c = -Im sigma / k_x."""
        c, s = self._pair_dofs()
        plus = np.linalg.norm(X[c] - 1j * X[s])
        minus = np.linalg.norm(X[c] + 1j * X[s])
        return (sigma, X) if plus >= minus else (sigma.conjugate(), X.conjugate())

    def species_part(self, mode: Mode, i: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(cos, sin) parts of species i's eigenfunction at its dofs."""
        def dofs(part: int) -> np.ndarray:
            sub = self.V.sub(part)
            sub = sub.sub(i) if sub.num_sub_spaces else sub  # two species: shape (1,)
            return np.asarray(sub.collapse()[1]).ravel()

        return mode.vector[dofs(2)], mode.vector[dofs(self.n_parts + 2)]


def dispersion(stab: FourierStability, wavelengths: Sequence[float], target: float = 1.0,
               nev: int = 6, kx: float = 0.0) -> np.ndarray:
    """sigma_max (the largest real part) at each wavelength 2 pi / k_z, at k_x, by the SLEPc
    search of :meth:`FourierStability.growth_rates` (for k_x != 0 on a sheared base use
    :meth:`FourierStability.rightmost_dense`)."""
    return np.array([stab.growth_rates(lam, target=target, nev=nev, kx=kx)[0].sigma.real
                     for lam in wavelengths])


class _SurfaceJets:
    """The graph map of :mod:`feseg.physics.free_surface` on the jets of one phase: the base has
    no relief, the perturbation's is d.eta (its z- and x-derivatives from the partner), so

        F = I + e_y grad(Yhat eta),  J = det F = 1 + d_y(Yhat eta),  u_mesh = Yhat eta_t e_y,

    and the linearised problem gets the domain perturbation's terms from UFL's derivative."""

    def __init__(self, stab: FourierStability, d: _Phase, r: _Phase):
        """The map of the phase's relief d.eta (rate r.eta) on the column mesh of ``stab``."""
        msh = stab.msh
        self.Yhat = ufl.SpatialCoordinate(msh)[0] / stab.h_top
        self.d, self.axes = d, stab.mesh_axes
        self.velocity_axes = stab.physics.velocity_axes
        g = {"y": (self.Yhat * d.eta).dx(0), "z": self.Yhat * d.etaz}
        if stab.oblique:
            g["x"] = self.Yhat * d.etax
        grad = ufl.as_vector([g[a] for a in self.axes])
        e_y = ufl.as_vector([1.0 if a == "y" else 0.0 for a in self.axes])
        n = len(self.axes)
        self.F = ufl.Identity(n) + ufl.outer(e_y, grad)
        self.J, self.Finv = ufl.det(self.F), ufl.inv(self.F)
        self.J_t = (self.Yhat * r.eta).dx(0)
        self.eta_t = r.eta
        self.u_mesh = ufl.as_vector([0.0, self.Yhat * r.eta, 0.0])

    def physical(self, grad: object) -> object:
        """grad_x = grad_X F^{-1} of a jet gradient (vector or matrix)."""
        return ufl.dot(grad, self.Finv)

    def surface_rows(self, u: object, w: _Phase, ds_top: ufl.Measure, dx: ufl.Measure
                     ) -> object:
        """The kinematic condition eta_t = u_y - u_z d_z eta (- u_x d_x eta) at the surface and
        eta constant along y below it (:meth:`feseg.physics.free_surface.GraphMap.extension`),
        tested with the phase's test relief."""
        d = self.d
        flux = u[1] - u[2] * d.etaz - (u[0] * d.etax if d.etax is not None else 0.0)
        return ((self.eta_t - flux) * w.eta * ds_top
                + d.eta.dx(0) * w.eta.dx(0) * dx)

    def capillary_row(self, grad_w: object, tension: object, ds_top: ufl.Measure) -> object:
        """int gamma_s div_Gamma w dGamma of
        :meth:`feseg.physics.free_surface.GraphMap.capillary_residual` on the jets: N = e_y -
        grad_h eta, n = N / |N|, div_Gamma w = tr((I - n n) grad_x w) over the mesh axes."""
        slopes = {"z": self.d.etaz, "x": self.d.etax}
        return tension * capillary_density(slopes, grad_w, self.velocity_axes,
                                           self.axes) * ds_top


__all__ = ["MESH_AXES", "OBLIQUE_AXES", "FourierStability", "Mode", "dispersion"]
