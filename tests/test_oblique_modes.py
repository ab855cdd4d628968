"""Oblique modes e^{i(k_x x + k_z z) + sigma t} of the frozen column states
(:mod:`feseg.analysis.linear_stability`, ``oblique=True``; docs/oblique-modes.md).

* k_x = 0: the oblique forms assemble the cross-slope matrices bit for bit, so sigma is the
  cross-slope sigma of tests/test_linear_stability.py exactly;
* exact limits of a base without shear (the Newtonian two-fluid Rayleigh-Taylor set-up of
  tests/test_linear_stability.py, at rest): isotropy, sigma(k cos a, k sin a) = sigma(0, k) for
  the whole leading spectrum, and Galilean invariance, a uniform base velocity U along x shifts
  every eigenvalue by -i k_x U;
* the granular light-near-base column at t = 100 (sheared, u_x = 0 to 7.5): Re sigma of the
  most unstable cross-slope wavelength falls as k_x grows, and the unstable mode travels with
  the base velocity at the interface;
* ``feseg stability --kx``, serially and under mpiexec -n 2 (rank 0 computes).
"""

from __future__ import annotations

import math

from mpi4py import MPI

import numpy as np
import pytest
from dolfinx import mesh
from helpers import BINARY, on_root

from feseg.analysis.linear_stability import FourierStability
from feseg.analysis.stability_scan import (
    column_config,
    refine_maximum,
    rightmost,
    scan,
    set_base_from_column,
)
from feseg.params import load_config
from feseg.physics.mixture import NewtonianMixture

RHO = 6.0 / math.pi  # feseg's density of a species of mass ratio 1 (d = 1)
LNB = {"mixture": {**BINARY, "initial": "light-near-base"},
       "numerics": {"cells": 24}, "output": {"progress_every_s": 0.0}}
LNB_TOML = ('[mixture]\nnames = ["light", "heavy"]\ndensity_ratios = [1.0, 2.0]\n'
            'composition = [0.5, 0.5]\ninitial = "light-near-base"\n[numerics]\ncells = 24\n')


def newtonian(oblique: bool, u_x: float = 0.0, tag: str = "") -> FourierStability:
    """Light fluid (rho = RHO) below y = 0.5, heavy (3 RHO) above, between no-slip walls at 0
    and 1, mu = 0.01 RHO (the Chandrasekhar case of test_linear_stability.py), on 32 cells;
    the base at rest, or moving uniformly at u_x (no shear)."""
    cfg = load_config({"mixture": {"names": ["light", "heavy"], "density_ratios": [1.0, 3.0],
                                   "composition": [0.5, 0.5]}, "chute": {"h_min": 1.0}})
    msh = mesh.create_interval(MPI.COMM_SELF, 32, [0.0, 1.0])
    phys = lambda m, c, ax: NewtonianMixture(m, c, ax, viscosities=[0.01 * RHO])
    st = FourierStability(cfg, msh, physics=phys, prefix=f"obl_newt{tag}{int(oblique)}_",
                          oblique=oblique)
    st.set_base(lambda x: u_x + 0 * x[0], lambda x: 0 * x[0],
                lambda x: (x[0] < 0.5) + 0.5 * np.isclose(x[0], 0.5))
    return st


def leading(st: FourierStability, kx: float, kz: float, n: int = 12) -> np.ndarray:
    """The n rightmost eigenvalues of the e^{+i theta} modes at (k_x, k_z) (dense)."""
    lam = 2 * math.pi / kz if kz > 0 else math.inf
    return st.eigenvalues_dense(lam, kx)[:n]


def same_spectrum(a: np.ndarray, b: np.ndarray, n: int, tol: float) -> bool:
    """The n rightmost of a and of b match, each within tol of one of the other's 2n rightmost
    (near-equal real parts, a complex pair's, may come in either order)."""
    near = lambda x, y: all(np.min(np.abs(y[:2 * n] - v)) < tol for v in x[:n])
    return near(a, b) and near(b, a)


@pytest.fixture(scope="module")
def lnb100():
    """The granular light-near-base column (24 cells) at t = 100, and its cross-slope and
    oblique operators on the column's mesh."""
    from feseg.run import simulate

    cfg = column_config(load_config(LNB), 100.0)
    model = simulate(cfg, None, comm=MPI.COMM_SELF, progress=False, prefix="obl_lnb_").model
    ops = {}
    for oblique in (False, True):
        ops[oblique] = FourierStability(cfg, model.msh, model.k, oblique=oblique,
                                        prefix=f"obl_lnb{int(oblique)}_")
        set_base_from_column(ops[oblique], model)
    return model, ops


