"""Work-precision chart of the 2D (y-z) cross-section: the binary light-near-base demo case.

The case is ``demos/configs/section_binary_r2_25deg_light_near_base.toml`` (density ratio 2,
25 deg, 50/50, light grains below heavy ones, W = 20 d, h_min = 24 d, a seeded random interface
displacement of amplitude 0.1 d), run to t = 520 as a fresh ``feseg run`` process per variant.
Three observables, each against the finest run (``ref``):

* ``sigma_1``: the growth rate of the heavy species' mode-1 amplitude, the least-squares slope
  of ln amp_heavy_1(t) over the diagnostics rows in t in [150, 240] (the linear phase of the
  demo: ln A is straight there to 1 %, docs/instability-2d.md);
* ``ycom_light@450``, ``ycom_heavy@450``: the centres of mass at t = 450 (d; the 72 x 60
  reference run stops at t = 464, when f leaves [0, 1] by 5e-3 under the lid);
* ``t_cross``: the time at which y_com,light - y_com,heavy goes from negative to non-negative
  (linear interpolation, :func:`feseg.io.timeseries.crossing`; inf if never: the rows written
  before that function was used here say nan).

Cost is the feseg-reported solve time (``run_summary.json``: ``solve_s``) and, apart, the set-up
with JIT (``setup_jit_s``) and the whole-process wall time. The sweep varies one thing at a time
about the demo's settings (Q2/Q1/Q2, SUPG auto, BDF2 adaptive with v_rtol = f_atol = 1e-3, the
Jacobian reused for 3 iterations and across steps):

* the mesh: 12 x 10, 24 x 20, 36 x 30, 48 x 40 (the demo), 72 x 60 (the reference);
* the degree: 3 (Q3/Q2/Q3) on 16 x 14 (about the dofs of Q2 on 24 x 20) and 24 x 20;
* the quadrature degree of the cell integrals: 6 and 4 (default 8 = 3k + 2) on 24 x 20 and
  48 x 40;
* the stabilisation: Galerkin (``none``) against SUPG on 24 x 20 and 48 x 40;
* the time tolerances: 1e-2 and 1e-4 on 24 x 20 and 48 x 40;
* the integrator: BDF1 on 24 x 20 and 48 x 40.

Usage::

    python -m benchmarks.work_precision_2d                 # run what the CSV lacks, then chart
    python -m benchmarks.work_precision_2d --only m24,m48  # some runs
    python -m benchmarks.work_precision_2d --ranks 2       # each run under mpiexec -n 2
    python -m benchmarks.work_precision_2d --replot        # chart and table from the CSV

Each run's row in ``benchmarks/results/work_precision_2d.csv`` carries its command, the number
of ranks, the machine and the load average at its start (the machine is shared: solve times
are comparable between rows only to the load's noise; the ranks are 1 unless stated). The chart
is ``docs/work-precision-2d.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import STUDY_CONTROLLER
from feseg.io.timeseries import crossing

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "demos/configs/section_binary_r2_25deg_light_near_base.toml"
CSV = ROOT / "benchmarks/results/work_precision_2d.csv"
PNG = ROOT / "docs/work-precision-2d.png"
RUNS = Path(os.environ.get("FESEG_WP2D_RUNS", "/tmp/feseg_wp2d"))
T_END = 520.0
FIT = (150.0, 240.0)
#: y_com is compared here: the 72 x 60 reference stops at t = 464 (f leaves [0, 1] by 5e-3 at
#: the lid, the thin pure-light layer of docs/instability-2d.md section 6)
T_YCOM = 450.0

#: name -> overrides of the demo config (``--set`` syntax)
VARIANTS: dict[str, dict[str, object]] = {  # in the order they run (cheap first)
    "m24": {"numerics.cells": 24, "numerics.cells_z": 20},
    "m48": {},
    "m36": {"numerics.cells": 36, "numerics.cells_z": 30},
    "m24_quad4": {"numerics.cells": 24, "numerics.cells_z": 20, "numerics.quadrature_degree": 4},
    "m24_quad6": {"numerics.cells": 24, "numerics.cells_z": 20, "numerics.quadrature_degree": 6},
    "m24_tol1e-2": {"numerics.cells": 24, "numerics.cells_z": 20,
                    "numerics.v_rtol": 1e-2, "numerics.f_atol": 1e-2},
    "m24_tol1e-4": {"numerics.cells": 24, "numerics.cells_z": 20,
                    "numerics.v_rtol": 1e-4, "numerics.f_atol": 1e-4},
    "m24_bdf1": {"numerics.cells": 24, "numerics.cells_z": 20, "numerics.integrator": "bdf1"},
    "m24_galerkin": {"numerics.cells": 24, "numerics.cells_z": 20,
                     "numerics.stabilisation": "none"},
    "m16_q3": {"numerics.cells": 16, "numerics.cells_z": 14, "numerics.degree": 3},
    "m48_quad4": {"numerics.quadrature_degree": 4},
    "ref": {"numerics.cells": 72, "numerics.cells_z": 60},
    "m24_q3": {"numerics.cells": 24, "numerics.cells_z": 20, "numerics.degree": 3},
    "m48_quad6": {"numerics.quadrature_degree": 6},
    "m48_tol1e-2": {"numerics.v_rtol": 1e-2, "numerics.f_atol": 1e-2},
    "m48_bdf1": {"numerics.integrator": "bdf1"},
    "m48_galerkin": {"numerics.stabilisation": "none"},
    "m48_tol1e-4": {"numerics.v_rtol": 1e-4, "numerics.f_atol": 1e-4},
    "m12": {"numerics.cells": 12, "numerics.cells_z": 10},
    # the time error: the former criterion tighter, and the in-plane velocity's relative
    # tolerance (numerics.plane_rtol) that follows the instability while it is small
    "m24_tol1e-5": {"numerics.cells": 24, "numerics.cells_z": 20,
                    "numerics.v_rtol": 1e-5, "numerics.f_atol": 1e-5},
    "m24_plane1e-3": {"numerics.cells": 24, "numerics.cells_z": 20,
                      "numerics.plane_rtol": 1e-3},
    "m24_plane3e-4": {"numerics.cells": 24, "numerics.cells_z": 20,
                      "numerics.plane_rtol": 3e-4},
    "m24_plane1e-4": {"numerics.cells": 24, "numerics.cells_z": 20,
                      "numerics.plane_rtol": 1e-4, "numerics.v_rtol": 1e-4,
                      "numerics.f_atol": 1e-4},
}

#: the same for every run: to t = 520, no XDMF, few profiles, no checkpoints, and the demo
#: config's solver settings of the study (Jacobian lag 3, Newton 1e-9, automatic quadrature 8,
#: plane_rtol 0),
#: which the CSV's rows were run with: the config now has lag 10, 1e-6 and 6
#: (docs/work-precision-2d.md, "The 5-minute demo target")
COMMON = {"numerics.t_end": T_END, "output.xdmf_every": 1e9, "output.checkpoint_every": 1e9,
          "output.profile_times": "[500.0]", "output.progress_every_s": 30.0,
          "numerics.jacobian_lag": 3, "numerics.snes_rtol": 1e-9, "numerics.quadrature_degree": 0,
          **STUDY_CONTROLLER}  # plane_rtol 0 unless a variant sets it


def command(name: str, ranks: int) -> list[str]:
    """The ``feseg run`` command line of one variant."""
    py = str(Path(sys.executable))
    sets = [f"{k}={v}" for k, v in {**COMMON, **VARIANTS[name]}.items()]
    cmd = [py, "-m", "feseg.cli", "run", str(CONFIG.relative_to(ROOT)),
           "--out", str(RUNS / name)]
    for s in sets:
        cmd += ["--set", s]
    if ranks > 1:
        cmd = [str(Path(sys.executable).parent / "mpiexec"), "-n", str(ranks), *cmd]
    return cmd


def observables(outdir: Path) -> dict[str, float]:
    """sigma_1 (slope of ln amp_heavy_1 on FIT), y_com at T_YCOM and t_cross of one run (the
    ones its diagnostics reach)."""
    with open(outdir / "diagnostics.csv") as fh:
        rows = list(csv.DictReader(fh))
    col = {k: np.array([float(r[k]) for r in rows]) for k in
           ("t", "amp_heavy_1", "ycom_light", "ycom_heavy")}
    t = col["t"]
    sel = (t >= FIT[0] - 1e-9) & (t <= FIT[1] + 1e-9)
    if sel.sum() < 3:
        raise RuntimeError(f"{outdir}: fewer than 3 rows in the fit window {FIT}")
    slope = np.polyfit(t[sel], np.log(col["amp_heavy_1"][sel]), 1)[0]
    out = {"sigma_1": float(slope),
           "t_cross": crossing(t, col["ycom_light"], col["ycom_heavy"])}
    if t[-1] >= T_YCOM - 1e-9:
        for s in ("light", "heavy"):
            out[f"ycom_{s}@450"] = float(np.interp(T_YCOM, t, col[f"ycom_{s}"]))
    return out


def run_one(name: str, ranks: int) -> dict:
    """Run one variant as a fresh process; its costs and observables."""
    cmd = command(name, ranks)
    load = os.getloadavg()[0]
    print(f"[wp2d] {name}: {shlex.join(cmd)}", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    (RUNS / f"{name}.log").write_text(proc.stdout + proc.stderr)
    row: dict = {"name": name, "ranks": ranks, "status": "ok" if proc.returncode == 0 else
                 f"exit {proc.returncode}", "wall_s": round(wall, 2),
                 "load_at_start": round(load, 2)}
    summ = RUNS / name / "run_summary.json"
    if summ.exists():
        s = json.loads(summ.read_text())
        row.update(t_reached=s["t"], steps=s["steps"], rejected=s["rejected"],
                   newton_its=s["newton_its"], setup_jit_s=round(s["setup_jit_s"], 2),
                   solve_s=round(s["solve_s"], 2), output_s=round(s["output_s"], 2))
    if row.get("t_reached", 0.0) >= FIT[1]:
        row.update(observables(RUNS / name))
    _describe(row, name, ranks)
    print(f"[wp2d] {name}: " + ", ".join(f"{k}={v}" for k, v in row.items()
                                         if k not in ("command", "machine")), flush=True)
    return row


def collect(name: str, ranks: int) -> dict:
    """The row of a run that finished in its folder without this driver watching it (its
    whole-process wall time is then unknown)."""
    summ = json.loads((RUNS / name / "run_summary.json").read_text())
    row: dict = {"name": name, "ranks": ranks, "wall_s": "", "load_at_start": "",
                 "status": "ok" if summ["t"] >= T_END - 1e-9 else f"stopped at {summ['t']:g}",
                 "t_reached": summ["t"], "steps": summ["steps"], "rejected": summ["rejected"],
                 "newton_its": summ["newton_its"], "setup_jit_s": round(summ["setup_jit_s"], 2),
                 "solve_s": round(summ["solve_s"], 2), "output_s": round(summ["output_s"], 2)}
    if row["t_reached"] >= FIT[1]:
        row.update(observables(RUNS / name))
    return _describe(row, name, ranks)


def _describe(row: dict, name: str, ranks: int) -> dict:
    """Add the variant's settings, the machine and the command to a row."""
    over = VARIANTS[name]
    row.update(cells=over.get("numerics.cells", 48), cells_z=over.get("numerics.cells_z", 40),
               degree=over.get("numerics.degree", 2),
               quadrature=over.get("numerics.quadrature_degree", 0),
               stabilisation=over.get("numerics.stabilisation", "auto"),
               tol=over.get("numerics.v_rtol", 1e-3),
               integrator=over.get("numerics.integrator", "bdf2"),
               machine=f"{platform.node()} {os.cpu_count()} cores",
               command=shlex.join(command(name, ranks)).replace(str(ROOT) + "/", ""))
    return row


