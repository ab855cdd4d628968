"""Periodic constraints by master–slave elimination (:mod:`feseg.fem.periodic`).

Manufactured solutions on unit squares/cubes: the L2 errors of the reduced (periodic) problems
must converge at the optimal rates (P1: 2, P2: 3; Taylor–Hood velocity 3, pressure 2), with
one and two periodic directions (corner dofs slaves twice), Dirichlet data on the other sides
and a global Lagrange multiplier for the pressure gauge / the mean of a pure-periodic Poisson
problem. Every test runs on COMM_WORLD, so the MPI pass (``-m mpi`` under ``mpiexec -n 2``)
repeats them in parallel; the parallel-equals-serial comparisons skip on one rank.
"""

from mpi4py import MPI
from petsc4py import PETSc

import basix.ufl
import dolfinx.fem.petsc
import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from scipy.spatial import cKDTree

from feseg.fem.periodic import (
    PeriodicLinearProblem,
    PeriodicMap,
    PeriodicNonlinearProblem,
    lu_options,
)

pi = ufl.pi
X_PERIODIC = [(0, 0.0, 1.0)]
XY_PERIODIC = [(0, 0.0, 1.0), (1, 0.0, 1.0)]
NEWTON = {"snes_type": "newtonls", "snes_linesearch_type": "basic", "snes_rtol": 1e-10,
          "snes_atol": 1e-12, "snes_max_it": 5}


def _opts(comm):
    """Newton + direct LU (PETSc LU serial, MUMPS in parallel)."""
    return {**NEWTON, **lu_options(comm)}


def _l2(comm, a, b):
    """||a - b||_L2 over the mesh (high quadrature degree), summed over ranks."""
    form = fem.form(ufl.inner(a - b, a - b) * ufl.dx(degree=8))
    return float(np.sqrt(comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)))


def _rates(errs):
    """log2 of successive error ratios (mesh halved each time)."""
    e = np.asarray(errs)
    return np.log2(e[:-1] / e[1:])


def _report(msg):
    """Print on rank 0 only (the measured rates appear in ``pytest -s`` output)."""
    if MPI.COMM_WORLD.rank == 0:
        print(msg)


def _facets(msh, where):
    """Exterior facets where ``where(x)`` holds."""
    return mesh.locate_entities_boundary(msh, msh.topology.dim - 1, where)


def _gather_field(u, sub=None):
    """All owned (coordinates, values) of u (or of its sub-space ``sub``) on every rank."""
    V = u.function_space
    if sub is None:
        Vc, m = V, np.arange(u.x.array.size)
    else:
        Vc, m = V.sub(sub).collapse()
        m = np.asarray(m[0] if isinstance(m, list) else m).reshape(-1)
    bs, nloc = Vc.dofmap.index_map_bs, Vc.dofmap.index_map.size_local
    X = Vc.tabulate_dof_coordinates()[:nloc]
    vals = u.x.array[m].reshape(-1, bs)[:nloc]
    parts = V.mesh.comm.allgather((X, vals))
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _periodic_jump(u, directions, sub=None):
    """max |u(slave) - u(image on the lo sides)| from gathered coordinates (independent of the
    map under test); also returns how many dofs lie on hi sides."""
    X, vals = _gather_field(u, sub)
    hi = np.column_stack([np.isclose(X[:, a], h) for a, _, h in directions]).any(axis=1)
    img = X[hi].copy()
    for a, lo, h in directions:
        img[np.isclose(img[:, a], h), a] = lo
    dist, idx = cKDTree(X).query(img)
    assert np.all(dist < 1e-10)
    return float(np.max(np.abs(vals[hi] - vals[idx]), initial=0.0)), int(hi.sum())


# ---------------------------------------------------------------- scalar problems
def u_x(x):
    """Periodic in x, non-zero Dirichlet data on y = 0, 1."""
    return ufl.sin(2 * pi * x[0]) * ufl.sin(pi * x[1]) + ufl.cos(2 * pi * x[0]) * x[1] + x[1] ** 2


def u_xy(x):
    """Periodic in x and y, zero mean."""
    return (ufl.sin(2 * pi * x[0]) * ufl.cos(2 * pi * x[1])
            + ufl.cos(4 * pi * x[0] + 0.5) * ufl.sin(2 * pi * x[1]))


