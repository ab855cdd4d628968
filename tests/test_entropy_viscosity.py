"""The entropy viscosity of the species transport (feseg/physics/entropy_viscosity.py) on a small
cross-section: zero without history and for a uniform composition at rest in time, capped by
the first-order viscosity c_max h |a| everywhere, and concentrated at a front."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem
from helpers import BINARY

from feseg.models.section import CrossSectionModel
from feseg.params import load_config
from feseg.physics.entropy_viscosity import C_MAX_Q1


@pytest.fixture(scope="module")
def model():
    """A 6 x 5 light-near-base section (2 d interface) with the Bagnold flow."""
    cfg = load_config({
        "domain": {"kind": "cross-section", "width": 20.0},
        "mixture": {**BINARY, "initial": "light-near-base",
                    "interface_width": 2.0, "initial_velocity": "bagnold",
                    "perturbation": {"amplitude": 1.0, "mode": 1}},
        "rheology": {"pressure_min": 0.5},
        "numerics": {"cells": 6, "cells_z": 5, "stabilisation": "entropy-viscosity"},
        "output": {"progress_every_s": 0.0}})
    m = CrossSectionModel(cfg, MPI.COMM_SELF, prefix="t_ev_")
    m.set_initial_state(cfg)
    return m


def _cap(m) -> np.ndarray:
    """c_max h_K max_K |a| per cell, from the same expression the viscosity uses."""
    return m.ev.c_max * m.ev._eval(0).max(axis=(1, 2))


def test_no_history_no_viscosity(model):
    """Before the second accepted state there is no entropy residual: nu = 0."""
    model.ev.update(model.w.x.array, None, None)
    assert np.all(model.ev.nu.x.array == 0.0)


def test_uniform_composition_has_no_viscosity(model):
    """f = 1/2 everywhere and unchanged in time: E = 0 and R_E = 0, so nu = 0."""
    x = model.w.x.array.copy()
    x[model.idx_f] = 0.5
    model.ev.update(x, x, 1.0)
    assert np.abs(model.ev.nu.x.array).max() < 1e-14


def test_viscosity_is_capped_and_sits_at_the_front(model):
    """A sharp moving front (the interface shifted by 1 d in one unit of time): nu <= c_max h
    |a| in every cell, reaches half the cap or more, and is 10x larger on the front than
    below it."""
    from feseg.models import initial

    cfg, h = model.cfg, model.h
    x_n = model.w.x.array.copy()
    V, dofs = model.W.sub(2).collapse()
    X = V.tabulate_dof_coordinates()
    eta = initial.interface_displacement(cfg, X[:, 1])
    x_m = x_n.copy()  # the same interface 1 d higher
    x_m[np.asarray(dofs).reshape(-1)] = initial.concentrations(
        cfg, np.clip(X[:, 0] - eta - 1.0, 0.0, h), h)[0]
    model.ev.update(x_n, x_m, 1.0)
    nu = model.ev.nu.x.array
    cap = np.empty_like(nu)
    cap[model.ev._dofs] = _cap(model)  # cell order -> DG0 dof order
    assert np.all(nu <= cap * (1 + 1e-12))
    assert nu.max() > 0.5 * cap.max()
    # the front (interface at y ~ h/2 +- eta) against the cells far from it
    yc = model.ev.V0.tabulate_dof_coordinates()[:, 0]
    front = np.abs(yc - 0.5 * h) < 0.2 * h
    base = yc < 0.25 * h  # below the front (the lid row has viscosity too: there the
    # segregation velocity, gdot / (mu P) with P -> its floor, is large)
    assert nu[front].max() > 10 * max(nu[base].max(), 1e-30)
    assert model.ev.c_max == pytest.approx(C_MAX_Q1 / 2)


def test_residual_has_the_viscous_term(model):
    """The species residual carries int nu grad f . grad w: a constant nu changes it by
    exactly nu times the stiffness action on f."""
    form = fem.form(model.F)
    model.ev.nu.x.array[:] = 0.0
    b0 = fem.assemble_vector(form).array.copy()
    model.ev.nu.x.array[:] = 0.3
    b1 = fem.assemble_vector(form).array.copy()
    w_f = ufl.TestFunctions(model.W)[2]
    fu = ufl.split(model.w)[2]
    K = fem.assemble_vector(fem.form(0.3 * ufl.inner(ufl.grad(fu[0]), ufl.grad(w_f[0]))
                                     * model.dx)).array
    assert np.allclose(b1 - b0, K, atol=1e-10 * max(np.abs(K).max(), 1.0))
    assert np.abs(K).max() > 0
    model.ev.nu.x.array[:] = 0.0
