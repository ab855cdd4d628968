"""The grains' stochastic species flux (feseg/physics/fluctuations.py): the hash's and the Brownian
refinement's statistics, zero mean, conservation and bounds, reproducibility (two ranks = one
rank, resume = uninterrupted) and the keys. Fluctuation-dissipation:
tests/test_fluctuation_dissipation.py."""

from __future__ import annotations

import math
from types import SimpleNamespace

from mpi4py import MPI

import numpy as np
import pytest
from helpers import BINARY

from feseg.models.section import CrossSectionModel
from feseg.params import ConfigError, load_config
from feseg.physics.fluctuations import (
    Fluctuations,
    brownian_increment,
    gaussian_hash,
    interval_level,
)
from feseg.run import simulate


def test_gaussian_hash_is_standard_normal_and_keyed():
    """Mean 0, variance 1, no correlation between neighbouring counters; the same numbers for
    the same key, others for another seed or event."""
    c = np.arange(200_000)
    z = gaussian_hash(3, 7, c)
    assert abs(z.mean()) < 4.0 / math.sqrt(c.size)
    assert z.var() == pytest.approx(1.0, abs=4.0 * math.sqrt(2.0 / c.size))
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 4.0 / math.sqrt(c.size)
    kurt = np.mean(z**4)
    assert kurt == pytest.approx(3.0, abs=0.1)
    assert np.array_equal(z[1000:2000], gaussian_hash(3, 7, c[1000:2000]))
    assert abs(np.corrcoef(z, gaussian_hash(4, 7, c))[0, 1]) < 0.02
    assert abs(np.corrcoef(z, gaussian_hash(3, 8, c))[0, 1]) < 0.02


def test_brownian_increments_refine_one_path():
    """Levy's construction: at every level the increments are N(0, 1) (normalised by sqrt(tau))
    and independent of their sibling, and two halves sum to their parent's increment, so a run
    at tau / 2 resolves the same Brownian path as one at tau."""
    c = np.arange(50_000)
    for level, m in ((0, 3), (5, 21), (7, 100)):
        parent = brownian_increment(9, m, level, c)
        a = brownian_increment(9, 2 * m, level + 1, c)
        b = brownian_increment(9, 2 * m + 1, level + 1, c)
        assert np.allclose(np.sqrt(0.5) * (a + b), parent, rtol=0, atol=1e-12)
        for z in (a, b):
            assert z.var() == pytest.approx(1.0, abs=4.0 * math.sqrt(2.0 / c.size))
        assert abs(np.corrcoef(a, b)[0, 1]) < 4.0 / math.sqrt(c.size)
    assert interval_level(2.0) == 5 and interval_level(64.0) == 0
    with pytest.raises(ValueError):
        interval_level(0.1)


def _granular_config(initial: str, t_end: float, seed: int, enabled: bool = True,
                     **numerics) -> object:
    """A small flowing granular section (8 x 8 d, 1 d cells, Bagnold start)."""
    return load_config({
        "domain": {"kind": "cross-section", "width": 8.0},
        "chute": {"h_min": 8.0},
        "mixture": {**BINARY, "initial": initial,
                    "initial_velocity": "bagnold"},
        "rheology": {"pressure_min": 0.5},
        "numerics": {"cells": 8, "cells_z": 8, "t_end": t_end, "bounds_tolerance": 5e-3,
                     "jacobian_lag": 10, "jacobian_lag_persists": True, "snes_rtol": 1e-6,
                     **numerics},
        "fluctuations": {"enabled": enabled, "seed": seed, "length_x": 4.0},
        "output": {"progress_every_s": 0.0, "every": 2.0, "checkpoint_every": 3.0,
                   "checkpoint_wall_s": 0.0, "xdmf_every": 100.0,
                   "profile_times": [10.0]}})


def _projector(masses: np.ndarray, N: int) -> Fluctuations:
    """A Fluctuations object with only what its bounds projection needs (lumped masses)."""
    fl = object.__new__(Fluctuations)
    fl.N, fl.comm, fl.model = N, MPI.COMM_SELF, SimpleNamespace(h=1.0)
    fl._m_ref, fl._m_h, fl._n_owned_nodes = np.asarray(masses, float), 1.0, len(masses)
    fl.clipped = fl.lost = 0.0
    return fl


