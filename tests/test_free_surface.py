"""The free surface (``domain.surface = "free"``, :mod:`feseg.physics.free_surface`): the
z-invariant free-surface section is the column, a surface mode on a Stokes layer relaxes at the
analytic rate at (better than) second order in the mesh, the species inventory and the mean
height are kept to round-off through an overturn, the frames are written on the true geometry,
and 2 ranks give the serial run."""

import functools
import math

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem
from test_cross_section import _case

from feseg.models.section import CrossSectionModel
from feseg.params import ConfigError, load_config
from feseg.physics.mixture import NewtonianMixture
from feseg.reference.surface_waves import deep_layer_rate, relaxation_rate
from feseg.run import simulate


def test_z_invariant_free_section_is_the_column():
    """The column *is* a free-surface model: over t = 0..25 from rest on 12 cells in y, h,
    v_avg and y_com of the free-surface section agree with the column to 1e-4 relative
    (measured 3.6e-6, 1.8e-6, 4.7e-8: closer than the lid's, whose u_y = 0 and pressure gauge
    differ from the column's P = 0 at y = h), and the surface stays flat (|eta| < 1e-12)."""
    col = simulate(load_config(_case("column")), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="fs_zinv_col_")
    cfg = _case()
    cfg["domain"]["surface"] = "free"
    sec = simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="fs_zinv_sec_")
    assert len(sec.rows) == len(col.rows)
    for a, b in zip(col.rows, sec.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "ycom_heavy"):
            assert b[key] == pytest.approx(a[key], rel=1e-4, abs=1e-12), (a["t"], key)
        assert b["relief_max"] < 1e-12
    m = sec.model
    assert np.abs(m.w.x.array[m.idx_eta]).max() < 1e-12


# a Stokes layer: depth 1, wavelength 2, g = mu = 1e5 (the Reynolds number of the relaxation
# rho gamma H^2 / mu is 5e-6), relief 1e-3 (linear)
WAVE = {"depth": 1.0, "wavelength": 2.0, "g": 1.0e5, "mu": 1.0e5, "amplitude": 1.0e-3}
RHO = 6.0 / math.pi  # the density of grains of unit mass ratio in feseg's units


class _RelaxingSurface(CrossSectionModel):
    """A Newtonian layer at rest, hydrostatic, under the surface eta = A cos(k z)."""

    def set_initial_state(self, cfg, profile=None):
        h = super().set_initial_state(cfg, profile)
        arr, k = self.w.x.array, 2 * math.pi / WAVE["wavelength"]
        arr[self.idx_u] = 0.0
        for sub, fn in ((self.i_eta, lambda x: WAVE["amplitude"] * np.cos(k * x[self.iz])),
                        (1, lambda x: RHO * WAVE["g"] * (h - x[self.iy]))):
            V, dofs = self.W.sub(sub).collapse()
            f = fem.Function(V)
            f.interpolate(fn)
            arr[dofs] = f.x.array
        self.w.x.scatter_forward()
        return h


def _relaxation(cells: int, gamma: float, tension: float = 0.0, grad_div: float = 0.0,
                with_model: bool = False):
    """The decay rate of relief_1 on cells x cells Q2 cells over t = 1/gamma .. 4/gamma (a
    log-linear fit; dt at most 0.05 / gamma, so the BDF2 error is below the mesh's), with a
    surface tension ``tension`` and a grad-div coefficient ``grad_div`` (and the model)."""
    t_end = 4.0 / gamma
    cfg = load_config({
        "domain": {"kind": "cross-section", "width": WAVE["wavelength"], "surface": "free",
                   "surface_tension": tension},
        "chute": {"h_min": WAVE["depth"]},
        "mixture": {"names": ["fluid"], "density_ratios": [1.0], "composition": [1.0]},
        "numerics": {"cells": cells, "cells_z": cells, "layer_height": "fixed",
                     "t_end": t_end, "dt": 1e-3 / gamma, "dt_max": 0.05 / gamma,
                     "v_rtol": 1e-5, "f_atol": 1e-5, "plane_rtol": 0.0,
                     "grad_div": grad_div},
        "output": {"every": t_end / 20, "profile_times": [], "xdmf_every": 1e9,
                   "checkpoint_every": 1e9, "progress_every_s": 0.0}})
    phys = functools.partial(NewtonianMixture, viscosities=[WAVE["mu"]],
                             gravity=(0.0, -WAVE["g"], 0.0))
    res = simulate(cfg, None, comm=MPI.COMM_SELF, progress=False,
                   model_class=functools.partial(_RelaxingSurface, physics=phys),
                   prefix=f"fs_wave{cells}_")
    t = np.array([r["t"] for r in res.rows])
    a = np.array([r["relief_1"] for r in res.rows])
    keep = t >= 0.25 * t_end
    rate = float(-np.polyfit(t[keep], np.log(a[keep]), 1)[0])
    return (rate, res.model) if with_model else rate


