"""Work-precision study of the main 1D case: feseg against the method-of-lines peer.

The main case (binary, density ratio 2, theta = 25 deg, 50/50 well mixed, from rest, to
t = 6000) is run by feseg over a sweep of grids (25 to 800 cells), element degrees (P1, P2),
integrators (BDF1, BDF2) with fixed dt and with adaptive dt at several tolerances, and by the
peer (``benchmarks/baselines/mol_chute.py``, finite volumes + ``solve_ivp`` BDF) over grids and
tolerances. Every run is a fresh subprocess, so its timings and its peak memory are clean.

Errors are measured against a converged reference that feseg computes itself (P2, 1600 cells,
BDF2 with tolerances 1e-6), which the finest peer runs confirm independently:

* ``ycom_err``: max over t in {0, 10, ..., 6000} of |y_com - y_com_ref| (both species, in d);
* ``fL_L2_t500``, ``fL_L2_t6000``: ||f_L - f_L,ref||_L2(0, h) at t = 500 and 6000 (d^1/2),
  integrated exactly (3-point Gauss on 1600 sub-intervals; the FE fields are evaluated, the
  peer's cell values are joined linearly between cell centres), compared at equal y/h;
* ``vavg_err``: max over t of |v_avg - v_avg,ref| (sqrt(g d)), and relative to max v_avg,ref.

Usage::

    python -m benchmarks.work_precision                 # full sweep (~7 min wall, one core)
    python -m benchmarks.work_precision --quick         # 6 runs (~15 s), the smoke test
    python -m benchmarks.work_precision --replot        # redraw the PNG from the CSV
    python -m benchmarks.work_precision --append        # run only what the CSV lacks

The CSV (``benchmarks/results/work_precision.csv``) has one row per run plus one row of machine
information; the command that produced it is in its header comment. The reference is cached in
``benchmarks/results/reference_1d.npz`` (``--new-reference`` recomputes it).

feseg profiles at exact times come from the interpolated state that feseg uses for its own
outputs: the worker subclasses :class:`feseg.models.column.ChuteModel` and passes it to
:func:`feseg.run.simulate` as ``model_class`` (``profiles`` is wrapped to evaluate the FE field
at the Gauss points whenever a raw profile is written). That is the only hook into feseg;
nothing in the solver changes.

A run that crashes or fails is listed with its status; the benchmark then exits with status 1
(after writing the CSV and the chart of the runs that completed). So does a ``--quick`` run
whose targets do not reach their accuracy.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import io
import json
import math
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import BINARY

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
CSV_PATH = RESULTS / "work_precision.csv"
REF_PATH = RESULTS / "reference_1d.npz"
PNG_PATH = ROOT / "docs" / "work-precision-1d.png"

T_END = 6000.0
EVERY = 10.0
PROFILE_TIMES = (500.0, 6000.0)
ACCURACY = 0.01  # the y_com accuracy of the targets (d)
PEER_EPS = 1e-5  # the peer's |gdot| regularisation, set to feseg's rheology.shear_rate_eps

MAIN_CASE = {
    "chute": {"theta_deg": 25.0},
    "mixture": {**BINARY, "initial": "mixed"},
}
REFERENCE = {"solver": "feseg", "cells": 1600, "degree": 2, "integrator": "bdf2",
             "adaptive": True, "tol": 1e-6}


def gauss_xi(subintervals: int = 1600) -> tuple[np.ndarray, np.ndarray]:
    """3-point Gauss nodes and weights on a uniform partition of [0, 1]."""
    g, w = np.polynomial.legendre.leggauss(3)
    left = np.arange(subintervals) / subintervals
    half = 0.5 / subintervals
    xi = (left[:, None] + half * (g[None, :] + 1.0)).ravel()
    wt = np.tile(half * w, subintervals)
    return xi, wt


XI, XI_W = gauss_xi()
T_GRID = np.arange(0.0, T_END + 0.5 * EVERY, EVERY)


# ---------------------------------------------------------------------------- runners
def method_name(p: dict) -> str:
    """Line label of a run: one line per method in the chart."""
    if p["solver"] == "peer":
        return f"peer (MoL FV + solve_ivp BDF, h-interval {p['h_interval']:g})"
    step = "adaptive" if p["adaptive"] else "fixed dt"
    grade = f", graded {p['grading']:g}" if p.get("grading") else ""
    jit = f" [JIT {p['jit']} cache]" if p.get("jit") else ""
    exp = ""
    parts = ([f"{p['lu']} LU"] if p.get("lu") else []) + (["loose Newton"] if p.get("extra")
                                                           else [])
    if parts:
        exp = f" [experiment: {', '.join(parts)}]"
    return f"feseg P{p['degree']} {p['integrator'].upper()} {step}{grade}{jit}{exp}"


def feseg_overrides(p: dict, t_end: float = T_END) -> list[str]:
    """feseg config overrides of a run description."""
    ov = [
        f"numerics.cells={p['cells']}",
        f"numerics.degree={p['degree']}",
        f"numerics.integrator={p['integrator']}",
        f"numerics.adaptive={'true' if p['adaptive'] else 'false'}",
        f"numerics.t_end={t_end}",
        f"output.every={EVERY}",
        "output.xdmf_every=1e9",
        "output.checkpoint_every=1e9",
        "output.profile_average=false",
        "output.progress_every_s=0",
        "output.profile_times=[" + ", ".join(f"{t:g}" for t in PROFILE_TIMES) + "]",
    ]
    if p["adaptive"]:
        # h_rtol as measured (1e-6; "auto" would take the 1e-6 reference's to 1e-7)
        ov += [f"numerics.v_rtol={p['tol']}", f"numerics.f_atol={p['tol']}",
               "numerics.h_rtol=1e-6"]
        if "dt" in p:
            ov.append(f"numerics.dt={p['dt']}")
    else:
        ov.append(f"numerics.dt={p['dt']}")
    if p.get("grading"):
        ov.append(f"numerics.surface_grading={p['grading']}")
    for k, v in p.get("extra", {}).items():
        ov.append(f"{k}={v}")
    return ov


def _jit_files() -> int:
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fenics"
    return sum(1 for _ in cache.glob("*.so")) if cache.is_dir() else 0


def run_feseg(p: dict) -> dict:
    """One feseg run in this process; returns scalars and trajectories."""
    t_imp = time.perf_counter()
    import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
    from mpi4py import MPI

    from dolfinx import fem, geometry

    import feseg.run as frun
    from feseg.models.column import ChuteModel
    from feseg.params import load_config

    import_s = time.perf_counter() - t_imp
    stash: list[tuple[float, np.ndarray]] = []

    class ProfiledModel(ChuteModel):
        """ChuteModel whose raw profile outputs also evaluate f_L at the Gauss points, and
        (an experiment, ``p["lu"]``) whose LU factorisation uses another package."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            if p.get("lu"):
                self.snes.getKSP().getPC().setFactorSolverType(p["lu"])

        def profiles(self, state=None, fields=None):
            out = super().profiles(state, fields=fields)
            if fields is None:  # a raw profile (diagnostics rows ask for the f_i only)
                stash.append((self.h, _eval_f_first(self, fem, geometry)))
            return out

    cfg = load_config(MAIN_CASE, feseg_overrides(p))
    jit_before = _jit_files()
    t0 = time.perf_counter()
    try:
        res = frun.simulate(cfg, None, comm=MPI.COMM_SELF, progress=False,
                            prefix=f"wp{os.getpid()}_", model_class=ProfiledModel)
        status = "ok"
    except frun.SimulationError as e:
        status, res = f"failed: {e}", None
    run_s = time.perf_counter() - t0
    out: dict = {"status": status, "import_s": import_s, "jit_compiled": _jit_files() > jit_before}
    if res is None:
        return out
    s = res.stats
    rows = res.rows
    t = np.array([r["t"] for r in rows])
    if t.size != T_GRID.size or np.abs(t - T_GRID).max() > 1e-6:
        raise RuntimeError("unexpected diagnostics times")
    if len(stash) != len(PROFILE_TIMES):
        raise RuntimeError(f"expected {len(PROFILE_TIMES)} raw profiles, got {len(stash)}")
    min_f = min(float(np.min(res.model.species_values(res.model.w.x.array))), 1.0)
    out.update(
        setup_s=s.setup_s, solve_s=s.solve_s, output_s=s.output_s, run_s=run_s,
        steps=s.steps, rejected=s.rejected, newton_its=s.newton_its, linear_its=s.linear_its,
        ycom_light=np.array([r["ycom_light"] for r in rows]),
        ycom_heavy=np.array([r["ycom_heavy"] for r in rows]),
        v_avg=np.array([r["v_avg"] for r in rows]),
        h=np.array([r["h"] for r in rows]),
        prof_fL=np.array([f for _, f in stash]),
        prof_h=np.array([h for h, _ in stash]),
        min_f_final=min_f,
        rejections=[list(r) for r in s.rejections[:20]],
    )
    return out


