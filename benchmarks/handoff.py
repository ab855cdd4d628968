"""When can a user go back to the 1D column? The binary light-near-base section continued in
2D against the column restarted from its width-averaged state.

Three runs of ``demos/configs/section_binary_r2_25deg_light_near_base.toml`` (ratio 2, 25°,
50/50, W = 20 d) to t = 3000:

* ``2d``: the cross-section throughout;
* ``at500``: the section to t = 500, then the column from its exact width average
  (``handoff.at = 500``, as the paper restarts its 1D model from DEM profiles);
* ``auto``: the hybrid with the default criterion (``handoff.to_column = true``).

For each: y_com of both species at t = 1000, 2000 and 3000, the differences from ``2d``, the
switch time and the wall time of each part (JIT included: the forms are cached after the first).

    .venv/bin/mpiexec -n 2 .venv/bin/python -m benchmarks.handoff            # 0.5 d mesh
    .venv/bin/mpiexec -n 2 .venv/bin/python -m benchmarks.handoff --coarse   # 1 d mesh

writes ``benchmarks/results/handoff[_coarse].csv`` and ``docs/figures/handoff[_coarse].png``.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

from benchmarks import STUDY_CONTROLLER
from feseg.handoff import simulate_hybrid
from feseg.io.output import read_csv
from feseg.params import load_config
from feseg.run import simulate

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "demos" / "configs" / "section_binary_r2_25deg_light_near_base.toml"
TIMES = (1000.0, 2000.0, 3000.0)


def config(coarse: bool, extra: dict) -> object:
    """The demo section to t = 3000 (1 d cells with ``coarse``), quiet, sparse 2D outputs."""
    over = {"numerics.t_end": 3000.0, "output.progress_every_s": 0.0,
            "output.xdmf_every": 500.0, "output.checkpoint_every": 1e9,
            "output.profile_times": [500.0, 1000.0, 3000.0], **STUDY_CONTROLLER, **extra}
    if coarse:
        # the thin pure-light top layer that forms after the overturn takes f out of [0, 1] by
        # 5e-3 at t = 671 on 1 d cells (the demo's tolerance stops the run there)
        over.update({"numerics.cells": 24, "numerics.cells_z": 20,
                     "numerics.bounds_tolerance": 2e-2})
    return load_config(CONFIG, over)


def run_all(coarse: bool, out: Path, comm: MPI.Comm) -> dict:
    """The three runs; {name: (hybrid.csv or diagnostics columns, wall, t_switch)}."""
    res = {}
    tic = time.perf_counter()
    simulate(config(coarse, {}), out / "2d", comm=comm, progress=False, prefix="ho_2d_")
    res["2d"] = (out / "2d" / "diagnostics.csv", time.perf_counter() - tic, None)
    for name, extra in (("at500", {"handoff.to_column": True, "handoff.at": 500.0}),
                        ("auto", {"handoff.to_column": True})):
        tic = time.perf_counter()
        h = simulate_hybrid(config(coarse, extra), out / name, comm=comm, progress=False,
                            prefix=f"ho_{name}_")
        res[name] = (out / name / "hybrid.csv", time.perf_counter() - tic, h.t_switch)
    return res


def main(argv: list[str] | None = None) -> None:
    """Run, tabulate and plot."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coarse", action="store_true", help="1 d cells (24 x 20)")
    ap.add_argument("--out", type=Path, default=Path("out/benchmark_handoff"))
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    tag = "_coarse" if args.coarse else ""
    res = run_all(args.coarse, args.out / tag.strip("_") if tag else args.out, comm)
    if comm.rank != 0:
        return
    cols = {k: read_csv(p) for k, (p, _, _) in res.items()}
    ref = cols["2d"]
    cmd = " ".join(argv or sys.argv[1:])
    lines = [f"# mpiexec -n {comm.size} python -m benchmarks.handoff {cmd}",
             f"# machine: {platform.node()} python {platform.python_version()}, "
             f"{comm.size} rank(s)",
             "run,t_switch,wall_s,t,ycom_light,ycom_heavy,d_ycom_light,d_ycom_heavy"]
    for name, (_, wall, ts) in res.items():
        c = cols[name]
        for t in TIMES:
            yl = float(np.interp(t, c["t"], c["ycom_light"]))
            yh = float(np.interp(t, c["t"], c["ycom_heavy"]))
            dl = yl - float(np.interp(t, ref["t"], ref["ycom_light"]))
            dh = yh - float(np.interp(t, ref["t"], ref["ycom_heavy"]))
            lines.append(f"{name},{ts if ts is not None else ''},{wall:.1f},{t:g},{yl:.5f},"
                         f"{yh:.5f},{dl:+.5f},{dh:+.5f}")
            print(lines[-1], flush=True)
    path = ROOT / "benchmarks" / "results" / f"handoff{tag}.csv"
    path.write_text("\n".join(lines) + "\n")
    figure(cols, res, ROOT / "docs" / "figures" / f"handoff{tag}.png")


def figure(cols: dict, res: dict, path: Path) -> None:
    """y_com(t) of the three runs."""
    from feseg.io.plotting import DPI, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    styles = {"2d": ("-", "2D throughout"), "at500": ("--", "column from the 2D state at 500"),
              "auto": (":", "hybrid (automatic switch)")}
    for name, c in cols.items():
        ls, lab = styles[name]
        ts = res[name][2]
        for sp, colr in (("light", "C0"), ("heavy", "C3")):
            ax.plot(c["t"], c[f"ycom_{sp}"], ls, color=colr, label=f"{sp}: {lab}")
        if ts is not None:
            ax.axvline(ts, color="0.6", ls=ls, lw=0.8)
    ax.set_xlabel("t")
    ax.set_ylabel(r"$y_{com}$ ($d$)")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


if __name__ == "__main__":
    main()