def _divergence_ratio(m) -> float:
    """|div u|_L2 / |grad u|_L2 of the model's state, on the true geometry."""
    from feseg.models.section import VELOCITY_AXES
    from feseg.physics.kinematics import velocity_gradient

    geo = m.surface_map(m.w)
    L = velocity_gradient(ufl.split(m.w)[0], m.MESH_AXES, VELOCITY_AXES,
                          grad=geo.grad(ufl.split(m.w)[0]))
    div2, grad2 = (fem.assemble_scalar(fem.form(e * geo.dx))
                   for e in (ufl.tr(L) ** 2, ufl.inner(L, L)))
    return math.sqrt(div2 / grad2)


def test_a_surface_mode_relaxes_at_the_stokes_rate():
    """kH = pi: gamma = 0.27549 (:func:`feseg.reference.surface_waves.relaxation_rate`; its
    deep-layer limit rho g / (2 mu k) is 0.30396). On 4^2 and 8^2 Q2 cells the measured rate is
    off by -1.74e-2 and -4.2e-4 (16^2: 3.9e-5): faster than second order, the error below
    1e-3 on 8^2."""
    k = 2 * math.pi / WAVE["wavelength"]
    gamma = relaxation_rate(k, WAVE["depth"], RHO, WAVE["g"], WAVE["mu"])
    assert gamma < deep_layer_rate(k, RHO, WAVE["g"], WAVE["mu"])  # the base slows it
    err = [abs(_relaxation(n, gamma) / gamma - 1.0) for n in (4, 8)]
    assert err[1] < 1e-3
    assert err[0] / err[1] > 16.0  # faster than second order (measured 41)


def test_a_surface_tension_stiffens_the_relaxation_as_laplace_says():
    """domain.surface_tension = gamma_s adds the weak Laplace traction int gamma_s div_Gamma w
    dGamma: a mode's normal-stress balance is then rho g + gamma_s k^2 instead of rho g, so
    the Stokes rate is :func:`relaxation_rate` with g + gamma_s k^2 / rho. With gamma_s = 5e4
    (gamma_s k^2 = 2.6 rho g) it rises from 0.2755 to 0.98731, and the run is off by 7.7e-3 and
    1.2e-3 on 4^2 and 8^2 cells."""
    k = 2 * math.pi / WAVE["wavelength"]
    tension = 5.0e4
    g_eff = WAVE["g"] + tension * k**2 / RHO
    gamma = relaxation_rate(k, WAVE["depth"], RHO, g_eff, WAVE["mu"])
    assert gamma > 3.0 * relaxation_rate(k, WAVE["depth"], RHO, WAVE["g"], WAVE["mu"])
    err = [abs(_relaxation(n, gamma, tension) / gamma - 1.0) for n in (4, 8)]
    # (the faster relaxation has fewer steps per e-folding under the same dt_max rule, and
    # the 8^2 error, 1.2e-3, is the test without tension's 4.2e-4 plus that time error)
    assert err[1] < 2e-3 and err[0] / err[1] > 4.0