def _eval_f_first(model, fem, geometry) -> np.ndarray:
    """f of the first species (the light one) of ``model.w_tmp`` at y = XI h."""
    msh = model.msh
    fsub = model.w_tmp.sub(1).collapse()
    pts = np.zeros((XI.size, 3))
    pts[:, 0] = np.clip(XI * model.h, 0.0, model.h)
    tree = geometry.bb_tree(msh, msh.topology.dim)
    cand = geometry.compute_collisions_points(tree, pts)
    cells = geometry.compute_colliding_cells(msh, cand, pts)
    idx = np.array([cells.links(i)[0] for i in range(XI.size)], dtype=np.int32)
    vals = fsub.eval(pts, idx)
    return np.asarray(vals)[:, 0].copy()


def run_peer(p: dict) -> dict:
    """One peer run in this process (steps counted by wrapping solve_ivp)."""
    t_imp = time.perf_counter()
    from benchmarks.baselines import mol_chute

    import_s = time.perf_counter() - t_imp
    counter = {"steps": 0, "calls": 0}
    orig = mol_chute.solve_ivp

    def counting(*args, **kwargs):
        sol = orig(*args, **kwargs)
        counter["steps"] += len(sol.t) - 1
        counter["calls"] += 1
        return sol

    mol_chute.solve_ivp = counting
    t0 = time.perf_counter()
    try:
        res = mol_chute.solve(cells=p["cells"], rtol=p["rtol"], atol=p["rtol"] * p["atol_factor"],
                              h_update_interval=p["h_interval"], t_end=T_END,
                              output_times=T_GRID, eps=p.get("eps", PEER_EPS))
        status = "ok"
    except RuntimeError as e:
        status, res = f"failed: {e}", None
    finally:
        mol_chute.solve_ivp = orig
    run_s = time.perf_counter() - t0
    out: dict = {"status": status, "import_s": import_s, "jit_compiled": False}
    if res is None:
        return out
    n = p["cells"]
    xc = (np.arange(n) + 0.5) / n
    prof, prof_h = [], []
    for tp in PROFILE_TIMES:
        k = int(np.argmin(np.abs(res["t"] - tp)))
        prof.append(np.interp(XI, xc, res["f_hist"][k, 0]))
        prof_h.append(res["h"][k])
    out.update(
        setup_s=0.0, solve_s=float(res["wall_s"]), output_s=0.0, run_s=run_s,
        steps=counter["steps"], rejected=0, newton_its=0, linear_its=0,
        nfev=int(res["nfev"]), njev=int(res["njev"]), nlu=int(res["nlu"]),
        ycom_light=res["ycom"][:, 0], ycom_heavy=res["ycom"][:, 1], v_avg=res["v_avg"],
        h=res["h"], prof_fL=np.array(prof), prof_h=np.array(prof_h),
        min_f_final=float(res["f"].min()), rejections=[],
    )
    return out


