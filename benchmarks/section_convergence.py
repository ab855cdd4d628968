"""Mesh convergence of the cross-section, with and without SUPG on the species.

The case is the binary light-near-base start (ratio 2, 25°, 50/50, W = 20 d). The interface
is 2 d wide, so that the coarsest mesh resolves it, and it starts from a mode-1 displacement of
0.5 d. It runs to t = 150, while the instability grows linearly. Each run records:

* the observables the instability studies use: amp_light_1, ke_plane and y_com at t = 100 and
  150;
* how far f leaves [0, 1];
* the cost: steps, Newton iterations and solve seconds, with the JIT reported apart.

The differences from the finest run, mesh by mesh, show whether the stabilised and the Galerkin
transport converge, and to the same answer.

    .venv/bin/python -m benchmarks.section_convergence          # ~10 min on this machine
    .venv/bin/python -m benchmarks.section_convergence --quick  # 2 meshes, ~1 min

writes ``benchmarks/results/section_convergence.csv``, with the command and a machine row.
"""

from __future__ import annotations

import argparse
import csv
import platform
import sys
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

from feseg.params import load_config
from feseg.run import Interrupted, SimulationError, simulate

RESULTS = Path(__file__).parent / "results" / "section_convergence.csv"
MESHES = [(12, 10), (24, 20), (48, 40)]
TIMES = (100.0, 150.0)


def case(ny: int, nz: int, stabilisation: str) -> dict:
    """The light-near-base cross-section on ny x nz cells."""
    return {
        "domain": {"kind": "cross-section", "width": 20.0},
        "mixture": {"names": ["light", "heavy"], "density_ratios": [1.0, 2.0],
                    "composition": [0.5, 0.5], "initial": "light-near-base",
                    "interface_width": 2.0,
                    "perturbation": {"amplitude": 0.5, "mode": 1}},
        "rheology": {"pressure_min": 0.5},
        "numerics": {"cells": ny, "cells_z": nz, "t_end": TIMES[-1],
                     "stabilisation": stabilisation},
        "output": {"every": 50.0, "profile_times": [], "xdmf_every": 1e9,
                   "checkpoint_every": 1e9, "progress_every_s": 0.0},
    }


def run_one(ny: int, nz: int, stabilisation: str) -> dict:
    """One run; its observables at TIMES, bounds and cost."""
    cfg = load_config(case(ny, nz, stabilisation))
    row: dict = {"cells": ny, "cells_z": nz, "stabilisation": stabilisation}
    t0 = time.perf_counter()
    try:
        res = simulate(cfg, None, comm=MPI.COMM_SELF, progress=False,
                       prefix=f"conv_{stabilisation}_{ny}_")
    except Interrupted:
        raise  # Ctrl-C / SIGTERM stops the sweep, not just this run
    except SimulationError as e:
        row.update(status=f"failed: {e}", wall_s=time.perf_counter() - t0)
        return row
    s = res.stats
    row.update(status="ok", wall_s=time.perf_counter() - t0, setup_jit_s=s.setup_s,
               solve_s=s.solve_s, steps=s.steps, newton_its=s.newton_its,
               f_min=min(r["f_min"] for r in res.rows), f_max=max(r["f_max"] for r in res.rows))
    for t in TIMES:
        r = next(r for r in res.rows if abs(r["t"] - t) < 1e-9)
        for key in ("amp_light_1", "ke_plane", "ycom_light", "ycom_heavy"):
            row[f"{key}@{t:g}"] = r[key]
    return row


def main(argv: list[str] | None = None) -> int:
    """Run the sweep, write the CSV, print the differences from the finest mesh."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the two coarsest meshes only")
    args = ap.parse_args(argv)
    meshes = MESHES[:2] if args.quick else MESHES
    rows = []
    for st in ("supg", "none"):
        for ny, nz in meshes:
            rows.append(run_one(ny, nz, st))
            r = rows[-1]
            print(f"{st} {ny} x {nz}: {r['status']}, {r.get('steps', '-')} steps, "
                  f"wall {r['wall_s']:.1f} s", flush=True)
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in rows[0], k))
    RESULTS.parent.mkdir(exist_ok=True)
    with RESULTS.open("w", newline="") as fh:
        cmd = [".venv/bin/python", "-m", "benchmarks.section_convergence",
               *(sys.argv[1:] if argv is None else argv)]
        fh.write(f"# command: {' '.join(cmd)}\n")
        fh.write(f"# machine: {platform.node()} {platform.processor() or platform.machine()}, "
                 f"{time.strftime('%Y-%m-%d')}\n")
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    failed = [r for r in rows if r["status"] != "ok"]
    last = f"{TIMES[-1]:g}"
    for st in ("supg", "none"):
        ok = [r for r in rows if r["stabilisation"] == st and r["status"] == "ok"]
        for r in ok:
            amp, yl = r[f"amp_light_1@{last}"], r[f"ycom_light@{last}"]
            d_amp = abs(amp - ok[-1][f"amp_light_1@{last}"])
            print(f"{st:5s} {r['cells']:3d} x {r['cells_z']:3d}: amp_light_1 {amp:.6f} "
                  f"(|diff from finest| {d_amp:.2e}), ycom_light {yl:.5f}, "
                  f"f in [{r['f_min']:.2e}, 1 {r['f_max'] - 1:+.2e}], {r['steps']} steps, "
                  f"solve {r['solve_s']:.1f} s")
    for r in failed:
        print(f"{r['stabilisation']} {r['cells']} x {r['cells_z']}: {r['status']}")
    print(f"wrote {RESULTS}")
    return 1 if failed else 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