def test_kx_zero_is_the_cross_slope_problem(lnb100):
    """At k_x = 0 the oblique operator's A and M equal the cross-slope ones bit for bit
    (the x-derivative slots are 0 k_x), so sigma(40 d) of the shift-and-invert search is the
    same float, and so is the dense solve's rightmost, real, eigenvalue."""
    _, ops = lnb100
    for st in ops.values():
        st.assemble(40.0)
    for name in ("A", "M"):
        a, b = (getattr(ops[o], name).copy().convert("dense").getDenseArray()
                for o in (False, True))
        assert np.array_equal(a, b), name
    s0, s1 = (rightmost(ops[o], 40.0, 0.5) for o in (False, True))
    assert s0 == s1 and s0.real > 0.03, (s0, s1)
    d = ops[True].rightmost_dense(40.0, 0.0).sigma
    assert d.real == pytest.approx(s0.real, rel=1e-9) and abs(d.imag) < 1e-12


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 75.0])
def test_isotropy_without_base_shear(angle_deg):
    """A base at rest (no shear, gravity along -y) is invariant under rotations about y, and
    the discrete problem too (the rotation mixes u_x and u_z in one space): the six rightmost
    eigenvalues at (k cos a, k sin a) equal those of the cross-slope mode (0, k), the real
    unstable one (1.02367, the Chandrasekhar root 1.0246 on 32 cells) and the complex pair
    after it. a = 0 is the pure downslope mode, k_z = 0. Measured: 1.2e-13 to 2.5e-13."""
    k, a = math.pi, math.radians(angle_deg)
    ref = leading(newtonian(False, tag="iso"), 0.0, k)
    got = leading(newtonian(True, tag="iso"), k * math.cos(a), k * math.sin(a))
    assert ref[0].real == pytest.approx(1.02367, rel=1e-5) and abs(ref[0].imag) < 1e-9
    assert np.iscomplexobj(ref) and abs(ref[2].imag) > 1e-3  # the spectrum is not all real
    assert same_spectrum(got, ref, 6, 1e-9 * abs(ref[0])), (got[:6], ref[:6])


def test_uniform_base_velocity_shifts_sigma_by_minus_i_kx_U():
    """Galilean invariance: a uniform base u_x = U (advection, no shear) turns a mode of the
    base at rest into one travelling at c = U: sigma_U = sigma_0 - i k_x U for every
    eigenvalue, with the e^{+i theta} convention of the dense solver (a wrong sign or factor
    of the advection term, or of the pair's orientation, fails; measured: 2e-13). And SLEPc's
    oriented rightmost eigenvalue is the dense one."""
    kx, kz, U = 1.3, 2.0, 0.7
    rest = leading(newtonian(True, 0.0, "gal"), kx, kz)
    moving = newtonian(True, U, "gal")
    shifted = leading(moving, kx, kz)
    assert same_spectrum(shifted, rest - 1j * kx * U, 6, 1e-9), (shifted[:6], rest[:6])
    slepc = moving.growth_rates(2 * math.pi / kz, target=3.0, kx=kx)[0].sigma
    assert slepc == pytest.approx(shifted[0], rel=1e-9)


def test_downslope_wavenumber_damps_the_light_near_base_instability(lnb100):
    """At the most unstable cross-slope wavelength of the t = 100 state (k_x = 0), Re sigma
    falls monotonically with k_x: the base shear (u_x from 0 to 7.5 over h = 24.7) shears an
    oblique mode apart before it grows. Measured on 24 cells at lambda = 38.74 d: 0.03379,
    0.02094 (k_x = 0.05), -0.00065 (0.1), -0.00123 (0.2), -0.00179 (0.3). The unstable oblique
    mode travels at the base velocity of the interface (c = -Im sigma / k_x = 5.44 at
    k_x = 0.05, u_x = 4.50 to 6.01 between y = 0.4 h and 0.6 h); the rightmost mode at 0.1 to
    0.3 is a nearly neutral one at the free surface (c = 7.456, u_x(h) = 7.467). SLEPc finds
    the k_x = 0.05 eigenvalue too."""
    model, ops = lnb100
    st = ops[True]
    lams = np.array([20.0, 30.0, 40.0, 60.0])
    lam, _ = refine_maximum(lams, np.array([rightmost(st, lam, 0.5).real for lam in lams]))
    kxs = [0.0, 0.05, 0.1, 0.2, 0.3]
    sig = [rightmost(st, lam, 0.5)] + [st.rightmost_dense(lam, kx).sigma for kx in kxs[1:]]
    re = np.array([s.real for s in sig])
    assert 30.0 < lam < 50.0 and re[0] > 0.03, (lam, re)
    assert np.all(np.diff(re) < 0), re
    assert re[-1] < 0 < re[1], re  # unstable at k_x = 0.05, no growth at 0.3
    y = np.linspace(0.0, model.h, 201)
    u = np.interp(y, *_u_profile(st))
    c = -sig[1].imag / kxs[1]
    assert u[80] < c < u[120], (c, u[80], u[120])
    c_top = -sig[-1].imag / kxs[-1]
    assert c_top == pytest.approx(u[-1], rel=0.01), (c_top, u[-1])
    slepc = st.growth_rates(lam, target=0.5, nev=8, kx=kxs[1])[0].sigma
    assert slepc == pytest.approx(sig[1], rel=1e-8)


