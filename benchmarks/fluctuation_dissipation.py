"""Fluctuation-dissipation of the grains' noise (feseg/physics/fluctuations.py): pure diffusion with
the stochastic flux in a periodic cross-section, against the binomial count seen through the FE
mass matrix.

Two species of equal density (no flow) in a 4 x 16 d periodic section of 1 d Q2 cells, constant
D = 0.03 (the Newtonian mixture's diffusivity), L_x = 2000 d (f stays far inside [0, 1], so the
bounds projection never acts), white noise (ell = 0) in impulses every tau = 0.125 at fixed
steps of 0.125. The run starts from a draw of the predicted stationary distribution
f = 1/2 + N(0, s M_r^{-1}), s = f (1 - f) / (n L_x), and records every accepted state at an
impulse time (before its kick: for BDF2 with the shifted history that sample is within 2 % of
the stationary variance up to lambda tau = 0.3, and the fastest mode here has lambda tau = 0.3).
For the 64 cell averages and the 47 Fourier modes with 1.5 <= |k| <= 3.2 it prints the ratio of
the measured second moment about the known mean to s c^T M_r^{-1} c.

    .venv/bin/python -m benchmarks.fluctuation_dissipation            # t = 2000, ~6 min
    .venv/bin/python -m benchmarks.fluctuation_dissipation --t-end 200

``tests/test_fluctuation_dissipation.py`` runs the same to t = 200 and imports its pieces from here.
"""

from __future__ import annotations

import argparse
import functools
import math
import time

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import dolfinx.fem.petsc
import numpy as np
import ufl
from dolfinx import fem

from feseg.fem.periodic import PeriodicMap
from feseg.models.section import CrossSectionModel
from feseg.params import load_config
from feseg.physics.fluctuations import GRAIN_VOLUME
from feseg.physics.mixture import NewtonianMixture
from feseg.run import simulate

# pure diffusion in a 4 x 16 d periodic section of 1 d cells: the fastest discrete mode decays
# at lambda_max ~ D 79, so lambda_max tau = 0.3, where the pre-impulse variance of the scheme is
# within 2 % of the stationary one (a scalar BDF2 recurrence with the shifted history)
D_FDT, LX_FDT, TAU_FDT, W_FDT = 0.03, 2000.0, 0.125, 16.0
S_FDT = 0.25 * GRAIN_VOLUME / LX_FDT  # f (1 - f) / (n L_x), n = phi / V_p, phi = 1


def fdt_config(t_end: float, ell: float = 0.0) -> object:
    """Two species of equal density (no flow), 4 x 16 d periodic section, constant D."""
    return load_config({
        "domain": {"kind": "cross-section", "width": W_FDT, "sides": "periodic"},
        "chute": {"h_min": 4.0},
        "mixture": {"names": ["a", "b"], "density_ratios": [1.0, 1.0],
                    "composition": [0.5, 0.5]},
        "numerics": {"cells": 4, "cells_z": int(W_FDT), "layer_height": "fixed", "adaptive": False,
                     "dt": TAU_FDT, "t_end": t_end, "stabilisation": "none"},
        "fluctuations": {"enabled": True, "length_x": LX_FDT, "interval": TAU_FDT,
                         "correlation_length": ell, "seed": 11},
        "output": {"progress_every_s": 0.0, "every": 10.0, "profile_times": []}})


class Recorded(CrossSectionModel):
    """A Newtonian pure-diffusion section that starts from a draw of the predicted stationary
    distribution f = 1/2 + N(0, s M_r^{-1}) (numpy's generator, not the model's noise) and
    records the species dofs of every accepted state at an impulse time, before its kick."""

    def __init__(self, cfg, comm, prefix):
        physics = functools.partial(NewtonianMixture, diffusivity=D_FDT)
        super().__init__(cfg, comm, prefix=prefix, physics=physics)
        self.samples: list[tuple[float, np.ndarray]] = []
        apply = self.fluctuations.apply

        def recording(x, j):
            self.samples.append((j * self.fluctuations.tau, x[self.fluctuations.f_dofs].copy()))
            return apply(x, j)

        self.fluctuations.apply = recording

    def set_initial_state(self, cfg, profile=None):
        h = super().set_initial_state(cfg, profile)
        Mr, P = periodic_mass(self)
        L = np.linalg.cholesky(np.linalg.inv(Mr))
        z = np.random.default_rng(2024).standard_normal(Mr.shape[0])
        self.w.x.array[self.fluctuations.f_dofs] += P @ (math.sqrt(S_FDT) * (L @ z))
        return h