@pytest.mark.parametrize("N", [2, 3])
def test_projection_conserves_and_keeps_the_simplex(N):
    """A kick that takes species out of [0, 1] next to pure and absent nodes: after the
    projection every node is on the simplex within its bounds, every species' inventory is the
    kicked one to round-off, an absent species stays absent, and the clipped part is
    counted (nothing lost)."""
    rng = np.random.default_rng(4)
    n = 40
    before = rng.dirichlet(np.ones(N), size=n)
    before[:5] = np.eye(N)[0]  # pure nodes of species 0
    before[5:10, -1] = 0.0  # species N-1 absent there
    before[5:10] /= before[5:10].sum(axis=1, keepdims=True)
    kick = rng.normal(0.0, 0.08, size=(n, N))
    kick -= kick.mean(axis=1, keepdims=True)  # sum_i df_i = 0 at every node
    kick[:10] *= 0.3  # the kick is small but nonzero near the pure and absent nodes
    after = before + kick
    m = rng.uniform(0.5, 1.5, n)
    fl = _projector(m, N)
    out = fl._project(before[:, :-1], after[:, :-1])
    full = np.column_stack([out, 1.0 - out.sum(axis=1)])
    assert np.all(full >= -1e-14) and np.all(full <= 1 + 1e-14)
    assert np.allclose(m @ full, m @ after, rtol=0, atol=1e-12)
    assert fl.clipped > 0.0 and fl.lost == 0.0
    if N == 3:
        absent = (before[:, -1] == 0.0) & (full[:, -1] > 1e-14)
        assert not np.any(absent & (after[:, -1] <= 0.0))


def test_noise_has_zero_mean():
    """An ensemble of noisy well-mixed flowing sections has the noise-free run's y_com within
    three standard errors, while each member differs from it by more than round-off."""
    ref = simulate(_granular_config("mixed", 10.0, 0, enabled=False), None,
                   comm=MPI.COMM_SELF, prefix="t_fl_ref_").rows[-1]["ycom_light"]
    vals = [simulate(_granular_config("mixed", 10.0, s), None, comm=MPI.COMM_SELF,
                     prefix="t_fl_ens_").rows[-1]["ycom_light"] for s in range(4)]
    dev = np.array(vals) - ref
    se = dev.std(ddof=1) / math.sqrt(dev.size)
    print("zero mean: deviations", dev, "standard error", se)
    assert np.all(np.abs(dev) > 1e-6)
    assert abs(dev.mean()) < 3.0 * se