def scalar_problem(comm, n, deg, directions, exact, reaction=1.0, dirichlet=None,
                   multiplier=False, prefix="per_scalar_"):
    """-div grad u + reaction u = f (f from ``exact``) on the periodic square; returns
    (L2 error, problem, map). ``dirichlet``: marker of the facets where u = exact."""
    msh = mesh.create_unit_square(comm, n, n)
    V = fem.functionspace(msh, ("Lagrange", deg))
    x = ufl.SpatialCoordinate(msh)
    uex = exact(x)
    f = -ufl.div(ufl.grad(uex)) + reaction * uex
    u, v = fem.Function(V), ufl.TestFunction(V)
    F = (ufl.inner(ufl.grad(u), ufl.grad(v)) + reaction * u * v - f * v) * ufl.dx
    bcs = []
    if dirichlet is not None:
        g = fem.Function(V)
        g.interpolate(fem.Expression(uex, V.element.interpolation_points))
        bcs = [fem.dirichletbc(g, fem.locate_dofs_topological(V, 1, _facets(msh, dirichlet)))]
    pm = PeriodicMap(V, directions)
    prob = PeriodicNonlinearProblem(F, u, bcs, pm, petsc_options_prefix=f"{prefix}{n}_{deg}_",
                                    petsc_options=_opts(comm),
                                    multiplier=v * ufl.dx if multiplier else None)
    prob.solve()
    assert prob.solver.getConvergedReason() > 0
    return _l2(comm, u, uex), prob, pm


def y_walls(x):
    """The non-periodic sides y = 0 and y = 1."""
    return np.isclose(x[1], 0.0) | np.isclose(x[1], 1.0)


@pytest.mark.mpi
@pytest.mark.parametrize("deg", [1, 2])
def test_poisson_periodic_in_x_rates(deg):
    comm = MPI.COMM_WORLD
    errs = []
    for n in (8, 16, 32):
        err, prob, pm = scalar_problem(comm, n, deg, X_PERIODIC, u_x, reaction=0.0,
                                       dirichlet=y_walls, prefix="per_px_")
        k = deg * n
        assert pm.n_global == k * (k + 1) and pm.num_slaves == k + 1
        assert prob.solver.getIterationNumber() == 1  # linear: one Newton step
        jump, nhi = _periodic_jump(prob.u, X_PERIODIC)
        assert nhi == k + 1 and jump < 1e-13
        errs.append(err)
    rates = _rates(errs)
    _report(f"periodic-x Poisson P{deg}: L2 errors {errs}, rates {rates}")
    assert np.all(np.abs(rates - (deg + 1)) < 0.2)


@pytest.mark.mpi
@pytest.mark.parametrize("deg", [1, 2])
def test_doubly_periodic_reaction_diffusion_rates(deg):
    """-Δu + u = f periodic in x and y: the corner dof (1, 1) maps to (0, 0)."""
    comm = MPI.COMM_WORLD
    errs = []
    for n in (8, 16, 32) if deg == 2 else (16, 32, 64):  # P1 at n = 8 is pre-asymptotic
        err, prob, pm = scalar_problem(comm, n, deg, XY_PERIODIC, u_xy, prefix="per_xy_")
        k = deg * n
        assert pm.n_global == k * k and pm.num_slaves == 2 * k + 1
        jump, _ = _periodic_jump(prob.u, XY_PERIODIC)
        assert jump < 1e-13
        errs.append(err)
    rates = _rates(errs)
    _report(f"doubly periodic -Δu+u P{deg}: L2 errors {errs}, rates {rates}")
    assert np.all(np.abs(rates - (deg + 1)) < 0.2)