def unknowns(ny: int, nz: int, k: int) -> int:
    """Unknowns of the periodic Q_k (u, 3 components) / Q_{k-1} (p) / Q_k (f) section plus the
    lid multiplier: (k ny + 1) k nz nodes per Q_k field (z periodic)."""
    nodes = lambda q: (q * ny + 1) * q * nz
    return 4 * nodes(k) + nodes(k - 1) + 1


def work(row: dict) -> float:
    """The load-free cost measure of a run: Newton iterations x unknowns (10^6)."""
    n = unknowns(int(row["cells"]), int(row["cells_z"]), int(row["degree"]))
    return float(row["newton_its"]) * n / 1e6


def read_rows() -> list[dict]:
    """The CSV's rows (numbers as floats where they parse)."""
    if not CSV.exists():
        return []
    with open(CSV) as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v)
            except (TypeError, ValueError):
                pass
    return rows


FIELDS = ["name", "status", "cells", "cells_z", "degree", "quadrature", "stabilisation", "tol",
          "integrator", "ranks", "unknowns", "t_reached", "steps", "rejected", "newton_its",
          "work_Mdof_its", "setup_jit_s",
          "solve_s", "output_s", "wall_s", "load_at_start", "sigma_1", "ycom_light@450",
          "ycom_heavy@450", "t_cross", "err_sigma_1", "err_ycom@450", "err_t_cross", "machine",
          "command"]


