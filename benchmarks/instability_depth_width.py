"""How the light-near-base instability depends on the layer depth H and on the box width W.

Linear stability (:mod:`feseg.analysis.linear_stability`) of the binary light-near-base column
(ratio 2, 25 deg, 50/50, heavy over light), at 2 cells per d as in the demos.

* **Depth.** For H = h_min from 4 to 48 d the base is the column started in steady Bagnold
  flow with the sharp two-layer composition and run to t = ``--base-time`` (default 10: the
  flow is developed and the interface only diffused by ~sqrt(D t) ~ 0.5 d). sigma(lambda) is
  scanned over lambda = 0.5 H ... 6 H; the script reports sigma_max, lambda_max / H and the
  e-folding time, against D'Ortona, Martinand & Thomas (APS DFD 2020: no instability for
  H < 10 d, lambda_max = 1.9 H).
  sigma t_mix, with t_mix = (h/2)^2 / D the time diffusion needs to mix the layers, counts
  the e-foldings the instability has before its base is gone.
* **Width.** A periodic box of width W admits only lambda = W / n. From the demo's own base
  (started from rest, as the 2D demo is) at t = 100, 200 and 300, the script reports which n
  wins for W = 10, 20 and 40 d and its growth rate.

    .venv/bin/python -m benchmarks.instability_depth_width          # ~2 min, 1 rank
    .venv/bin/python -m benchmarks.instability_depth_width --quick  # 3 depths

writes ``benchmarks/results/instability_depth.csv``, ``instability_width.csv`` and
``docs/figures/instability_depth.png``.
"""

from __future__ import annotations

import argparse
import csv
import platform
import sys
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)

import numpy as np

from feseg.analysis.stability_scan import scan
from feseg.models.initial import bagnold_velocity
from feseg.params import load_config

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
DEPTHS = [4.0, 6.0, 8.0, 10.0, 12.0, 16.0, 24.0, 32.0, 48.0]
WIDTHS = [10.0, 20.0, 40.0]
DEMO = ROOT / "demos" / "configs" / "binary_r2_25deg_light_near_base.toml"


def depth_config(h: float) -> object:
    """The binary LNB column of depth h in steady Bagnold flow at t = 0, 2 cells per d."""
    return load_config(DEMO, {"chute.h_min": h, "numerics.cells": round(2 * h),
                              "mixture.initial_velocity": "bagnold",
                              "output.progress_every_s": 0.0})


def mixing_time(cfg: object, h: float) -> float:
    """t_mix = (h/2)^2 / D_mid, D_mid = b gdot(h/2) d^2 in Bagnold flow: the time shear-driven
    diffusion needs to mix the two layers (the base the instability lives on)."""
    y = np.array([0.5 * h - 1e-4, 0.5 * h + 1e-4])
    v = bagnold_velocity(cfg, y, h)
    gdot = (v[1] - v[0]) / 2e-4
    return (0.5 * h) ** 2 / (cfg["segregation.b"] * gdot)


def depth_study(depths: list[float], base_time: float) -> list[dict]:
    """sigma_max, lambda_max at each depth (lambda from 0.5 H to 6 H, 25 points)."""
    rows = []
    for h in depths:
        tic = time.perf_counter()
        res = scan(depth_config(h), [base_time], np.geomspace(0.5 * h, 6.0 * h, 25),
                   progress=False)
        lm, sm = res.lam_max[0], res.sigma_max[0]
        t_mix = mixing_time(depth_config(h), res.heights[0])
        rows.append({"h_min": h, "h": res.heights[0], "base_time": base_time,
                     "lambda_max": lm, "lambda_max_over_h": lm / res.heights[0],
                     "sigma_max": sm, "e_folding": 1 / sm if sm > 0 else float("inf"),
                     "t_mix": t_mix, "efolds_before_mixing": sm * t_mix,
                     "unstable": bool(sm > 0), "wall_s": time.perf_counter() - tic})
        print(f"H = {h:5.1f}: sigma_max = {sm:+.4e} at lambda = {lm:6.2f} "
              f"({lm / res.heights[0]:.2f} h); sigma t_mix = {sm * t_mix:.3g}", flush=True)
    return rows


