"""Manufactured-solution convergence of the cross-section's momentum and continuity equations
(:mod:`feseg.models.section`) with the full mu(I) rheology (JFP friction, dilatancy phi(I), the
variable anisotropy beta(I) e_y e_y, p_eff = smooth max(p, p_min)), the convective term and
gravity, periodic in z, with the lid-pressure multiplier.

The source is minus the model's OWN residual evaluated at the exact fields: the closures come
from ``model.closures_of`` and the weak forms from :mod:`feseg.physics.forms`, so no second copy of
the physics exists. Because that residual is the weak form (sigma : grad w, no boundary integral),
``-R(u_e; w)`` already contains the lid traction of the exact solution: with w = 0 on the base,
w_y = 0 on the lid and w periodic in z,

    -R(u_e; w) = -int (rho_b (L u - g) - div sigma) . w dx
                 - int_lid (sigma_xy w_x + sigma_zy w_z) ds

(checked below, vector against vector). No separate boundary term is added to the weak
residual: a second -int_lid (sigma_xy w_x + sigma_zy w_z) ds would count the traction twice
(measured with it: Newton fails, SNES reasons -6/-5, and |u - u_e| = 0.68, 0.47, 0.43 on 4, 8,
16 cells, no convergence).

Steady problem: the BDF weights alpha are set to 0, so u_t = 0. One species, so there are no
concentration unknowns. Q2 velocity -> L2 rate 3, Q1 pressure -> L2 rate 2.
"""

from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem.petsc
import numpy as np
import pytest
import ufl
from dolfinx import fem
from helpers import interpolate_sub

from feseg.models.section import MESH_AXES, VELOCITY_AXES, CrossSectionModel
from feseg.params import load_config
from feseg.physics import kinematics
from feseg.physics.forms import continuity_residual, convective_acceleration, momentum_residual

H, WIDTH = 1.0, 1.0  # layer height and period (in d)
U = 0.5  # shear-velocity scale: du_x/dy in [0.22, 0.6]
A = 0.1  # in-plane (overturning) velocity scale
P0, C, DP = 1.0, 0.6, 0.1  # p = P0 + C (H - y) + DP cos(pi y / H) sin(k z) in [0.9, 1.7]
# so that I = gdot sqrt(rho_mix / p) stays in [0.38, 0.98], inside the JFP well-posed window
# (0.016, 1.31). (With P0 = 0.3, I reaches 1.95 and the velocity rates are pre-asymptotic
# longer: 2.85, 2.80, 3.15, 3.08 on 4..64 cells.)
CELLS = (4, 8, 16)


def exact(msh):
    """(u_e, p_e) as UFL expressions of SpatialCoordinate (y = x[0], z = x[1]).

    u_x = U H sin(y/H) (1 + 0.2 cos kz)            shear, du_x/dy >= 0.43 U > 0 everywhere;
    (u_y, u_z) = (dpsi/dz, -dpsi/dy),  psi = A H s^2 sin(pi s) sin(kz) / k,   s = y/H:
        div u = 0 exactly, u = 0 at y = 0 (psi = dpsi/dy = 0), u_y = 0 at y = H (psi = 0);
    p = P0 + C (H - y) + DP cos(pi s) sin(kz)       (lithostatic-like, > 0);
    all periodic in z with period W (k = 2 pi / W).
    """
    y, z = ufl.SpatialCoordinate(msh)
    k, s, pi = 2.0 * ufl.pi / WIDTH, y / H, ufl.pi
    ux = U * H * ufl.sin(s) * (1.0 + 0.2 * ufl.cos(k * z))
    uy = A * H * s**2 * ufl.sin(pi * s) * ufl.cos(k * z)
    uz = -A * (2.0 * s * ufl.sin(pi * s) + pi * s**2 * ufl.cos(pi * s)) * ufl.sin(k * z) / k
    p = P0 + C * (H - y) + DP * ufl.cos(pi * s) * ufl.sin(k * z)
    return ufl.as_vector([ux, uy, uz]), p