def add_errors(rows: list[dict]) -> None:
    """Refresh each row's observables from its run folder (when it is there), then the errors
    against the ``ref`` row: relative for sigma_1, in d for y_com (max of the two species), in
    time units for t_cross. A run that stopped early keeps the observables it reached."""
    for r in rows:
        diag = RUNS / r["name"] / "diagnostics.csv"
        if diag.exists() and isinstance(r.get("t_reached"), float) and r["t_reached"] >= FIT[1]:
            r.update(observables(RUNS / r["name"]))
    for r in rows:
        if isinstance(r.get("newton_its"), float | int):
            r["unknowns"] = unknowns(int(r["cells"]), int(r["cells_z"]), int(r["degree"]))
            r["work_Mdof_its"] = work(r)
    ref = time_converged_reference(rows)
    for r in rows:
        if r["name"] == "ref":
            continue
        if isinstance(r.get("sigma_1"), float) and isinstance(ref.get("sigma_1"), float):
            r["err_sigma_1"] = abs(r["sigma_1"] / ref["sigma_1"] - 1.0)
        if all(isinstance(x.get(f"ycom_{s}@450"), float) for x in (r, ref)
               for s in ("light", "heavy")):
            r["err_ycom@450"] = max(abs(r[f"ycom_{s}@450"] - ref[f"ycom_{s}@450"])
                                    for s in ("light", "heavy"))
        if all(isinstance(x.get("t_cross"), float) and np.isfinite(x["t_cross"])
               for x in (r, ref)):
            r["err_t_cross"] = abs(r["t_cross"] - ref["t_cross"])