def width_study(widths: list[float], times: list[float]) -> list[dict]:
    """For each W, the mode n (lambda = W / n) with the largest sigma, from the demo's base."""
    cfg = load_config(DEMO, {"numerics.cells": 48, "output.progress_every_s": 0.0})
    lams = sorted({w / n for w in widths for n in range(1, 9) if w / n >= 2.0})
    res = scan(cfg, times, lams, progress=False)
    rows = []
    for i, t in enumerate(res.times):
        for w in widths:
            allowed = [(n, w / n) for n in range(1, 9) if w / n >= 2.0]
            sig = {n: float(res.sigma[i, lams.index(lam)]) for n, lam in allowed}
            n_best = max(sig, key=sig.get)
            rows.append({"t": t, "width": w, "winning_mode": n_best,
                         "lambda": w / n_best, "sigma": sig[n_best],
                         "sigma_mode1": sig[1], "sigma_mode2": sig.get(2, float("nan"))})
            print(f"t = {t:5.0f}, W = {w:4.0f}: mode {n_best} (lambda = {w / n_best:5.2f}) "
                  f"sigma = {sig[n_best]:.4e}; mode 1 {sig[1]:.4e}", flush=True)
    return rows


def write_csv(path: Path, rows: list[dict], command: str) -> None:
    """Rows plus a comment line with the command and the machine."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        fh.write(f"# {command}\n# machine: {platform.node()} {platform.processor()} "
                 f"python {platform.python_version()}, 1 rank\n")
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def figure(rows: list[dict], path: Path) -> None:
    """sigma_max and lambda_max / h against H."""
    from feseg.io.plotting import DPI, pyplot

    plt = pyplot()
    h = np.array([r["h"] for r in rows])
    s = np.array([r["sigma_max"] for r in rows])
    lr = np.array([r["lambda_max_over_h"] for r in rows])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8.5, 3.4))
    a1.plot(h, s, "o-", color="k")
    a1.axhline(0, color="0.6", lw=0.8)
    a1.axvline(10, color="C3", ls=":", lw=1, label="D'Ortona et al.: stable below 10 d")
    a1.set_xlabel(r"layer depth $h$ ($d$)")
    a1.set_ylabel(r"$\sigma_{max}$ ($\sqrt{g/d}$)")
    a1.legend(fontsize=7)
    a2.plot(h[s > 0], lr[s > 0], "o-", color="k", label="feseg linear theory")
    a2.axhline(1.9, color="C3", ls=":", lw=1, label=r"D'Ortona et al.: $\lambda = 1.9h$")
    a2.set_xlabel(r"layer depth $h$ ($d$)")
    a2.set_ylabel(r"$\lambda_{max} / h$")
    a2.legend(fontsize=7)
    fig.suptitle("binary light-near-base column (ratio 2, 25°), Bagnold base, sharp interface",
                 fontsize=9)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Run both studies and write the files."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 depths, one width time")
    ap.add_argument("--base-time", type=float, default=10.0)
    args = ap.parse_args(argv)
    command = "python -m benchmarks.instability_depth_width " + " ".join(argv or sys.argv[1:])
    depths = [6.0, 12.0, 24.0] if args.quick else DEPTHS
    rows = depth_study(depths, args.base_time)
    wrows = width_study(WIDTHS, [100.0] if args.quick else [100.0, 200.0, 300.0])
    if not args.quick:
        write_csv(RESULTS / "instability_depth.csv", rows, command.strip())
        write_csv(RESULTS / "instability_width.csv", wrows, command.strip())
        figure(rows, ROOT / "docs" / "figures" / "instability_depth.png")


if __name__ == "__main__":
    main()
