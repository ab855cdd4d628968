"""Buffered outputs (feseg.stepping.recorder, feseg.io.output): the files a serial run writes from
memory are those DOLFINx's writer and the row-by-row writers wrote, and whatever ends a run (an
interrupt, a numerical failure) every row, profile and frame evaluated so far is on disk."""

from __future__ import annotations

import os
import signal

from mpi4py import MPI

import h5py
import numpy as np
import pytest
from helpers import BINARY

from feseg.io.output import read_csv
from feseg.params import load_config
from feseg.run import Interrupted, SimulationError, simulate
from feseg.stepping import recorder

serial = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="the serial XDMF writer")


def _column(**over) -> dict:
    """A short binary column run with every kind of output."""
    cfg = {"mixture": {**BINARY},
           "numerics": {"cells": 20, "t_end": 120.0},
           "output": {"every": 10.0, "progress_every_s": 0.0, "profile_times": [50.0, 100.0],
                      "xdmf_every": 25.0, "checkpoint_every": 60.0, "checkpoint_wall_s": 0.0}}
    for key, v in over.items():
        sec, k = key.split("__")
        cfg.setdefault(sec, {})[k] = v
    return cfg


def _section() -> dict:
    """A tiny cross-section (quadrilaterals, a 3-component velocity in the frames)."""
    cfg = _column(numerics__cells=6, numerics__t_end=10.0, output__xdmf_every=2.5,
                  output__profile_times=[10.0], output__checkpoint_every=1e9)
    cfg["domain"] = {"kind": "cross-section"}
    cfg["numerics"]["cells_z"] = 4
    cfg["mixture"].update(initial="light-near-base", interface_width=2.0,
                          perturbation={"amplitude": 0.5, "mode": 1})
    return cfg


def _h5(path) -> dict:
    """Every dataset of an HDF5 file: name -> (values, dtype, shape)."""
    out = {}
    with h5py.File(path, "r") as fh:
        fh.visititems(lambda n, o: out.__setitem__(n, (o[()], o.dtype, o.shape))
                      if isinstance(o, h5py.Dataset) else None)
    return out


@serial
@pytest.mark.parametrize("case", ["column", "section"])
def test_serial_xdmf_is_what_dolfinx_writes(tmp_path, monkeypatch, case):
    """The buffered serial writer gives the same fields.xdmf, byte for byte, and the same
    fields.h5 datasets as DOLFINx's XDMFFile (which a run under MPI uses)."""
    cfg = _column() if case == "column" else _section()
    simulate(load_config(cfg), tmp_path / "own", progress=False, prefix=f"buf_{case}_")
    monkeypatch.setattr(recorder.Recorder, "_frame_layout", lambda self: None)
    simulate(load_config(cfg), tmp_path / "dolfinx", progress=False, prefix=f"buf_{case}_")
    own, ref = (tmp_path / d for d in ("own", "dolfinx"))
    assert (own / "fields.xdmf").read_text() == (ref / "fields.xdmf").read_text()
    a, b = _h5(own / "fields.h5"), _h5(ref / "fields.h5")
    assert sorted(a) == sorted(b)
    assert any(k.startswith("Mesh/mesh_4/") for k in a)
    for k, (v, dtype, shape) in b.items():
        assert (a[k][1], a[k][2]) == (dtype, shape), k
        np.testing.assert_array_equal(a[k][0], v, err_msg=k)
    if case == "section":  # ParaView's X = z (0..W), Y = y (0..h): the base at the bottom
        X = a["Mesh/mesh_0/geometry"][0]
        assert X.shape[1] == 2
        assert np.isclose(X[:, 0].max(), load_config(cfg)["domain.width"])
        assert np.isclose(X[:, 1].max(), load_config(cfg)["chute.h_min"], rtol=0.05)
        u = a[max((k for k in a if k.startswith("Function/u/")),
                  key=lambda k: float(k.rsplit("/", 1)[1].replace("_", ".")))][0]  # the last
        assert u[:, 2].max() <= 0.0 < -u[:, 2].min()  # Z = -x: the downslope flow is -u_Z


