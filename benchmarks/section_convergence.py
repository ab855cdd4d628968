"""Mesh convergence of the cross-section, with and without SUPG on the species.

The case is the binary light-near-base start (ratio 2, 25°, 50/50, W = 20 d). The interface
is 2 d wide, so that the coarsest mesh resolves it, and it starts from a mode-1 displacement of
0.5 d, with the steady Bagnold velocity (``mixture.initial_velocity = "bagnold"``; ``--velocity
rest`` for the start from rest). It runs to t = 150, while the instability grows linearly. Each
run records:

* the observables the instability studies use: amp_light_1, ke_plane and y_com at t = 100 and
  150;
* how far f leaves [0, 1];
* the cost: steps, Newton iterations and solve seconds, with the JIT reported apart, and every
  rejected step with its reason.

The differences from the finest run, mesh by mesh, show whether the stabilised and the Galerkin
transport converge, and to the same answer.

Why Bagnold: from rest, the layer starts as an eps-regularised plug (gdot ~ eps = 1e-5 above a
shear front that rises from the base at ~1 d per unit time). Its Newton solves get harder with
the mesh: 12 x 10 needs <= 5 iterations per step after the first, 24 x 20 fails once
(DIVERGED_MAX_IT, t = 3.65), and 48 x 40 climbs to 7 iterations and fails by a line search at
t = 2.46 (docs/stability-2d.md, section 0). The start-up is not what this benchmark measures, so
it starts from the developed flow, as the paper's fig. 4 does.

    .venv/bin/python -m benchmarks.section_convergence -v       # all 3 meshes x 2 schemes
    .venv/bin/python -m benchmarks.section_convergence --quick  # 2 meshes
    .venv/bin/python -m benchmarks.section_convergence -v --meshes 48x40 --stabilisation supg \
        --csv /tmp/supg_48.csv                                  # one case (run cases apart)
    .venv/bin/python -m benchmarks.section_convergence --merge /tmp/*.csv   # then merge them

writes ``benchmarks/results/section_convergence.csv``, with the command and a machine row.
"""

from __future__ import annotations

import argparse
import csv
import logging
import platform
import sys
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

from benchmarks import BINARY, STUDY_CONTROLLER
from feseg.params import load_config
from feseg.run import Interrupted, SimulationError, simulate

RESULTS = Path(__file__).parent / "results" / "section_convergence.csv"
MESHES = [(12, 10), (24, 20), (48, 40)]
TIMES = (100.0, 150.0)


def case(ny: int, nz: int, stabilisation: str, velocity: str = "rest") -> dict:
    """The light-near-base cross-section on ny x nz cells, starting from ``velocity``
    (``mixture.initial_velocity``: "rest" or "bagnold")."""
    return {
        "domain": {"kind": "cross-section", "width": 20.0},
        "mixture": {**BINARY, "initial": "light-near-base",
                    "interface_width": 2.0, "initial_velocity": velocity,
                    "perturbation": {"amplitude": 0.5, "mode": 1}},
        "rheology": {"pressure_min": 0.5},
        # bounds_tolerance 1e-3: these results' (before the light-near-base "auto" of 5e-3)
        "numerics": {"cells": ny, "cells_z": nz, "t_end": TIMES[-1],
                     "stabilisation": stabilisation, "bounds_tolerance": 1.0e-3},
        "output": {"every": 50.0, "profile_times": [], "xdmf_every": 1e9,
                   "checkpoint_every": 1e9, "progress_every_s": 0.0},
    }


def run_one(ny: int, nz: int, stabilisation: str, velocity: str = "rest",
            verbose: bool = False) -> dict:
    """One run; its observables at TIMES, bounds, cost and the rejections (with reasons).
    ``verbose``: feseg's progress line every 30 s."""
    c = case(ny, nz, stabilisation, velocity)
    if verbose:
        c["output"]["progress_every_s"] = 30.0
    cfg = load_config(c, STUDY_CONTROLLER)
    row: dict = {"cells": ny, "cells_z": nz, "stabilisation": stabilisation,
                 "initial_velocity": velocity}
    t0 = time.perf_counter()
    try:
        res = simulate(cfg, None, comm=MPI.COMM_SELF, progress=verbose,
                       prefix=f"conv_{stabilisation}_{ny}_")
    except Interrupted:
        raise  # Ctrl-C / SIGTERM stops the sweep, not just this run
    except SimulationError as e:
        row.update(status=f"failed: {e}", wall_s=time.perf_counter() - t0)
        return row
    s = res.stats
    row.update(status="ok", wall_s=time.perf_counter() - t0, setup_jit_s=s.setup_s,
               solve_s=s.solve_s, steps=s.steps, newton_its=s.newton_its, rejected=s.rejected,
               rejections="; ".join(f"t={t:.4g} dt={dt:.3g}: {why}"
                                    for t, dt, why in s.rejections),
               f_min=min(r["f_min"] for r in res.rows), f_max=max(r["f_max"] for r in res.rows))
    for t in TIMES:
        r = next(r for r in res.rows if abs(r["t"] - t) < 1e-9)
        for key in ("amp_light_1", "ke_plane", "ycom_light", "ycom_heavy"):
            row[f"{key}@{t:g}"] = r[key]
    return row