#: the observables a reference gives
OBSERVABLES = ("sigma_1", "t_cross", "ycom_light@450", "ycom_heavy@450")
#: the 24 x 20 time-tolerance sequence of the time correction (former criterion, 1e-3..1e-5)
TIME_SEQUENCE = ("m24", "m24_tol1e-4", "m24_tol1e-5")


def richardson_limit(x1: float, x2: float, x3: float) -> float:
    """The limit of a geometrically converging sequence x1, x2, x3 (equal tolerance ratios):
    x3 + (x3 - x2) r / (1 - r), r = (x3 - x2) / (x2 - x1); x3 if it does not shrink."""
    d1, d2 = x2 - x1, x3 - x2
    r = d2 / d1 if d1 != 0.0 else 1.0
    return x3 + d2 * r / (1.0 - r) if 0.0 < r < 1.0 else x3


def time_converged_reference(rows: list[dict]) -> dict:
    """The reference converged in space and in time: the 72 x 60 run (``ref``, at the default
    tolerance) plus the time correction of 24 x 20, the Richardson limit of its tolerance
    sequence :data:`TIME_SEQUENCE` minus its default-tolerance value (the mesh and time errors
    taken as additive). The plain ``ref`` if the sequence is not complete."""
    by = {r["name"]: r for r in rows}
    ref = dict(by.get("ref", {}))
    seq = [by.get(n, {}) for n in TIME_SEQUENCE]
    for k in OBSERVABLES:
        vals = [r.get(k) for r in seq]
        if isinstance(ref.get(k), float) and all(isinstance(v, float) and np.isfinite(v)
                                                 for v in vals):
            ref[k] = ref[k] + richardson_limit(*vals) - vals[0]
    return ref