@pytest.mark.mpi
def test_pure_periodic_poisson_with_mean_multiplier():
    """-Δu = f periodic in x and y is singular (constants); lambda fixes ∫u = 0."""
    comm = MPI.COMM_WORLD
    errs, means = [], []
    for n in (8, 16, 32):
        err, prob, _ = scalar_problem(comm, n, 2, XY_PERIODIC, u_xy, reaction=0.0,
                                      multiplier=True, prefix="per_mean_")
        errs.append(err)
        means.append(comm.allreduce(fem.assemble_scalar(fem.form(prob.u * ufl.dx)), op=MPI.SUM))
        assert abs(prob.multiplier) < 1e-8  # ∫f = 0: the multiplier vanishes
    rates = _rates(errs)
    _report(f"pure periodic Poisson P2 + mean multiplier: errors {errs}, rates {rates}")
    assert np.max(np.abs(means)) < 1e-12
    assert np.all(np.abs(rates - 3) < 0.2)


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["x-dirichlet", "xy-multiplier"])
def test_nonlinear_diffusion_newton(case):
    """-div((1 + u²) grad u) = f: several Newton steps (Jacobian PtAP reused), P2 rate 3;
    periodic in x with Dirichlet walls, or in x and y with the mean multiplier."""
    comm = MPI.COMM_WORLD
    errs = []
    for n in (8, 16, 32):
        msh = mesh.create_unit_square(comm, n, n)
        V = fem.functionspace(msh, ("Lagrange", 2))
        x = ufl.SpatialCoordinate(msh)
        uex = u_x(x) if case == "x-dirichlet" else u_xy(x)
        f = -ufl.div((1 + uex**2) * ufl.grad(uex))
        u, v = fem.Function(V), ufl.TestFunction(V)
        F = ((1 + u**2) * ufl.inner(ufl.grad(u), ufl.grad(v)) - f * v) * ufl.dx
        bcs, dirs, ell = [], XY_PERIODIC, v * ufl.dx
        if case == "x-dirichlet":
            g = fem.Function(V)
            g.interpolate(fem.Expression(uex, V.element.interpolation_points))
            bcs = [fem.dirichletbc(g, fem.locate_dofs_topological(V, 1, _facets(msh, y_walls)))]
            dirs, ell = X_PERIODIC, None
        prob = PeriodicNonlinearProblem(F, u, bcs, PeriodicMap(V, dirs),
                                        petsc_options_prefix=f"per_nl_{case}_{n}_",
                                        petsc_options={**_opts(comm), "snes_max_it": 20},
                                        multiplier=ell)
        prob.solve()
        snes = prob.solver
        assert snes.getConvergedReason() > 0
        assert 3 <= snes.getIterationNumber() <= 8 and snes.getLinearSolveIterations() >= 3
        assert _periodic_jump(u, dirs)[0] < 1e-13
        errs.append(_l2(comm, u, uex))
    rates = _rates(errs)
    _report(f"nonlinear diffusion ({case}) P2: errors {errs}, rates {rates}")
    assert np.all(np.abs(rates - 3) < 0.2)


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["x-dirichlet", "xy-multiplier"])
def test_the_public_linearisation_is_the_solvers_own(case):
    """``linearise`` gives the SNES's (J, -F): J d is the derivative of F along d (to the
    finite-difference error, O(eps)), the Dirichlet rows are identity; ``bordered`` of the reduced
    full-space Jacobian is J itself, entry for entry (the benchmarks' preconditioners are built
    on it)."""
    comm = MPI.COMM_WORLD
    msh = mesh.create_unit_square(comm, 6, 6)
    V = fem.functionspace(msh, ("Lagrange", 2))
    x = ufl.SpatialCoordinate(msh)
    u, v = fem.Function(V), ufl.TestFunction(V)
    u.interpolate(lambda X: 0.3 + 0.2 * np.sin(2 * np.pi * X[0]) * np.cos(2 * np.pi * X[1]))
    F = ((1 + u**2) * ufl.inner(ufl.grad(u), ufl.grad(v)) - ufl.sin(x[0]) * v) * ufl.dx
    bcs, dirs, ell = [], XY_PERIODIC, v * ufl.dx
    if case == "x-dirichlet":
        g = fem.Function(V)
        bcs = [fem.dirichletbc(g, fem.locate_dofs_topological(V, 1, _facets(msh, y_walls)))]
        dirs, ell = X_PERIODIC, None
    prob = PeriodicNonlinearProblem(F, u, bcs, PeriodicMap(V, dirs),
                                    petsc_options_prefix=f"per_lin_{case}_",
                                    petsc_options=_opts(comm), multiplier=ell)
    x0 = prob.initial_iterate().copy()
    J, mF0 = prob.linearise(x0)
    J = J.copy()
    d = x0.duplicate()
    lo, hi = d.getOwnershipRange()
    d.array[:] = np.cos(0.7 * np.arange(lo, hi))  # the same direction on any number of ranks
    d.array[prob.pm.bc_rows(bcs)] = 0.0  # stay on the Dirichlet values
    Jd = J.createVecLeft()
    J.mult(d, Jd)
    diffs = []
    for eps in (1e-3, 5e-4):
        xe = x0.copy()
        xe.axpy(eps, d)
        _, mFe = prob.linearise(xe)
        fd = mF0.copy()
        fd.axpy(-1.0, mFe)  # F(x + eps d) - F(x)
        fd.axpy(-eps, Jd)
        diffs.append(fd.norm() / (eps * Jd.norm()))
    _report(f"linearise ({case}): |(F(x+e d) - F(x))/e - J d| / |J d| = {diffs}")
    assert diffs[0] < 1e-2 and 1.6 < diffs[0] / diffs[1] < 2.4  # first order in eps
    prob.linearise(x0)  # back at x0: u and the full-space Jacobian of x0
    A = dolfinx.fem.petsc.assemble_matrix(fem.form(ufl.derivative(F, u)))
    A.assemble()
    B = prob.bordered(prob.pm.reduce_matrix(A))
    B.axpy(-1.0, J, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    assert B.norm() == 0.0


@pytest.mark.mpi
def test_blocked_vector_space():
    """A blocked (non-mixed) 3-vector P2 space on the 2D mesh: each component is the scalar
    problem, so the error is sqrt(1 + 4 + 1) times the scalar one."""
    comm = MPI.COMM_WORLD
    err_s, _, _ = scalar_problem(comm, 16, 2, XY_PERIODIC, u_xy, prefix="per_vec_ref_")
    msh = mesh.create_unit_square(comm, 16, 16)
    V = fem.functionspace(msh, ("Lagrange", 2, (3,)))
    x = ufl.SpatialCoordinate(msh)
    uex = ufl.as_vector([u_xy(x), 2 * u_xy(x), -u_xy(x)])
    f = -ufl.div(ufl.grad(uex)) + uex
    u, v = fem.Function(V), ufl.TestFunction(V)
    F = (ufl.inner(ufl.grad(u), ufl.grad(v)) + ufl.inner(u - f, v)) * ufl.dx
    pm = PeriodicMap(V, XY_PERIODIC)
    assert pm.n_global == 3 * 32 * 32
    prob = PeriodicNonlinearProblem(F, u, [], pm, petsc_options_prefix="per_vec_",
                                    petsc_options=_opts(comm))
    prob.solve()
    assert prob.solver.getConvergedReason() > 0
    assert _l2(comm, u, uex) == pytest.approx(np.sqrt(6) * err_s, rel=1e-8)
    assert _periodic_jump(u, XY_PERIODIC)[0] < 1e-13


# ---------------------------------------------------------------- Stokes, mixed space
def stokes(comm, n, gauge="top", tag="per_stokes"):
    """Taylor–Hood Stokes, periodic in x, velocity = exact on y = 0, 1, in the model's mixed
    space: P2 velocity with 3 components on the 2D mesh (z-invariant), P1 pressure, and a P2
    2-component 'concentration' solving -Δc + c = f_c (natural BC). The pressure gauge is the
    multiplier: ∫_{y=1} p ds = 0 (gauge="top") or ∫ p dx = 0 (gauge="mean")."""
    msh = mesh.create_unit_square(comm, n, n)
    c = msh.basix_cell()
    W = fem.functionspace(msh, basix.ufl.mixed_element([
        basix.ufl.element("Lagrange", c, 2, shape=(3,)), basix.ufl.element("Lagrange", c, 1),
        basix.ufl.element("Lagrange", c, 2, shape=(2,))]))
    x = ufl.SpatialCoordinate(msh)
    psi = ufl.sin(2 * pi * x[0]) * ufl.sin(pi * x[1]) ** 2
    uex = ufl.as_vector([psi.dx(1), -psi.dx(0),
                         ufl.cos(2 * pi * x[0] + 0.3) * x[1] * (1 - x[1]) + x[1]])
    pex = ufl.cos(2 * pi * x[0]) * (x[1] - 0.5) + ufl.sin(2 * pi * x[0])
    cex = ufl.as_vector([ufl.cos(2 * pi * x[0] + 0.2) * ufl.cos(pi * x[1]),
                         ufl.sin(2 * pi * x[0]) * ufl.cos(2 * pi * x[1])])
    w = fem.Function(W)
    u, p, cc = ufl.split(w)
    v, q, s = ufl.TestFunctions(W)
    div = lambda a: a[0].dx(0) + a[1].dx(1)
    f = -ufl.div(ufl.grad(uex)) + ufl.as_vector([pex.dx(0), pex.dx(1), 0.0])
    fc = -ufl.div(ufl.grad(cex)) + cex
    F = (ufl.inner(ufl.grad(u), ufl.grad(v)) - p * div(v) - q * div(u) - ufl.inner(f, v)
         + ufl.inner(ufl.grad(cc), ufl.grad(s)) + ufl.inner(cc - fc, s)) * ufl.dx
    V0, _ = W.sub(0).collapse()
    g = fem.Function(V0)
    g.interpolate(fem.Expression(uex, V0.element.interpolation_points))
    dofs = fem.locate_dofs_topological((W.sub(0), V0), 1, _facets(msh, y_walls))
    bcs = [fem.dirichletbc(g, dofs, W.sub(0))]
    top = mesh.meshtags(msh, 1, _facets(msh, lambda x: np.isclose(x[1], 1.0)), 1)
    ell = q * ufl.ds(domain=msh, subdomain_data=top, subdomain_id=1) if gauge == "top" \
        else q * ufl.dx
    pm = PeriodicMap(W, X_PERIODIC)
    prob = PeriodicNonlinearProblem(F, w, bcs, pm, petsc_options_prefix=f"{tag}_{gauge}_{n}_",
                                    petsc_options=_opts(comm), multiplier=ell)
    prob.solve()
    assert prob.solver.getConvergedReason() > 0
    errs = [_l2(comm, w.sub(0), uex), _l2(comm, w.sub(1), pex), _l2(comm, w.sub(2), cex)]
    return errs, prob, pm


@pytest.mark.mpi
def test_stokes_taylor_hood_periodic_in_x_rates():
    comm = MPI.COMM_WORLD
    errs = []
    for n in (8, 16, 32):
        e, prob, pm = stokes(comm, n)
        k = 2 * n
        assert pm.n_global == 5 * k * (k + 1) + n * (n + 1)  # 3 + 2 P2 components, P1
        assert abs(prob.multiplier) < 1e-8
        errs.append(e)
    rates = _rates(errs)
    _report(f"Taylor-Hood Stokes (u, p, c) L2 errors {errs}\n  rates {rates.tolist()}")
    assert np.all(np.abs(rates[:, 0] - 3) < 0.2)  # velocity
    assert np.all(rates[:, 1] > 1.8)  # pressure (pre-asymptotically up to 3)
    assert np.all(np.abs(rates[:, 2] - 3) < 0.2)  # concentration


@pytest.mark.mpi
def test_mixed_space_slaves_equal_masters():
    """After solve every sub-space/component of u is periodic (checked by coordinates)."""
    comm = MPI.COMM_WORLD
    _, prob, _ = stokes(comm, 8, gauge="mean")
    p_mean = comm.allreduce(fem.assemble_scalar(fem.form(prob.u.sub(1) * ufl.dx)), op=MPI.SUM)
    assert abs(p_mean) < 1e-12
    for sub, nodes in ((0, 17), (1, 9), (2, 17)):
        jump, nhi = _periodic_jump(prob.u, X_PERIODIC, sub=sub)
        assert nhi == nodes and jump < 1e-12, sub


# ---------------------------------------------------------------- invariance, reuse, errors
@pytest.mark.mpi
def test_translation_invariance():
    """A source shifted by s = 3h in x gives the solution shifted by s (nodes map to nodes)."""
    comm = MPI.COMM_WORLD
    n, s = 16, 3 / 16
    msh = mesh.create_unit_square(comm, n, n)
    V = fem.functionspace(msh, ("Lagrange", 2))
    src = lambda x0: lambda x: np.exp(np.cos(2 * np.pi * (x[0] - x0))) * (1 + x[1]) \
        + np.sin(4 * np.pi * (x[0] - x0)) * x[1]
    f, u, v = fem.Function(V), fem.Function(V), ufl.TestFunction(V)
    F = (ufl.inner(ufl.grad(u), ufl.grad(v)) + u * v - f * v) * ufl.dx
    bc = fem.dirichletbc(0.0, fem.locate_dofs_topological(V, 1, _facets(msh, y_walls)), V)
    pm = PeriodicMap(V, X_PERIODIC)
    prob = PeriodicNonlinearProblem(F, u, [bc], pm, petsc_options_prefix="per_shift_",
                                    petsc_options=_opts(comm))
    sols = []
    for x0 in (0.0, s):
        f.interpolate(src(x0))
        prob.solve()
        assert prob.solver.getConvergedReason() > 0
        sols.append(_gather_field(u))
    (X, u0), (X1, u1) = sols
    img = X1.copy()
    img[:, 0] = np.mod(img[:, 0] - s + 1e-12, 1.0) - 1e-12
    dist, idx = cKDTree(X).query(img)
    assert np.all(dist < 1e-10)
    assert np.max(np.abs(u1[:, 0] - u0[idx, 0])) < 1e-12 * np.max(np.abs(u0))
    assert np.max(np.abs(u1 - u0)) > 1e-2  # the shift is not trivial


@pytest.mark.mpi
def test_linear_helper_and_repeated_solves():
    """PeriodicLinearProblem = the Newton wrapper; solving again with scaled data (source and
    Dirichlet values, as in a time loop) reuses the compiled forms and scales the solution."""
    comm = MPI.COMM_WORLD
    msh = mesh.create_unit_square(comm, 12, 12)
    V = fem.functionspace(msh, ("Lagrange", 2))
    x = ufl.SpatialCoordinate(msh)
    k = fem.Constant(msh, 1.0)
    uex = u_x(x)
    g = fem.Function(V)
    g.interpolate(fem.Expression(uex, V.element.interpolation_points))
    bc = fem.dirichletbc(g, fem.locate_dofs_topological(V, 1, _facets(msh, y_walls)))
    u, w, v = fem.Function(V), ufl.TrialFunction(V), ufl.TestFunction(V)
    a = ufl.inner(ufl.grad(w), ufl.grad(v)) * ufl.dx
    L = -k * ufl.div(ufl.grad(uex)) * v * ufl.dx
    pm = PeriodicMap(V, X_PERIODIC)
    lin = PeriodicLinearProblem(a, L, u, [bc], pm, petsc_options_prefix="per_lin_",
                                petsc_options=lu_options(comm))
    lin.solve()
    assert lin.solver.getConvergedReason() > 0 and lin.solver.getIterationNumber() == 1
    u1 = u.x.array.copy()
    err, prob, _ = scalar_problem(comm, 12, 2, X_PERIODIC, u_x, reaction=0.0, dirichlet=y_walls,
                                  prefix="per_lin_ref_")
    assert np.max(np.abs(prob.u.x.array - u1)) < 1e-11
    assert _l2(comm, u, uex) == pytest.approx(err, rel=1e-9)
    k.value = 2.0
    g.x.array[:] *= 2.0
    lin.solve()
    assert lin.solver.getConvergedReason() > 0
    assert np.max(np.abs(u.x.array - 2 * u1)) < 1e-11


@pytest.mark.mpi
def test_non_periodic_dirichlet_data_and_mesh_are_rejected():
    comm = MPI.COMM_WORLD
    msh = mesh.create_unit_square(comm, 6, 6)
    V = fem.functionspace(msh, ("Lagrange", 1))
    u, v = fem.Function(V), ufl.TestFunction(V)
    g = fem.Function(V)
    g.interpolate(lambda x: x[0])  # g(0, y) = 0 != g(1, y) = 1
    bc = fem.dirichletbc(g, fem.locate_dofs_topological(V, 1, _facets(msh, y_walls)))
    F = (ufl.inner(ufl.grad(u), ufl.grad(v)) - v) * ufl.dx
    prob = PeriodicNonlinearProblem(F, u, [bc], PeriodicMap(V, X_PERIODIC),
                                    petsc_options_prefix="per_badbc_", petsc_options=_opts(comm))
    with pytest.raises(ValueError, match="periodic"):
        prob.solve()
    msh.geometry.x[:, 1] += 0.01 * msh.geometry.x[:, 0]  # sheared: hi nodes have no image
    W = fem.functionspace(msh, ("Lagrange", 1))
    with pytest.raises(ValueError, match="no master"):
        PeriodicMap(W, X_PERIODIC)


# ---------------------------------------------------------------- 3D box, x and z periodic
@pytest.mark.mpi
def test_box_periodic_in_x_and_z():
    """-Δu + u = f on the unit cube periodic in x and z, Dirichlet on y = 0, 1: the edge
    (x, z) = (1, 1) is slaved to (0, 0); P2 rate 3."""
    comm = MPI.COMM_WORLD
    dirs = [(0, 0.0, 1.0), (2, 0.0, 1.0)]
    errs = []
    for n in (2, 4, 8):
        msh = mesh.create_unit_cube(comm, n, n, n)
        V = fem.functionspace(msh, ("Lagrange", 2))
        x = ufl.SpatialCoordinate(msh)
        uex = ufl.sin(2 * pi * x[0]) * ufl.cos(2 * pi * x[2]) * ufl.sin(pi * x[1]) + x[1]
        f = -ufl.div(ufl.grad(uex)) + uex
        u, v = fem.Function(V), ufl.TestFunction(V)
        F = (ufl.inner(ufl.grad(u), ufl.grad(v)) + u * v - f * v) * ufl.dx
        g = fem.Function(V)
        g.interpolate(fem.Expression(uex, V.element.interpolation_points))
        bc = fem.dirichletbc(g, fem.locate_dofs_topological(V, 2, _facets(msh, y_walls)))
        pm = PeriodicMap(V, dirs)
        k = 2 * n
        assert pm.n_global == k * k * (k + 1)
        prob = PeriodicNonlinearProblem(F, u, [bc], pm, petsc_options_prefix=f"per_box_{n}_",
                                        petsc_options=_opts(comm))
        prob.solve()
        assert prob.solver.getConvergedReason() > 0
        jump, nhi = _periodic_jump(u, dirs)
        assert nhi == (k + 1) * (2 * k + 1) and jump < 1e-13
        errs.append(_l2(comm, u, uex))
    rates = _rates(errs)
    _report(f"3D box periodic in x, z, P2: errors {errs}, rates {rates}")
    assert np.all(rates > 2.6) and abs(rates[-1] - 3) < 0.2  # n = 2 is pre-asymptotic


# ---------------------------------------------------------------- parallel = serial
def _remote_masters(pm):
    """Number of owned slaves whose master is owned by another rank."""
    c = pm.col[pm.slaves]
    return int(np.sum((c < pm.offset) | (c >= pm.offset + pm.n_local)))


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares COMM_WORLD with COMM_SELF")
def test_parallel_equals_serial():
    world = MPI.COMM_WORLD
    e_par, _, pm = stokes(world, 8)
    e_ser, _, _ = stokes(MPI.COMM_SELF, 8, tag=f"per_stokes_ser{world.rank}")
    np.testing.assert_allclose(e_par, e_ser, rtol=1e-10)
    err_p, prob_p, pm2 = scalar_problem(world, 16, 2, XY_PERIODIC, u_xy, reaction=0.0,
                                      multiplier=True, prefix="per_par_")
    err_s, prob_s, _ = scalar_problem(MPI.COMM_SELF, 16, 2, XY_PERIODIC, u_xy, reaction=0.0,
                                      multiplier=True, prefix=f"per_ser{world.rank}_")
    assert err_p == pytest.approx(err_s, rel=1e-10)
    cross = sum(_remote_masters(m) for m in (pm, pm2))
    assert world.allreduce(cross) > 0  # some slaves' masters live on the other rank
    Xp, up = _gather_field(prob_p.u)
    Xs, us = _gather_field(prob_s.u)
    dist, idx = cKDTree(Xs).query(Xp)
    assert np.all(dist < 1e-12)
    np.testing.assert_allclose(up, us[idx], atol=1e-11)
