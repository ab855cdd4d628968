"""The conservative interface sharpening of the species transport
(feseg/physics/interface_sharpening.py): the sigmoid of width eps is its equilibrium (the discrete
flux vanishes at second order in the mesh), a wider interface is compressed and a narrower one
widened, its speed is the lagged largest species speed, it keeps the inventory, and its keys are
checked."""

from __future__ import annotations

import functools
import math

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem
from helpers import BINARY

from feseg.models.section import CrossSectionModel
from feseg.params import ConfigError, load_config
from feseg.physics.mixture import NewtonianMixture
from feseg.run import simulate

EPS = 0.05


def _config(cells: int, **numerics) -> object:
    """Light fluid below heavy in a 1 x 1 free-slip box (the van Keken set-up, coarse), the
    interface at y = 0.5 with the sigmoid width EPS."""
    return load_config({
        "domain": {"kind": "cross-section", "width": 1.0, "sides": "free-slip"},
        "chute": {"h_min": 1.0},
        "mixture": {**BINARY, "initial": "light-near-base",
                    "interface_width": EPS, "perturbation": {"amplitude": 0.05, "mode": 1}},
        "numerics": {"cells": cells, "cells_z": 2, "layer_height": "fixed",
                     "stabilisation": "interface-sharpening", **numerics},
        "output": {"progress_every_s": 0.0}})


def _model(cells: int, **numerics) -> CrossSectionModel:
    physics = functools.partial(NewtonianMixture, viscosities=[1.0])
    return CrossSectionModel(_config(cells, **numerics), MPI.COMM_SELF, physics=physics,
                             prefix=f"t_sharp{cells}_")


def _flux_action(m: CrossSectionModel, width: float) -> tuple[np.ndarray, float]:
    """The sharpening term b_j = int Gamma (eps grad f - f (1 - f) n) . grad phi_j dx (Gamma = 1)
    for f the sigmoid of ``width`` about y = 1/2 (P2 interpolant), and its action on w = y."""
    V = fem.functionspace(m.msh, ("Lagrange", 2))
    f = fem.Function(V)
    f.interpolate(lambda x: 1.0 / (1.0 + np.exp(-(x[0] - 0.5) / width)))
    v = ufl.TestFunction(V)
    m.sharpening.gamma.value = 1.0
    b = fem.assemble_vector(fem.form(m.sharpening.term([f], [ufl.grad(f)], [ufl.grad(v)],
                                                       m.dx))).array.copy()
    y = fem.Function(V)
    y.interpolate(lambda x: x[0])
    return b, float(b @ y.x.array)


def test_the_sigmoid_of_width_eps_is_the_equilibrium():
    """At width eps the discrete flux is a remainder that vanishes under refinement, against the
    O(1) flux of a profile twice as wide: |b(eps)| / |b(2 eps)| measured 0.0433, 0.0117, 0.0038
    on 16, 32, 64 cells across the interface (eps = 1.6, 0.8, 0.4 node spacings at 32)."""
    ratios = []
    for cells in (16, 32):
        m = _model(cells)
        b_eq, _ = _flux_action(m, EPS)
        b_wide, _ = _flux_action(m, 2 * EPS)
        ratios.append(np.linalg.norm(b_eq) / np.linalg.norm(b_wide))
    assert ratios[1] < 0.02, ratios
    assert ratios[0] / ratios[1] > 3.0, ratios