def write_rows(rows: list[dict], argv: list[str]) -> None:
    """The CSV, one row per run, sorted in :data:`VARIANTS` order."""
    order = list(VARIANTS)
    rows.sort(key=lambda r: order.index(r["name"]) if r["name"] in order else 99)
    add_errors(rows)
    CSV.parent.mkdir(parents=True, exist_ok=True)
    with open(CSV, "w", newline="") as fh:
        fh.write(f"# python -m benchmarks.work_precision_2d {shlex.join(argv)}\n"
                 f"# case {CONFIG.relative_to(ROOT)} to t = {T_END:g}; errors against ref "
                 "(72 x 60) plus the time correction of 24 x 20 (time_converged_reference)\n")
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v)
                        for k, v in r.items()})


def family(name: str) -> str:
    """The sweep a run belongs to (its marker in the chart)."""
    if name in ("m12", "m24", "m36", "m48"):
        return "mesh (Q2/Q1/Q2, SUPG, BDF2 1e-3)"
    for key, label in (("q3", "degree 3"), ("quad", "quadrature degree"), ("galerkin", "Galerkin"),
                       ("tol", "time tolerance"), ("plane", "in-plane tolerance"),
                       ("bdf1", "BDF1")):
        if key in name:
            return label
    return "reference"


def plot(rows: list[dict]) -> None:
    """Three panels: each error against the solve time, one marker per sweep."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["name"] != "ref" and isinstance(r.get("work_Mdof_its"), float)]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    marks = dict(zip(["mesh (Q2/Q1/Q2, SUPG, BDF2 1e-3)", "degree 3", "quadrature degree",
                      "Galerkin", "time tolerance", "in-plane tolerance", "BDF1"], "osPD^*v",
                     strict=True))
    keys = (("err_sigma_1", "relative error of the mode-1 growth rate"),
            ("err_ycom@450", "|y_com - y_com,ref| at t = 450 (d)"),
            ("err_t_cross", "|t_cross - t_cross,ref|"))
    for ax, (key, label) in zip(axes, keys, strict=True):
        for fam, m in marks.items():
            sel = [r for r in ok if family(r["name"]) == fam and isinstance(r.get(key), float)]
            if not sel:
                continue
            x = [r["work_Mdof_its"] for r in sel]
            y = [max(r[key], 1e-8) for r in sel]
            ax.loglog(x, y, m + ("-" if fam.startswith("mesh") else ""), label=fam)
            for r, xi, yi in zip(sel, x, y, strict=True):
                stop = "" if r["status"] == "ok" else f" (stops t={r['t_reached']:.0f})"
                ax.annotate(r["name"] + stop, (xi, yi), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        ax.set_xlabel("work: Newton iterations x unknowns (10^6)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, loc="center right")
    fig.suptitle("2D binary light-near-base section: error against work; the reference is "
                 "converged in space (72 x 60) and in time (24 x 20's 1e-3, 1e-4, 1e-5 limit)",
                 fontsize=10)
    fig.tight_layout()
    PNG.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(PNG, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the missing (or the named) variants, write the CSV and the chart."""
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated variant names")
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--replot", action="store_true")
    ap.add_argument("--rerun", action="store_true", help="rerun even if the CSV has the row")
    ap.add_argument("--collect", default="",
                    help="comma-separated variants whose runs finished in their folders: "
                         "record them without rerunning")
    args = ap.parse_args(argv)
    rows = read_rows()
    for name in [n for n in args.collect.split(",") if n]:
        rows = [r for r in rows if r["name"] != name] + [collect(name, args.ranks)]
        write_rows(rows, argv)
    if not args.replot and not args.collect:
        names = [n for n in args.only.split(",") if n] or list(VARIANTS)
        unknown = set(names) - set(VARIANTS)
        if unknown:
            raise SystemExit(f"--only: unknown variants {sorted(unknown)}; "
                             f"allowed: {', '.join(VARIANTS)}")
        done = {r["name"] for r in rows if r["status"] == "ok"}
        RUNS.mkdir(parents=True, exist_ok=True)
        for name in names:
            if name in done and not args.rerun:
                continue
            row = run_one(name, args.ranks)
            rows = [r for r in read_rows() if r["name"] != name] + [row]
            write_rows(rows, argv)
    write_rows(rows, argv)
    plot(read_rows())
    failed = [r["name"] for r in rows if r["status"] != "ok"]
    if failed:
        print(f"[wp2d] failed: {failed}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