def test_grad_div_is_consistent_and_cuts_the_pointwise_divergence():
    """numerics.grad_div = gamma adds gamma int div(u) div(w) dx, zero for the exact flow: with
    gamma = 10 mu the Stokes relaxation rate still converges to the analytic one (off by
    -2.6e-2 and -8.2e-4 on 4^2 and 8^2 cells, against -1.7e-2 and +3.8e-4 without), while the
    Taylor-Hood velocity's pointwise divergence (zero only against the Q1 pressures) drops:
    |div u| / |grad u| on 8^2 from 1.77e-2 to 1.29e-2 (4^2: 0.29 to 0.098). At gamma = 100 mu
    the 8^2 rate is off by -7.8e-3: the term is for a skin whose viscosity is far below gamma
    (docs/model-2d.md, *Free surface*)."""
    k = 2 * math.pi / WAVE["wavelength"]
    gamma = relaxation_rate(k, WAVE["depth"], RHO, WAVE["g"], WAVE["mu"])
    gd = 10.0 * WAVE["mu"]
    err4 = abs(_relaxation(4, gamma, grad_div=gd) / gamma - 1.0)
    rate8, m8 = _relaxation(8, gamma, grad_div=gd, with_model=True)
    err8 = abs(rate8 / gamma - 1.0)
    assert err8 < 1e-3 and err4 / err8 > 16.0  # consistent: faster than second order
    _, m0 = _relaxation(8, gamma, with_model=True)
    assert _divergence_ratio(m8) < 0.8 * _divergence_ratio(m0)
    with pytest.raises(ConfigError) as e:
        load_config({**_case(), "domain": {"kind": "column"}, "numerics": {"grad_div": 1.0}})
    assert e.value.key == "numerics.grad_div"


def _overturn(comm, prefix: str, t_end: float, **over):
    cfg = _case(numerics__cells=8, numerics__cells_z=10, numerics__t_end=t_end,
                output__every=10.0, **over)
    cfg["domain"]["surface"] = "free"
    cfg["mixture"]["initial"] = "light-near-base"
    cfg["mixture"]["interface_width"] = 2.0
    cfg["mixture"]["perturbation"] = {"amplitude": 0.5, "mode": 1}
    return simulate(load_config(cfg), None, comm=comm, progress=False, prefix=prefix)


def test_an_overturning_free_surface_keeps_the_inventory_and_the_mean_height():
    """A light-near-base start (p_min at the column's 1e-3): the surface rises over the
    light plume (relief_1 > 0.02 d by t = 60), and at the last step the species' inventory
    int f J dX / (h W) is the initial one to 1e-12 and the mean relief is zero to 1e-12. With
    a surface diffusion (0.05), so that every term of the kinematic form K is in the
    species' flux through the discrete surface, -K(f_i w_i), whose total is the multiplier's,
    zero (without it the same holds, measured; the rows between steps are interpolated: the
    inventory of an interpolated (f, eta) is not exact, 1e-7 there)."""
    res = _overturn(MPI.COMM_SELF, "fs_ovt_", 60.0, numerics__surface_diffusion=0.05)
    m, last = res.model, res.rows[-1]
    assert last["t"] == 60.0
    assert last["relief_1"] > 0.02 and last["ke_plane"] > res.rows[1]["ke_plane"]
    assert last["mean_f_light"] == pytest.approx(res.rows[0]["mean_f_light"], rel=1e-12)
    mean_eta = fem.assemble_scalar(fem.form(ufl.split(m.w)[m.i_eta] * m.ds_top)) / m.width
    assert abs(mean_eta) < 1e-12