def worker(p: dict, out_path: str) -> None:
    """Subprocess entry: run one case, write its result (npz) and peak memory."""
    t0 = time.perf_counter()
    res = run_feseg(p) if p["solver"] == "feseg" else run_peer(p)
    res["peak_mem_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    res["process_s"] = time.perf_counter() - t0
    arrays = {k: v for k, v in res.items() if isinstance(v, np.ndarray)}
    scalars = {k: v for k, v in res.items() if not isinstance(v, np.ndarray)}
    np.savez(out_path, meta=json.dumps(scalars, default=float), **arrays)


def run_subprocess(p: dict, timeout: float = 900.0) -> dict:
    """Run one case in a fresh single-threaded Python process."""
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""))
    if p.get("cache_dir"):  # dolfinx's JIT cache lives in $XDG_CACHE_HOME/fenics
        env["XDG_CACHE_HOME"] = p["cache_dir"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "res.npz"
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "benchmarks.work_precision", "--worker", json.dumps(p),
             "--worker-out", str(out)],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout, check=False)
        wall = time.perf_counter() - t0
        if proc.returncode != 0 or not out.exists():
            return {"status": f"crashed (rc {proc.returncode}): {proc.stderr.strip()[-300:]}",
                    "wall_total_s": wall}
        with np.load(out) as z:
            res = json.loads(str(z["meta"]))
            res.update({k: z[k] for k in z.files if k != "meta"})
    res["wall_total_s"] = wall
    return res


# ---------------------------------------------------------------------------- errors
def l2_profile(f: np.ndarray, h: float, f_ref: np.ndarray, h_ref: float) -> float:
    """||f - f_ref||_L2(0, h_ref) with both profiles given at y/h = XI."""
    del h  # compared at equal y/h; the heights differ by < 1e-4 d
    return float(math.sqrt(h_ref * np.sum(XI_W * (f - f_ref) ** 2)))


