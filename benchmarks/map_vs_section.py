"""The regime map's verdict against the cross-section it stands in for: the predicted onset
(t(amp_1 = 0.05)) and overturn (the y_com crossing) of four light-near-base scenes beside the
noisy 2D members of ``benchmarks.onset_fluctuations`` (the grains' fluctuations as the only
seed, 1 d cells, W = 20 d).

The scenes: the demo's case (binary, ratio 2, 25 deg, h_min = 24, its 8-member ensemble), the
ternary demo (1:2:3, its 4 members) and three away from the paper's cases: a shallow layer
(h_min = 12), a steep chute (29 deg) and a low density ratio (1.5), each with members 1 and 2:

    .venv/bin/python -m benchmarks.onset_fluctuations --seeds 1:2 --cells 12 --cells-z 20 \\
        --t-end 800 --set chute.h_min=12 --tag map_h12
    .venv/bin/python -m benchmarks.onset_fluctuations --seeds 1:2 --t-end 800 \\
        --set chute.theta_deg=29 --tag map_th29
    .venv/bin/python -m benchmarks.onset_fluctuations --seeds 1:2 --t-end 1500 \\
        --set "mixture.density_ratios=[1.0,1.5]" --tag map_r1p5
    .venv/bin/python -m benchmarks.map_vs_section

The prediction is the map's (:func:`feseg.analysis.scene.evaluate`) on the column of the
section's config (``demos/configs/section_{binary_r2,ternary_321}_25deg_light_near_base.toml``,
with their lid floors p_min = 0.5 and 1: like with like) with the scene's keys. It prints the
table and writes ``benchmarks/results/map_vs_section.csv``; the comparison is printed, not
asserted (the map's own predictions are asserted in tests/test_regime_map.py).
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)

import numpy as np

from benchmarks.onset_fluctuations import CONFIGS, RESULTS
from feseg.analysis.regime_map import map_base, point_config
from feseg.analysis.scene import ColumnPool, evaluate

#: (scene, map point, the ensemble's tag, the case of benchmarks.onset_fluctuations)
SCENES = [
    ("demo: ratio 2, 25 deg, h 24", {}, "binary_tau2_lx20", "binary"),
    # the column at 0.5 d (48 cells on 12 d: the f bounds fail at t = 198 at the top)
    ("shallow: h_min = 12", {"chute.h_min": 12.0, "numerics.cells": 24}, "map_h12", "binary"),
    ("steep: 29 deg", {"chute.theta_deg": 29.0}, "map_th29", "binary"),
    ("low ratio: 1.5", {"density_ratio": 1.5}, "map_r1p5", "binary"),
    # to t = 450: the section config's column (p_min = 1, graded to the lid) leaves the f
    # bounds at t = 455, under its thin pure-light top layer
    ("ternary 1:2:3, 25 deg, h 24", {"numerics.t_end": 450.0}, "ternary_tau2_lx20", "ternary"),
]


def ensemble(tag: str) -> dict[str, np.ndarray] | None:
    """The members' t_cross and t_amp_0.05 (None if the ensemble has not been run)."""
    path = RESULTS / f"onset_fluctuations_{tag}.csv"
    if not path.exists():
        return None
    rows = list(csv.DictReader(line for line in path.open() if not line.startswith("#")))
    return {k: np.array([float(r[k] or "nan") for r in rows]) for k in ("t_cross", "t_amp_0.05")}


def _stat(v: np.ndarray) -> tuple[float, float]:
    """Mean and sample standard deviation of the finite values."""
    v = v[np.isfinite(v)]
    return (float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan)


def main() -> None:
    """The table (printed) and its CSV."""
    bases = {case: map_base(CONFIGS[case]) for case in ("binary", "ternary")}
    pool = ColumnPool(prefix="map_vs_section_")
    out_rows = []
    print(f"{'scene':30s} {'t05 map':>8s} {'t05 2D':>14s} {'t_ov map':>9s} {'t_cross 2D':>16s}"
          f" {'diff':>7s}  members")
    for name, point, tag, case in SCENES:
        tic = time.perf_counter()
        row = evaluate(point_config(bases[case], point), pool)
        wall = time.perf_counter() - tic
        if row["status"] != "ok":
            print(f"{name:30s} {row['status']}")
            continue
        ens = ensemble(tag)
        m05, s05 = _stat(ens["t_amp_0.05"]) if ens else (math.nan, math.nan)
        mx, sx = _stat(ens["t_cross"]) if ens else (math.nan, math.nan)
        diff = row["t_overturn"] / mx - 1.0
        members = ", ".join(f"{v:.1f}" for v in ens["t_cross"]) if ens else "not run"
        print(f"{name:30s} {row['t_amp05']:8.1f} {m05:8.1f} +- {s05:4.0f} "
              f"{row['t_overturn']:9.1f} {mx:9.1f} +- {sx:4.0f} {100 * diff:+6.1f}%  {members}")
        out_rows.append({"scene": name, "tag": tag, "t_amp05_map": row["t_amp05"],
                         "t_amp05_2d_mean": m05, "t_overturn_map": row["t_overturn"],
                         "t_cross_2d_mean": mx, "t_cross_2d_sd": sx, "rel_diff": diff,
                         "members": members.replace(", ", ";"), "sigma_W": row["sigma_W"],
                         "efolds": row["efolds"], "needs_2d": row["needs_2d"],
                         "map_wall_s": wall})
    path = Path(RESULTS) / "map_vs_section.csv"
    with path.open("w", newline="") as fh:
        fh.write("# python -m benchmarks.map_vs_section\n")
        w = csv.DictWriter(fh, fieldnames=list(out_rows[0]))
        w.writeheader()
        for r in out_rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
