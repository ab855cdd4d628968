"""What a Newton iteration of the 3D box costs (docs/box-3d.md, section 5).

    python -m benchmarks.box_cost jacobian [--q 4,6,8] [--flags ""]
        Jacobian and residual assembly per cell at each quadrature degree (6 x 4 x 4
        hexahedra; the first call of each degree compiles its forms, then min of 3 is taken).
    python -m benchmarks.box_cost lu [--cells 8,10]
        MUMPS factorisation time and memory of the reduced bordered Jacobian at the initial
        state of the coarse light-near-base box with n x 1.2n x n cells.

JIT time is reported apart (the ``compile`` column).
"""

from __future__ import annotations

import argparse
import time
import tomllib

import dolfinx_solver  # noqa: F401  (before dolfinx and petsc4py)
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem.petsc
import ufl
from dolfinx import fem

from feseg.box import BoxModel
from feseg.params import load_config

CONFIG = "demos/configs/box_binary_r2_25deg_light_near_base.toml"


def _config(nx: int, ny: int, nz: int, q: int):
    """The coarse demo box with other cell counts and quadrature degree q."""
    with open(CONFIG, "rb") as fh:
        cfg = tomllib.load(fh)
    cfg["numerics"].update(cells=ny, cells_z=nz, cells_x=nx, quadrature_degree=q)
    cfg["output"]["progress_every_s"] = 0.0
    return load_config(cfg)


def jacobian(degrees: list[int], flags: list[str]) -> None:
    """Assembly time a cell of J and F: t = min over 3 assemblies / cells."""
    for q in degrees:
        m = BoxModel(_config(4, 6, 4, q), MPI.COMM_SELF, prefix=f"bc_j{q}_")
        m.set_initial_state(m.cfg)
        jit = {"cffi_extra_compile_args": flags} if flags else {}
        t0 = time.perf_counter()
        J = fem.form(ufl.derivative(m.F, m.w), jit_options=jit)
        F = fem.form(m.F, jit_options=jit)
        compile_s = time.perf_counter() - t0
        A = dolfinx.fem.petsc.create_matrix(J)
        b = dolfinx.fem.petsc.create_vector(m.W)
        ncell = m.msh.topology.index_map(3).size_local
        tj, tf = [], []
        for _ in range(3):
            s = time.perf_counter()
            A.zeroEntries()
            dolfinx.fem.petsc.assemble_matrix(A, J)
            A.assemble()
            tj.append(time.perf_counter() - s)
            s = time.perf_counter()
            dolfinx.fem.petsc.assemble_vector(b, F)
            tf.append(time.perf_counter() - s)
        print(f"quadrature {q}: compile {compile_s:.1f} s, Jacobian {min(tj) / ncell * 1e3:.2f} "
              f"ms/cell, residual {min(tf) / ncell * 1e3:.3f} ms/cell ({ncell} cells)",
              flush=True)


def lu(cells: list[int]) -> None:
    """MUMPS factorisation of the bordered reduced Jacobian at the initial state."""
    comm = MPI.COMM_WORLD
    for n in cells:
        m = BoxModel(_config(n, round(1.2 * n), n, 6), comm, prefix=f"bc_lu{n}_")
        m.set_initial_state(m.cfg)
        prob = m.problem
        Jm = prob._Jaug if prob._lam else prob._Jr
        prob._jacobian(m.snes, prob._x, Jm, Jm)
        ksp = PETSc.KSP().create(comm)
        ksp.setOperators(Jm)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        t0 = time.perf_counter()
        ksp.setUp()
        t1 = time.perf_counter()
        rhs = Jm.createVecLeft()
        rhs.set(1.0)
        sol = rhs.duplicate()
        ksp.solve(rhs, sol)
        t2 = time.perf_counter()
        mem = pc.getFactorMatrix().getMumpsInfog(22)
        if comm.rank == 0:
            print(f"{n} x {round(1.2 * n)} x {n} cells, {Jm.getSize()[0]} unknowns, {comm.size} "
                  f"rank(s): factor {t1 - t0:.2f} s, solve {t2 - t1:.3f} s, MUMPS {mem} MB",
                  flush=True)
        ksp.destroy()


def main() -> None:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    j = sub.add_parser("jacobian")
    j.add_argument("--q", default="4,6,8")
    j.add_argument("--flags", default="", help="e.g. '-O3 -march=native'")
    lu_p = sub.add_parser("lu")
    lu_p.add_argument("--cells", default="8,10")
    a = p.parse_args()
    if a.what == "jacobian":
        jacobian([int(v) for v in a.q.split(",")], a.flags.split())
    else:
        lu([int(v) for v in a.cells.split(",")])


if __name__ == "__main__":
    main()
