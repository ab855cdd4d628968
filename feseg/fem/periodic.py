"""Periodic constraints for DOLFINx without dolfinx_mpc: master–slave elimination.

DOLFINx meshes are not periodic. On a box-shaped mesh whose nodes match across the periodic
faces, the periodic space is the subspace of the ordinary (full) space V_h in which each dof on
a "hi" face equals the dof of the same sub-space and component at the image point on the "lo"
face. For the periodic directions (a_k, lo_k, hi_k), the image of a point x is x with
x[a_k] = hi_k replaced by lo_k for every k; a dof at a corner/edge of two directions (hi, hi)
maps straight to the dof at (lo, lo), so there is no chain of slaves.

With x_r the reduced unknowns (every owned non-slave dof of V_h, in order) the full dof vector
is x = P x_r, with the sparse prolongation P (PETSc AIJ, N x n_r, exactly one 1 per row: row i
has its 1 in the column of dof i, or of its master if i is a slave). The discrete periodic
problem is the Galerkin projection of F(x) = 0:

    F_r(x_r) = Pᵀ F(P x_r) = 0,        J_r = Pᵀ J(P x_r) P    (PETSc PtAP),

i.e. the residual of every master is the sum of its own and its slaves' residuals (the test
functions are periodic). Dirichlet conditions given on V_h are applied in the reduced space:
each constrained full dof i constrains the reduced dof col(i) (its own, or its master's), whose
row of F_r becomes x_r - g_r and whose row and column of J_r become the identity (the initial
iterate is set to g_r, so the Newton updates of those dofs are zero and the symmetric
elimination is exact). The values must be periodic (a slave and its master get the same g);
this is checked at every solve.

An optional global scalar unknown lambda (Lagrange multiplier) imposes one linear constraint
l(u) = c, e.g. l(u) = ∫_Γ p ds to fix the pressure gauge. With b = Pᵀ l(phi_i) assembled once:

    [ J_r  b ] [dx_r]     [F_r + lambda b ]
    [ bᵀ   0 ] [dlam] = - [bᵀ x_r - c     ],

assembled as one AIJ matrix from the CSR of J_r plus the border (the multiplier is the last
unknown, owned by the last rank), so direct LU (PETSc serial, MUMPS parallel) applies unchanged.

Limitations: point-evaluation (Lagrange-type) elements with matching nodes on the periodic
faces (the mesh must be periodic-conforming); Real (constant) elements are not supported.
"""

from __future__ import annotations

from collections.abc import Sequence

from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem.petsc
import numpy as np
import ufl
from dolfinx import fem
from scipy.spatial import cKDTree

Direction = tuple[int, float, float]


def lu_options(comm: MPI.Comm) -> dict:
    """Direct-solve PETSc options: ``preonly`` + LU (PETSc LU serial, MUMPS in parallel)."""
    solver = "petsc"
    if comm.size > 1:
        solver = next((p for p in ("mumps", "superlu_dist")
                       if PETSc.Sys.hasExternalPackage(p)), "petsc")
    return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": solver}


def _leaves(V: fem.FunctionSpace) -> list[tuple[np.ndarray, np.ndarray]]:
    """Scalar fields of V: per (sub-space, component), node coordinates X (n, 3) and the V dofs.

    A (possibly blocked) non-mixed space is one leaf per component, dof = node*bs + c; a mixed
    space is split recursively with ``V.sub(i).collapse()`` (the map takes collapsed dofs to
    the parent dofs).
    """
    bs = V.dofmap.index_map_bs
    if V.num_sub_spaces == 0 or bs > 1:
        X = V.tabulate_dof_coordinates()
        nodes = np.arange(X.shape[0], dtype=np.int64)
        return [(X, nodes * bs + c) for c in range(bs)]
    out = []
    for i in range(V.num_sub_spaces):
        Vi, parent = V.sub(i).collapse()
        if isinstance(parent, list | tuple):
            parent = parent[0] if len(parent) == 1 else np.concatenate(parent)
        parent = np.asarray(parent, dtype=np.int64).reshape(-1)
        out += [(X, parent[d]) for X, d in _leaves(Vi)]
    return out


