"""Linear solvers, Jacobian reuse and MPI scaling of the 2D cross-section.

Three studies on the binary light-near-base demo case
(``demos/configs/section_binary_r2_25deg_light_near_base.toml``):

* ``overturn``: each linear solver (``numerics.linear_solver``: MUMPS, SuperLU_dist, the
  Schur-complement block preconditioners with LU or GAMG on the velocity-transport block) and
  each Jacobian reuse (fresh every Newton iteration, or kept for 3 iterations and across steps)
  continues the same run through the overturn, t = T0 to T0 + WINDOW, from one checkpoint at T0
  (``feseg run --resume``). Reported: steps, rejections, Newton and Krylov iterations, solve time,
  and the y_com at the end against the MUMPS run (so a wrong solve shows);
* ``dofs``: the cost of one Newton iteration's parts against the number of unknowns, from 8k to
  about 530k (24 x 20 to 192 x 160 cells): residual assembly, Jacobian assembly (with the
  periodic reduction), LU factorisation and the triangular solves, for MUMPS (and SuperLU_dist
  up to 96 x 80), and the peak memory (on the Bagnold start; a direct solver's cost does not
  depend on the state);
* ``scaling``: the demo box from the start to t = 20 on 1 and 2 ranks (strong scaling, parallel
  efficiency E = T_1 / (2 T_2)), and a box twice as wide (W = 40, twice the cells in z) on 2
  ranks against the demo box on 1 rank (weak scaling, E = T_1 / T_2), each a fresh
  ``feseg run`` process; the peak memory of the largest rank from ``getrusage``. Run it on a
  quiet machine: 2 ranks need 2 free cores.

Usage::

    python -m benchmarks.solvers_2d overturn [--cells 48x40] [--t0 300] [--window 20]
    python -m benchmarks.solvers_2d dofs [--meshes 24,48,96,136,192]
    python -m benchmarks.solvers_2d scaling [--cells 48x40] [--t-end 20]

Each writes ``benchmarks/results/solvers_2d_<study>.csv`` with its command, the machine and the
load average in the header. The machine is shared: times within one study ran back to back.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIG = "demos/configs/section_binary_r2_25deg_light_near_base.toml"
RESULTS = ROOT / "benchmarks/results"
WORK = Path(os.environ.get("FESEG_SOLVERS_2D", "/tmp/feseg_solvers_2d"))
PY = str(Path(sys.executable))
MPIEXEC = str(Path(sys.executable).parent / "mpiexec")
QUIET = ["--set", "output.xdmf_every=1e9", "--set", "output.profile_times=[]",
         "--set", "output.progress_every_s=60.0",
         # the step controller these results were measured with (benchmarks.STUDY_CONTROLLER)
         "--set", "numerics.plane_rtol=0"]

#: name -> (linear solver, Jacobian lag, lag persists)
VARIANTS = {
    "mumps": ("mumps", 1, False),
    "mumps_lag3": ("mumps", 3, True),
    "superlu_dist": ("superlu_dist", 1, False),
    "superlu_dist_lag3": ("superlu_dist", 3, True),
    "schur-lu": ("schur-lu", 1, False),
    "schur-gamg": ("schur-gamg", 1, False),
}


def mesh_sets(cells: str) -> list[str]:
    """``--set`` arguments of an NYxNZ mesh."""
    ny, nz = (int(x) for x in cells.lower().split("x"))
    return ["--set", f"numerics.cells={ny}", "--set", f"numerics.cells_z={nz}"]


def feseg(args: list[str], ranks: int = 1,
          timed: bool = False) -> tuple[float, subprocess.CompletedProcess]:
    """Run ``feseg`` as a fresh process (under mpiexec for ranks > 1); (wall s, process).
    ``timed``: under GNU time, which prints the largest process's peak RSS (KiB) as the last
    stderr line ``peak_kib=...`` (for mpiexec: the largest rank)."""
    cmd = [PY, "-m", "feseg.cli", *args]
    if ranks > 1:
        cmd = [MPIEXEC, "-n", str(ranks), *cmd]
    if timed:
        cmd = ["/usr/bin/time", "-f", "peak_kib=%M", *cmd]
    tic = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    return time.perf_counter() - tic, proc


def summary(outdir: Path) -> dict:
    """run_summary.json of a run folder."""
    return json.loads((outdir / "run_summary.json").read_text())


def last_row(outdir: Path) -> dict:
    """The last diagnostics row."""
    with open(outdir / "diagnostics.csv") as fh:
        return list(csv.DictReader(fh))[-1]


def prepare(cells: str, t0: float) -> Path:
    """The run to t0 with a checkpoint there (reused when present)."""
    base = WORK / f"base_{cells}_{t0:g}"
    if (base / "checkpoint.h5").exists() and summary(base)["t"] >= t0 - 1e-9:
        return base
    # feseg checkpoints after the first step at or past a multiple of checkpoint_every, if it
    # ends before t_end: run on for 20 past t0 (steps are ~3-15 there)
    args = ["run", CONFIG, "--out", str(base), *mesh_sets(cells), *QUIET,
            "--set", f"numerics.t_end={t0 + 20.0}", "--set", f"output.checkpoint_every={t0}",
            "--set", "output.checkpoint_wall_s=0"]
    print(f"[solvers_2d] preparing {base} ...", flush=True)
    _, proc = feseg(args, ranks=2)
    if proc.returncode:
        raise RuntimeError(f"preparing {base} failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    return base


def continue_run(base: Path, name: str, t1: float, sets: list[str], ranks: int) -> dict:
    """Copy the checkpoint folder and resume it to t1; the counts of the continuation."""
    d = WORK / name
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(base, d)
    import h5py

    with h5py.File(base / "checkpoint.h5", "r") as fh:  # the counters where the resume starts
        s0 = {k: int(fh.attrs[k]) for k in ("steps", "rejected", "newton_its", "linear_its")}
        t_start = float(fh["hist_t"][0])
    wall, proc = feseg(["run", CONFIG, "--out", str(d), "--resume", *sets,
                        "--set", f"numerics.t_end={t1}", *QUIET], ranks)
    (WORK / f"{name}.log").write_text(proc.stdout + proc.stderr)
    s = summary(d)
    row = {"status": "ok" if proc.returncode == 0 else f"exit {proc.returncode}",
           "t_start": t_start, "t_reached": s["t"], "ranks": ranks, "wall_s": round(wall, 2),
           "setup_jit_s": round(s["setup_jit_s"], 2), "solve_s": round(s["solve_s"], 2)}
    for k in ("steps", "rejected", "newton_its", "linear_its"):
        row[k] = s[k] - s0[k]
    if proc.returncode == 0:
        r = last_row(d)
        row.update(ycom_light=float(r["ycom_light"]), ycom_heavy=float(r["ycom_heavy"]))
    return row


def study_overturn(cells: str, t0: float, window: float, only: list[str]) -> list[dict]:
    """Every solver variant through the overturn window from one checkpoint."""
    base = prepare(cells, t0)
    rows = []
    for name in only or list(VARIANTS):
        ls, lag, persist = VARIANTS[name]
        sets = [*mesh_sets(cells), "--set", f'numerics.linear_solver="{ls}"',
                "--set", f"numerics.jacobian_lag={lag}",
                "--set", f"numerics.jacobian_lag_persists={str(persist).lower()}"]
        row = {"variant": name, "cells": cells, "linear_solver": ls, "jacobian_lag": lag,
               "persists": persist,
               **continue_run(base, f"overturn_{cells}_{name}", t0 + window, sets, ranks=1)}
        rows.append(row)
        print(row, flush=True)
    ref = next((r for r in rows if r["variant"] == "mumps" and r["status"] == "ok"), None)
    for r in rows:
        if ref and r["status"] == "ok":
            r["dycom_vs_mumps"] = max(abs(r[k] - ref[k]) for k in ("ycom_light", "ycom_heavy"))
    return rows


def study_scaling(cells: str, t_end: float) -> list[dict]:
    """Strong scaling (the demo box on 1 and 2 ranks) and weak scaling (a box twice as wide,
    twice the cells in z, on 2 ranks against the demo box on 1 rank), each from the start to
    t_end as a fresh process, with the largest rank's peak memory."""
    rows = []
    ny, nz = (int(x) for x in cells.split("x"))
    for study, ranks, width, cz in (("strong+weak", 1, 20.0, nz), ("strong", 2, 20.0, nz),
                                     ("weak", 2, 40.0, 2 * nz)):
        d = WORK / f"scaling_{ny}x{cz}_{ranks}"
        shutil.rmtree(d, ignore_errors=True)
        args = ["run", CONFIG, "--out", str(d), "--set", f"numerics.cells={ny}",
                "--set", f"numerics.cells_z={cz}", "--set", f"domain.width={width}",
                "--set", f"numerics.t_end={t_end}", "--set", "output.checkpoint_every=1e9",
                *QUIET]
        wall, proc = feseg(args, ranks, timed=True)
        peak = [ln for ln in proc.stderr.splitlines() if ln.startswith("peak_kib=")]
        peak_mib = round(int(peak[-1].split("=")[1]) / 1024, 1) if peak else float("nan")
        s = summary(d)
        rows.append({"study": study, "cells": f"{ny}x{cz}", "width": width, "ranks": ranks,
                     "status": "ok" if proc.returncode == 0 else f"exit {proc.returncode}",
                     "t_reached": s["t"], "wall_s": round(wall, 2),
                     "setup_jit_s": round(s["setup_jit_s"], 2),
                     "solve_s": round(s["solve_s"], 2), "steps": s["steps"],
                     "newton_its": s["newton_its"],
                     "peak_rank_mib": peak_mib})
        print(rows[-1], flush=True)
    one, two, wide = rows
    if all(r["status"] == "ok" for r in rows):
        one["note"] = "the 1-rank reference of both"
        two["efficiency"] = round(one["solve_s"] / (2 * two["solve_s"]), 3)
        wide["efficiency"] = round(one["solve_s"] / wide["solve_s"], 3)
    return rows


