"""Manufactured-solution convergence of the 3D box (:mod:`feseg.models.box`): the steady momentum
and continuity equations with the full mu(I) rheology, doubly periodic (x and z), a no-slip base
and the free-slip lid with its pressure multiplier, as tests/test_cross_section_mms.py does for
the section, now with a flow that varies along x.

The source is minus the model's own residual at the exact fields (the closures from
``model.closures_of``, the forms from :mod:`feseg.physics.forms`), so no second copy of the physics
exists; the lid traction of the exact solution is already contained in that weak residual
(tests/test_cross_section_mms.py). Q2 velocity: L2 rate 3; Q1 pressure: rate 2.
"""

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem
from helpers import interpolate_sub

from feseg.models.box import MESH_AXES, BoxModel
from feseg.models.section import VELOCITY_AXES
from feseg.params import load_config
from feseg.physics import kinematics
from feseg.physics.forms import continuity_residual, convective_acceleration, momentum_residual

H = L = W = 1.0  # layer height and the two periods (in d)
U, A, B = 0.5, 0.1, 0.03  # shear, cross-slope roll and downslope roll velocity scales
P0, C, DP = 1.0, 0.6, 0.1
CELLS = (2, 4, 8)
QUADRATURE = 6  # 4^3 points a cell (the box's cost is its Jacobian: 6.2 ms a cell at 6)


def exact(msh):
    """(u_e, p_e) of SpatialCoordinate (x, y, z), s = y/H, k_x = 2 pi/L, k_z = 2 pi/W:

    u = U H sin(s) (1 + 0.2 cos k_z z) e_x  +  curl-type rolls in the y-z plane (psi) and in
    the x-y plane (chi):
        (u_y, u_z) += (d psi/dz, -d psi/dy),  psi = A H s^2 sin(pi s) sin(k_z z) / k_z,
        (u_x, u_y) += (d chi/dy, -d chi/dx),  chi = B H s^2 sin(pi s) sin(k_x x) / k_x,
    so div u = 0 exactly, u = 0 at y = 0, u_y = 0 at y = H, and du_x/dy > 0 (B is small);
    p = P0 + C (H - y) + DP cos(pi s) (sin k_z z + cos k_x x) > 0.
    """
    x, y, z = ufl.SpatialCoordinate(msh)
    kx, kz, s, pi = 2.0 * ufl.pi / L, 2.0 * ufl.pi / W, y / H, ufl.pi
    g = H * s**2 * ufl.sin(pi * s)  # the roll profile, zero with its slope at y = 0
    dg = 2.0 * s * ufl.sin(pi * s) + pi * s**2 * ufl.cos(pi * s)  # dg/dy
    ux = U * H * ufl.sin(s) * (1.0 + 0.2 * ufl.cos(kz * z)) + B * dg * ufl.sin(kx * x) / kx
    uy = A * g * ufl.cos(kz * z) - B * g * ufl.cos(kx * x)
    uz = -A * dg * ufl.sin(kz * z) / kz
    p = P0 + C * (H - y) + DP * ufl.cos(pi * s) * (ufl.sin(kz * z) + ufl.cos(kx * x))
    return ufl.as_vector([ux, uy, uz]), p


def source(model, tests):
    """-R(u_e, p_e; w, q): the model's steady momentum + continuity residual at the exact
    fields, with the model's quadrature."""
    ue, pe = exact(model.msh)
    cl = model.closures_of(ue, pe, [])
    w_u, q = tests[0], tests[1]
    grad_w = kinematics.velocity_gradient(w_u, MESH_AXES, VELOCITY_AXES)
    acc = convective_acceleration(cl.L, cl.u)
    R = momentum_residual(cl.rho_b, acc, model.physics.gravity(), w_u, cl.stress, grad_w,
                          model.dx)
    return -(R + continuity_residual(cl.L, q, model.dx))


def _config(n: int):
    return load_config({
        "mixture": {"names": ["grain"], "density_ratios": [1.0], "composition": [1.0]},
        "domain": {"kind": "box", "length": L, "width": W, "sides": "periodic"},
        "chute": {"h_min": H},
        "numerics": {"cells": n, "cells_z": n, "cells_x": n, "quadrature_degree": QUADRATURE},
        "output": {"progress_every_s": 0.0},
    })


def solve_mms(comm: MPI.Comm, n: int) -> dict:
    """Steady MMS on n^3 cells from 0.8 u_e, 1.1 p_e; the L2 errors of u and p."""
    model = BoxModel(_config(n), comm, prefix=f"boxmms{n}_", source=source)
    for a in model.alpha:
        a.value = 0.0  # steady
    ue, pe = exact(model.msh)
    lid = fem.assemble_scalar(fem.form(pe * model.ds_top))
    model.problem.multiplier_value = comm.allreduce(lid, op=MPI.SUM)
    interpolate_sub(model, 0, 0.8 * ue)
    interpolate_sub(model, 1, 1.1 * pe)
    model.w.x.scatter_forward()
    reason, its, _ = model.solve()
    uh, ph = ufl.split(model.w)[:2]
    dxq = ufl.dx(domain=model.msh, metadata={"quadrature_degree": 8})
    err = lambda a, b: float(np.sqrt(comm.allreduce(
        fem.assemble_scalar(fem.form(ufl.inner(a - b, a - b) * dxq)), op=MPI.SUM)))
    return {"reason": reason, "its": its, "eu": err(uh, ue), "ep": err(ph, pe),
            "lam": model.problem.multiplier}


@pytest.mark.slow
@pytest.mark.mpi
def test_box_mms_rates():
    """Q2/Q1 rates 3 and 2 of the steady doubly periodic mu(I) box (on COMM_WORLD: serial in
    the serial pass, partitioned on 2 ranks in the MPI pass)."""
    comm = MPI.COMM_WORLD
    res = [solve_mms(comm, n) for n in CELLS]
    eu = np.array([r["eu"] for r in res])
    ep = np.array([r["ep"] for r in res])
    ru, rp = np.log2(eu[:-1] / eu[1:]), np.log2(ep[:-1] / ep[1:])
    if comm.rank == 0:
        print(f"\nbox MMS on {comm.size} rank(s), cells {CELLS}^3: Newton its "
              f"{[r['its'] for r in res]}\n  |u - u_e| {eu.tolist()} rates {ru.tolist()}"
              f"\n  |p - p_e| {ep.tolist()} rates {rp.tolist()}")
    assert all(r["reason"] > 0 for r in res), [r["reason"] for r in res]
    # Measured (1 rank): |u - u_e| 2.49e-2, 2.01e-3, 1.57e-4 (rates 3.63, 3.67); |p - p_e|
    # 6.06e-2, 9.00e-3, 1.81e-3 (rates 2.75, 2.31). On these coarse meshes the rates are
    # still above the asymptotic 3 and 2, as in the section (3.87 from 4 to 8 cells, 3.04 from
    # 8 to 16): at least the design rates is asserted on both pairs (a wrong x-derivative or
    # a missing periodic coupling gives 1 or less), and the absolute errors on 8^3.
    assert np.all(ru > 2.8) and np.all(rp > 1.8)
    assert eu[-1] < 2.5e-4 and ep[-1] < 2.5e-3
    assert all(abs(r["lam"]) < 1e-10 for r in res)
