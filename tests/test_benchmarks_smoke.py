"""Smoke test of the work-precision benchmark (benchmarks/work_precision.py).

The ``--quick`` sweep (five feseg runs and one peer run of the main case to t = 6000, each in a
fresh subprocess; ~15 s with a warm JIT cache) must complete, every run must reach the y_com
accuracy it is known to reach, and a crashing run must make the benchmark exit non-zero (it
once crashed in every feseg run and still exited 0).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the benchmarks package lives next to tests/
    sys.path.insert(0, str(ROOT))

from benchmarks import work_precision as wp  # noqa: E402


def test_quick_sweep_runs_and_reaches_its_accuracy(tmp_path, capsys):
    csv_path, png = tmp_path / "wp.csv", tmp_path / "wp.png"
    wp.main(["--quick", "--csv", str(csv_path), "--png", str(png)])  # SystemExit(1) on failure
    rows = [r for r in wp.read_csv(csv_path) if r["solver"] in ("feseg", "peer")
            and "reference" not in str(r["notes"])]
    runs = wp.sweep(quick=True)
    assert len(rows) == len(runs)
    for p, r in zip(runs, rows, strict=True):
        assert r["status"] == "ok", r
        assert r["ycom_err"] <= p["expect"], (r["method"], r["cells"], r["ycom_err"])
    assert png.exists()
    out = capsys.readouterr().out
    assert "feseg: feseg P2 BDF2 adaptive" in out  # the target is met, not "no run reaches"


def test_a_crashing_run_exits_nonzero(tmp_path, monkeypatch):
    def crashed(p, timeout=900.0):
        return {"status": "crashed (rc 1): TypeError: ...", "wall_total_s": 0.1}

    monkeypatch.setattr(wp, "run_subprocess", crashed)
    monkeypatch.setattr(wp, "machine_info", lambda: {"solver": "machine", "status": "info"})
    with pytest.raises(SystemExit) as exc:
        wp.main(["--quick", "--csv", str(tmp_path / "wp.csv"), "--png", str(tmp_path / "p.png")])
    assert exc.value.code == 1


def test_check_run_flags_failure_and_missed_accuracy():
    p = {"solver": "feseg", "cells": 50, "tol": 1e-3, "expect": 0.01}
    assert wp.check_run(p, {"method": "m", "status": "ok", "ycom_err": 5e-3}) == []
    assert wp.check_run(p, {"method": "m", "status": "ok", "ycom_err": 2e-2})
    assert wp.check_run(p, {"method": "m", "status": "failed: SNES"})


def test_box_resolution_reads_rates_ratios_and_crossing(tmp_path):
    """benchmarks/box_resolution.py on a synthetic box diagnostics file: exponential energies
    (ke_kx0 = e^{0.04 t}, ke_kx_nonzero = 1e-3 e^{-0.2 t}) give their e-folding rates and
    ratios exactly, and y_com lines that meet at t = 300 give that crossing."""
    from benchmarks import box_resolution as br

    t = np.arange(0.0, 501.0, 10.0)
    cols = {"t": t, "ke_kx0": np.exp(0.04 * t), "ke_kx_nonzero": 1e-3 * np.exp(-0.2 * t),
            "ycom_light": 7.0 + 0.02 * t, "ycom_heavy": 19.0 - 0.02 * t}
    run = tmp_path / "box"
    run.mkdir()
    with (run / "diagnostics.csv").open("w") as fh:
        fh.write(",".join(cols) + "\n")
        for i in range(t.size):
            fh.write(",".join(repr(float(c[i])) for c in cols.values()) + "\n")
    obs = br.observables(run, [100.0, 250.0])
    assert obs["rate 50-150"] == pytest.approx(0.04, rel=1e-12)
    assert obs["rate 100-250"] == pytest.approx(0.04, rel=1e-12)
    assert obs["rate kx!=0 10-60"] == pytest.approx(-0.2, rel=1e-12)
    assert obs["kx!=0/kx0 at 60"] == pytest.approx(1e-3 * np.exp(-0.24 * 60), rel=1e-12)
    assert obs["ycom_light at 250"] == pytest.approx(12.0)
    assert obs["crossing"] == pytest.approx(300.0, rel=1e-12)