def test_the_frames_are_on_the_true_geometry(tmp_path):
    """The last XDMF frame's surface nodes sit at y = h + eta (ParaView's Y is y), the
    snapshot carries eta on the true geometry, and ``feseg plot`` draws surface_relief.png."""
    import h5py

    from feseg.io.plotting import plot_run

    cfg = _case(numerics__cells=4, numerics__cells_z=4, numerics__t_end=20.0,
                output__xdmf_every=20.0, output__profile_times=[20.0])
    cfg["domain"]["surface"] = "free"
    cfg["mixture"]["initial"] = "light-near-base"
    cfg["mixture"]["interface_width"] = 2.0
    cfg["mixture"]["perturbation"] = {"amplitude": 0.5, "mode": 1}
    res = simulate(load_config(cfg), tmp_path, comm=MPI.COMM_SELF, progress=False,
                   prefix="fs_xdmf_")
    m = res.model
    with h5py.File(tmp_path / "fields.h5", "r") as fh:
        last = sorted(fh["Mesh"], key=lambda s: int(s.split("_")[1]))[-1]
        xy = fh[f"Mesh/{last}/geometry"][:]
    m.w_tmp.x.array[:] = m.w.x.array
    eta = m.relief_at_q1_nodes()
    X = m.V1.tabulate_dof_coordinates()
    top = np.isclose(X[:, 0], m.h)
    y_true = m.h + eta[top]
    written = xy[np.isclose(xy[:, 1], m.h, atol=0.5), :]  # (z, y) rows of the surface nodes
    assert np.abs(eta[top]).max() > 1e-3
    order_w, order_t = np.argsort(written[:, 0]), np.argsort(X[top, 1])
    np.testing.assert_allclose(written[order_w, 0], X[top, 1][order_t], atol=1e-12)
    np.testing.assert_allclose(written[order_w, 1], y_true[order_t], atol=1e-10)
    with h5py.File(tmp_path / "profiles.h5", "r") as fh:
        snap = fh["snapshots/000"]
        top_s = np.isclose(snap["eta"][:] + m.h, snap["y"][:], atol=1e-10)
        assert top_s.sum() == top.sum()  # the surface nodes at y = h + eta
    assert (tmp_path / "surface_relief.png") in plot_run(tmp_path)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares 2 ranks with 1")
def test_two_ranks_give_the_serial_free_surface_run():
    world = MPI.COMM_WORLD
    ref = _overturn(MPI.COMM_SELF, "fs_ser_", 30.0).rows if world.rank == 0 else None
    par = _overturn(world, "fs_par_", 30.0).rows
    if world.rank == 0:
        assert len(par) == len(ref)
        for a, b in zip(ref, par, strict=True):
            for key in ("h", "v_avg", "ycom_light", "ke_plane", "relief_1", "relief_max"):
                assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-14), (a["t"], key)


@pytest.mark.parametrize("over,message", [
    ({"domain": {"kind": "column", "surface": "free"}}, "cross-section"),
    ({"domain": {"kind": "cross-section", "surface": "wavy"}}, "lid, free"),
    ({"domain": {"kind": "cross-section", "surface": "free", "sides": "friction"}},
     "friction"),
    ({"domain": {"kind": "cross-section", "surface": "free"},
      "numerics": {"stabilisation": "entropy-viscosity"}}, "stabilisation"),
    ({"domain": {"kind": "cross-section", "surface": "free"},
      "numerics": {"linear_solver": "schur-lu"}}, "direct"),
])
def test_bad_surface_input_names_the_key(over, message):
    """A free surface refuses what it does not take, naming domain.surface and why."""
    cfg = _case()
    for sec, vals in over.items():
        cfg[sec].update(vals)
    with pytest.raises(ConfigError) as e:
        load_config(cfg)
    assert e.value.key == "domain.surface" and message in str(e.value)


@pytest.mark.parametrize("key", ["domain.surface_tension", "numerics.surface_diffusion"])
def test_surface_keys_on_the_lid_name_themselves(key):
    """A surface tension or diffusion on the flat lid is an error naming its own key."""
    cfg = _case()
    sec, name = key.split(".")
    cfg[sec][name] = 0.3
    with pytest.raises(ConfigError) as e:
        load_config(cfg)
    assert e.value.key == key and "free" in str(e.value)