class PeriodicMap:
    """Master–slave map x = P x_r of a function space V for periodic directions.

    Args:
        V: the full space (scalar, blocked vector, or one mixed space of such).
        directions: (axis, lo, hi) per periodic direction (at most ``gdim``); dofs with
            x[axis] = hi are slaves of the dof of the same field at the image x[axis] = lo.
        tol: geometric matching tolerance (default 1e-8 max(hi - lo)).

    Attributes: ``P`` (N x n_r AIJ), ``n_local``/``n_global`` (reduced sizes), ``offset``
    (first owned reduced index), ``col`` (reduced global index of each owned full dof),
    ``slaves`` (local indices of the owned slave dofs), ``num_slaves`` (global count).
    """

    def __init__(self, V: fem.FunctionSpace, directions: Sequence[Direction],
                 tol: float | None = None):
        self.V = V
        self.comm = V.mesh.comm
        self.directions = [(int(a), float(lo), float(hi)) for a, lo, hi in directions]
        if any(hi <= lo for _, lo, hi in self.directions):
            raise ValueError("each periodic direction needs lo < hi")
        if len({a for a, _, _ in self.directions}) < len(self.directions):
            raise ValueError("periodic directions must have distinct axes")
        # no direction: P is the identity (a wall-bounded problem through the same solver)
        self.tol = tol if tol is not None else 1e-8 * max(
            [h - lo for _, lo, h in self.directions] or [1.0])
        imap, bs = V.dofmap.index_map, V.dofmap.index_map_bs
        self.n_owned = imap.size_local * bs
        fields = self._owned_fields(_leaves(V))
        is_slave = np.zeros(self.n_owned, dtype=bool)
        for _, dofs, hi, _ in fields:
            is_slave[dofs[hi.any(axis=1)]] = True
        self.slaves = np.flatnonzero(is_slave).astype(np.int32)
        self.n_local = self.n_owned - self.slaves.size
        offset = self.comm.exscan(self.n_local)  # collective; None on rank 0
        self.offset = int(offset) if self.comm.rank > 0 else 0
        self.n_global = self.comm.allreduce(self.n_local)
        self.num_slaves = self.comm.allreduce(int(self.slaves.size))
        self.nonslaves = np.flatnonzero(~is_slave).astype(np.int32)
        self.col = np.full(self.n_owned, -1, dtype=np.int64)
        self.col[self.nonslaves] = self.offset + np.arange(self.n_local)
        self._match(fields)
        self.P = self._build_P()

    def _owned_fields(self, leaves: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple]:
        """Per field: owned coordinates X, owned dofs, and (n, ndir) masks at hi and at lo."""
        fields, count = [], np.zeros(self.n_owned, dtype=np.int64)
        for X, dofs in leaves:
            own = dofs < self.n_owned
            Xo, do = X[own], dofs[own]
            nd = len(self.directions)
            hi = np.zeros((Xo.shape[0], nd), dtype=bool)
            lo = np.zeros((Xo.shape[0], nd), dtype=bool)
            for j, (a, l, h) in enumerate(self.directions):
                hi[:, j] = np.abs(Xo[:, a] - h) < self.tol
                lo[:, j] = np.abs(Xo[:, a] - l) < self.tol
            fields.append((Xo, do, hi, lo))
            count += np.bincount(do, minlength=self.n_owned)
        if np.any(count != 1):
            raise RuntimeError("sub-space split does not cover each owned dof exactly once")
        return fields

    def _match(self, fields: list[tuple]) -> None:
        """col[slave] = reduced index of the master: gather the lo-side dofs, KD-tree match."""
        cands = []
        for X, dofs, hi, lo in fields:
            m = lo.any(axis=1) & ~hi.any(axis=1)
            cands.append((X[m], self.col[dofs[m]]))
        gathered = self.comm.allgather(cands)
        missing = 0
        for k, (X, dofs, hi, _) in enumerate(fields):
            s = hi.any(axis=1)
            if not s.any():
                continue
            img = X[s].copy()
            for j, (a, lo_, _) in enumerate(self.directions):
                img[hi[s, j], a] = lo_
            Xm = np.concatenate([g[k][0] for g in gathered])
            cm = np.concatenate([g[k][1] for g in gathered])
            if Xm.shape[0] == 0:
                missing += int(s.sum())
                continue
            dist, idx = cKDTree(Xm).query(img, distance_upper_bound=self.tol)
            ok = np.isfinite(dist)
            missing += int((~ok).sum())
            self.col[dofs[s][ok]] = cm[idx[ok]]
        missing = self.comm.allreduce(missing)
        if missing:
            raise ValueError(f"{missing} slave dofs have no master: is the mesh periodic "
                             "(matching nodes on the lo/hi faces) and tol large enough?")

    def _build_P(self) -> PETSc.Mat:
        """P (N x n_r): row i holds a single 1 in column col(i)."""
        N = self.comm.allreduce(self.n_owned)
        indptr = np.arange(self.n_owned + 1, dtype=PETSc.IntType)
        cols = self.col.astype(PETSc.IntType)
        vals = np.ones(self.n_owned, dtype=PETSc.ScalarType)
        P = PETSc.Mat().createAIJ(((self.n_owned, N), (self.n_local, self.n_global)),
                                  csr=(indptr, cols, vals), comm=self.comm)
        P.assemble()
        return P

    def create_vector(self) -> PETSc.Vec:
        """A reduced vector x_r (layout of the columns of P)."""
        return self.P.createVecRight()

    def to_full(self, xr: PETSc.Vec, u: fem.Function) -> None:
        """u = P x_r (owned entries), then ghost update: slaves take their master's value."""
        self.P.mult(xr, u.x.petsc_vec)
        u.x.scatter_forward()

    def to_reduced(self, u: fem.Function, xr: PETSc.Vec) -> None:
        """x_r = R u: the owned non-slave values of u (injection; slave values are ignored)."""
        xr.array[:] = u.x.array[self.nonslaves]

    def restrict(self, b: PETSc.Vec, br: PETSc.Vec) -> None:
        """b_r = Pᵀ b (b already ghost-accumulated): masters collect their slaves' entries."""
        self.P.multTranspose(b, br)

    def enforce(self, u: fem.Function) -> None:
        """u <- P R u: copy each master value onto its slaves (make u periodic)."""
        xr = self.create_vector()
        self.to_reduced(u, xr)
        self.to_full(xr, u)
        xr.destroy()

    def reduce_matrix(self, A: PETSc.Mat, result: PETSc.Mat | None = None) -> PETSc.Mat:
        """J_r = Pᵀ A P (symbolic product on the first call, numeric reuse with ``result``)."""
        if result is None:
            return A.PtAP(self.P)
        return A.PtAP(self.P, result=result)

    def bc_rows(self, bcs: Sequence[fem.DirichletBC]) -> np.ndarray:
        """Owned local reduced indices constrained by ``bcs`` (own or master's column)."""
        mask = self.create_vector()
        mask.set(0.0)
        for bc in bcs:
            dofs, nown = bc.dof_indices()
            idx = self.col[np.asarray(dofs[:nown])].astype(PETSc.IntType)
            mask.setValues(idx, np.ones(idx.size), addv=PETSc.InsertMode.INSERT_VALUES)
        mask.assemble()
        rows = np.flatnonzero(mask.array_r > 0.5).astype(np.int32)
        mask.destroy()
        return rows

    def bc_values(self, bcs: Sequence[fem.DirichletBC], gr: PETSc.Vec, u: fem.Function,
                  rtol: float = 1e-10) -> None:
        """g_r: the Dirichlet values mapped to the reduced dofs (average over a master and its
        constrained slaves); raises if they differ, i.e. if the data are not periodic."""
        g = np.zeros_like(u.x.array)
        flag = np.zeros(self.n_owned, dtype=bool)
        for bc in bcs:
            bc.set(g)
            dofs, nown = bc.dof_indices()
            flag[np.asarray(dofs[:nown])] = True
        own = np.flatnonzero(flag)
        idx = self.col[own].astype(PETSc.IntType)
        cnt = gr.duplicate()
        for vec, vals in ((gr, g[own]), (cnt, np.ones(own.size))):
            vec.set(0.0)
            vec.setValues(idx, vals, addv=PETSc.InsertMode.ADD_VALUES)
            vec.assemble()
        nz = cnt.array_r > 0
        gr.array[nz] = gr.array_r[nz] / cnt.array_r[nz]
        cnt.destroy()
        back = self.P.createVecLeft()
        self.P.mult(gr, back)
        err = np.max(np.abs(back.array_r[own] - g[own]), initial=0.0)
        scale = np.max(np.abs(g[own]), initial=0.0)
        back.destroy()
        buf = np.array([err, scale])
        self.comm.Allreduce(MPI.IN_PLACE, buf, op=MPI.MAX)
        if buf[0] > rtol * max(buf[1], 1.0):
            raise ValueError(f"Dirichlet values differ by {buf[0]:.3e} between a slave and its "
                             "master: the boundary data must be periodic")

    def __del__(self):
        """Destroy P (collective; the test teardown collects on all ranks together)."""
        if getattr(self, "P", None) is not None:
            self.P.destroy()