def _read_rows(path: Path) -> list[dict]:
    """Rows of a CSV written by :func:`_write_rows` (numbers back to float/int)."""
    def conv(v: str) -> object:
        for typ in (int, float):
            try:
                return typ(v)
            except ValueError:
                pass
        return v
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return [{k: conv(v) for k, v in r.items() if v != ""} for r in csv.DictReader(lines)]


def _write_rows(path: Path, rows: list[dict], argv: list[str]) -> None:
    """The CSV with the command and a machine row."""
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in rows[0], k))
    path.parent.mkdir(exist_ok=True)
    with path.open("w", newline="") as fh:
        cmd = [".venv/bin/python", "-m", "benchmarks.section_convergence", *argv]
        fh.write(f"# command: {' '.join(cmd)}\n")
        fh.write(f"# machine: {platform.node()} {platform.processor() or platform.machine()}, "
                 f"{time.strftime('%Y-%m-%d')}\n")
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def _summary(rows: list[dict]) -> None:
    """Differences from the finest mesh of each scheme, and SUPG against Galerkin."""
    last = f"{TIMES[-1]:g}"
    for st in ("supg", "none"):
        ok = sorted((r for r in rows if r["stabilisation"] == st and r["status"] == "ok"),
                    key=lambda r: r["cells"])
        for r in ok:
            amp, yl = r[f"amp_light_1@{last}"], r[f"ycom_light@{last}"]
            d_amp = abs(amp - ok[-1][f"amp_light_1@{last}"])
            d_y = abs(yl - ok[-1][f"ycom_light@{last}"])
            print(f"{st:5s} {r['cells']:3d} x {r['cells_z']:3d}: amp_light_1 {amp:.6f} "
                  f"(|diff from finest| {d_amp:.2e}), ycom_light {yl:.5f} ({d_y:.2e}), "
                  f"f in [{r['f_min']:.3e}, 1 {r['f_max'] - 1:+.3e}], {r['steps']} steps, "
                  f"{r['newton_its']} Newton, solve {r['solve_s']:.1f} s")
    by = {(r["stabilisation"], r["cells"]): r for r in rows if r["status"] == "ok"}
    for (st, n), r in sorted(by.items()):
        g = by.get(("none", n))
        if st == "supg" and g is not None:
            print(f"{n:3d} cells: |SUPG - Galerkin| amp_light_1 "
                  f"{abs(r[f'amp_light_1@{last}'] - g[f'amp_light_1@{last}']):.2e}, "
                  f"ycom_light {abs(r[f'ycom_light@{last}'] - g[f'ycom_light@{last}']):.2e}")


def main(argv: list[str] | None = None) -> int:
    """Run the sweep (or some of its cases), write the CSV, print the differences from the
    finest mesh."""
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the two coarsest meshes only")
    ap.add_argument("--meshes", default=None, help="e.g. 48x40 (default: all, or --quick)")
    ap.add_argument("--stabilisation", default="supg,none")
    ap.add_argument("--velocity", default="bagnold", choices=["rest", "bagnold"],
                    help="mixture.initial_velocity of every run")
    ap.add_argument("--csv", type=Path, default=RESULTS, help="where to write the rows")
    ap.add_argument("-v", "--verbose", action="store_true",
                    help="log rejections (INFO) and a progress line every 30 s")
    ap.add_argument("--merge", type=Path, nargs="*", default=None,
                    help="no runs: merge these CSVs (of single cases) into --csv")
    args = ap.parse_args(argv)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.merge is not None:
        rows = [r for p in args.merge for r in _read_rows(p)]
    else:
        if args.meshes:
            meshes = [tuple(int(x) for x in m.split("x")) for m in args.meshes.split(",")]
        else:
            meshes = MESHES[:2] if args.quick else MESHES
        rows = []
        for st in args.stabilisation.split(","):
            for ny, nz in meshes:
                rows.append(run_one(ny, nz, st, args.velocity, args.verbose))
                r = rows[-1]
                print(f"{st} {ny} x {nz}: {r['status']}, {r.get('steps', '-')} steps, "
                      f"{r.get('rejected', '-')} rejected, wall {r['wall_s']:.1f} s", flush=True)
    _write_rows(args.csv, rows, argv)
    _summary(rows)
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        print(f"{r['stabilisation']} {r['cells']} x {r['cells_z']}: {r['status']}")
    print(f"wrote {args.csv}")
    return 1 if failed else 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
