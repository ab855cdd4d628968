"""Tests of the method-of-lines peer solver ``mol_chute`` (fast: a few seconds in total).

The agreement test between this peer solver and feseg itself lives in ``tests/`` of the
main package (tests/test_peer_agreement.py); here the peer is only checked against exact
results (:mod:`feseg.reference.analytic`, itself checked against the literature in
tests/test_analytic.py) and against the converged reference solution of the main case
(``benchmarks/results/reference_1d.npz``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmarks.baselines.mol_chute import (
    I0,
    MU_M,
    MU_S,
    ChuteModel,
    LaggedMass,
    initial_profiles,
    solve,
)
from feseg.reference import analytic

THETA = np.radians(25.0)
REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference_1d.npz"


@pytest.mark.parametrize("lagged", [False, True])
def test_plug_acceleration_from_rest(lagged: bool) -> None:
    """Slow uniform shear (I -> 0): every cell accelerates at g (sin - mu_s cos (1 - a(0) tan)).

    This is the t = 0+ plug acceleration of the unregularised model; the state has
    gdot = 1e-6 >> eps = 1e-10 so that sgn_eps(gdot) = 1 and mu = mu_s to 1e-5.
    """
    n, h = 40, 24.0
    model = ChuteModel(
        theta=THETA,
        ratios=np.array([2.0, 1.0]),
        n=n,
        c=3.0,
        b=0.041,
        eps=1e-10,
        p_floor=0.0,
        n_fixed_point=10,
    )
    f = np.full((2, n), 0.5)
    v = 1e-6 * (np.arange(n) + 0.5) * h / n
    u = model.join(f, v)
    lag = None
    if lagged:
        col = model.column(f, v, h, sweeps=10)
        lag = LaggedMass(m0=col["phi"] * col["rho_c"] * h / n, rate=np.zeros(n), t0=0.0)
    dudt = model.rhs(0.0, u, h, lag, None)
    expected = analytic.plug_acceleration(THETA, MU_S, float(analytic.anisotropy(0.0)))
    np.testing.assert_allclose(dudt[n:], expected, rtol=1e-4)  # velocity block
    assert np.abs(dudt[:n]).max() < 1e-6  # uniform f: no segregation flux divergence


def test_monodisperse_bagnold_steady_state() -> None:
    """Steady monodisperse flow is the Bagnold profile with the anisotropy factor."""
    i_th = analytic.steady_inertial_number(THETA, MU_S, MU_M, I0)
    a_th = float(analytic.anisotropy(i_th))
    phi = 0.59 - 0.16 * i_th
    h = 24.0 * 0.59 / phi

    res = solve(
        density_ratios=(1.0,),
        composition=(1.0,),
        t_end=1500.0,
        cells=50,
        h_update_interval=10.0,
    )
    assert res["h"][-1] == pytest.approx(h, rel=1e-5)
    exact = analytic.bagnold_velocity(res["y"], h, THETA, 1.0, phi, i_th, a_th)
    np.testing.assert_allclose(res["v"], exact, rtol=1e-3, atol=1e-3)
    # the depth average (its own output, used by the benchmarks): measured 1.2e-4 relative
    u_s = float(analytic.bagnold_velocity(h, h, THETA, 1.0, phi, i_th, a_th))
    assert res["v_avg"][-1] == pytest.approx(0.6 * u_s, rel=3e-4)


@pytest.mark.parametrize("initial", ["heavy_base", "light_base"])
def test_layered_initial_states(initial: str) -> None:
    """Sigmoid layers of thickness composition_i h, ordered by density from the base."""
    ratios, comp = np.array([2.0, 1.0, 3.0]), np.array([0.3, 0.5, 0.2])
    h, n = 24.0, 240
    y = (np.arange(n) + 0.5) * h / n
    f = initial_profiles(ratios, comp, initial, y, h, width=0.5)
    np.testing.assert_allclose(f.sum(axis=0), 1.0, atol=1e-14)
    np.testing.assert_allclose(f.mean(axis=1), comp, atol=1e-4)
    order = [2, 0, 1] if initial == "heavy_base" else [1, 0, 2]  # species from the base up
    tops = h * np.cumsum(comp[order])
    centres = np.concatenate([[0.0], tops[:-1]]) + 0.5 * h * comp[order]
    for species, centre in zip(order, centres, strict=True):
        k = int(np.argmin(np.abs(y - centre)))
        assert f[species, k] > 0.99


@pytest.mark.parametrize(
    ("ratios", "composition", "initial"),
    [((1.0, 2.0), (0.3, 0.7), "light_base"), ((3.0, 1.0, 2.0), (0.2, 0.5, 0.3), "mixed")],
)
def test_species_volume_conservation(
    ratios: tuple[float, ...], composition: tuple[float, ...], initial: str
) -> None:
    """Zero-flux walls and the h update (nodal values kept) conserve mean(f_i) exactly."""
    res = solve(
        density_ratios=ratios,
        composition=composition,
        initial=initial,
        t_end=300.0,
        cells=40,
        h_update_interval=5.0,
    )
    mean_f = res["f_hist"].mean(axis=2)
    assert np.abs(mean_f - mean_f[0]).max() < 1e-8
    np.testing.assert_allclose(res["f_hist"].sum(axis=1), 1.0, atol=1e-12)
    if initial == "mixed":
        np.testing.assert_allclose(mean_f[0], composition, atol=1e-12)
    assert res["f"].min() > -1e-6
    # segregation has started: relative to the layer, the heaviest species sinks and the
    # lightest rises
    rel = res["ycom"] / res["h"][:, None]
    heavy, light = int(np.argmax(ratios)), int(np.argmin(ratios))
    assert rel[-1, heavy] < rel[0, heavy] - 0.005
    assert rel[-1, light] > rel[0, light] + 0.001


def test_binary_main_case_matches_converged_reference() -> None:
    """R = 2, c = 3, 25 deg, 50/50 mixed, 100 cells: y_com and h at t = 6000 against the
    converged solution (feseg P2 on 1600 cells, tolerances 1e-6: reference_1d.npz).

    Measured: |y_com - reference| = 3.5e-4 d (light), 4.0e-4 d (heavy); |h - reference| =
    9e-5 d. (feseg at its defaults, 100 cells, is 1.4e-3 / 1.1e-3 d from the reference, so the
    peer and feseg differ by 1.8e-3 / 1.5e-3 d on this case.)
    """
    ref = np.load(REFERENCE, allow_pickle=True)
    assert ref["t"][-1] == 6000.0
    res = solve(t_end=6000.0, cells=100, h_update_interval=50.0, output_times=[0.0, 6000.0])
    ycom_l, ycom_h = res["ycom"][-1]
    assert abs(ycom_l - ref["ycom_light"][-1]) < 6e-4
    assert abs(ycom_h - ref["ycom_heavy"][-1]) < 6e-4
    assert abs(res["h"][-1] - ref["h"][-1]) < 2e-4
    assert res["ycom"][0] == pytest.approx([0.5 * 24.0, 0.5 * 24.0], rel=1e-3)


def test_lagged_pressure_matches_coupled() -> None:
    """Lagging the column mass over an h-interval changes the transient negligibly.

    Extrapolated masses (default) agree with the fully coupled column to ~3e-5 in v_avg
    during spin-up; frozen masses to ~7e-4.
    """
    kwargs = dict(t_end=100.0, cells=20, h_update_interval=1.0, output_times=[20.0, 100.0])
    cpl = solve(pressure="coupled", **kwargs)
    lag = solve(pressure="lagged", **kwargs)
    frozen = solve(pressure="lagged", extrapolate_mass=False, **kwargs)
    np.testing.assert_allclose(lag["v_avg"], cpl["v_avg"], rtol=1e-4)
    np.testing.assert_allclose(lag["ycom"], cpl["ycom"], rtol=1e-5)
    np.testing.assert_allclose(lag["h"], cpl["h"], rtol=1e-5)
    np.testing.assert_allclose(frozen["v_avg"], cpl["v_avg"], rtol=2e-3)
    np.testing.assert_allclose(frozen["ycom"], cpl["ycom"], rtol=1e-4)