def exact_residual(model, tests, dx):
    """R(u_e, p_e; w, q): the model's steady momentum + continuity residual (as in
    ``CrossSectionModel._residual`` with u_t = 0) at the exact fields, convective term and
    gravity included."""
    ue, pe = exact(model.msh)
    cl = model.closures_of(ue, pe, [])
    w_u, q = tests[0], tests[1]
    g = ufl.as_vector([model.par["sin"], -model.par["cos"], 0.0])
    grad_w = kinematics.velocity_gradient(w_u, MESH_AXES, VELOCITY_AXES)
    acc = convective_acceleration(cl.L, cl.u)
    R = momentum_residual(cl.rho_b, acc, g, w_u, cl.stress, grad_w, dx)
    return R + continuity_residual(cl.L, q, dx)


def source(model, tests):
    """-R(u_e, p_e; w, q) with the model's quadrature (the lid traction is implied, see the
    module doc)."""
    return -exact_residual(model, tests, model.dx)


def _config(n: int):
    return load_config({
        "mixture": {"names": ["grain"], "density_ratios": [1.0], "composition": [1.0]},
        "domain": {"kind": "cross-section", "width": WIDTH, "sides": "periodic"},
        "chute": {"h_min": H},
        "numerics": {"cells": n, "cells_z": n},
        "output": {"progress_every_s": 0.0},
    })


def solve_mms(comm: MPI.Comm, n: int, tag: str) -> dict:
    """Steady MMS on n x n cells from a perturbed interpolant; the L2 errors of u and p."""
    model = CrossSectionModel(_config(n), comm, prefix=f"mms_{tag}{n}_", source=source)
    for a in model.alpha:
        a.value = 0.0  # u_t = a0 u + a1 u_n + a2 u_nm1 = 0: steady
    ue, pe = exact(model.msh)
    lid = fem.assemble_scalar(fem.form(pe * model.ds_top))
    model.problem.multiplier_value = comm.allreduce(lid, op=MPI.SUM)  # the exact p's gauge
    # start away from the answer (Newton must do the work): 0.8 u_e, 1.1 p_e
    interpolate_sub(model, 0, 0.8 * ue)
    interpolate_sub(model, 1, 1.1 * pe)
    model.w.x.scatter_forward()
    reason, its, _ = model.solve()
    uh, ph = ufl.split(model.w)[:2]
    dxq = ufl.dx(domain=model.msh, metadata={"quadrature_degree": 10})
    err = lambda a, b: float(np.sqrt(comm.allreduce(
        fem.assemble_scalar(fem.form(ufl.inner(a - b, a - b) * dxq)), op=MPI.SUM)))
    I_e = _nodal(model, model.closures_of(ue, pe, []).I)
    I_min, I_max = comm.allreduce(I_e.min(), op=MPI.MIN), comm.allreduce(I_e.max(), op=MPI.MAX)
    return {"reason": reason, "its": its, "eu": err(uh, ue), "ep": err(ph, pe),
            "lam": model.problem.multiplier, "I": (I_min, I_max)}


def _nodal(model, expr) -> np.ndarray:
    """Owned Q1-node values of a scalar UFL expression."""
    V = fem.functionspace(model.msh, ("Lagrange", 1))
    fn = fem.Function(V)
    fn.interpolate(fem.Expression(expr, V.element.interpolation_points))
    return fn.x.array[: V.dofmap.index_map.size_local]


