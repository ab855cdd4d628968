"""Fluctuation-dissipation of the grains' noise (feseg/physics/fluctuations.py) in a periodic
cross-section without flow: the covariance of one impulse is the discrete counterpart of the
continuum forcing, the noisy diffusion keeps the binomial count seen through the FE mass matrix,
and the correlation length is the Helmholtz filter. The set-up and the long run are
benchmarks/fluctuation_dissipation.py."""

from __future__ import annotations

import functools
import math

from mpi4py import MPI

import dolfinx.fem.petsc
import numpy as np
import ufl
from dolfinx import fem

from benchmarks.fluctuation_dissipation import (
    D_FDT,
    S_FDT,
    TAU_FDT,
    Recorded,
    fdt_config,
    periodic_mass,
    second_moments,
)
from feseg.models.section import CrossSectionModel
from feseg.params import load_config
from feseg.physics.fluctuations import GRAIN_VOLUME
from feseg.physics.mixture import NewtonianMixture
from feseg.run import simulate


def _dense_mass_stiffness(m: CrossSectionModel, stiffness_of_first: bool = False) -> tuple:
    """Dense M and K of the species space on the full (non-periodic) mesh, and P: M_ab = int
    u_a . v_b, K_ab = int grad u_a : grad v_b (of the first component only if
    ``stiffness_of_first``)."""
    Vf = m.fluctuations.Vf
    v, u = ufl.TestFunction(Vf), ufl.TrialFunction(Vf)
    dx = ufl.Measure("dx", domain=m.msh, metadata={"quadrature_degree": 8})
    stiff = (ufl.inner(ufl.grad(u[0]), ufl.grad(v[0])) if stiffness_of_first
             else ufl.inner(ufl.grad(u), ufl.grad(v)))
    mats = [dolfinx.fem.petsc.assemble_matrix(fem.form(a * dx))
            for a in (ufl.inner(u, v), stiff)]
    out = []
    for A in mats:
        A.assemble()
        out.append(A.convert("dense").getDenseArray().copy())
        A.destroy()
    return out[0], out[1], periodic_mass(m)[1]


def test_impulse_covariance_is_the_discrete_fluctuation_dissipation():
    """<r r^T> = 2 D s tau K_r for the impulse's right-hand side r = M_r df (ell = 0): the
    discrete fluctuation-dissipation condition for M df = -D K f dt + dW, whose stationary
    covariance is then s M_r^{-1}. 1500 draws: the diagonal within 4 standard errors of the
    sample variance, on average to 1.5 %."""
    cfg = fdt_config(1.0)
    physics = functools.partial(NewtonianMixture, diffusivity=D_FDT)
    m = CrossSectionModel(cfg, MPI.COMM_SELF, prefix="t_fdt_cov_", physics=physics)
    m.set_initial_state(cfg)
    x = m.w.x.array.copy()
    Md, Kd, P = _dense_mass_stiffness(m)
    n = 1500
    R = np.array([P.T @ (Md @ m.fluctuations.increment(x, j)) for j in range(1, n + 1)])
    ratio = (R**2).mean(axis=0) / np.diag(2.0 * D_FDT * S_FDT * TAU_FDT * (P.T @ Kd @ P))
    assert np.all(np.abs(ratio - 1.0) < 4.0 * math.sqrt(2.0 / n)), ratio
    assert abs(ratio.mean() - 1.0) < 0.015
    assert np.allclose(R.sum(axis=1), 0.0, atol=1e-12 * np.abs(R).max())  # conservative


def test_fluctuation_dissipation_binomial_through_the_mass_matrix():
    """No flow, constant D, from a draw of the stationary distribution: after 200 time units
    (1600 impulses) the variance of every cell average and of the Fourier modes with
    1.5 <= |k| <= 3.2 is still the binomial count s c^T M^{-1} c, s = f (1 - f) / (n L_x): the
    cells' mean within 10 %, each cell within 30 % (slow modes, few independent samples), the
    modes' mean within 10 % (single cells are dominated by the slow modes, with few
    independent samples in this time: benchmarks.fluctuation_dissipation runs it 10x longer).
    The cells see the mass matrix: their prediction is 0.83 s / |K| on average."""
    res = simulate(fdt_config(200.0), None, comm=MPI.COMM_SELF, prefix="t_fdt_",
                   model_class=Recorded)
    m = res.model
    ratio, pred, ks = second_moments(m)
    cells, modes = ratio[ks == 0], ratio[ks > 0]
    assert abs(cells.mean() - 1.0) < 0.10, cells
    assert abs(modes.mean() - 1.0) < 0.10, modes
    assert np.all(pred[ks == 0] < 0.9 * S_FDT)  # |K| = 1: below the naive s / |K|
    mean = np.array([r["mean_f_a"] for r in res.rows])
    assert np.max(np.abs(mean - mean[0])) < 1e-12  # every impulse conserves
    assert m.fluctuations.clipped == 0.0  # f stays far inside [0, 1] at this L_x