@pytest.mark.parametrize("factor, sign", [(2.0, -1.0), (0.5, 1.0)])
def test_a_wrong_width_is_driven_back_to_eps(factor, sign):
    """With the residual R = M f_t + b, d/dt int y f = -b(y). For a rising sigmoid of width w the
    flux along +y is -Gamma (eps f' - f (1 - f)) = Gamma f (1 - f) (1 - eps / w): up the
    gradient (compressive) for w = 2 eps, down it for w = eps / 2. With f (1 - f) = w f',
    b(y) = int (eps f' - f (1 - f)) dA = (eps - w) (f(1) - f(0)) on the unit box: its sign
    and value (measured to 8e-5 and 9e-5 relative on 32 cells; n carries the regularisation
    delta)."""
    m = _model(32)
    _, action = _flux_action(m, factor * EPS)
    w = factor * EPS
    s0, s1 = (1.0 / (1.0 + math.exp(0.5 / w)), 1.0 / (1.0 + math.exp(-0.5 / w)))
    exact = (EPS - w) * (s1 - s0)
    assert math.copysign(1.0, action) == sign
    assert action == pytest.approx(exact, rel=5e-4)


def test_speed_is_the_lagged_largest_species_speed():
    """Gamma = numerics.sharpening_speed x max |u_plane| of the accepted state: 0 at rest, and
    1.5 x 0.2 for u_z = 0.2 everywhere (the Newtonian species move with the mixture)."""
    m = _model(8, sharpening_speed=1.5)
    x = np.zeros_like(m.w.x.array)
    m.sharpening.update(x)
    assert m.sharpening.gamma.value == 0.0
    _, dofs_z = m.W.sub(0).sub(2).collapse()
    x[np.asarray(dofs_z)] = 0.2
    m.sharpening.update(x)
    assert m.sharpening.gamma.value == pytest.approx(0.3, rel=1e-12)


def _short_run(comm: MPI.Comm, prefix: str):
    """Rayleigh-Taylor from rest on 8 x 8 to t = 2 with the sharpening on."""
    cfg = _config(8)
    cfg = load_config({**cfg.sections, "numerics": {**cfg.sections["numerics"], "cells_z": 8,
                                                    "t_end": 2.0, "dt": 0.01}})
    phys = functools.partial(NewtonianMixture, viscosities=[1.0])
    return simulate(cfg, None, comm=comm, progress=False, prefix=prefix,
                    model_class=functools.partial(CrossSectionModel, physics=phys))


def test_a_short_run_keeps_the_inventory():
    """The inventory of the light fluid is kept to round-off (the flux is a divergence with zero
    normal component), and the speed has been switched on by the flow."""
    res = _short_run(MPI.COMM_SELF, "t_sharp_run_")
    m0 = res.rows[0]["mean_f_light"]
    assert res.rows[-1]["t"] == pytest.approx(2.0)
    assert max(abs(r["mean_f_light"] - m0) for r in res.rows) < 1e-12
    assert res.model.sharpening.gamma.value > 0.0


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares 2 ranks with 1")
def test_two_ranks_give_the_serial_run():
    """The same short run on COMM_WORLD and on one rank: the same steps, v_rms, y_com and f
    range, and the same speed Gamma (a max over both ranks' cells)."""
    world = MPI.COMM_WORLD
    ref = _short_run(MPI.COMM_SELF, "t_sharp_ser_") if world.rank == 0 else None
    par = _short_run(world, "t_sharp_par_")
    gam = par.model.sharpening.gamma.value
    if world.rank == 0:
        assert len(par.rows) == len(ref.rows)
        for a, b in zip(ref.rows, par.rows, strict=True):
            for key in ("steps", "v_rms_plane", "ycom_light", "f_min", "f_max"):
                assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-14), (a["t"], key)
        assert gam == pytest.approx(ref.model.sharpening.gamma.value, rel=1e-8)


@pytest.mark.parametrize("over, key", [({"interface_width": 0.0}, "mixture.interface_width"),
                                       ({"sharpening_speed": 0.0},
                                        "numerics.sharpening_speed")])
def test_bad_sharpening_input_names_the_key(over, key):
    sec = _config(4).sections
    mix, nu = dict(sec["mixture"]), dict(sec["numerics"])
    if "interface_width" in over:
        mix["interface_width"] = over["interface_width"]
    else:
        nu["sharpening_speed"] = over["sharpening_speed"]
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config({**sec, "mixture": mix, "numerics": nu})
