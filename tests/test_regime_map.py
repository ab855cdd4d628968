"""The regime map (``feseg map``): its grid and keys, the column re-targeted to another scene
(the same run as a fresh column), the onset prediction against its closed forms, a 4-point map
with the paper's verdicts, its resume, and 2 ranks = 1 rank (the same CSV)."""

import csv
import math

from mpi4py import MPI

import numpy as np
import pytest
from helpers import BINARY

from feseg.analysis import onset_prediction as onset
from feseg.analysis.regime_map import (
    POINT_SETTINGS,
    _append,
    grid,
    map_base,
    parse_vary,
    point_config,
    read_rows,
    run_map,
)
from feseg.analysis.scene import ColumnPool, column_results, run_column
from feseg.cli import main
from feseg.models.column import ChuteModel
from feseg.params import ConfigError
from feseg.run import simulate

SMALL = {"mixture": {**BINARY}, "numerics": {"cells": 24, "t_end": 600.0},
         "output": {"progress_every_s": 0.0}}


# ---------------------------------------------------------------- the grid and its keys
def test_parse_vary_ranges_lists_and_words():
    v = parse_vary("chute.theta_deg=21:31:6")
    assert v.key == "chute.theta_deg" and v.values == pytest.approx([21, 23, 25, 27, 29, 31])
    assert parse_vary("mixture.initial=mixed,light-near-base").values == [
        "mixed", "light-near-base"]
    assert parse_vary("mixture.composition=[0.3,0.7],[0.5,0.5]").values == [[0.3, 0.7],
                                                                              [0.5, 0.5]]
    assert parse_vary("density_ratio=1.5").values == [1.5]
    for bad in ("density_ratio", "density_ratio=1:2:0", "density_ratio=1:x:3", "=1,2"):
        with pytest.raises(ConfigError, match="--vary"):
            parse_vary(bad)
    pts = grid([parse_vary("a.b=1,2"), parse_vary("c.d=x,y,z")])
    assert len(pts) == 6 and pts[1] == {"a.b": 1, "c.d": "y"}  # the first key slowest
    with pytest.raises(ConfigError, match="twice"):
        grid([parse_vary("a.b=1,2"), parse_vary("a.b=3")])


def test_point_config_keys_and_their_errors():
    base = map_base(SMALL)
    cfg = point_config(base, {"density_ratio": 3.0, "mixture.composition": 0.2})
    assert cfg["mixture.density_ratios"] == [1.0, 3.0]
    assert cfg["mixture.composition"] == pytest.approx([0.2, 0.8])
    assert cfg["domain.kind"] == "column"
    assert point_config(base, {"density_ratio.light": 0.5})["mixture.density_ratios"] == [
        0.5, 2.0]
    cases = [({"density_ratio.medium": 2.0}, "density_ratio.medium"),
             ({"chute.theta_deg": 36.0}, "chute.theta_deg"),  # no steady flow above 35.3
             ({"chute.no_such_key": 1.0}, "chute.no_such_key"),
             ({"mixture.composition": [0.2, 0.5]}, "mixture.composition")]
    for point, key in cases:
        with pytest.raises(ConfigError) as e:
            point_config(base, point)
        assert e.value.key == key and "map point" in str(e.value)


def test_points_resolve_their_own_defaults():
    """A point is validated from the base's source, so its "auto" defaults are its own: a
    light-near-base cross-section's lid floor (0.5) and bounds (5e-3) are not a column's, and
    the section's chord method and fluctuations are not the map's (POINT_SETTINGS)."""
    section = {**SMALL, "domain": {"kind": "cross-section"},
               "mixture": {**BINARY, "initial": "light-near-base"},
               "fluctuations": {"enabled": True},
               "numerics": {**SMALL["numerics"], "jacobian_lag": 10, "v_rtol": 1e-5}}
    base = map_base(section)
    assert base["rheology.pressure_min"] == 0.5 and base["numerics.bounds_tolerance"] == 5e-3
    cfg = point_config(base, {"chute.theta_deg": 26.0})
    assert cfg["rheology.pressure_min"] == 1e-3 and cfg["numerics.bounds_tolerance"] == 1e-3
    assert cfg["numerics.h_rtol"] == pytest.approx(1e-6)  # from its own v_rtol and f_atol
    assert point_config(base, {"numerics.v_rtol": 1e-7})["numerics.h_rtol"] == pytest.approx(
        1e-8)
    for key, value in POINT_SETTINGS.items():
        assert cfg[key] == value