def study_dofs(meshes: list[int], repeats: int = 3, argv: list[str] | None = None,
               packages: tuple[str, ...] = ("mumps", "superlu_dist"),
               max_superlu: int = 96) -> list[dict]:
    """Per-Newton-iteration parts against the unknowns, each mesh in a fresh process (the CSV
    is rewritten after every row, so a stopped study keeps what it measured)."""
    rows: list[dict] = []
    for ny in meshes:
        for pkg in packages:
            if pkg == "superlu_dist" and ny > max_superlu:
                continue  # 3x MUMPS's time and memory: not worth the machine's time above that
            cmd = [PY, "-m", "benchmarks.solvers_2d", "_dofs_worker", str(ny), pkg, str(repeats)]
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            if proc.returncode:
                rows.append({"cells": f"{ny}x{ny * 5 // 6}", "lu": pkg,
                             "status": f"exit {proc.returncode}: {proc.stderr[-300:]}"})
            else:
                rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
            write("dofs", rows, argv or [])
    return rows


def dofs_worker(ny: int, pkg: str, repeats: int) -> dict:
    """Time the parts of one Newton iteration of the ny x (5 ny / 6) section (one rank):
    ``repeats`` single-iteration solves (``snes_max_it`` 1, fresh Jacobian) from the Bagnold
    start, split by PETSc's own log events (per iteration: the best of the repeats)."""
    import dolfinx_solver  # noqa: F401  (first: the wheel's MPI and PETSc)
    from mpi4py import MPI
    from petsc4py import PETSc

    from feseg.models.section import CrossSectionModel
    from feseg.params import load_config

    nz = ny * 5 // 6
    cfg = load_config(ROOT / CONFIG, [f"numerics.cells={ny}", f"numerics.cells_z={nz}",
                                      f'numerics.linear_solver="{pkg}"',
                                      "numerics.snes_max_it=1", "numerics.jacobian_lag=1",
                                      "numerics.jacobian_lag_persists=false",
                                      'mixture.initial_velocity="bagnold"'])
    tic = time.perf_counter()
    m = CrossSectionModel(cfg, MPI.COMM_SELF, prefix=f"dofs{ny}_")
    m.set_initial_state(cfg)
    setup = time.perf_counter() - tic
    PETSc.Log.begin()
    # PCSetUp is the LU factorisation (symbolic and numeric) of every package: MUMPS logs
    # MatLUFactorNum, SuperLU_dist does not
    events = {"residual": "SNESFunctionEval", "jacobian": "SNESJacobianEval",
              "factor": "PCSetUp", "solve": "MatSolve"}
    best = {k: float("inf") for k in events}
    for _ in range(repeats):
        before = {k: PETSc.Log.Event(e).getPerfInfo()["time"] for k, e in events.items()}
        m.solve()
        for k, e in events.items():
            best[k] = min(best[k], PETSc.Log.Event(e).getPerfInfo()["time"] - before[k])
    mem = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = {"cells": f"{ny}x{nz}", "lu": pkg, "status": "ok", "dofs": m.problem.A.getSize()[0],
           "setup_s": round(setup, 3), "peak_mib": round(mem / 1024, 1)}
    for k, v in best.items():
        out[f"{k}_s"] = round(v, 4)
    out["iteration_s"] = round(sum(best.values()), 4)
    return out