def _stokes_layer_eigenvalue(cells: int, tension: float = 0.0) -> complex:
    """The rightmost eigenvalue of the linearised Stokes layer of :data:`WAVE` (a uniform
    Newtonian fluid at rest: the relaxation of its surface is its only slow mode), with a
    surface tension ``tension``."""
    from dolfinx import mesh

    from feseg.analysis.linear_stability import FourierStability

    cfg = load_config({
        "domain": {"kind": "cross-section", "width": WAVE["wavelength"], "surface": "free",
                   "surface_tension": tension},
        "chute": {"h_min": WAVE["depth"]},
        "mixture": {"names": ["fluid"], "density_ratios": [1.0], "composition": [1.0]}})
    msh = mesh.create_interval(MPI.COMM_SELF, cells, [0.0, WAVE["depth"]])
    phys = functools.partial(NewtonianMixture, viscosities=[WAVE["mu"]],
                             gravity=(0.0, -WAVE["g"], 0.0))
    stab = FourierStability(cfg, msh, physics=phys, prefix=f"fs_lsa_wave{cells}_{tension:g}_")
    stab.set_base(lambda x: 0.0 * x[0], lambda x: RHO * WAVE["g"] * (WAVE["depth"] - x[0]))
    return stab.eigenvalues_dense(WAVE["wavelength"], bound=1e2)[0]


def test_the_linear_theory_of_a_free_surface_relaxes_at_the_stokes_rate():
    """The free-surface option of the linear theory (the graph map on Fourier jets, linearised
    by UFL) gives sigma = -gamma of :func:`relaxation_rate`: off by 4.95e-4, 3.7e-5, 2.1e-6 on
    4, 8, 16 Q2 cells (about fourth order, the eigenvalue's superconvergence); with the surface
    tension 5e4 (the rate with g + gamma_s k^2 / rho) by 4.9e-4, 3.6e-5, 1.3e-6."""
    k = 2 * math.pi / WAVE["wavelength"]
    gamma = relaxation_rate(k, WAVE["depth"], RHO, WAVE["g"], WAVE["mu"])
    sig = [_stokes_layer_eigenvalue(n) for n in (4, 8, 16)]
    assert all(abs(s.imag) < 1e-12 for s in sig)
    err = [abs(-s.real / gamma - 1.0) for s in sig]
    assert err[2] < 1e-5
    assert err[0] / err[1] > 12.0 and err[1] / err[2] > 12.0
    g_eff = WAVE["g"] + 5.0e4 * k**2 / RHO
    gamma_s = relaxation_rate(k, WAVE["depth"], RHO, g_eff, WAVE["mu"])
    assert abs(-_stokes_layer_eigenvalue(8, 5.0e4).real / gamma_s - 1.0) < 1e-4


def test_the_free_surface_speeds_up_the_overturn_a_little():
    """The demo's column state at t = 100 on 24 cells: the free surface is one constraint
    fewer than the lid, so the rightmost growth rate at lambda = 20 d rises, by +0.53 %
    (0.019920 against 0.019815 with the demo config's settings; +0.5 to +0.7 % over
    t = 100-250 on 48 cells; an independent estimate was +0.3 %), and at 40 d by +6.9 %: the
    longer the wave, the more of it the surface carries."""
    from feseg.analysis.stability_scan import scan

    cfg = "demos/configs/section_binary_r2_25deg_light_near_base.toml"
    sig = {}
    for surface in ("lid", "free"):
        c = load_config(cfg, {"numerics.cells": 24, "domain.surface": surface})
        sig[surface] = scan(c, [100.0], [20.0, 40.0], progress=False).sigma[0]
    rise = sig["free"] / sig["lid"] - 1.0
    assert 4e-3 < rise[0] < 7e-3, rise
    assert rise[1] > 3 * rise[0], rise