def test_torn_rows_are_dropped_and_appends_start_a_line(tmp_path):
    """A row cut short by a kill is not a done point, and the next row starts a line."""
    cols = ["a.b", "status", "t90"]
    part = tmp_path / "map.rank0.part.csv"
    _append(part, cols, {"a.b": 1.0, "status": "ok", "t90": 5.0})
    with part.open("a") as fh:
        fh.write("2,ok")  # killed mid-row
    assert [r["a.b"] for r in read_rows(part, cols)] == ["1"]
    _append(part, cols, {"a.b": 3.0, "status": "ok", "t90": 7.0})
    assert [r["a.b"] for r in read_rows(part, cols)] == ["1", "3"]
    with pytest.raises(ConfigError, match="another map"):
        read_rows(part, ["x.y", "status", "t90"])


def test_cli_map_bad_input_exits_2(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[mixture]\nnames = ["light", "heavy"]\ndensity_ratios = [1.0, 2.0]\n'
                   'composition = [0.5, 0.5]\n')
    for vary in ("chute.theta_deg=21:41:3", "mixture.nope=1,2"):
        assert main(["map", str(cfg), "--vary", vary, "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert "chute.theta_deg" in err and "mixture.nope" in err
    assert not (tmp_path / "m" / "map.csv").exists()


# ---------------------------------------------------------------- re-targeting a column
def test_retargeted_column_is_a_fresh_column():
    """A column built for one scene and re-targeted to another runs that scene as a column
    built for it: the same rows, bit for bit (every varied parameter is a Constant)."""
    base = map_base(SMALL)
    a = point_config(base, {"density_ratio": 3.0, "chute.theta_deg": 28.0})
    b = point_config(base, {"chute.h_min": 16.0, "mixture.initial": "light-near-base",
                            "mixture.composition": 0.3})
    pool = ColumnPool(prefix="t_map_pool_")
    run_column(a, pool, None, keep=False)
    reused, _ = run_column(b, pool, None, keep=False)
    assert len(pool.built) == 1
    fresh, _ = run_column(b, ColumnPool(prefix="t_map_fresh_"), None, keep=False)
    assert isinstance(reused.model, ChuteModel)
    assert len(reused.rows) == len(fresh.rows)
    for r1, r2 in zip(reused.rows, fresh.rows, strict=True):
        assert r1 == r2
    # and a column built for b alone (its mesh on [0, 16], not [0, 1]): to round-off
    own = simulate(b, None, comm=MPI.COMM_SELF, progress=False, prefix="t_map_own_",
                   warn_stratification=False)
    assert len(own.rows) == len(fresh.rows)
    for r1, r2 in zip(own.rows, fresh.rows, strict=True):
        assert all(r1[k] == pytest.approx(r2[k], rel=1e-10, abs=1e-12) for k in r1)
    res = column_results(b, fresh.rows)
    assert 0 < res["t90"] <= 600.0 and res["ycom_light"] > fresh.rows[0]["ycom_light"]


# ---------------------------------------------------------------- the onset prediction
def test_mean_square_amplitude_closed_forms():
    """dA^2/dt = 2 sigma A^2 + q: A^2 = q (e^{2 sigma t} - 1) / (2 sigma) for constant sigma
    and q (growth, sigma > 0; the equilibrium q / (2 |sigma|) for sigma < 0)."""
    t = np.linspace(0.0, 300.0, 30001)
    for sigma in (0.02, -0.05):
        A2, G = onset.mean_square_amplitude(t, np.full_like(t, sigma), np.full_like(t, 1e-7))
        exact = 1e-7 * np.expm1(2 * sigma * t) / (2 * sigma)
        assert np.allclose(A2[1:], exact[1:], rtol=2e-6)
        assert G[-1] == pytest.approx(300 * sigma, rel=1e-12)
    t = np.linspace(0.0, 400.0, 40001)
    p = onset.predict(t, np.full_like(t, 0.02), np.full_like(t, 1e-7), horizon=1e9)
    # sqrt(q / (2 sigma)) e^{sigma t} = 1 at t = ln(1 / sqrt(q / 2 sigma)) / sigma
    t_exact = math.log(1.0 / math.sqrt(1e-7 / 0.04)) / 0.02
    assert p.needs_2d and p.t_overturn == pytest.approx(t_exact, rel=1e-4)
    assert p.a_seed == pytest.approx(math.sqrt(1e-7 / 0.04), rel=1e-3)
    assert p.efolds == pytest.approx(400 * 0.02, rel=1e-12)  # over the whole period
    late = onset.predict(t, np.full_like(t, 0.02), np.full_like(t, 1e-7), horizon=0.9 * t_exact)
    assert not late.needs_2d and math.isnan(late.t_overturn)


def test_noise_variance_and_relaxation_rate():
    """a_eq^2 = 4 int f(1-f) dy / (n L_x h^2 W) and r = k^2 b gdot for a uniform mixture in
    simple shear."""
    y = np.linspace(0.0, 20.0, 201)
    f, phi = np.full_like(y, 0.3), np.full_like(y, 0.55)
    n = 6 * 0.55 / math.pi
    assert onset.noise_variance(y, f, phi, 20.0, 10.0, 5.0) == pytest.approx(
        4 * 0.21 * 20 / (n * 5 * 400 * 10), rel=1e-12)
    r = onset.relaxation_rate(y, f, 0.4 * y, 0.041, 10.0)
    assert r == pytest.approx((2 * math.pi / 10) ** 2 * 0.041 * 0.4, rel=1e-12)
    assert onset.relaxation_rate(y, np.zeros_like(y), 0.4 * y, 0.041, 10.0) == 0.0


# ---------------------------------------------------------------- a map
def _read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.mpi
def test_four_point_map_verdicts_resume_and_ranks(outdir):
    """The paper's verdicts on 4 points (a well-mixed start is 1D, the light-near-base binary
    needs 2D, overturning before its column restores the stratification), the
    map resumed (nothing recomputed), and on 2 ranks the CSV of 1 rank."""
    base = map_base(SMALL)
    varies = [parse_vary("mixture.initial=mixed,light-near-base"),
              parse_vary("density_ratio=1.5,2")]
    comm = MPI.COMM_WORLD
    rows = run_map(base, varies, outdir / "map", comm, progress=False)
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert [r["needs_2d"] for r in rows] == ["0", "0", "1", "1"]
    by = {r["mixture.initial"]: r for r in rows if r["density_ratio"] == "2"}
    assert by["mixed"]["needs_2d"] == "0"
    lnb = by["light-near-base"]
    assert lnb["needs_2d"] == "1"
    # the column has not restored its stratification by t_end = 600 (it needs ~2400): the
    # predicted overturn at ~370 comes first (the sections' ensemble: 402 +- 45)
    assert math.isnan(float(lnb["t_cross_1d"])) and 250.0 < float(lnb["t_overturn"]) < 500.0
    assert float(lnb["sigma_W"]) > 0.01 and float(by["mixed"]["sigma_W"]) < 0.0
    # the lower density contrast grows more slowly and overturns later
    lnb15 = next(r for r in rows if r["density_ratio"] == "1.5" and r["needs_2d"] == "1")
    assert float(lnb15["sigma_W"]) < float(lnb["sigma_W"])
    assert float(lnb15["t_overturn"]) > float(lnb["t_overturn"])
    if comm.rank == 0:  # the figure: one pair of keys, the paper's 1:2 cases marked
        from feseg.io.map_plots import base_values, plot_map

        figs = plot_map(outdir / "map" / "map.csv", [v.key for v in varies],
                        base_values(base.cfg))
        assert [f.name for f in figs] == ["map_mixture_initial__density_ratio.png"]
        assert figs[0].stat().st_size > 10_000
    comm.Barrier()
    before = (outdir / "map" / "map.csv").read_text()
    again = run_map(base, varies, outdir / "map", comm, progress=False)
    assert again == rows and (outdir / "map" / "map.csv").read_text() == before
    if comm.size > 1:  # the serial map of rank 0 on its own
        if comm.rank == 0:
            serial = run_map(base, varies, outdir / "serial", MPI.COMM_SELF, progress=False)
            assert (outdir / "serial" / "map.csv").read_text() == before
            assert serial == rows
        comm.Barrier()