def write(study: str, rows: list[dict], argv: list[str]) -> Path:
    """The study's CSV, with its command and machine."""
    path = RESULTS / f"solvers_2d_{study}.csv"
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        fh.write(f"# python -m benchmarks.solvers_2d {shlex.join(argv)}\n"
                 f"# machine: {platform.node()} {os.cpu_count()} cores, "
                 f"{time.strftime('%Y-%m-%d')}, load average at the end "
                 f"{os.getloadavg()[0]:.1f} (shared machine)\n")
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    print(f"wrote {path}")
    return path


def main(argv: list[str] | None = None) -> int:
    """Run one study and write its CSV."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "_dofs_worker":
        print(json.dumps(dofs_worker(int(argv[1]), argv[2], int(argv[3]))))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=["overturn", "dofs", "scaling"])
    ap.add_argument("--cells", default="48x40")
    ap.add_argument("--t0", type=float, default=300.0)
    ap.add_argument("--window", type=float, default=30.0,
                    help="continue from the checkpoint (just past t0) to t0 + window")
    ap.add_argument("--only", default="", help="overturn: comma-separated variants")
    ap.add_argument("--meshes", default="24,48,96,136,192")
    ap.add_argument("--t-end", type=float, default=20.0, help="scaling: runs from the start")
    ap.add_argument("--repeats", type=int, default=2, help="dofs: iterations timed per mesh")
    args = ap.parse_args(argv)
    WORK.mkdir(parents=True, exist_ok=True)
    if args.study == "overturn":
        rows = study_overturn(args.cells, args.t0, args.window,
                              [v for v in args.only.split(",") if v])
    elif args.study == "scaling":
        rows = study_scaling(args.cells, args.t_end)
    else:
        rows = study_dofs([int(x) for x in args.meshes.split(",")], args.repeats, argv=argv)
    write(args.study, rows, argv)
    return 0 if all(r.get("status") == "ok" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