def test_the_fits_are_held_beyond_their_range():
    """rheology.fit_I_max = I_max holds phi(I), a(I) and the segregation drag at about their
    values at I_max above it (:func:`feseg.physics.rheology.held_inertial_number`,
    I / (1 + (I / I_max)^8)^(1/8); 0: off), so that at a free surface, where P -> 0 and
    I -> infinity, phi stays positive, a bounded and the drag 1/eta finite."""
    from feseg.physics.rheology import held_inertial_number
    from feseg.physics.segregation import held_shear_rate

    I = np.array([0.0, 0.1, 0.5, 1.0, 1.2, 2.0, 10.0, 470.0])
    np.testing.assert_array_equal(held_inertial_number(I, 0.0), I)
    held = held_inertial_number(I, 1.2)
    assert np.all(np.diff(held) > 0) and np.all(held <= np.minimum(I, 1.2) + 1e-15)
    np.testing.assert_allclose(held[:3], I[:3], rtol=2e-4)  # the bulk's I: (I / I_max)^8 / 8
    assert held[-1] == pytest.approx(1.2, abs=1e-5)
    # the segregation drag's shear rate, gdot I_h / I: unchanged in the dense flow, and beyond
    # I_max the rate that I_max gives at the same P (gdot I_max / I)
    gdot = np.array([0.1, 0.2, 0.5, 1.0, 1.0, 2.0, 4.0, 10.0])
    Ip = I + 1e-12  # I > 0 wherever gdot > 0
    np.testing.assert_array_equal(held_shear_rate(gdot, Ip, 0.0), gdot)
    g_h = held_shear_rate(gdot, Ip, 1.2)
    np.testing.assert_allclose(g_h[1:3], gdot[1:3], rtol=2e-4)
    assert g_h[-1] == pytest.approx(gdot[-1] * 1.2 / 470.0, rel=1e-5)
    with pytest.raises(ConfigError) as e:
        load_config({**_case(), "rheology": {"fit_I_max": -1.0}})
    assert e.value.key == "rheology.fit_I_max"


def test_x_invariant_free_box_is_the_free_cross_section():
    """The box's free surface eta(x, z) (the same graph map on the 3D mesh, u . N with u_x
    d_x eta) on a z-mode of the light-near-base start, 2 cells long: it stays x-invariant and
    reproduces the free-surface cross-section to 1e-8 relative (measured 1.3e-9 in relief_1
    and 8e-11 in the in-plane energy, 1e-12 and less in the rest). Galerkin, as the lid's
    test (tests/test_box.py: SUPG's tau sees u_x in the box only)."""
    from test_box import _overturn as box_overturn

    over = {"numerics__stabilisation": "none", "domain__surface": "free"}
    sec = box_overturn("cross-section", "fs_bs_sec_", t_end=10.0, **over)
    box = box_overturn("box", "fs_bs_box_", t_end=10.0, **over)
    assert len(sec.rows) == len(box.rows) and sec.rows[-1]["relief_1"] > 1e-5
    for a, b in zip(sec.rows, box.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "amp_light_1", "relief_1", "relief_max"):
            assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-14), (a["t"], key)
        assert b["ke_plane"] / 10.0 == pytest.approx(a["ke_plane"], rel=1e-8, abs=1e-20)
        assert b["ke_kx_nonzero"] <= 1e-12 * max(b["ke_kx0"], 1e-20)


def test_a_resumed_free_surface_run_ends_on_the_uninterrupted_one(tmp_path):
    """Checkpoint and --resume with the relief in the stored history (and the heights of the
    BDF levels its volume factors use): stopped two steps before its end and resumed, the run
    ends on the uninterrupted one's steps and to 1e-9 in h, y_com, the in-plane energy and the
    relief."""
    cfg = _case(numerics__cells=6, numerics__cells_z=4, numerics__t_end=20.0,
                output__checkpoint_every=2.0, output__checkpoint_wall_s=0.0)
    cfg["domain"]["surface"] = "free"
    cfg["mixture"].update(initial="light-near-base", interface_width=2.0,
                          perturbation={"amplitude": 0.5, "mode": 1})
    full = simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False,
                    prefix="fsres_")
    cut = tmp_path / "cut"
    simulate(load_config(cfg), cut, comm=MPI.COMM_SELF, progress=False,
             stop_after_steps=full.stats.steps - 2, prefix="fsres_")
    res = simulate(load_config(cfg), cut, comm=MPI.COMM_SELF, progress=False, resume=True,
                   prefix="fsres_")
    assert res.rows[0]["t"] > 0.0
    a, b = full.rows[-1], res.rows[-1]
    assert b["t"] == a["t"] == pytest.approx(20.0) and b["steps"] == a["steps"]
    assert a["relief_1"] > 1e-4
    for key in ("h", "v_avg", "ycom_light", "ke_plane", "relief_1", "relief_max"):
        assert b[key] == pytest.approx(a[key], rel=1e-9, abs=1e-30), key