def errors(res: dict, ref: dict) -> dict:
    """The error measures of a run against the reference (see the module docstring)."""
    if not str(res.get("status", "")).startswith("ok"):
        return {}
    e_l = float(np.max(np.abs(res["ycom_light"] - ref["ycom_light"])))
    e_h = float(np.max(np.abs(res["ycom_heavy"] - ref["ycom_heavy"])))
    ev = float(np.max(np.abs(res["v_avg"] - ref["v_avg"])))
    out = {
        "ycom_err_light": e_l, "ycom_err_heavy": e_h, "ycom_err": max(e_l, e_h),
        "ycom_final_err": float(max(abs(res["ycom_light"][-1] - ref["ycom_light"][-1]),
                                    abs(res["ycom_heavy"][-1] - ref["ycom_heavy"][-1]))),
        "vavg_err": ev, "vavg_relerr": ev / float(np.max(ref["v_avg"])),
        "h_err": float(np.max(np.abs(res["h"] - ref["h"]))),
    }
    for k, tp in enumerate(PROFILE_TIMES):
        out[f"fL_L2_t{tp:g}"] = l2_profile(res["prof_fL"][k], res["prof_h"][k],
                                           ref["prof_fL"][k], ref["prof_h"][k])
    return out


def load_reference(recompute: bool = False) -> dict:
    """The converged feseg reference (cached in REF_PATH)."""
    if REF_PATH.exists() and not recompute:
        with np.load(REF_PATH) as z:
            ref = {k: z[k] for k in z.files}
        ref["meta"] = json.loads(str(ref["meta"]))
        return ref
    print(f"computing the reference {REFERENCE} ...", flush=True)
    res = run_subprocess(REFERENCE, timeout=3600)
    if res.get("status") != "ok":
        raise RuntimeError(f"reference run failed: {res.get('status')}")
    keys = ("ycom_light", "ycom_heavy", "v_avg", "h", "prof_fL", "prof_h")
    meta = {k: v for k, v in res.items() if not isinstance(v, np.ndarray)}
    meta["params"] = REFERENCE
    RESULTS.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(REF_PATH, meta=json.dumps(meta, default=float), t=T_GRID,
                        **{k: res[k] for k in keys})
    return load_reference()


# ---------------------------------------------------------------------------- sweep
def sweep(quick: bool) -> list[dict]:
    """The runs of the study (``quick``: a handful, for a smoke test)."""
    runs: list[dict] = []

    def fe(cells, degree, integrator, adaptive, tol=None, dt=None, **kw):
        p = {"solver": "feseg", "cells": cells, "degree": degree, "integrator": integrator,
             "adaptive": adaptive, **kw}
        if adaptive:
            p["tol"] = tol
        else:
            p["dt"] = dt
        runs.append(p)

    def peer(cells, rtol, h_interval, atol_factor=None):
        atol_factor = 1e-2 if atol_factor is None else atol_factor
        runs.append({"solver": "peer", "cells": cells, "rtol": rtol, "h_interval": h_interval,
                     "atol_factor": atol_factor})

    if quick:  # "expect": the y_com error each reaches (about twice the measured one)
        fe(25, 2, "bdf2", True, tol=1e-3, expect=0.05)
        fe(100, 2, "bdf2", True, tol=1e-3, expect=ACCURACY)
        fe(50, 1, "bdf2", True, tol=1e-3, expect=0.05)
        fe(50, 2, "bdf1", True, tol=1e-3, expect=0.06)
        fe(50, 2, "bdf2", False, dt=20.0, expect=0.06)
        peer(50, 1e-4, 10.0)
        runs[-1]["expect"] = ACCURACY
        return runs
    grids = (25, 50, 100, 200, 400, 800)
    for degree in (2, 1):
        for cells in grids:
            for tol in (1e-2, 1e-3, 1e-4, 1e-5):
                fe(cells, degree, "bdf2", True, tol=tol)
    for degree in (2, 1):
        for cells in (25, 100, 400):
            for tol in (1e-2, 1e-3, 1e-4):
                fe(cells, degree, "bdf1", True, tol=tol)
    for cells in (25, 50, 100, 200):  # grading towards the free surface (cells shrink 2x)
        for tol in (1e-3, 1e-4):
            fe(cells, 2, "bdf2", True, tol=tol, grading=0.5)
    for cells in (50, 200):
        for dt in (40.0, 10.0, 2.5):
            fe(cells, 2, "bdf2", False, dt=dt)
        for dt in (10.0, 2.5, 1.0):
            fe(cells, 2, "bdf1", False, dt=dt)
    # JIT: the default main case (100 cells, P2, BDF2, tol 1e-3) with an empty cache, then again
    cache = tempfile.mkdtemp(prefix="feseg_wp_jit_")
    for state in ("cold", "warm"):
        fe(100, 2, "bdf2", True, tol=1e-3, jit=state, cache_dir=cache)
    # experiments (not feseg's defaults): MUMPS instead of PETSc's own LU (the serial default
    # since the stepper refactoring; MUMPS is what runs under MPI), and a looser Newton
    for cells, tol in ((50, 1e-3), (100, 1e-3), (800, 1e-3)):
        fe(cells, 2, "bdf2", True, tol=tol, lu="mumps")
    for cells, tol, grading in ((25, 1e-3, 0.5), (25, 1e-2, 0.5), (50, 1e-2, 0.0),
                                (50, 1e-3, 0.0)):
        fe(cells, 2, "bdf2", True, tol=tol,
           extra={"numerics.snes_rtol": 1e-4, "numerics.snes_atol": 1e-6},
           **({"grading": grading} if grading else {}))
    # the peer as written (its defaults rtol 1e-6, atol 1e-8; h updated every 1.0, close to
    # the paper's 0.1); 400 cells is the independent confirmation of the reference ...
    for cells in (25, 50, 100, 200, 400):
        peer(cells, 1e-6, 1.0)
    peer(100, 1e-3, 1.0)  # rtol hardly changes its cost: the 6000 h-intervals set it
    # ... and tuned: h updated every 10 or 20 (the h lag stays below ~5e-3 d in y_com)
    for cells in (25, 50, 100, 200, 400):
        peer(cells, 1e-3, 10.0)
    for cells in (25, 35, 50, 100):
        peer(cells, 1e-3, 20.0)
    return runs


