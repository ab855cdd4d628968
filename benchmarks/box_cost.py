"""What a Newton iteration of the 3D box costs (docs/box-3d.md, section 5).

    python -m benchmarks.box_cost jacobian [--q 4,6,8] [--flags ""]
        Jacobian and residual assembly per cell at each quadrature degree (6 x 4 x 4
        hexahedra; the first call of each degree compiles its forms, then min of 3 is taken).
    python -m benchmarks.box_cost lu [--cells 8,10]
        MUMPS factorisation time and memory of the reduced bordered Jacobian at the initial
        state of the coarse light-near-base box with n x 1.2n x n cells.
    python -m benchmarks.box_cost solvers [--cells 5,10] [--dt 5]
                                          [--solvers mumps,schur-lu,schur-gamg,schur-gamg-node]
        One Newton linear solve J dx = -F at the initial (Bagnold) state, a BDF1 step of dt,
        with each ``numerics.linear_solver``: set-up (the factorisation or the preconditioner)
        and solve time, Krylov iterations (at most 400), and the error against the first
        solver's solution. ``schur-gamg-node`` is ``schur-gamg`` with the [u, f] split
        ordered node by node, (u_x, u_y, u_z, f_1..) at each Q2 node, with that block size and
        the near-null space of the constant fields composed on it (so that GAMG aggregates
        nodes, not components), and up to 10 GMRES iterations on GAMG to 1e-2 for that block.

    python -m benchmarks.box_cost picard [--cells 4] [--dt 5]
        The same Newton solve preconditioned from the Picard operator (the mu(I) viscosity
        frozen): by LU of it, and by the Schur block preconditioners built on it.

    python -m benchmarks.box_cost seed [--meshes 10x12x10,13x16x13,16x12x16,20x12x20]
            [--min-wavelength 2]
        The k_x = 0 seed of the random oblique interface, amp_heavy_1 of the discrete initial
        state, on NXxNYxNZ cells (docs/box-3d.md, section 4: with every mode down to 2 d,
        ``--min-wavelength 2``, the shortest waves alias on 2 d cells; the config's 8 d cut
        gives every mesh the same seed).

JIT time is reported apart (the ``compile`` column).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time
import tomllib

import dolfinx_solver  # noqa: F401  (before dolfinx and petsc4py)
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem.petsc
import numpy as np
import ufl
from dolfinx import fem

from feseg.fem.linear_solvers import ksp_options, split_index_sets
from feseg.models.box import BoxModel
from feseg.params import load_config

CONFIG = "demos/configs/box_binary_r2_25deg_light_near_base.toml"


def _config(nx: int, ny: int, nz: int, q: int, min_wavelength: float | None = None):
    """The coarse demo box with other cell counts and quadrature degree q (and another
    ``mixture.perturbation.min_wavelength``, if given)."""
    with open(CONFIG, "rb") as fh:
        cfg = tomllib.load(fh)
    cfg["numerics"].update(cells=ny, cells_z=nz, cells_x=nx, quadrature_degree=q)
    if min_wavelength is not None:
        cfg["mixture"]["perturbation"]["min_wavelength"] = min_wavelength
    cfg["output"]["progress_every_s"] = 0.0
    cfg["numerics"]["plane_rtol"] = 0.0  # the controller of these results (STUDY_CONTROLLER)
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
        Jm, _ = m.problem.linearise(m.problem.x)  # at the SNES vector as created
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


def node_split(W, pm, multiplier: bool) -> tuple[PETSc.IS, PETSc.IS]:
    """The splits of :func:`feseg.fem.linear_solvers.split_index_sets` with [u, f] node by node,
    block size 3 + N - 1 and a near-null space (see ``schur-gamg-node``)."""
    comm = pm.comm
    _, p1 = split_index_sets(W, pm, multiplier)
    Vu, pu = W.sub(0).collapse()
    Vf, pf = W.sub(2).collapse()
    Xu, Xf = Vu.tabulate_dof_coordinates(), Vf.tabulate_dof_coordinates()
    ou, of = (np.lexsort(np.round(X, 10).T[::-1]) for X in (Xu, Xf))
    assert np.allclose(Xu[ou], Xf[of], atol=1e-8), "u and f do not share nodes"
    nodes = np.hstack([np.asarray(pu, dtype=np.int64).reshape(-1, 3)[ou],
                       np.asarray(pf, dtype=np.int64).reshape(Xf.shape[0], -1)[of]])
    keep = np.zeros(pm.n_owned, dtype=bool)
    keep[pm.nonslaves] = True
    own = nodes[:, 0] < pm.n_owned
    own[own] = keep[nodes[own, 0]]
    bs = nodes.shape[1]
    idx = pm.col[nodes[own].ravel()].astype(PETSc.IntType)
    is0 = PETSc.IS().createGeneral(idx, comm=comm)
    is0.setBlockSize(bs)
    vecs = []
    for c in range(bs):
        v = PETSc.Vec().createMPI((idx.size, PETSc.DETERMINE), comm=comm)
        v.array[:] = 0.0
        v.array[c::bs] = 1.0
        v.normalize()
        vecs.append(v)
    is0.compose("nearnullspace", PETSc.NullSpace().create(vectors=vecs, comm=comm))
    return is0, p1


_SOLVES = itertools.count()
NODE = {"fieldsplit_0_ksp_type": "gmres", "fieldsplit_0_ksp_max_it": 10,
        "fieldsplit_0_ksp_rtol": 1e-2, "fieldsplit_0_pc_gamg_threshold": 0.02}


def newton_system(n: int, dt: float, prefix: str) -> tuple:
    """(model, bordered reduced Jacobian J, -F) of the first Newton iteration of a BDF1 step
    of dt from the Bagnold start of the n x 1.2n x n box."""
    m = BoxModel(_config(n, round(1.2 * n), n, 6), MPI.COMM_WORLD, prefix=prefix)
    m.set_initial_state(m.cfg)
    m.alpha[0].value, m.alpha[1].value = 1.0 / dt, -1.0 / dt
    m.w_n.x.array[:] = m.w.x.array
    Jm, rhs = m.problem.linearise()
    return m, Jm, rhs


def timed_solve(label: str, m, J, P, rhs, opts: dict, node: bool, ref=None):
    """Solve J x = rhs with the Krylov options ``opts`` (preconditioned from P), the
    fieldsplit by :func:`node_split` if ``node``; print set-up, solve, iterations, reason and
    the error against ``ref``; return x."""
    comm = m.comm
    pre = f"bc_solve{next(_SOLVES)}_"  # deterministic: the same on every rank
    o = PETSc.Options()
    for k, v in opts.items():
        o[pre + k] = v
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(pre)
    ksp.setOperators(J, P)
    ksp.setFromOptions()
    if ksp.getPC().getType() == PETSc.PC.Type.FIELDSPLIT:
        is0, is1 = (node_split if node else split_index_sets)(m.W, m.problem.pm, True)
        ksp.getPC().setFieldSplitIS(("0", is0), ("1", is1))
    sol = rhs.duplicate()
    t0 = time.perf_counter()
    ksp.setUp()
    t1 = time.perf_counter()
    ksp.solve(rhs, sol)
    t2 = time.perf_counter()
    err = 0.0
    if ref is not None:
        d = sol.copy()
        d.axpy(-1.0, ref)
        err = d.norm() / ref.norm()
    if comm.rank == 0:
        print(f"{J.getSize()[0]} unknowns, {comm.size} rank(s), {label}: set-up "
              f"{t1 - t0:.2f} s, solve {t2 - t1:.3f} s, {ksp.getIterationNumber()} Krylov "
              f"its, reason {ksp.getConvergedReason()}, error {err:.1e}", flush=True)
    ksp.destroy()
    return sol


def solvers(cells: list[int], names: list[str], dt: float, extra_opts: dict) -> None:
    """Set-up and solve time of each linear solver on the same bordered reduced Jacobian and
    Newton right-hand side -F(x0), at the initial state; error against the first (LU)."""
    comm = MPI.COMM_WORLD
    for n in cells:
        m, J, rhs = newton_system(n, dt, f"bc_s{n}_")
        ref = None
        for name in names:
            node = name.endswith("-node")
            opts = {**ksp_options(name.removesuffix("-node"), comm, saddle_point=True),
                    **(NODE if node else {}), **extra_opts}
            sol = timed_solve(f"{n} x {round(1.2 * n)} x {n} cells, {name}", m, J, J, rhs,
                              opts, node, ref)
            ref = sol if ref is None else ref


def picard_matrix(m, state) -> PETSc.Mat:
    """The Picard operator at ``state``, bordered and reduced like J: the derivative of the
    residual with the mu(I) viscosity eta = mu(I) P / (gdot / 2) (and beta) frozen at the
    state, tau = 2 eta_e D(du), everything else (inertia, buoyancy, transport) as in J."""
    import dolfinx.fem.petsc as fp

    from feseg.physics import rheology
    from feseg.physics.forms import cauchy_stress
    from feseg.physics.mixture import Tests

    w_e = fem.Function(m.W)
    w_e.x.array[:] = state
    cl, ce = m.closures(m.w), m.closures(w_e)
    k = m.physics.par
    a = rheology.anisotropy(ce.I, m.cfg["rheology.anisotropy"], k["a_constant"])
    beta = a * k["tan"] / (1.0 - a * k["tan"])
    tau = 2.0 * ce.mu * ce.P / ce.gdot * cl.D
    e_y = ufl.as_vector([0.0, 1.0, 0.0])
    clp = dataclasses.replace(cl, stress=cauchy_stress(cl.p, tau, beta, e_y))
    n_, nm1 = ufl.split(m.w_n), ufl.split(m.w_nm1)
    a0, a1, a2 = m.alpha
    w_u, q, *rest = ufl.TestFunctions(m.W)
    w_f = [rest[0][i] for i in range(m.N - 1)]
    tests = Tests(w_u, ufl.grad(w_u), q, w_f, [ufl.grad(v) for v in w_f])
    u_t = a0 * cl.u + a1 * n_[0] + a2 * nm1[0]
    f_t = [a0 * cl.f[i] + a1 * n_[2][i] + a2 * nm1[2][i] for i in range(m.N - 1)]
    F = m.physics.residual(clp, u_t, f_t, tests, m.dx, supg_rate=2.0 * a0 if m.stabilised
                           else None, cell_size=ufl.CellDiameter(m.msh) / m.k)
    t0 = time.perf_counter()
    form = fem.form(ufl.derivative(F, m.w))
    print(f"Picard form: compile {time.perf_counter() - t0:.1f} s", flush=True)
    A = fp.create_matrix(form)
    fp.assemble_matrix(A, form)
    A.assemble()
    return m.problem.bordered(m.problem.pm.reduce_matrix(A))


def picard(cells: list[int], dt: float) -> None:
    """The Newton system preconditioned from the Picard operator P (:func:`picard_matrix`):
    P by LU (how far P is from J), the Schur block preconditioner built on P with LU on its
    [u, f] block, and with node-blocked GAMG on it (``schur-gamg-node``)."""
    comm = MPI.COMM_WORLD
    for n in cells:
        m, J, rhs = newton_system(n, dt, f"bc_p{n}_")
        P = picard_matrix(m, m.w.x.array)
        ref = timed_solve(f"{n} cells, J by LU", m, J, J, rhs,
                          ksp_options("mumps", comm, True), False)
        krylov = {"ksp_type": "fgmres", "ksp_rtol": 1e-8, "ksp_atol": 1e-14,
                  "ksp_max_it": 400, "ksp_gmres_restart": 200}
        timed_solve(f"{n} cells, J from P by LU", m, J, P, rhs,
                    {**ksp_options("mumps", comm, True), **krylov}, False, ref)
        timed_solve(f"{n} cells, J from P by schur-lu", m, J, P, rhs,
                    ksp_options("schur-lu", comm, True), False, ref)
        timed_solve(f"{n} cells, J from P by schur-gamg-node", m, J, P, rhs,
                    {**ksp_options("schur-gamg", comm, True), **NODE}, True, ref)


def seed(meshes: list[str], min_wavelength: float | None) -> None:
    """amp_heavy_1 (the z-mode 1 of the heavy species, k_x = 0) at t = 0 on each mesh."""
    for spec in meshes:
        nx, ny, nz = (int(v) for v in spec.lower().split("x"))
        m = BoxModel(_config(nx, ny, nz, 6, min_wavelength), MPI.COMM_WORLD,
                     prefix=f"bc_seed{nx}_{ny}_{nz}_")
        m.set_initial_state(m.cfg)
        amp = m.scalars(m.w.x.array.copy())["amp_heavy_1"]
        if m.comm.rank == 0:
            print(f"{spec} cells: amp_heavy_1 at t = 0 {amp:.4e}", flush=True)


def main() -> None:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    j = sub.add_parser("jacobian")
    j.add_argument("--q", default="4,6,8")
    j.add_argument("--flags", default="", help="e.g. '-O3 -march=native'")
    lu_p = sub.add_parser("lu")
    lu_p.add_argument("--cells", default="8,10")
    s_p = sub.add_parser("solvers")
    s_p.add_argument("--cells", default="5,10")
    s_p.add_argument("--solvers", default="mumps,schur-lu,schur-gamg,schur-gamg-node")
    s_p.add_argument("--dt", type=float, default=5.0)
    s_p.add_argument("--opt", action="append", default=[],
                     help="an extra PETSc option KEY=VALUE of the Krylov solvers (repeatable)")
    pic = sub.add_parser("picard")
    pic.add_argument("--cells", default="4")
    pic.add_argument("--dt", type=float, default=5.0)
    sd = sub.add_parser("seed")
    sd.add_argument("--meshes", default="10x12x10,13x16x13,16x12x16,20x12x20")
    sd.add_argument("--min-wavelength", type=float, default=None,
                    help="the seed's shortest mode (default: the config's 8 d; 2: all modes)")
    a = p.parse_args()
    if a.what == "seed":
        seed(a.meshes.split(","), a.min_wavelength)
    elif a.what == "picard":
        picard([int(v) for v in a.cells.split(",")], a.dt)
    elif a.what == "jacobian":
        jacobian([int(v) for v in a.q.split(",")], a.flags.split())
    elif a.what == "lu":
        lu([int(v) for v in a.cells.split(",")])
    else:
        solvers([int(v) for v in a.cells.split(",")], a.solvers.split(","), a.dt,
                dict(o.split("=", 1) for o in a.opt))


if __name__ == "__main__":
    main()