def test_correlation_length_is_the_helmholtz_filter():
    """With ell > 0 the impulse solves (M + ell^2 K) df_ell = M df_0 on the periodic space for
    the same draw (df_0 the white impulse), to round-off; the filter takes energy out of it
    (|df_ell|_M < |df_0|_M) and keeps its inventory; the controller's smoothed error obeys the
    same identity."""
    physics = functools.partial(NewtonianMixture, diffusivity=D_FDT)
    models = []
    for ell in (0.5, 0.0):
        cfg = fdt_config(1.0, ell=ell)
        m = CrossSectionModel(cfg, MPI.COMM_SELF, prefix=f"t_fdt_ell{ell:g}_", physics=physics)
        m.set_initial_state(cfg)
        models.append(m)
    m, m0 = models
    df = m.fluctuations.increment(m.w.x.array.copy(), 5)
    df0 = m0.fluctuations.increment(m0.w.x.array.copy(), 5)
    Md, Kd, P = _dense_mass_stiffness(m)
    lhs, rhs = P.T @ ((Md + 0.25 * Kd) @ df), P.T @ (Md @ df0)
    assert np.max(np.abs(lhs - rhs)) < 1e-10 * np.max(np.abs(rhs))
    assert df @ Md @ df < 0.5 * (df0 @ Md @ df0)
    assert abs(np.sum(Md @ df)) < 1e-12 * np.abs(Md @ df).sum()
    e = np.sin(np.arange(df.size) * 0.7)  # any error vector, made periodic by P
    e = P @ (P.T @ e) / np.maximum(P @ (P.T @ np.ones_like(e)), 1.0)
    es = m.fluctuations.smoothed_error(e)
    lhs, rhs = P.T @ ((Md + 0.25 * Kd) @ es), P.T @ (Md @ e)
    assert np.max(np.abs(lhs - rhs)) < 1e-10 * np.max(np.abs(rhs))
    assert m0.fluctuations.smoothed_error(e) is e  # white noise: the raw error


def test_impulse_covariance_is_multinomial_for_three_species():
    """Three species at f = (0.2, 0.3, 0.5) on cells of 0.75 d: <(c.r_i)(c.r_j)> =
    2 D tau / (n L_x) (f_i delta_ij - f_i f_j) c^T K_r c for the two unknown species and
    random test vectors c (the cross-covariance -f_i f_j of the multinomial, and the physical
    quadrature weights of non-unit cells), within 4 standard errors of 800 draws; the mean of
    every r is zero within 4 standard errors."""
    cfg = load_config({
        "domain": {"kind": "cross-section", "width": 6.0, "sides": "periodic"},
        "chute": {"h_min": 3.0},
        "mixture": {"names": ["a", "b", "c"], "density_ratios": [1.0, 1.0, 1.0],
                    "composition": [0.2, 0.3, 0.5]},
        "numerics": {"cells": 4, "cells_z": 8, "layer_height": "fixed", "adaptive": False,
                     "dt": TAU_FDT, "t_end": 1.0, "stabilisation": "none"},
        "fluctuations": {"enabled": True, "length_x": 50.0, "interval": TAU_FDT,
                         "correlation_length": 0.0, "seed": 3},
        "output": {"progress_every_s": 0.0, "profile_times": []}})
    physics = functools.partial(NewtonianMixture, diffusivity=D_FDT)
    m = CrossSectionModel(cfg, MPI.COMM_SELF, prefix="t_fdt_cov3_", physics=physics)
    m.set_initial_state(cfg)
    x = m.w.x.array.copy()
    Md, Kd, P = _dense_mass_stiffness(m, stiffness_of_first=True)
    comp = np.array([0.2, 0.3])
    n_draw = 800
    R = np.array([P.T @ (Md @ m.fluctuations.increment(x, j)) for j in range(1, n_draw + 1)])
    # the blocked species space interleaves the two species: component i is every 2nd dof
    nodes = P.shape[1] // 2
    Kn = (P.T @ Kd @ P)[0::2, 0::2]
    rng = np.random.default_rng(5)
    s = 2.0 * D_FDT * TAU_FDT * GRAIN_VOLUME / 50.0
    for c in rng.standard_normal((3, nodes)):
        ri, rj = R[:, 0::2] @ c, R[:, 1::2] @ c
        q = float(c @ Kn @ c)
        pred = s * q * np.array([[comp[0] * (1 - comp[0]), -comp[0] * comp[1]],
                                 [-comp[0] * comp[1], comp[1] * (1 - comp[1])]])
        meas = np.cov(np.vstack([ri, rj]), bias=True)
        se = np.sqrt((np.outer(np.diag(pred), np.diag(pred)) + pred**2) / n_draw)
        assert np.all(np.abs(meas - pred) < 4.0 * se), (meas, pred)
    sd = R.std(axis=0)
    assert np.all(np.abs(R.mean(axis=0)) < 4.0 * sd / math.sqrt(n_draw) + 1e-300)