# ---------------------------------------------------------------------------- output
COLUMNS = [
    "solver", "method", "cells", "degree", "integrator", "stepping", "tol", "dt", "rtol",
    "h_interval", "status", "wall_total_s", "import_s", "setup_s", "jit_compiled", "solve_s",
    "output_s", "steps", "rejected", "newton_its", "linear_its", "nfev", "njev", "nlu",
    "peak_mem_mb", "ycom_err", "ycom_err_light", "ycom_err_heavy", "ycom_final_err",
    "fL_L2_t500", "fL_L2_t6000", "vavg_err", "vavg_relerr", "h_err", "ycom_heavy_6000",
    "v_avg_6000", "min_f_final", "notes",
]


def machine_info() -> dict:
    """CPU, cores, load and library versions (one CSV row)."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    vers = []
    for mod in ("numpy", "scipy", "dolfinx", "petsc4py"):
        try:
            out = subprocess.run([sys.executable, "-c",
                                  f"import dolfinx_solver, {mod}; print({mod}.__version__)"],
                                 capture_output=True, text=True, check=False, timeout=60)
            vers.append(f"{mod} {out.stdout.strip() or '?'}")
        except (OSError, subprocess.SubprocessError):
            vers.append(f"{mod} ?")
    try:
        git = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        git = "?"
    note = (f"feseg git {git}; cpu={cpu}; cores={os.cpu_count()}; "
            f"load1={os.getloadavg()[0]:.2f}; "
            f"python={platform.python_version()}; {'; '.join(vers)}; "
            f"date={datetime.datetime.now().isoformat(timespec='seconds')}; "
            "workers single-threaded (OMP/OPENBLAS_NUM_THREADS=1)")
    return {"solver": "machine", "method": "machine info", "status": "info", "notes": note}


def csv_row(p: dict, res: dict, err: dict) -> dict:
    """One CSV row of a run."""
    row = {"solver": p["solver"], "method": method_name(p), "cells": p["cells"],
           "status": res.get("status", "")}
    if p["solver"] == "feseg":
        row.update(degree=p["degree"], integrator=p["integrator"],
                   stepping="adaptive" if p["adaptive"] else "fixed",
                   tol=p.get("tol", ""), dt=p.get("dt", ""))
    else:
        row.update(degree=0, integrator="scipy BDF", stepping="adaptive", rtol=p["rtol"],
                   h_interval=p["h_interval"])
    for k in ("wall_total_s", "import_s", "setup_s", "jit_compiled", "solve_s", "output_s",
              "steps", "rejected", "newton_its", "linear_its", "nfev", "njev", "nlu",
              "peak_mem_mb", "min_f_final"):
        if k in res:
            row[k] = res[k]
    row.update(err)
    if "ycom_heavy" in res:
        row["ycom_heavy_6000"] = float(res["ycom_heavy"][-1])
        row["v_avg_6000"] = float(res["v_avg"][-1])
    notes = []
    if p["solver"] == "feseg" and not p["adaptive"] and res.get("rejected"):
        notes.append("fixed dt with rejections (dt/4 after a bounds or SNES failure, then kept)")
    if p["solver"] == "peer":
        notes.append(f"atol = {p['atol_factor']:g} rtol")
    row["notes"] = "; ".join(notes)
    return row


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_csv(path: Path, rows: list[dict], command: str) -> None:
    """The CSV with a header comment (command, reference, error definitions)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    buf.write(f"# command: {command}\n")
    buf.write(f"# reference: feseg {json.dumps(REFERENCE)}; errors: see benchmarks/"
              "work_precision.py (y_com max over t in d; f_L L2 at t=500, 6000 in d^0.5; "
              "v_avg max over t)\n")
    w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r.get(k, "")) for k in COLUMNS})
    path.write_text(buf.getvalue())