def _check_rates(comm: MPI.Comm, tag: str) -> None:
    res = [solve_mms(comm, n, tag) for n in CELLS]
    eu = np.array([r["eu"] for r in res])
    ep = np.array([r["ep"] for r in res])
    ru, rp = np.log2(eu[:-1] / eu[1:]), np.log2(ep[:-1] / ep[1:])
    if comm.rank == 0:
        print(f"\ncross-section MMS on {comm.size} rank(s), cells {CELLS}:"
              f"\n  Newton its {[r['its'] for r in res]}, multiplier {[r['lam'] for r in res]}"
              f"\n  I range {[tuple(round(float(v), 3) for v in r['I']) for r in res]}"
              f"\n  |u - u_e| {eu.tolist()}  rates {ru.tolist()}"
              f"\n  |p - p_e| {ep.tolist()}  rates {rp.tolist()}")
    assert all(r["reason"] > 0 for r in res), [r["reason"] for r in res]
    # the exact fields keep I inside the JFP well-posed window (0.016, 1.31)
    assert 0.3 < res[-1]["I"][0] and res[-1]["I"][1] < 1.0
    # Measured (1 and 2 ranks alike): |u - u_e| 2.12e-3, 1.45e-4, 1.76e-5 (rates 3.87, 3.04);
    # |p - p_e| 6.53e-3, 1.29e-3, 3.02e-4 (rates 2.34, 2.09); on 32 cells 3.04 and 2.02. The
    # first pair is pre-asymptotic (super-convergent), so the rates are asserted on the last.
    assert abs(ru[-1] - 3.0) < 0.25 and abs(rp[-1] - 2.0) < 0.25
    assert np.all(ru > 2.75) and np.all(rp > 1.75)
    assert eu[-1] < 3e-5 and ep[-1] < 5e-4  # absolute, on 16 x 16 (|u| <= 0.5, p ~ 1.3)
    # the exact p satisfies the gauge, so the multiplier (the lid's extra mean load) vanishes
    assert all(abs(r["lam"]) < 1e-10 for r in res)


def test_cross_section_mms_rates_serial():
    """Q2/Q1 rates 3 and 2 of the steady periodic mu(I) cross-section on one rank."""
    _check_rates(MPI.COMM_SELF, "self")


@pytest.mark.mpi
def test_cross_section_mms_rates_world():
    """The same on COMM_WORLD (2 ranks in the MPI pass; the mesh is then partitioned)."""
    _check_rates(MPI.COMM_WORLD, "world")


def test_weak_source_contains_the_lid_traction():
    """The source needs no boundary term: on the periodic test space with the Dirichlet rows
    removed, the weak residual at the exact fields equals the strong form plus the lid
    traction, R(u_e; w) = int (rho_b (L u - g) - div sigma) . w dx + int_lid (sigma e_y) . w ds
    (- int q div u dx, zero here), to quadrature error (measured 3e-9 against entries of 3e-2);
    without the lid term the two differ by 2.6e-2."""
    model = CrossSectionModel(_config(8), MPI.COMM_SELF, prefix="mms_lid8_")
    tests = ufl.TestFunctions(model.W)
    w, q = tests[0], tests[1]
    ue, pe = exact(model.msh)
    cl = model.closures_of(ue, pe, [])
    sig = cl.stress
    gs = ufl.grad(sig)  # (3, 3, 2): mesh axes (y, z) are velocity axes 1, 2
    div_sig = ufl.as_vector([gs[a, 1, 0] + gs[a, 2, 1] for a in range(3)])
    g = ufl.as_vector([model.par["sin"], -model.par["cos"], 0.0])
    dx = ufl.dx(domain=model.msh, metadata={"quadrature_degree": 12})
    e_y = ufl.as_vector([0.0, 1.0, 0.0])
    interior = ufl.inner(cl.rho_b * (convective_acceleration(cl.L, ue) - g) - div_sig,
                         w) * dx - q * ufl.tr(cl.L) * dx
    lid = ufl.inner(ufl.dot(sig, e_y), w) * model.ds_top
    pm = model.pm
    keep = np.setdiff1d(np.arange(pm.n_local), pm.bc_rows(model.bcs))

    def reduced(F):
        b = dolfinx.fem.petsc.assemble_vector(fem.form(F))
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        br = pm.create_vector()
        pm.restrict(b, br)
        out = br.array[keep].copy()
        b.destroy()
        br.destroy()
        return out

    weak = reduced(exact_residual(model, tests, dx))
    strong, traction = reduced(interior), reduced(lid)
    assert np.abs(weak).max() > 1e-2
    assert np.abs(weak - strong - traction).max() < 1e-7
    assert np.abs(weak - strong).max() > 1e-2