def periodic_mass(m: CrossSectionModel) -> tuple[np.ndarray, np.ndarray]:
    """The species mass matrix on the periodic space, M_r = P^T M P, and P, dense."""
    Vf = m.fluctuations.Vf
    v, u = ufl.TestFunction(Vf), ufl.TrialFunction(Vf)
    dx = ufl.Measure("dx", domain=m.msh, metadata={"quadrature_degree": 8})
    M = dolfinx.fem.petsc.assemble_matrix(fem.form(ufl.inner(u, v) * dx))
    M.assemble()
    pm = PeriodicMap(Vf, m.periodic_directions())
    Mr = pm.reduce_matrix(M)
    out = (Mr.convert("dense").getDenseArray().copy(),
           pm.P.convert("dense").getDenseArray().copy())
    for obj in (M, Mr):
        obj.destroy()
    return out


def functionals(m: CrossSectionModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """c_a = int v_a g for g the indicators of the 64 cells and the Fourier modes
    cos/sin(2 pi n z / W) cos(m pi y / h) with 1.5 <= |k| <= 3.2 (they decorrelate within
    ~30-120 steps); the predicted variances s c_r^T M_r^{-1} c_r on the periodic space
    (M_r = P^T M P); and |k| of each functional (0 for the cells)."""
    v = ufl.TestFunction(m.fluctuations.Vf)
    X = ufl.SpatialCoordinate(m.msh)
    y, z = X[0], X[1]
    gs, ks = [], []
    for iy in range(4):
        for iz in range(int(W_FDT)):
            inside = ufl.And(ufl.And(ufl.gt(y, iy), ufl.lt(y, iy + 1)),
                             ufl.And(ufl.gt(z, iz), ufl.lt(z, iz + 1)))
            gs.append(ufl.conditional(inside, 1.0, 0.0))
            ks.append(0.0)
    for my in range(0, 5):
        for nz in range(0, 9):
            k = math.hypot(my * math.pi / 4.0, 2.0 * math.pi * nz / W_FDT)
            if not 1.5 <= k <= 3.2:
                continue
            arg = 2.0 * math.pi * nz * z / W_FDT
            for trig in ((ufl.cos,) if nz == 0 else (ufl.cos, ufl.sin)):
                gs.append(trig(arg) * ufl.cos(my * math.pi * y / 4.0))
                ks.append(k)
    dx = ufl.Measure("dx", domain=m.msh, metadata={"quadrature_degree": 8})
    C = np.array([fem.assemble_vector(fem.form(g * v[0] * dx)).array for g in gs])
    Mr, P = periodic_mass(m)
    Cr = C @ P
    pred = S_FDT * np.einsum("ia,ia->i", Cr, np.linalg.solve(Mr, Cr.T).T)
    return C, pred, np.array(ks)


def second_moments(m: CrossSectionModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(measured second moment about the known mean / prediction, prediction, |k|) of every
    functional of :func:`functionals` over the recorded samples. The mean is known (1/2
    everywhere: the inventory is exact), so the second moment about it is used, not the sample
    variance, whose time mean would absorb the slow modes' excursions."""
    C, pred, ks = functionals(m)
    X = np.array([a for _, a in m.samples]) @ C.T - 0.5 * C.sum(axis=1)
    return (X**2).mean(axis=0) / pred, pred, ks


def main(argv: list[str] | None = None) -> None:
    """Run, print the ratios."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=2000.0)
    args = ap.parse_args(argv)
    tic = time.perf_counter()
    res = simulate(fdt_config(args.t_end), None, comm=MPI.COMM_SELF, prefix="b_fdt_",
                   model_class=Recorded, progress=False)
    wall = time.perf_counter() - tic
    r, pred, ks = second_moments(res.model)
    c, k = r[ks == 0], r[ks > 0]
    se = math.sqrt(2.0 / max(len(res.model.samples), 1))
    print(f"t = {args.t_end:g} ({len(res.model.samples)} samples, {wall:.0f} s): cells "
          f"{c.mean():.4f} (min {c.min():.3f}, max {c.max():.3f}, n = {c.size}); modes "
          f"{k.mean():.4f} (min {k.min():.3f}, max {k.max():.3f}, n = {k.size}); cell "
          f"prediction / naive s/|K| = {pred[ks == 0].mean() / S_FDT:.4f}; clipped "
          f"{res.model.fluctuations.clipped:g}; 1/sqrt(samples/2) = {se:.3g}")


if __name__ == "__main__":
    main()