def _on_disk(out) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(CSV t, /spacetime t, raw profiles, XDMF frames) of a run folder."""
    t_csv = read_csv(out / "diagnostics.csv")["t"]
    with h5py.File(out / "profiles.h5", "r") as fh:
        t_st, n_raw = fh["spacetime/t"][()], len(fh["raw"])
    frames = (out / "fields.xdmf").read_text().count('<Attribute Name="f_light"')
    return t_csv, t_st, n_raw, frames


def test_interrupted_run_keeps_what_it_evaluated(outdir):
    """SIGINT in the step that passes t = 70: the run stops with Interrupted, and the rows and
    frames up to that step and the raw profiles before it are on disk, with no checkpoint or flush
    interval in between (both far away)."""
    cfg = load_config(_column(output__checkpoint_every=1e9))
    sent = []

    def on_attempt(t: float, dt: float, a) -> None:
        if not sent and a.why is None and t + dt > 70.0:
            sent.append(t + dt)
            if MPI.COMM_WORLD.rank == 0:
                os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(Interrupted):
        simulate(cfg, outdir, progress=False, prefix="buf_int_", on_attempt=on_attempt)
    if MPI.COMM_WORLD.rank == 0:
        t_csv, t_st, n_raw, frames = _on_disk(outdir)
        expected = np.arange(0.0, sent[0] + 1e-9, 10.0)
        np.testing.assert_allclose(t_csv, expected, atol=1e-9)
        np.testing.assert_allclose(t_st, expected, atol=1e-9)
        assert n_raw == sum(tp <= sent[0] for tp in (50.0, 100.0))
        assert frames == len(np.arange(0.0, sent[0] + 1e-9, 25.0))


def test_failed_run_keeps_what_it_evaluated(outdir):
    """A SimulationError raised in the step loop after t = 95: everything emitted before it
    (the rows, profiles and frames to that t) is written by the failure path."""
    cfg = load_config(_column(output__checkpoint_every=1e9))
    failed = []

    def on_attempt(t: float, dt: float, a) -> None:
        if t > 95.0:
            failed.append(t)
            raise SimulationError(f"test failure at t = {t}")

    with pytest.raises(SimulationError, match="test failure"):
        simulate(cfg, outdir, progress=False, prefix="buf_fail_", on_attempt=on_attempt)
    if MPI.COMM_WORLD.rank == 0:
        t_csv, t_st, n_raw, frames = _on_disk(outdir)
        np.testing.assert_allclose(t_csv, np.arange(0.0, failed[0] + 1e-9, 10.0), atol=1e-9)
        np.testing.assert_allclose(t_st, t_csv, atol=1e-12)
        assert n_raw == sum(tp <= failed[0] for tp in (50.0, 100.0))
        assert frames == len(np.arange(0.0, failed[0] + 1e-9, 25.0))


def test_rows_reach_the_disk_during_the_run(outdir, monkeypatch):
    """The wall-time flush: with a zero interval the rows are on disk while the run goes on
    (so a killed run loses at most one interval's rows)."""
    monkeypatch.setattr(recorder, "FLUSH_EVERY_S", 0.0)
    cfg = load_config(_column(output__checkpoint_every=1e9, numerics__t_end=60.0))
    seen = []

    def on_attempt(t: float, dt: float, a) -> None:
        if MPI.COMM_WORLD.rank == 0 and t > 30.0 and not seen:
            seen.append(len(read_csv(outdir / "diagnostics.csv")["t"]))

    simulate(cfg, outdir, progress=False, prefix="buf_live_", on_attempt=on_attempt)
    if MPI.COMM_WORLD.rank == 0:
        assert seen[0] >= 4  # t = 0, 10, 20, 30 at least


def _objects(path) -> dict:
    """Every group and dataset of an HDF5 file with its attributes: name -> description."""
    out = {}

    def visit(name, obj) -> None:
        attrs = {k: (np.asarray(v).tolist(), np.asarray(v).dtype.str) for k, v in obj.attrs.items()}
        if isinstance(obj, h5py.Dataset):
            out[name] = (obj[()].tobytes(), obj.dtype.str, obj.shape, obj.chunks, obj.maxshape,
                         attrs)
        else:
            out[name] = ("group", attrs)

    with h5py.File(path, "r") as fh:
        fh.visititems(visit)
        out["/"] = {k: np.asarray(v).tolist() for k, v in fh.attrs.items()}
    return out


@serial
def test_profile_store_writes_what_h5py_writes(tmp_path):
    """ProfileStore's low-level writes (space-time rows, profile sets and their attributes)
    give the objects that h5py's resize / slice assignment / create_group / attrs give."""
    from feseg.io.output import ProfileStore

    rng = np.random.default_rng(2)
    names, xi = ["light", "heavy"], np.linspace(0.0, 1.0, 11)
    rows = [(0.1 * i, 24.0 + 1e-3 * i, rng.random((2, 11))) for i in range(150)]
    prof = {k: rng.random(11) for k in ("y", "v_x", "f_light", "f_heavy")}
    store = ProfileStore(tmp_path / "own.h5", names, xi, None)
    for i, r in enumerate(rows):
        store.append_spacetime(*r)
        if i % 40 == 39:
            store.write_profile("raw", r[0], prof)
            store.write_profile("avg", r[0], prof, 20)
            store.flush()
    store.close()

    ref = tmp_path / "ref.h5"
    store = ProfileStore(ref, names, xi, None)
    store.close()
    with h5py.File(ref, "a") as fh:
        st = fh["spacetime"]
        for i, (t, h, f) in enumerate(rows):
            for ds, v in (("t", t), ("h", h), *((f"f_{n}", f[j]) for j, n in enumerate(names))):
                st[ds].resize(i + 1, axis=0)
                st[ds][i] = v
            if i % 40 == 39:
                for kind, n_avg in (("raw", 1), ("avg", 20)):
                    grp = fh.require_group(kind)
                    g = grp.create_group(f"{len(grp):03d}")
                    g.attrs["t"] = t
                    g.attrs["snapshots"] = n_avg
                    for k, v in prof.items():
                        g.create_dataset(k, data=v)
    assert _objects(tmp_path / "own.h5") == _objects(ref)


def test_csv_cells_are_fmt():
    """DiagnosticsCSV.write formats each cell as output._fmt does (floats and numpy floats to
    10 digits, everything else as text, missing columns empty)."""
    from feseg.io.output import DiagnosticsCSV, _fmt

    class _Sink(DiagnosticsCSV):
        def __init__(self, columns):  # no file: the queued rows only
            self.columns, self._buf = columns, []

    cols = ["t", "a", "b", "c", "d", "e", "missing"]
    row = {"t": 0.1, "a": np.float64(1.0 / 3.0), "b": 7, "c": "x", "d": float("nan"),
           "e": -0.0}
    sink = _Sink(cols)
    sink.write(row)
    assert sink._buf == [[_fmt(row.get(c, "")) for c in cols]]