def read_csv(path: Path) -> list[dict]:
    """Rows of the CSV (numbers as floats where they parse)."""
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    out = []
    for r in csv.DictReader(lines):
        row = {}
        for k, v in r.items():
            try:
                row[k] = float(v)
            except (TypeError, ValueError):
                row[k] = v
        out.append(row)
    return out


# ---------------------------------------------------------------------------- analysis
def pareto(points: list[tuple[float, float, dict]]) -> list[tuple[float, float, dict]]:
    """Lower-left envelope (cost, error): each point is cheaper than every more accurate one."""
    pts = sorted(points, key=lambda p: (p[0], p[1]))
    out, best = [], math.inf
    for c, e, r in pts:
        if e < best:
            out.append((c, e, r))
            best = e
    return out


def cost(r: dict) -> float:
    """Wall time of the solve (feseg: solve_s, JIT and outputs excluded; peer: solve wall)."""
    return float(r["solve_s"])


def summarise(rows: list[dict]) -> dict:
    """The target numbers: cheapest runs at ACCURACY, speed-up, slope in cells, memory."""
    ok = [r for r in rows if r.get("status") == "ok" and isinstance(r.get("ycom_err"), float)
          and "[" not in r["method"]]
    fe = [r for r in ok if r["solver"] == "feseg"]
    pe = [r for r in ok if r["solver"] == "peer"]
    pe_default = [r for r in pe if r["h_interval"] == 1.0]
    out: dict = {}

    def cheapest(rs):
        good = [r for r in rs if r["ycom_err"] <= ACCURACY]
        return min(good, key=cost) if good else None

    out["feseg"] = cheapest(fe)
    out["feseg_fixed"] = cheapest([r for r in fe if r["stepping"] == "fixed"])
    out["peer_default"] = cheapest(pe_default)
    out["peer"] = cheapest(pe)
    # slope of solve time in cells, P2 BDF2 adaptive at each tolerance
    slopes = {}
    for tol in sorted({r["tol"] for r in fe if r["stepping"] == "adaptive"}):
        sel = sorted((r for r in fe if r["method"] == "feseg P2 BDF2 adaptive"
                      and r["tol"] == tol),
                     key=lambda r: r["cells"])
        if len(sel) >= 3:
            x = np.log([r["cells"] for r in sel])
            y = np.log([cost(r) for r in sel])
            ys = np.log([cost(r) / r["steps"] for r in sel])
            big = np.array([r["cells"] >= 100 for r in sel])
            slopes[tol] = {
                "all": float(np.polyfit(x, y, 1)[0]),
                "ge100": float(np.polyfit(x[big], y[big], 1)[0]) if big.sum() >= 2 else math.nan,
                "per_step_ge100": (float(np.polyfit(x[big], ys[big], 1)[0])
                                   if big.sum() >= 2 else math.nan),
                "cells": [r["cells"] for r in sel], "solve_s": [cost(r) for r in sel],
                "steps": [r["steps"] for r in sel],
            }
    out["slopes"] = slopes
    out["mem_max_feseg"] = max((r["peak_mem_mb"] for r in fe), default=math.nan)
    out["mem_max_peer"] = max((r["peak_mem_mb"] for r in pe), default=math.nan)
    return out