class PeriodicNonlinearProblem:
    """PETSc SNES for F(u; v) = 0 on the periodic subspace: F_r = Pᵀ F(P x_r) = 0.

    Args:
        F: residual form (linear in the test function of V).
        u: the full-space state; holds the solution after :meth:`solve` (slaves = masters).
        bcs: Dirichlet conditions on V (or its sub-spaces), with periodic data.
        periodic_map: the :class:`PeriodicMap` of ``u.function_space``.
        petsc_options_prefix: deterministic, non-empty prefix of the SNES (and its objects).
        petsc_options: options set under that prefix (e.g. :func:`lu_options`).
        J: Jacobian form (default: the Gateaux derivative of F).
        multiplier: optional linear form l(v) adding one global unknown lambda:
            F(u; v) + lambda l(v) = 0 and l(u) = ``multiplier_value`` (settable attribute).

    All forms are compiled once; :meth:`solve` can be called every time step.
    """

    def __init__(self, F: ufl.Form, u: fem.Function, bcs: Sequence[fem.DirichletBC] | None,
                 periodic_map: PeriodicMap, *, petsc_options_prefix: str,
                 petsc_options: dict | None = None, J: ufl.Form | None = None,
                 multiplier: ufl.Form | None = None, multiplier_value: float = 0.0,
                 form_compiler_options: dict | None = None, jit_options: dict | None = None):
        if not petsc_options_prefix:
            raise ValueError("PETSc options prefix cannot be empty")
        opts = {"form_compiler_options": form_compiler_options, "jit_options": jit_options}
        self._F = fem.form(F, **opts)
        self._J = fem.form(ufl.derivative(F, u) if J is None else J, **opts)
        self._u, self.pm = u, periodic_map
        self.comm = periodic_map.comm
        self._bcs = list(bcs or [])
        self._bc_rows = periodic_map.bc_rows(self._bcs)
        self._bc_rows_global = (self._bc_rows + periodic_map.offset).astype(PETSc.IntType)
        self._b = dolfinx.fem.petsc.create_vector(u.function_space)
        self._A = dolfinx.fem.petsc.create_matrix(self._J)
        self._xr, self._Fr, self._gr = (periodic_map.create_vector() for _ in range(3))
        self._assemble_full_jacobian()
        self._Jr = periodic_map.reduce_matrix(self._A)
        self._Jr.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        self.multiplier_value = float(multiplier_value)
        self.multiplier = 0.0  # lambda after solve
        self._lam = multiplier is not None
        self._last = self.comm.size - 1
        self._Jaug = None
        if self._lam:
            self._setup_multiplier(fem.form(multiplier, **opts))
        else:
            self._x, self._res = self._xr, self._Fr
        self._snes = PETSc.SNES().create(self.comm)
        mat = self._Jaug if self._lam else self._Jr
        self._snes.setFunction(self._residual, self._res)
        self._snes.setJacobian(self._jacobian, mat, mat)
        self._set_options(petsc_options_prefix, petsc_options, mat)

    def _set_options(self, prefix: str, petsc_options: dict | None, mat: PETSc.Mat) -> None:
        """Prefix the SNES/matrix/vectors; push ``petsc_options`` under the prefix (as DOLFINx)."""
        self._snes.setOptionsPrefix(prefix)
        mat.setOptionsPrefix(f"{prefix}A_")
        self._res.setOptionsPrefix(f"{prefix}b_")
        self._x.setOptionsPrefix(f"{prefix}x_")
        opts = PETSc.Options()
        opts.prefixPush(prefix)
        for k, v in (petsc_options or {}).items():
            opts[k] = v
        self._snes.setFromOptions()
        # a fieldsplit PC reads its sub-solvers' options at set-up (the first solve): keep them
        for k in petsc_options or {}:
            if not k.startswith("fieldsplit_"):
                del opts[k]
        opts.prefixPop()

    def _setup_multiplier(self, ell: fem.Form) -> None:
        """b = Pᵀ l(phi_i) (assembled once) and the bordered AIJ matrix [[J_r, b0], [b0ᵀ, 0]]
        (b0: b with the Dirichlet rows zeroed; lambda is the last unknown, on the last rank)."""
        bfull = dolfinx.fem.petsc.create_vector(self._u.function_space)
        with bfull.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(bfull, ell)
        bfull.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._bl = self.pm.create_vector()
        self.pm.restrict(bfull, self._bl)
        bfull.destroy()
        self._bl0 = self._bl.copy()
        self._bl0.array[self._bc_rows] = 0.0
        rows = self.comm.gather(self._bl0.array_r.copy(), root=self._last)
        self._brow = np.concatenate([*rows, [0.0]]) if self.comm.rank == self._last else None
        n, N = self.pm.n_local, self.pm.n_global
        extra = 1 if self.comm.rank == self._last else 0
        size = ((n + extra, N + 1), (n + extra, N + 1))
        self._Jaug = PETSc.Mat().createAIJ(size, csr=self._bordered_csr(), comm=self.comm)
        self._Jaug.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        self._Jaug.assemble()
        self._x = PETSc.Vec().createMPI((n + extra, N + 1), comm=self.comm)
        self._res = self._x.duplicate()

    def _bordered_csr(self, Jr: PETSc.Mat | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
        """Local CSR of [[J_r, b0], [b0ᵀ, 0]] (J_r: the Jacobian's, or ``Jr``): each row of J_r
        gets the column N (lambda); the last rank appends the dense row (b0ᵀ, 0)."""
        ai, aj, av = (self._Jr if Jr is None else Jr).getValuesCSR()
        n, N = ai.size - 1, self.pm.n_global
        indptr = ai + np.arange(n + 1, dtype=ai.dtype)
        ends = indptr[1:] - 1
        keep = np.ones(indptr[-1], dtype=bool)
        keep[ends] = False
        cols = np.empty(indptr[-1], dtype=PETSc.IntType)
        vals = np.empty(indptr[-1], dtype=PETSc.ScalarType)
        cols[keep], vals[keep] = aj, av
        cols[ends], vals[ends] = N, self._bl0.array_r
        if self.comm.rank == self._last:
            indptr = np.append(indptr, indptr[-1] + N + 1).astype(PETSc.IntType)
            cols = np.concatenate([cols, np.arange(N + 1, dtype=PETSc.IntType)])
            vals = np.concatenate([vals, self._brow])
        return indptr.astype(PETSc.IntType), cols, vals

    def _state(self, x: PETSc.Vec) -> tuple[PETSc.Vec, float]:
        """u = P x_r for the SNES iterate x; return (x_r, lambda) (lambda = 0 without one)."""
        if not self._lam:
            self.pm.to_full(x, self._u)
            return x, 0.0
        n = self.pm.n_local
        self._xr.array[:] = x.array_r[:n]
        self.pm.to_full(self._xr, self._u)
        lam = float(x.array_r[n]) if self.comm.rank == self._last else None
        return self._xr, self.comm.bcast(lam, root=self._last)

    def _residual(self, _snes: PETSc.SNES, x: PETSc.Vec, res: PETSc.Vec) -> None:
        """F_r = Pᵀ F(P x_r) (+ lambda b0), Dirichlet rows x_r - g_r, constraint bᵀx_r - c."""
        xr, lam = self._state(x)
        Fr = self._Fr if self._lam else res
        with self._b.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(self._b, self._F)
        self._b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.pm.restrict(self._b, Fr)
        r = self._bc_rows
        Fr.array[r] = xr.array_r[r] - self._gr.array_r[r]
        if not self._lam:
            return
        Fr.axpy(lam, self._bl0)
        con = self._bl.dot(xr) - self.multiplier_value
        n = self.pm.n_local
        out = res.array
        out[:n] = Fr.array_r
        if self.comm.rank == self._last:
            out[n] = con

    def _assemble_full_jacobian(self) -> None:
        """A = J(u) on the full space (no Dirichlet rows: they are set in the reduced matrix)."""
        self._A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self._A, self._J)
        self._A.assemble()

    def _jacobian(self, _snes: PETSc.SNES, x: PETSc.Vec, Jmat: PETSc.Mat, _P: PETSc.Mat) -> None:
        """J_r = Pᵀ J P with identity Dirichlet rows/columns (and the multiplier border)."""
        self._state(x)
        self._assemble_full_jacobian()
        self.pm.reduce_matrix(self._A, result=self._Jr)
        self._Jr.zeroRowsColumns(self._bc_rows_global, diag=1.0)
        if self._lam:
            self._Jaug.zeroEntries()
            self._Jaug.setValuesCSR(*self._bordered_csr())
            self._Jaug.assemble()

    def initial_iterate(self) -> PETSc.Vec:
        """The SNES vector of the current u as :meth:`solve` starts from it (made periodic,
        Dirichlet values imposed, the last multiplier): :attr:`x`, filled."""
        self.pm.bc_values(self._bcs, self._gr, self._u)
        self.pm.to_reduced(self._u, self._xr)
        r = self._bc_rows
        self._xr.array[r] = self._gr.array_r[r]
        if self._lam:
            n = self.pm.n_local
            self._x.array[:n] = self._xr.array_r
            if self.comm.rank == self._last:
                self._x.array[n] = self.multiplier
        return self._x

    def linearise(self, x: PETSc.Vec | None = None) -> tuple[PETSc.Mat, PETSc.Vec]:
        """(J, -F) of the SNES at ``x`` (default: :meth:`initial_iterate`), the system of a first
        Newton iteration. J is :attr:`A` (the problem's own matrix, overwritten by the next
        assembly), -F a new vector."""
        x = self.initial_iterate() if x is None else x
        self._jacobian(self._snes, x, self.A, self.A)
        rhs = self.A.createVecLeft()
        self._residual(self._snes, x, rhs)
        rhs.scale(-1.0)
        return self.A, rhs

    def bordered(self, Ar: PETSc.Mat) -> PETSc.Mat:
        """A new matrix laid out as :attr:`A` from a reduced-space matrix ``Ar`` (e.g. a
        preconditioner's P^T A P): its Dirichlet rows and columns made identity, and with a
        multiplier the border [[A_r, b0], [b0ᵀ, 0]]. ``Ar`` is modified."""
        Ar.zeroRowsColumns(self._bc_rows_global, diag=1.0)
        if not self._lam:
            return Ar
        M = PETSc.Mat().createAIJ(self._Jaug.getSizes(), csr=self._bordered_csr(Ar),
                                  comm=self.comm)
        M.assemble()
        return M

    def solve(self) -> fem.Function:
        """Solve from the current u (made periodic, Dirichlet values imposed); u = P x_r."""
        self._snes.solve(None, self.initial_iterate())
        self.multiplier = self._state(self._x)[1]
        return self._u

    @property
    def solver(self) -> PETSc.SNES:
        """The SNES (check ``getConvergedReason() > 0``)."""
        return self._snes

    @property
    def u(self) -> fem.Function:
        """The full-space solution function."""
        return self._u

    @property
    def A(self) -> PETSc.Mat:
        """The matrix the SNES factorises (J_r, or the bordered matrix with a multiplier)."""
        return self._Jaug if self._lam else self._Jr

    @property
    def x(self) -> PETSc.Vec:
        """The reduced SNES vector (x_r, then lambda on the last rank if a multiplier is used)."""
        return self._x

    def __del__(self):
        """Destroy the PETSc objects created here (collective)."""
        names = ("_snes", "_Jaug", "_Jr", "_A", "_b", "_bl", "_bl0",
                 "_gr", "_Fr", "_xr")
        for name in names:
            obj = getattr(self, name, None)
            if obj is not None:
                obj.destroy()
        if getattr(self, "_lam", False):
            for name in ("_x", "_res"):
                obj = getattr(self, name, None)
                if obj is not None:
                    obj.destroy()


class PeriodicLinearProblem(PeriodicNonlinearProblem):
    """a(u, v) = L(v) on the periodic subspace: one SNES ``ksponly`` step on F = a(u, v) - L(v).

    Same arguments as :class:`PeriodicNonlinearProblem` with ``a``, ``L`` in place of ``F``;
    ``J`` is ``a`` (assembled and factorised once per :meth:`solve`).
    """

    def __init__(self, a: ufl.Form, L: ufl.Form, u: fem.Function,
                 bcs: Sequence[fem.DirichletBC] | None, periodic_map: PeriodicMap, *,
                 petsc_options_prefix: str, petsc_options: dict | None = None, **kwargs):
        opts = {"snes_type": "ksponly", **(petsc_options or {})}
        super().__init__(ufl.action(a, u) - L, u, bcs, periodic_map,
                         petsc_options_prefix=petsc_options_prefix, petsc_options=opts,
                         J=a, **kwargs)
