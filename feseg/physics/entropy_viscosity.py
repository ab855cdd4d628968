"""Entropy-viscosity stabilisation of the species transport (Guermond, Pasquetti & Popov 2011;
the variant of ASPECT, Kronbichler, Heister & Bangerth 2012).

Each species equation gets an artificial diffusion int nu_K grad f_i . grad w_i dx with one
cell-wise constant nu_K, evaluated from the two previous accepted states (so it is a known
coefficient in the Newton solve, and the forms are compiled once):

    E(f) = (f - 1/2)^2 / 2,    R_E = (E(f_n) - E(f_{n-1})) / dt_n + (f* - 1/2) a* . grad f*,
    nu_K = min(c_max h_K max_K |a*|,  c_E h_K^2 max_K |R_E| / max_Omega |E(f_n) - mean E|)

with f* = (f_n + f_{n-1}) / 2, a* = u_plane + v_i e_y the species velocity at f*, h_K the cell
diameter, c_max = 0.052 / k and c_E = 0.11 (ASPECT's beta and c_R for degree k). The entropy
residual vanishes where the solution is smooth (nu ~ h^2, consistent to the order of the
scheme) and is large at a front, where nu falls back to first-order upwind diffusion
c_max h |a|. It is the maximum over the N - 1 unknown species. Before there are two states
(the first step) nu = 0.
"""

from __future__ import annotations

from typing import Any

from mpi4py import MPI

import basix
import numpy as np
import ufl
from dolfinx import fem

C_MAX_Q1 = 0.052  # ASPECT's beta for Q1; divided by the degree
C_E = 0.11  # ASPECT's c_R


class EntropyViscosity:
    """The cell-wise artificial diffusivity ``nu`` (a DG0 function) of a model's species.

    Args:
        model: a model with ``msh``, ``W`` (mixed space, species in sub-space 2), ``N``, ``k``
            and ``closures_of(u, p, fu)``.
    """

    def __init__(self, model: Any):
        msh = model.msh
        self.model = model
        self.comm = msh.comm
        self.V0 = fem.functionspace(msh, ("DG", 0))
        self.nu = fem.Function(self.V0, name="entropy_viscosity")
        self.w_n, self.w_nm1 = fem.Function(model.W), fem.Function(model.W)
        self.inv_dt = fem.Constant(msh, 0.0)
        self.c_max = C_MAX_Q1 / model.k
        n_cells = msh.topology.index_map(msh.topology.dim)
        self.cells = np.arange(n_cells.size_local + n_cells.num_ghosts, dtype=np.int32)
        self._build(model)

    def _build(self, model: Any) -> None:
        """Expressions of |a*|, |R_E| and E(f_n) at the cells' quadrature points."""
        pn, pm = ufl.split(self.w_n), ufl.split(self.w_nm1)
        n = model.N - 1
        fs = [0.5 * (pn[2][i] + pm[2][i]) for i in range(n)]
        us = 0.5 * (pn[0] + pm[0])
        cl = model.closures_of(us, 0.5 * (pn[1] + pm[1]), fs)
        h = ufl.CellDiameter(model.msh)
        amax, rmax, ent = [], [], []
        for i in range(n):
            a = cl.species_velocity[i]
            E_n = 0.5 * (pn[2][i] - 0.5) ** 2
            E_m = 0.5 * (pm[2][i] - 0.5) ** 2
            R = (E_n - E_m) * self.inv_dt + (fs[i] - 0.5) * ufl.dot(a, ufl.grad(fs[i]))
            amax.append(h * ufl.sqrt(ufl.dot(a, a)))
            rmax.append(h**2 * abs(R))
            ent.append(E_n)
        pts, _ = basix.make_quadrature(model.msh.basix_cell(), 2 * model.k)
        self._exprs = [fem.Expression(ufl.as_vector(x), pts) for x in (amax, rmax, ent)]
        self._n = n
        self._dofs = self.V0.dofmap.list[:, 0]

    def _eval(self, j: int) -> np.ndarray:
        """Expression j at the quadrature points of every local cell: (cells, points, n)."""
        vals = self._exprs[j].eval(self.model.msh, self.cells)
        return vals.reshape(self.cells.size, -1, self._n)

    def update(self, x_n: np.ndarray, x_nm1: np.ndarray | None, dt_n: float | None) -> None:
        """nu from the accepted states x_n (at t_n) and x_{n-1} (at t_n - dt_n); nu = 0 without
        x_{n-1}. Collective (the entropy range is global)."""
        if x_nm1 is None or not dt_n:
            self.nu.x.array[:] = 0.0
            return
        self.w_n.x.array[:] = x_n
        self.w_nm1.x.array[:] = x_nm1
        self.inv_dt.value = 1.0 / dt_n
        a = self._eval(0).max(axis=1)  # (cells, n): h max|a|
        r = self._eval(1).max(axis=1)  # h^2 max|R_E|
        own = self.model.msh.topology.index_map(self.model.msh.topology.dim).size_local
        E = self._eval(2)[:own]  # owned cells only: each point counted once
        sums = np.append(E.sum(axis=(0, 1)), float(E.shape[0] * E.shape[1]))
        self.comm.Allreduce(MPI.IN_PLACE, sums, op=MPI.SUM)
        mean = sums[:-1] / max(sums[-1], 1.0)
        dev = np.abs(E - mean).max(axis=(0, 1)) if own else np.zeros(self._n)
        self.comm.Allreduce(MPI.IN_PLACE, dev, op=MPI.MAX)
        nu = np.minimum(self.c_max * a, C_E * r / np.maximum(dev, 1e-12)).max(axis=1)
        self.nu.x.array[self._dofs] = nu
        self.nu.x.scatter_forward()

    def term(self, grad_f: list, grad_w: list, dx: Any) -> Any:
        """sum_i int nu grad f_i . grad w_i dx."""
        return sum(self.nu * ufl.inner(g, v) * dx for g, v in zip(grad_f, grad_w, strict=True))

