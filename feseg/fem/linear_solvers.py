"""The linear solver inside each Newton iteration (``numerics.linear_solver``).

Every Newton iteration solves J_r dx = -F_r for the reduced (periodic) mixed unknowns
x = (u, p, f_1..f_{N-1}) plus, in the cross-section, the lid-pressure multiplier lambda.

* ``auto``: direct LU, PETSc's own on one rank for the column (banded, 3-4x faster than MUMPS),
  MUMPS for the cross-section (it pivots through the saddle point's zero pressure block) and in
  parallel, else SuperLU_dist;
* ``mumps``, ``superlu_dist``, ``petsc``: that LU package;
* ``schur-lu``, ``schur-gamg``: FGMRES with a block (Schur complement) preconditioner on the
  two splits [u, f | p, lambda]:

      J = [[A, B^T], [C, 0]],   P^-1 ~ [[A, B^T], [0, S]]^-1,   S ~ -C diag(A)^-1 B^T

  (PETSc ``fieldsplit`` type ``schur``, factorisation ``upper``, ``selfp``); A (the velocity
  and transport block) is solved by LU (``schur-lu``: tests the Schur approximation alone) or one
  GAMG V-cycle (``schur-gamg``: no factorisation, the route to 3D sizes), S by one GAMG V-cycle.
  The Krylov tolerance (``ksp_rtol`` 1e-8) keeps Newton's convergence quadratic to the SNES
  tolerance.
"""

from __future__ import annotations

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np

from feseg.params import choices

DIRECT = ("mumps", "superlu_dist", "petsc")
BLOCK = ("schur-lu", "schur-gamg")
SOLVERS = choices("numerics.linear_solver")  # auto, DIRECT, BLOCK


def direct_package(comm: MPI.Comm, saddle_point: bool) -> str:
    """The LU package of ``auto``: PETSc's own LU for a serial column (3-4x faster than MUMPS
    for these small banded systems, benchmarks/profile_main.py), MUMPS for a saddle point or in
    parallel, SuperLU_dist when MUMPS is missing."""
    if comm.size == 1 and not saddle_point:
        return "petsc"
    for pkg in ("mumps", "superlu_dist"):
        if PETSc.Sys().hasExternalPackage(pkg):
            return pkg
    return "petsc"


def ksp_options(name: str, comm: MPI.Comm, saddle_point: bool) -> dict:
    """PETSc KSP/PC options of ``numerics.linear_solver = name`` (see the module docstring)."""
    if name not in SOLVERS:
        raise ValueError(f"numerics.linear_solver = {name!r}; allowed: {', '.join(SOLVERS)}")
    if name in ("auto", *DIRECT):
        pkg = direct_package(comm, saddle_point) if name == "auto" else name
        if pkg != "petsc" and not PETSc.Sys().hasExternalPackage(pkg):
            raise ValueError(f"numerics.linear_solver = {name!r}: PETSc has no {pkg}")
        return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": pkg}
    if not saddle_point:
        raise ValueError(f"numerics.linear_solver = {name!r} needs the cross-section's "
                         "saddle point; the column takes auto, mumps, superlu_dist or petsc")
    a00 = ({"fieldsplit_0_pc_type": "lu", "fieldsplit_0_pc_factor_mat_solver_type":
            direct_package(comm, True)} if name == "schur-lu" else
           {"fieldsplit_0_pc_type": "gamg", "fieldsplit_0_pc_gamg_threshold": 0.01})
    return {"ksp_type": "fgmres", "ksp_rtol": 1e-8, "ksp_atol": 1e-14, "ksp_max_it": 400,
            "ksp_gmres_restart": 100, "pc_type": "fieldsplit",
            "pc_fieldsplit_type": "schur", "pc_fieldsplit_schur_fact_type": "upper",
            "pc_fieldsplit_schur_precondition": "selfp",
            "fieldsplit_0_ksp_type": "preonly", **a00,
            "fieldsplit_1_ksp_type": "preonly", "fieldsplit_1_pc_type": "gamg"}


def split_index_sets(W, pm, multiplier: bool) -> tuple[PETSc.IS, PETSc.IS]:
    """Global reduced indices of the two splits: [u, f] (sub-spaces 0 and 2) and [p] (sub 1)
    plus the multiplier (the last unknown, on the last rank). ``pm`` is the
    :class:`feseg.fem.periodic.PeriodicMap` of W; slaves are left out (they are not unknowns)."""
    comm = pm.comm
    keep = np.zeros(pm.n_owned, dtype=bool)
    keep[pm.nonslaves] = True
    parts: list[list[np.ndarray]] = [[], []]
    for i in range(W.num_sub_spaces):
        _, parent = W.sub(i).collapse()
        parent = np.asarray(parent, dtype=np.int64)
        owned = parent[parent < pm.n_owned]
        owned = owned[keep[owned]]
        parts[1 if i == 1 else 0].append(pm.col[owned])
    if multiplier and comm.rank == comm.size - 1:
        parts[1].append(np.array([pm.n_global], dtype=np.int64))
    out = []
    for p in parts:
        idx = np.sort(np.concatenate(p)).astype(PETSc.IntType)
        out.append(PETSc.IS().createGeneral(idx, comm=comm))
    return out[0], out[1]


def attach_splits(snes: PETSc.SNES, W, pm, multiplier: bool) -> None:
    """Give a fieldsplit PC its two index sets (no-op for the direct solvers)."""
    pc = snes.getKSP().getPC()
    if pc.getType() != PETSc.PC.Type.FIELDSPLIT:
        return
    is0, is1 = split_index_sets(W, pm, multiplier)
    pc.setFieldSplitIS(("0", is0), ("1", is1))