class _Checked(CrossSectionModel):
    """The section, checking every kick after its projection: inside [min(0, f), max(1, f)]
    for both species, and conservative."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        apply = self.fluctuations.apply
        self.kick_violation = self.kick_inventory = 0.0

        def checked(x, j):
            df = apply(x, j)
            fb = x[self.fluctuations.f_dofs]
            fa = fb + df
            lo, hi = np.minimum(fb, 0.0), np.maximum(fb, 1.0)
            self.kick_violation = max(self.kick_violation, float(np.max(lo - fa)),
                                      float(np.max(fa - hi)))
            m = self.fluctuations._m_ref
            self.kick_inventory = max(self.kick_inventory, abs(float(m @ df)))
            return df

        self.fluctuations.apply = checked


def test_light_near_base_conserves_and_stays_in_bounds(outdir):
    """A layered start (the overshoot case: pure layers next to a sharp interface): every kick
    stays inside the bounds after its projection and keeps the inventory to round-off, the
    projection does act (clipped > 0, nothing lost), the run conserves every species; and a
    run resumed from a checkpoint between two kicks gives the uninterrupted one."""
    cfg = _granular_config("light-near-base", 12.0, 3)
    full = simulate(cfg, outdir / "full", comm=MPI.COMM_SELF, prefix="t_fl_lnb_",
                    model_class=_Checked)
    fl = full.model.fluctuations
    assert full.model.kick_violation <= 1e-13
    assert full.model.kick_inventory < 1e-12
    assert fl.clipped > 0.0 and fl.lost == 0.0
    mean = np.array([r["mean_f_light"] for r in full.rows])
    assert np.max(np.abs(mean - 0.5)) < 1e-11
    assert fl.impulses == 6
    assert full.rows[-1]["amp_light_1"] > 1e-7  # the noise seeds the cross-slope modes
    steps_at_4 = next(r["steps"] for r in full.rows if r["t"] >= 4.0)
    part = simulate(cfg, outdir / "part", comm=MPI.COMM_SELF, prefix="t_fl_lnb_",
                    stop_after_steps=int(steps_at_4))
    assert 4.0 - 1e-9 <= part.t < 6.0  # its last checkpoint: the first step past t = 3
    res = simulate(cfg, outdir / "part", comm=MPI.COMM_SELF, prefix="t_fl_lnb_", resume=True)
    # the same draws after the restart; the chord method's Jacobian starts fresh there, so the
    # Newton iterates (converged to snes_rtol = 1e-6) differ below that tolerance
    a, b = full.rows[-1], res.rows[-1]
    assert b["steps"] == a["steps"]
    for key in ("ycom_light", "amp_light_1", "v_rms_plane", "f_min"):
        assert b[key] == pytest.approx(a[key], rel=1e-7, abs=1e-12), key


def test_box_takes_the_3d_noise():
    """The box resolves x: its noise is the 3D form (no L_x), it keeps the inventory, and it
    drives the oblique (k_x != 0) modes as well as the rolls."""
    cfg = load_config({
        "domain": {"kind": "box", "length": 8.0, "width": 8.0},
        "chute": {"h_min": 8.0},
        "mixture": {**BINARY, "initial": "light-near-base",
                    "initial_velocity": "bagnold", "interface_width": 2.0},
        "rheology": {"pressure_min": 0.5},
        "numerics": {"cells": 4, "cells_z": 4, "cells_x": 2, "t_end": 4.0,
                     "quadrature_degree": 4, "jacobian_lag": 10, "jacobian_lag_persists": True,
                     "snes_rtol": 1e-6, "bounds_tolerance": 2e-2},
        "fluctuations": {"enabled": True, "seed": 2, "length_x": 1000.0},
        "output": {"progress_every_s": 0.0, "every": 2.0, "profile_times": [],
                   "xdmf_every": 1e9, "checkpoint_every": 1e9}})
    res = simulate(cfg, None, comm=MPI.COMM_SELF, prefix="t_fl_box_")
    fl = res.model.fluctuations
    assert fl.length_x == 1.0 and fl.gdim == 3 and fl.impulses == 2
    mean = np.array([r["mean_f_light"] for r in res.rows])
    assert np.max(np.abs(mean - 0.5)) < 1e-11
    last = res.rows[-1]
    assert last["ke_kx_nonzero"] > 0.0 and last["ke_kx0"] > 0.0
    # the step control judges the species error by its x-mean along each downslope line: of
    # g(y, z) + cos(2 pi x / L) k(y, z) it keeps g (the lumped Q2 weights integrate the
    # period's cosine exactly on the 2 x-cells)
    m = res.model
    X = fl.Vf.tabulate_dof_coordinates()
    g, k = X[:, 1] * (X[:, 2] - 2.0), 1.0 + X[:, 1]
    e = np.repeat(g + np.cos(2.0 * np.pi * X[:, 0] / 8.0) * k, fl.Vf.dofmap.index_map_bs)
    assert np.abs(np.cos(2.0 * np.pi * X[:, 0] / 8.0) * k).max() > 1.0  # a real x-varying part
    view = m.controlled_species_error(e)
    assert np.abs(view - np.repeat(g, fl.Vf.dofmap.index_map_bs)).max() < 1e-12


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="needs 2 ranks (the MPI pass)")
def test_two_ranks_give_the_serial_noisy_run():
    """The noise is drawn by original cell index: 2 ranks give the serial run to 1e-8."""
    world = MPI.COMM_WORLD
    cfg = _granular_config("light-near-base", 8.0, 5)
    ref = simulate(cfg, None, comm=MPI.COMM_SELF, prefix="t_fl_ser_") if world.rank == 0 \
        else None
    par = simulate(cfg, None, comm=world, prefix="t_fl_par_")
    if world.rank == 0:
        assert len(par.rows) == len(ref.rows)
        for a, b in zip(ref.rows, par.rows, strict=True):
            for key in ("steps", "v_rms_plane", "ycom_light", "amp_light_1", "f_min"):
                assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-14), (a["t"], key)
        assert par.model.fluctuations.clipped == pytest.approx(
            ref.model.fluctuations.clipped, rel=1e-8, abs=1e-14)


@pytest.mark.parametrize("over, key", [
    ({"fluctuations": {"enabled": True}}, "fluctuations.enabled"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"interval": 0.0}},
     "fluctuations.interval"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"interval": 3.0}},
     "fluctuations.interval"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"length_x": -1.0}},
     "fluctuations.length_x"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"correlation_length": 50.0}},
     "fluctuations.correlation_length"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"species_error": "x"}},
     "fluctuations.species_error"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"seed": 1.5}},
     "fluctuations.seed"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"enabled": True},
      "numerics": {"t_start": 1.0}}, "numerics.t_start"),
    ({"domain": {"kind": "cross-section"}, "fluctuations": {"enabled": True},
      "numerics": {"plane_rtol": 1e-3}}, "numerics.plane_rtol")])
def test_bad_fluctuation_input_names_the_key(binary, over, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config({**binary, **over})



def test_the_steps_to_a_kick_are_even_or_land_directly():
    """fluctuations.landing: "even" makes the ceil(gap / dt) steps left to the next kick equal
    (so no sliver of a step restarts the controller's growth), "direct" cuts the last one; a
    kick at or after t_end is the stepper's business."""
    fake = SimpleNamespace(tau=2.0, landing="even")
    fake.next_time = lambda t: Fluctuations.next_time(fake, t)

    def step(t: float, dt: float) -> float:
        return Fluctuations.landing_step(fake, t, dt, 20.0)

    assert step(8.0, 1.869) == pytest.approx(1.0)  # two steps of 1, not 1.869 + 0.131
    assert step(8.0, 0.9) == pytest.approx(2.0 / 3.0)
    assert step(8.0, 2.5) == pytest.approx(2.0)  # cut to the kick
    assert step(8.0, 1.9995) == pytest.approx(2.0)  # stretched by < 1e-3 dt
    assert step(19.0, 3.0) == 3.0  # the next kick is t_end's
    fake.landing = "direct"
    assert step(8.0, 1.869) == 1.869
    assert step(9.869, 1.869) == pytest.approx(0.131)
