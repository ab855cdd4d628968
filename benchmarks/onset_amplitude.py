"""How the overturn's timing depends on the initial perturbation: amplitude and random seed.

The binary light-near-base cross-section of the demo (ratio 2, 25°, 50/50, W = 20 d), on the
1 d mesh (24 x 20 cells) to keep the sweep affordable; the crossing time of the 0.5 d demo mesh
is within 1.3 of it (398.2 against 399.5). Seeded random interface displacements
(``mixture.perturbation.mode = 0``) of amplitude A = 0.01, 0.03, 0.1, 0.3 and 1 d (seed 1), and
seeds 1-4 at A = 0.1 d. For each run: the time the light and heavy centres of mass cross, and
the time the mode-1 amplitude of f_light reaches 0.05.

Linear theory (docs/instability-2d.md) predicts a crossing time t_x = t_0 + ln(A_sat / A) /
<sigma>: linear in ln A with slope -1 / <sigma> ~ -45 for sigma(20 d) ~ 0.022.

    .venv/bin/python -m benchmarks.onset_amplitude            # 8 runs, ~15 min on 1 rank
    .venv/bin/python -m benchmarks.onset_amplitude --quick    # 3 amplitudes

writes ``benchmarks/results/onset_amplitude.csv`` and ``docs/figures/onset_amplitude.png``.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

from benchmarks import STUDY_CONTROLLER
from feseg.io.timeseries import crossing
from feseg.params import load_config
from feseg.run import simulate

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "demos" / "configs" / "section_binary_r2_25deg_light_near_base.toml"
AMPLITUDES = [0.01, 0.03, 0.1, 0.3, 1.0]
SEEDS = [1, 2, 3, 4]


def first_above(t: np.ndarray, v: np.ndarray, level: float) -> float:
    """First t where v reaches ``level`` (linear interpolation in ln v)."""
    idx = np.flatnonzero(v >= level)
    if idx.size == 0 or idx[0] == 0:
        return math.inf if idx.size == 0 else float(t[0])
    i = idx[0]
    la, lb = math.log(v[i - 1]), math.log(v[i])
    return float(t[i - 1] + (math.log(level) - la) * (t[i] - t[i - 1]) / (lb - la))


def run(amplitude: float, seed: int, t_end: float) -> dict:
    """One section run; its crossing and onset times and cost."""
    # bounds: the thin light top layer after the overturn leaves [0, 1] by 5e-3 on 1 d cells
    cfg = load_config(CONFIG, {"numerics.cells": 24, "numerics.cells_z": 20,
                               "numerics.bounds_tolerance": 2e-2, **STUDY_CONTROLLER,
                               "numerics.t_end": t_end, "output.every": 5.0,
                               "output.progress_every_s": 0.0, "output.profile_times": [],
                               "output.xdmf_every": t_end, "output.checkpoint_every": 1e9,
                               "mixture.perturbation": {"amplitude": amplitude, "mode": 0,
                                                        "seed": seed}})
    tic = time.perf_counter()
    res = simulate(cfg, None, comm=MPI.COMM_SELF, progress=False,
                   prefix=f"onset_{seed}_{int(amplitude * 1000)}_")
    wall = time.perf_counter() - tic
    col = {k: np.array([r[k] for r in res.rows]) for k in res.rows[0]}
    row = {"amplitude": amplitude, "seed": seed,
           "t_cross": crossing(col["t"], col["ycom_light"], col["ycom_heavy"]),
           "t_amp_0.05": first_above(col["t"], col["amp_light_1"], 0.05),
           "amp1_t0": float(col["amp_light_1"][0]), "steps": res.stats.steps,
           "wall_s": wall}
    print(", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                    for k, v in row.items()), flush=True)
    return row


def main(argv: list[str] | None = None) -> None:
    """The sweep, its fit t_cross = a + b ln A, the CSV and the figure."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--t-end", type=float, default=600.0)
    args = ap.parse_args(argv)
    amps = [0.01, 0.1, 1.0] if args.quick else AMPLITUDES
    rows = [run(a, 1, args.t_end) for a in amps]
    if not args.quick:
        rows += [run(0.1, s, args.t_end) for s in SEEDS[1:]]
    amp_rows = [r for r in rows if r["seed"] == 1 and math.isfinite(r["t_cross"])]
    slope, icpt = np.polyfit(np.log([r["amplitude"] for r in amp_rows]),
                             [r["t_cross"] for r in amp_rows], 1)
    print(f"t_cross = {icpt:.1f} + ({slope:.1f}) ln A  (slope -1/sigma: sigma = "
          f"{-1 / slope:.4f})", flush=True)
    seeds = [r["t_cross"] for r in rows if r["amplitude"] == 0.1]
    print(f"seeds at A = 0.1: t_cross = {np.mean(seeds):.1f} +- {np.std(seeds):.1f} "
          f"(min {min(seeds):.1f}, max {max(seeds):.1f})", flush=True)
    cmd = "python -m benchmarks.onset_amplitude " + " ".join(argv or sys.argv[1:])
    lines = [f"# {cmd.strip()}", f"# machine: {platform.node()} python "
             f"{platform.python_version()}, 1 rank; fit t_cross = {icpt:.2f} + {slope:.2f} ln A",
             ",".join(rows[0])]
    lines += [",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in r.values())
              for r in rows]
    if not args.quick:
        (ROOT / "benchmarks" / "results" / "onset_amplitude.csv").write_text(
            "\n".join(lines) + "\n")
        figure(rows, slope, icpt, ROOT / "docs" / "figures" / "onset_amplitude.png")


def figure(rows: list[dict], slope: float, icpt: float, path: Path) -> None:
    """t_cross against A (log axis), the fit, the seeds, the DEM window."""
    from feseg.io.plotting import DPI, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    a = np.array([r["amplitude"] for r in rows])
    t = np.array([r["t_cross"] for r in rows])
    s = np.array([r["seed"] for r in rows])
    ax.semilogx(a[s == 1], t[s == 1], "ko", label="seed 1")
    ax.semilogx(a[s != 1], t[s != 1], "o", color="C1", mfc="none", label="seeds 2-4")
    aa = np.geomspace(a.min(), a.max(), 20)
    ax.semilogx(aa, icpt + slope * np.log(aa), "k:", lw=1,
                label=f"fit: slope {slope:.0f} per e-fold")
    ax.axhspan(250, 500, color="0.88", label="DEM overturn")
    ax.set_xlabel("perturbation amplitude A (d)")
    ax.set_ylabel(r"$y_{com}$ crossing time")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


if __name__ == "__main__":
    main()
