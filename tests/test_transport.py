"""The species transport operator alone, with constant coefficients, against Gray & Chugunov.

With a constant shear rate and viscosity, the binary equation of feseg (heavy species f,
segregating down along e_n) is phi_t - d_z[S phi (1 - phi)] = d_z(D phi_z) with zero flux:
a Burgers-type equation with exact steady (logistic) and transient (Cole-Hopf) solutions.
Built from the same pieces as the chute model: :func:`feseg.physics.segregation.segregation_flux`,
:func:`feseg.physics.segregation.species_flux`, :func:`feseg.physics.forms.species_residual` and the
BDF weights of :mod:`feseg.stepping.timestepping`.
"""

import math

from mpi4py import MPI

import basix.ufl
import dolfinx.fem.petsc
import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh

from feseg.physics import segregation
from feseg.physics.forms import species_residual
from feseg.reference import analytic
from feseg.stepping.timestepping import bdf_weights


def solve_transport(S, D, t_end, cells, dt, degree=2, order=2, comm=MPI.COMM_SELF):
    """phi(z, t_end) on [0, 1] from phi = 1/2, by BDF-``order`` with fixed dt."""
    msh = mesh.create_unit_interval(comm, cells)
    V = fem.functionspace(msh, basix.ufl.element("Lagrange", msh.basix_cell(), degree))
    phi, phi_n, phi_nm1 = fem.Function(V), fem.Function(V), fem.Function(V)
    for f in (phi, phi_n, phi_nm1):
        f.x.array[:] = 0.5
    alpha = [fem.Constant(msh, 0.0) for _ in range(3)]
    w = ufl.TestFunction(V)
    masses = [2.0, 1.0]  # heavy first: the flux is -K phi (1 - phi) (m_H - m_L) = -S phi(1-phi)
    K = S * math.pi  # inv_viscosity g_n / (c pi) = S with c = 1, g_n = 1
    seg = segregation.segregation_flux(0, [phi, 1 - phi], masses, K, 1.0, 1.0)
    flux = segregation.species_flux(seg, D, ufl.as_vector([1.0]), ufl.grad(phi))
    phi_t = alpha[0] * phi + alpha[1] * phi_n + alpha[2] * phi_nm1
    F = species_residual(phi_t, phi, w, flux, None, ufl.dx)
    problem = dolfinx.fem.petsc.NonlinearProblem(
        F, phi, petsc_options_prefix=f"gc_{cells}_{degree}_{order}_{int(1e4 * dt)}_",
        petsc_options={"snes_type": "newtonls", "snes_atol": 1e-12, "snes_rtol": 1e-12,
                       "ksp_type": "preonly", "pc_type": "lu"})
    times = [0.0]
    t = 0.0
    nsteps = round(t_end / dt)
    for _ in range(nsteps):
        t += dt
        q = min(order, len(times))
        a = bdf_weights(t, times[::-1][:q])
        for c, v in zip(alpha, [*a, 0.0, 0.0][:3], strict=True):
            c.value = v
        problem.solve()
        assert problem.solver.getConvergedReason() > 0
        phi_nm1.x.array[:] = phi_n.x.array
        phi_n.x.array[:] = phi.x.array
        times.append(t)
    x = V.tabulate_dof_coordinates()[:, 0]
    order_ = np.argsort(x)
    return x[order_], phi.x.array[order_]


@pytest.mark.parametrize("t", [0.05, 0.2, 0.5])
def test_transient_matches_cole_hopf(t):
    z, phi = solve_transport(1.0, 0.1, t, 64, 1e-3)
    exact = analytic.gray_chugunov_transient(z, t, 1.0, 0.1)
    assert np.max(np.abs(phi - exact)) < 2e-4


def test_transient_converges_in_space():
    errs = []
    for n in (8, 16, 32):
        z, phi = solve_transport(1.0, 0.1, 0.2, n, 5e-4, degree=1)
        errs.append(np.max(np.abs(phi - analytic.gray_chugunov_transient(z, 0.2, 1.0, 0.1))))
    rates = np.log2(np.array(errs[:-1]) / errs[1:])
    print("P1 nodal errors", errs, "rates", rates)
    assert rates[-1] > 1.8


def test_steady_logistic():
    """Pe = S / D = 10, phi0 = 1/2: phi = 1 / (1 + exp(Pe (z - 1/2)))."""
    z, phi = solve_transport(1.0, 0.1, 6.0, 64, 0.05)
    np.testing.assert_allclose(phi, analytic.gray_chugunov_steady(z, 0.5, 10.0), atol=1e-5)
    assert np.trapezoid(phi, z) == pytest.approx(0.5, abs=1e-6)