def _u_profile(st: FourierStability) -> tuple[np.ndarray, np.ndarray]:
    """(y, u_x) of the base at its dofs, sorted by y."""
    V, idx = st.B.sub(0).sub(0).collapse()
    y = V.tabulate_dof_coordinates()[:, 0]
    u = st.base.x.array[np.asarray(idx).ravel()]
    o = np.argsort(y)
    return y[o], u[o]


def test_stability_cli_with_kx(tmp_path, lnb100):
    """`feseg stability --kx 0,0.3` adds the k_x rows (k_x the last column) with the numbers of
    the operators above; most_unstable.csv has one row per (t, k_x)."""
    from feseg.cli import main
    from feseg.io.output import read_csv

    cfg = tmp_path / "lnb.toml"
    cfg.write_text(LNB_TOML)
    out = tmp_path / "out"
    assert main(["stability", str(cfg), "--times", "100", "--wavelengths", "40",
                 "--kx", "0.3,0", "--out", str(out)]) == 0
    disp = read_csv(out / "dispersion.csv")
    assert list(disp["kx"]) == [0.0, 0.3] and list(disp["wavelength"]) == [40.0, 40.0]
    st = lnb100[1][True]
    ref = [rightmost(st, 40.0, 0.5), st.rightmost_dense(40.0, 0.3).sigma]
    assert np.allclose(disp["sigma"], [s.real for s in ref], rtol=1e-8, atol=0)
    assert np.allclose(disp["sigma_imag"], [s.imag for s in ref], rtol=1e-8, atol=1e-12)
    best = read_csv(out / "most_unstable.csv")
    assert list(best["kx"]) == [0.0, 0.3]
    assert (out / "dispersion.png").stat().st_size > 0
    assert main(["stability", str(cfg), "--times", "100", "--kx", "-0.1"]) == 2


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpiexec -n 2 (make test-mpi)")
def test_oblique_stability_cli_under_mpi(outdir):
    """Under mpiexec -n 2 the 1D problems stay serial: rank 0 runs the CLI (files), rank 1
    returns at once and meanwhile computes the same scan on COMM_SELF; rank 0's file holds
    rank 1's numbers."""
    from feseg.cli import main

    comm = MPI.COMM_WORLD
    cfg = outdir / "lnb.toml"
    if comm.rank == 0:
        cfg.write_text(LNB_TOML)
    comm.Barrier()
    assert main(["stability", str(cfg), "--times", "100", "--wavelengths", "40",
                 "--kx", "0,0.05", "--out", str(outdir / "st")]) == 0
    ref = None
    if comm.rank == 1:
        res = scan(load_config(LNB), [100.0], [40.0], progress=False, kx=[0.0, 0.05])
        ref = (res.sigma_kx[0, :, 0].tolist(), res.sigma_imag_kx[0, :, 0].tolist())
    ref = comm.bcast(ref, root=1)

    def check() -> None:
        """Rank 0's dispersion.csv against rank 1's scan."""
        from feseg.io.output import read_csv

        disp = read_csv(outdir / "st" / "dispersion.csv")
        assert np.allclose(disp["sigma"], ref[0], rtol=1e-9, atol=0)
        assert np.allclose(disp["sigma_imag"], ref[1], rtol=1e-9, atol=1e-12)
        assert disp["sigma"][0] > disp["sigma"][1] > 0

    on_root(comm, check)
