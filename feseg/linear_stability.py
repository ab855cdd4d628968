"""Frozen-time linear stability of a z-invariant (1D column) state to cross-slope Fourier modes.

A base state w0(y) = (u_x(y), 0, 0; p(y); f_i(y)) of the cross-section, which is the 1D column
(the z-invariant cross-section *is* the column), is perturbed by

    w = w0(y) + [w_c(y) cos(kz) + w_s(y) sin(kz)] e^{sigma t},

and the cross-section residual R(w; v) of :class:`feseg.mixture_flow.Mixture` (the same closures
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

from feseg.mixture_flow import GranularMixture, Jet, Mixture, Tests
from feseg.params import Config

MESH_AXES = ("y", "z")


@dataclass
class Mode:
    """One eigenpair: sigma (complex), the wavelength and the eigenvector (reduced parts)."""

    sigma: complex
    wavelength: float
    vector: np.ndarray


def _grad_vec(value: object, dz: object) -> object:
    """(3 x 2) jet gradient [d/dy value, dz] of a 3-vector."""
    return ufl.as_matrix([[value[i].dx(0), dz[i]] for i in range(3)])


def _grad_scalar(value: object, dz: object) -> object:
    """(2,) jet gradient [d/dy value, dz] of a scalar."""
    return ufl.as_vector([value.dx(0), dz])


class FourierStability:
    """The linearised cross-section operator of one Fourier mode on the column mesh ``msh``.

    ``physics(msh, cfg, mesh_axes)`` builds the closures (granular by default). The base state
    is set with :meth:`set_base` (u_x, p and f on this mesh); :meth:`growth_rates` solves for
    the rightmost eigenvalues at a wavelength.
    """

    def __init__(self, cfg: Config, msh: mesh.Mesh, degree: int = 2,
                 physics: Callable[..., Mixture] = GranularMixture,
                 prefix: str = "feseg_stability_"):
        """Spaces (Q_k velocity, Q_{k-1} pressure, Q_k concentrations, each as a cos/sin pair),
        the base-state function and the two bilinear forms, compiled once."""
        if msh.comm.size != 1:
            raise ValueError("the Fourier stability problem is 1D and serial: build it on a "
                             "mesh of MPI.COMM_SELF")
        self.cfg, self.msh, self.N, self.prefix = cfg, msh, cfg.n_species, prefix
        self.physics = physics(msh, cfg, MESH_AXES)
        cell = msh.basix_cell()
        one = [basix.ufl.element("Lagrange", cell, degree, shape=(3,)),
               basix.ufl.element("Lagrange", cell, max(degree - 1, 1))]
        if self.N > 1:
            one.append(basix.ufl.element("Lagrange", cell, degree, shape=(self.N - 1,)))
        self.n_parts = len(one)
        self.B = fem.functionspace(msh, basix.ufl.mixed_element(one))
        self.V = fem.functionspace(msh, basix.ufl.mixed_element(one + one))
        self.base = fem.Function(self.B, name="base")
        self.k = fem.Constant(msh, PETSc.ScalarType(1.0))
        self.dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 3 * degree + 2})
        self._a, self._m = self._forms()
        self.bcs = self._boundary_conditions()
        self.A = dolfinx.fem.petsc.create_matrix(self._a)
        self.M = dolfinx.fem.petsc.create_matrix(self._m)

    # ------------------------------------------------------------------ forms
    def _parts(self, parts: Sequence, phase: int) -> tuple:
        """(u, dz u, p, dz p, f list, dz f list) of a cos/sin pair at kz = 0 (phase 0) or
        kz = pi/2 (phase 1)."""
        n = self.n_parts
        c, s = parts[:n], parts[n:]
        val, partner, sign = (c, s, 1.0) if phase == 0 else (s, c, -1.0)
        k = sign * self.k
        fv = [val[2][i] for i in range(self.N - 1)] if self.N > 1 else []
        fz = [k * partner[2][i] for i in range(self.N - 1)] if self.N > 1 else []
        return val[0], k * partner[0], val[1], k * partner[1], fv, fz

    def _forms(self) -> tuple[fem.Form, fem.Form]:
        """a = d/d(dw) and m = d/d(dw_t) of the phase-averaged residual, at dw = dw_t = 0."""
        delta, rate = fem.Function(self.V), fem.Function(self.V)  # zero placeholders
        b = ufl.split(self.base)
        fb = [b[2][i] for i in range(self.N - 1)] if self.N > 1 else []
        zero3, zero = ufl.as_vector([0.0, 0.0, 0.0]), 0.0
        tests, dparts, rparts = (ufl.TestFunctions(self.V), ufl.split(delta), ufl.split(rate))
        F = 0
        for phase in (0, 1):
            u, uz, p, _, f, fz = self._parts(dparts, phase)
            jet = Jet(b[0] + u, _grad_vec(b[0] + u, zero3 + uz), b[1] + p,
                      [fb[i] + f[i] for i in range(self.N - 1)],
                      [_grad_scalar(fb[i] + f[i], zero + fz[i]) for i in range(self.N - 1)])
            wu, wuz, q, _, wf, wfz = self._parts(tests, phase)
            tj = Tests(wu, _grad_vec(wu, wuz), q, wf,
                       [_grad_scalar(wf[i], wfz[i]) for i in range(self.N - 1)])
            ut, _, _, _, ft, _ = self._parts(rparts, phase)
            cl = self.physics.closures(jet)
            F += 0.5 * self.physics.residual(cl, ut, ft, tj, self.dx)
        trial = ufl.TrialFunction(self.V)
        return (fem.form(ufl.derivative(F, delta, trial)),
                fem.form(ufl.derivative(F, rate, trial)))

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
            bcs.append(zero_on(Vu, top) if self.physics.top == "no-slip"
                       else zero_on(Vu.sub(1), top))
        return bcs

    # ------------------------------------------------------------------ base state
    def set_base(self, u_x: Callable | fem.Function, p: Callable | fem.Function | object,
                 f: Callable | fem.Function | None = None) -> None:
        """Interpolate the base state: u = (u_x, 0, 0), p, f_1..f_{N-1}. Each argument is a
        Function on this mesh, a callable of x (numpy), or (for p) a UFL expression."""
        arr = self.base.x.array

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
    def assemble(self, wavelength: float) -> None:
        """A and M at k = 2 pi / wavelength (Dirichlet rows: 1 in A, 0 in M)."""
        self.k.value = 2.0 * math.pi / wavelength
        for mat, form, diag in ((self.A, self._a, 1.0), (self.M, self._m, 0.0)):
            mat.zeroEntries()
            dolfinx.fem.petsc.assemble_matrix(mat, form, bcs=self.bcs, diag=diag)
            mat.assemble()

    def growth_rates(self, wavelength: float, target: float = 1.0, nev: int = 6,
                     tol: float = 1e-10) -> list[Mode]:
        """The ``nev`` eigenvalues sigma of -A x = sigma M x nearest ``target`` (which should
        lie to the right of the spectrum: the nearest are then the rightmost), sorted by
        decreasing real part. Raises RuntimeError if SLEPc does not converge."""
        from slepc4py import SLEPc

        self.assemble(wavelength)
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
        vr = negA.createVecRight()
        modes = []
        for i in range(nconv):
            sig = eps.getEigenpair(i, vr)
            modes.append(Mode(complex(sig), wavelength, vr.array.copy()))
        eps.destroy()
        negA.destroy()
        vr.destroy()
        return sorted(modes, key=lambda m: -m.sigma.real)

    def species_part(self, mode: Mode, i: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(cos, sin) parts of species i's eigenfunction at its dofs."""
        def dofs(part: int) -> np.ndarray:
            sub = self.V.sub(part)
            sub = sub.sub(i) if sub.num_sub_spaces else sub  # two species: shape (1,)
            return np.asarray(sub.collapse()[1]).ravel()

        return mode.vector[dofs(2)], mode.vector[dofs(self.n_parts + 2)]


def dispersion(stab: FourierStability, wavelengths: Sequence[float], target: float = 1.0,
               nev: int = 6) -> np.ndarray:
    """sigma_max (the largest real part) at each wavelength."""
    return np.array([stab.growth_rates(lam, target=target, nev=nev)[0].sigma.real
                     for lam in wavelengths])


__all__ = ["FourierStability", "Mode", "dispersion"]
