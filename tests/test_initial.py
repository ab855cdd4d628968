"""Initial states, and the warning for unstable (heavy-above-light) stratification."""

import warnings

import h5py
import numpy as np
import pytest
from helpers import run

from feseg.models import initial
from feseg.params import load_config
from feseg.run import UnstableStratificationWarning

TERNARY = {"mixture": {"names": ["light", "medium", "heavy"], "density_ratios": [1.0, 2.0, 3.0],
                       "composition": [0.2, 0.3, 0.5]}, "output": {"progress_every_s": 0.0}}


@pytest.mark.parametrize("kind,order", [("heavy-near-base", [2, 1, 0]),
                                        ("light-near-base", [0, 1, 2])])
def test_layered_states(kind, order):
    cfg = load_config(TERNARY, [f"mixture.initial={kind}", "mixture.interface_width=0.1"])
    y = np.linspace(0, 24, 4801)
    f = initial.concentrations(cfg, y, 24.0)
    np.testing.assert_allclose(f.sum(axis=0), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.trapezoid(f, y, axis=1) / 24, [0.2, 0.3, 0.5], atol=1e-3)
    # the species at the base and at the top follow the requested order
    assert np.argmax(f[:, 0]) == order[0] and np.argmax(f[:, -1]) == order[-1]


def test_profile_from_csv(tmp_path, binary):
    y = np.linspace(0, 24, 49)
    fl = 1 / (1 + np.exp(-(y - 12)))
    path = tmp_path / "dem_t500.csv"
    np.savetxt(path, np.column_stack([y, fl, 1 - fl]), delimiter=",", header="y,f_light,f_heavy")
    res = run(binary, mixture__initial=str(path), numerics__t_end=1.0, output__every=1.0,
              prefix="csv_")
    r0 = res.rows[0]
    # centre of mass of the light species of the given sigmoid
    expected = np.trapezoid(y * fl, y) / np.trapezoid(fl, y)
    assert r0["ycom_light"] == pytest.approx(expected, abs=0.02)
    assert r0["mean_f_light"] == pytest.approx(np.trapezoid(fl, y) / 24, abs=1e-3)


def test_light_near_base_warns_once_and_mixed_does_not(binary):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        run(binary, mixture__initial="light-near-base", numerics__t_end=50.0, prefix="lnb_")
    hits = [w for w in rec if issubclass(w.category, UnstableStratificationWarning)]
    assert len(hits) == 1 and "(y-z) plane" in str(hits[0].message)
    # the interface of the 50/50 layers is at y = 12, and the warning says so
    where = float(str(hits[0].message).split("steepest near y = ")[1].split(")")[0])
    assert where == pytest.approx(12.0, abs=0.5)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        run(binary, numerics__t_end=3000.0, output__xdmf_every=1e4, prefix="mixed_nowarn_")
    assert not [w for w in rec if issubclass(w.category, UnstableStratificationWarning)]


def test_outputs_of_a_run(binary, outdir):
    res = run(binary, outdir=outdir, numerics__t_end=120.0, output__every=10.0,
              output__profile_times=[48.1, 50.0, 100.0], output__xdmf_every=50.0,
              prefix="outputs_")
    t = [r["t"] for r in res.rows]
    np.testing.assert_allclose(t, np.arange(0, 121, 10.0), atol=1e-12)  # exact output times
    with h5py.File(outdir / "profiles.h5") as fh:
        assert sorted(g.attrs["t"] for g in fh["raw"].values()) == [48.1, 50.0, 100.0]
        avg = sorted(fh["avg"].values(), key=lambda g: g.attrs["t"])
        assert [g.attrs["snapshots"] for g in avg] == [20, 20, 20]
        for g in list(fh["raw"].values()) + avg:
            assert set(g) >= {"y", "f_light", "f_heavy", "v_x", "P", "tau", "I", "phi"}
        assert fh["spacetime/f_light"].shape == (len(t), fh["spacetime/xi"].shape[0])
        # the averaged profile at t = 50 (20 snapshots over [48.1, 50]) lies between the raw
        # ones at t - 1.9 and t: v_x grows in time from rest (no slip at the base: y > 0)
        raw = {float(g.attrs["t"]): g for g in fh["raw"].values()}
        avg50 = next(g for g in avg if g.attrs["t"] == 50.0)
        assert np.all(raw[48.1]["v_x"][1:] < avg50["v_x"][1:])
        assert np.all(avg50["v_x"][1:] < raw[50.0]["v_x"][1:])
    xdmf = (outdir / "fields.xdmf").read_text()
    assert xdmf.count('<Attribute Name="f_light"') == 3  # t = 0, 50, 100
    # every frame is on the true geometry: its own mesh, whose top is h(t) of the CSV row
    h = {r["t"]: r["h"] for r in res.rows}
    with h5py.File(outdir / "fields.h5") as fh:
        tops = [fh[f"Mesh/mesh_{k}/geometry"][:, 0].max() for k in range(3)]
    np.testing.assert_allclose(tops, [h[0.0], h[50.0], h[100.0]], rtol=1e-12)
    assert tops[2] > tops[0] * 1.03  # the layer dilates from rest
    assert "[@Name='mesh_2']" in xdmf
    cfg = (outdir / "config.toml").read_text()
    assert "feseg 0.1.0" in cfg and "theta_deg = 25.0" in cfg
    assert load_config(outdir / "config.toml").sections == res.model.cfg.sections