def plot(rows: list[dict], path: Path) -> None:
    """Error against solve wall time (log-log), one line (Pareto front) per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("status") == "ok" and isinstance(r.get("ycom_err"), float)
          and "[" not in r["method"]]
    methods = sorted({r["method"] for r in ok}, key=lambda m: (m.startswith("peer"), m))
    measures = [("ycom_err", r"max$_t$ |$y_{com}$ error| (d), both species"),
                ("fL_L2_t500", r"$\|f_L - f_{L,ref}\|_{L^2}$ at t = 500 (d$^{1/2}$)"),
                ("fL_L2_t6000", r"$\|f_L - f_{L,ref}\|_{L^2}$ at t = 6000 (d$^{1/2}$)"),
                ("vavg_relerr", r"max$_t$ |$v_{avg}$ error| / max $v_{avg}$")]
    fig, axes = plt.subplots(2, 2, figsize=(13, 10), constrained_layout=True)
    cmap = plt.get_cmap("tab10")
    style = {}
    for k, m in enumerate(methods):
        style[m] = dict(color=cmap(k % 10), ls="--" if "fixed" in m else "-",
                        marker="^" if "P1" in m else "o", mfc=None)
        if m.startswith("peer"):
            interval = m.rsplit(" ", 1)[-1].rstrip(")")
            style[m] = {"1": dict(color="k", ls="-.", marker="s", mfc=None),
                        "10": dict(color="k", ls="-.", marker="s", mfc="none"),
                        "20": dict(color="dimgray", ls=":", marker="D", mfc=None)}.get(
                            interval, dict(color="grey", ls="-.", marker="s", mfc="none"))
    for ax, (key, label) in zip(axes.ravel(), measures, strict=True):
        for m in methods:
            pts = [(cost(r), r[key], r) for r in ok if r["method"] == m and r[key] > 0]
            if not pts:
                continue
            st = style[m]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], ls="none", marker=st["marker"],
                    color=st["color"], alpha=0.25, ms=4)
            front = pareto(pts)
            ax.plot([p[0] for p in front], [p[1] for p in front], ls=st["ls"],
                    marker=st["marker"], color=st["color"], mfc=st["mfc"], label=m, ms=6)
        if key == "ycom_err":
            ax.axhline(ACCURACY, color="grey", lw=0.8, ls=":")
            ax.text(0.99, ACCURACY * 1.1, "0.01 d (target accuracy)", color="grey",
                    fontsize=8, ha="right", transform=ax.get_yaxis_transform())
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("solve wall time (s), one core; feseg JIT and output excluded")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    if axes[0, 0].get_legend_handles_labels()[0]:
        axes[0, 0].legend(fontsize=7.5, loc="lower left")
    fig.suptitle("Main 1D case (binary R = 2, 25°, 50/50 mixed, t = 6000): work-precision, "
                 "lines = cheapest run at each accuracy (Pareto front), faint = every run",
                 fontsize=11)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def report(rows: list[dict]) -> str:
    """Plain-text summary of the targets."""
    s = summarise(rows)
    lines = []
    for key in ("feseg", "feseg_fixed", "peer_default", "peer"):
        r = s[key]
        if r is None:
            lines.append(f"{key}: no run reaches {ACCURACY} d")
            continue
        extra = (f"tol {r['tol']}" if r["solver"] == "feseg" and r["stepping"] == "adaptive"
                 else f"dt {r['dt']}" if r["solver"] == "feseg"
                 else f"rtol {r['rtol']}, h-interval {r['h_interval']}")
        lines.append(f"{key}: {r['method']}, {int(r['cells'])} cells, {extra}: solve "
                     f"{cost(r):.3f} s (setup {r['setup_s']:.2f} s, jit "
                     f"{'compiled' if r['jit_compiled'] == 1 else 'cached'}), "
                     f"ycom_err {r['ycom_err']:.2e}, mem {r['peak_mem_mb']:.0f} MB")
    if s["feseg"] is not None:
        for key in ("peer_default", "peer"):
            if s[key] is not None:
                lines.append(f"speed-up vs {key}: {cost(s[key]) / cost(s['feseg']):.0f}x")
    for tol, sl in s["slopes"].items():
        lines.append(f"P2 BDF2 tol {tol:g}: slope of solve time in cells {sl['all']:.2f} (all), "
                     f"{sl['ge100']:.2f} (>= 100 cells), per step {sl['per_step_ge100']:.2f}; "
                     f"cells {sl['cells']} solve_s "
                     f"{[round(x, 3) for x in sl['solve_s']]} steps {sl['steps']}")
    lines.append(f"peak memory: feseg max {s['mem_max_feseg']:.0f} MB, "
                 f"peer max {s['mem_max_peer']:.0f} MB")
    jit = {r["method"]: r for r in rows if "[JIT" in str(r.get("method"))}
    for m, r in jit.items():
        lines.append(f"{m}: setup (incl. JIT) {r['setup_s']:.2f} s, solve {r['solve_s']:.3f} s, "
                     f"process wall {r['wall_total_s']:.2f} s")
    lines.append(f"cheapest run with max_t |y_com error| <= {ACCURACY} d, per method:")
    ok = [r for r in rows if r.get("status") == "ok" and isinstance(r.get("ycom_err"), float)
          and "[JIT" not in r["method"]]
    for m in sorted({r["method"] for r in ok}):
        good = [r for r in ok if r["method"] == m and r["ycom_err"] <= ACCURACY]
        if not good:
            best = min((r for r in ok if r["method"] == m), key=lambda r: r["ycom_err"])
            lines.append(f"  {m}: none (best {best['ycom_err']:.2e} at {cost(best):.2f} s)")
            continue
        r = min(good, key=cost)
        par = (f"tol {r['tol']}" if r["solver"] == "feseg" and r["stepping"] == "adaptive"
               else f"dt {r['dt']}" if r["solver"] == "feseg" else f"rtol {r['rtol']}")
        lines.append(f"  {m}: {int(r['cells'])} cells, {par}: {cost(r):.3f} s, "
                     f"ycom_err {r['ycom_err']:.2e}, steps {int(r['steps'])}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> None:
    """CLI (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few runs only (smoke test)")
    ap.add_argument("--no-peer", action="store_true", help="skip the peer runs")
    ap.add_argument("--csv", type=Path, default=None, help=f"CSV path (default {CSV_PATH})")
    ap.add_argument("--png", type=Path, default=None, help=f"chart path (default {PNG_PATH})")
    ap.add_argument("--replot", action="store_true", help="redraw the chart from the CSV")
    ap.add_argument("--new-reference", action="store_true", help="recompute the reference")
    ap.add_argument("--append", action="store_true",
                    help="keep the CSV's rows and run only the runs missing from it")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--worker-out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(json.loads(args.worker), args.worker_out)
        return
    quick = args.quick
    csv_path = args.csv or (RESULTS / "work_precision_quick.csv" if quick else CSV_PATH)
    png_path = args.png or (RESULTS / "work_precision_quick.png" if quick else PNG_PATH)
    if args.replot:
        rows = read_csv(csv_path)
        plot(rows, png_path)
        print(report(rows))
        return
    command = "python -m benchmarks.work_precision " + " ".join(argv if argv is not None
                                                                else sys.argv[1:])
    ref = load_reference(args.new_reference)
    sweep_runs = sweep(quick)
    runs = [p for p in sweep_runs if not (args.no_peer and p["solver"] == "peer")]
    if args.append and csv_path.exists():
        rows = read_csv(csv_path)
        old_lines = [ln for ln in csv_path.read_text().splitlines() if ln.startswith("# command")]
        command = "; then ".join([*(ln[len("# command: "):] for ln in old_lines[:1]), command])

        def key(m, c, par):
            return (m, int(c), float(par))

        have = {key(r["method"], r["cells"], r["tol"] if r["tol"] != "" else
                    r["dt"] if r["dt"] != "" else r["rtol"]) for r in rows
                if r.get("solver") in ("feseg", "peer") and r.get("cells") != ""}
        runs = [p for p in runs if key(method_name(p), p["cells"],
                                       p.get("tol", p.get("dt", p.get("rtol")))) not in have]
        rows.append({**machine_info(), "method": "machine info (appended runs)"})
    else:
        rows = [machine_info()]
        ref_row = csv_row(REFERENCE, {**ref["meta"], "status": "ok"}, {})
        ref_row["notes"] = "the reference (errors are measured against it)"
        rows.append(ref_row)
    problems = []
    for i, p in enumerate(runs):
        res = run_subprocess(p)
        err = errors(res, ref)
        row = csv_row(p, res, err)
        rows.append(row)
        problems += check_run(p, row)
        msg = (f"[{i + 1}/{len(runs)}] {row['method']}, {p['cells']} cells, "
               f"{p.get('tol', p.get('dt', p.get('rtol')))}: {row['status'][:60]}")
        if err:
            msg += (f"  solve {row['solve_s']:.3f} s, steps {row['steps']}, ycom_err "
                    f"{err['ycom_err']:.2e}, fL500 {err['fL_L2_t500']:.2e}, mem "
                    f"{row['peak_mem_mb']:.0f} MB")
        print(msg, flush=True)
        write_csv(csv_path, rows, command)
    for cache in {p["cache_dir"] for p in sweep_runs if p.get("cache_dir")}:
        shutil.rmtree(cache, ignore_errors=True)
    plot(rows, png_path)
    print(report(rows))
    if summarise(rows)["feseg"] is None and any(p["solver"] == "feseg" for p in runs):
        problems.append(f"no feseg run reaches {ACCURACY} d")
    if problems:
        print(f"feseg benchmark: {len(problems)} problem(s):", *problems, sep="\n  ",
              file=sys.stderr)
        sys.exit(1)


def check_run(p: dict, row: dict) -> list[str]:
    """What is wrong with one run: it crashed or failed, or (``p["expect"]``, the quick sweep)
    its y_com error exceeds the accuracy it is known to reach."""
    label = f"{row['method']}, {p['cells']} cells, {p.get('tol', p.get('dt', p.get('rtol')))}"
    if row.get("status") != "ok":
        return [f"{label}: {row.get('status')}"]
    if "expect" in p and not row.get("ycom_err", math.inf) <= p["expect"]:
        return [f"{label}: ycom_err {row.get('ycom_err', math.nan):.3g} > {p['expect']:g} d"]
    return []


if __name__ == "__main__":
    main()
