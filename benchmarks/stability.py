"""Where the 1D methods fail, and what feseg does about it (docs/stability-1d.md).

Four studies on the main case (binary R = 2, 25 deg, 50/50) or its heavy-near-base variant:

* ``fixed-dt``: too large a fixed dt for BDF1 and BDF2 (raw: bounds_tolerance = 0.5,
  max_rejections = 1, so no step is silently retried), and the dt the adaptive controller takes;
* ``interface``: sharp initial interfaces (heavy-near-base, interface width -> 0): how far f
  leaves [0, 1] for P1/P2 x BDF1/BDF2 and for the peer (finite volumes, exponential fitting);
* ``surface``: the top cells where the Peclet number is O(1-10) at any resolution: coarse
  Galerkin meshes with and without ``segregation.pressure_floor`` and ``numerics.surface_grading``;
* ``rest``: the start from rest, ``rheology.shear_rate_eps`` against the early velocity and the
  Newton iterations.

Usage::

    python -m benchmarks.stability [fixed-dt] [interface] [surface] [rest]   # default: all

Each study writes ``benchmarks/results/stability_<study>.csv`` and PNGs under
``docs/figures/stability/``, and prints a Markdown table. Total about 2 CPU minutes
(fixed-dt 70 s, the others 5-20 s each). The committed CSVs and docs/stability-1d.md are
regenerated together: re-running a study overwrites its CSV.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from benchmarks.instrument import RecordedRun, recorded_run

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from numpy.lib.npyio import NpzFile

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
FIGS = ROOT / "docs" / "figures" / "stability"
REF_PATH = RESULTS / "reference_1d.npz"

RAW = {"numerics.bounds_tolerance": 0.5, "numerics.max_rejections": 1}
TOL_F = 1e-3  # feseg's default bounds tolerance: "bounded" means f in [-1e-3, 1 + 1e-3]
MONO_TOL = 1e-6  # allowed decrease of y_com,L/h between accepted steps (SNES tolerance level)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _write(name: str, rows: list[dict]) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with (RESULTS / f"stability_{name}.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def _markdown(rows: list[dict], cols: list[str]) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}"
        return str(v)

    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(out)


def excursion(fmin: float, fmax: float) -> float:
    """How far f went outside [0, 1] (0 if inside)."""
    return max(0.0, -fmin, fmax - 1.0)


# ------------------------------------------------------------------------- fixed dt
def monotone_light(run) -> tuple[bool, float]:
    """Is y_com,L/h non-decreasing over the accepted steps? (and the largest decrease)."""
    acc = run.accepted
    if len(acc) < 2:
        return True, 0.0
    r = np.array([a.ycom["light"] / a.h for a in acc])
    drop = float(max(0.0, -np.diff(r).min()))
    return drop <= MONO_TOL, drop


FIXED_DTS = (10.0, 25.0, 50.0, 75.0, 100.0, 150.0, 200.0, 400.0, 800.0, 1600.0)
RESTART_TIMES = (0.0, 250.0, 500.0, 1000.0, 2000.0, 4000.0)


def _fixed_row(run, integ: str, t0: float, dt: float, ref) -> dict:
    acc = run.accepted
    mono, drop = monotone_light(run)
    fmin = min((a.fmin for a in acc), default=math.nan)
    fmax = max((a.fmax for a in acc), default=math.nan)
    worst = max(acc, key=lambda a: excursion(a.fmin, a.fmax)) if acc else None
    row = {"integrator": integ, "t0": t0, "dt": dt, "completed": run.completed,
           "steps": len(acc), "f_min": fmin, "f_max": fmax,
           "excursion": excursion(fmin, fmax),
           "t_worst": worst.t_new if worst and excursion(fmin, fmax) > 0 else math.nan,
           "bounded": bool(run.completed and excursion(fmin, fmax) <= TOL_F),
           "monotone": bool(run.completed and mono), "max_drop_ycomL_over_h": drop}
    if run.completed and t0 == 0.0:
        yl = np.array([r["ycom_light"] for r in run.result.rows])
        row["ycom_err_max"] = float(np.max(np.abs(yl - ref["ycom_light"])))
    if not run.completed:
        row["error"] = run.error[:120]
    return row


Trace = tuple[np.ndarray, np.ndarray, np.ndarray]  # (t, y_com,L/h, min f) at accepted steps


def _adaptive_runs(base: dict) -> dict[tuple[str, float], RecordedRun]:
    """The adaptive controller, BDF1 and BDF2, at the default tolerance 1e-3 and a loose 1e-2
    (v_rtol = f_atol = tol)."""
    adaptive = {}
    for integ in ("bdf1", "bdf2"):
        for tol in (1e-2, 1e-3):
            run = recorded_run({**base, "numerics.integrator": integ, "numerics.v_rtol": tol,
                                "numerics.f_atol": tol}, prefix=f"ad_{integ}_{tol:g}_")
            adaptive[(integ, tol)] = run
    return adaptive


def _checkpoint(base: dict, t_ad: np.ndarray, t0: float, tmp: Path) -> Path:
    """Checkpoint of the adaptive BDF2 run (accepted times ``t_ad``) at its first step t >= t0."""
    n_steps = int(np.argmax(t_ad >= t0)) + 1
    d0 = tmp / f"ck{t0:g}"
    recorded_run({**base, "output.checkpoint_every": t0,
                  "output.checkpoint_wall_s": 0.0}, scalars=False,
                 outdir=d0, stop_after_steps=n_steps, prefix=f"ck{t0:g}_")
    return d0 / "checkpoint.h5"


def _fixed_dt_run(base: dict, integ: str, dt: float, t0: float, ck: Path | None,
                  tmp: Path) -> RecordedRun:
    """One raw (RAW) fixed-dt run: from rest if ``ck`` is None, else from a copy of the
    checkpoint ``ck`` made to restart like a fresh start with step dt."""
    import shutil

    from benchmarks.instrument import restart_with_fixed_dt

    over = {**base, **RAW, "numerics.integrator": integ,
            "numerics.adaptive": False, "numerics.dt": dt,
            "numerics.dt_max": max(dt, 200.0),
            "output.checkpoint_every": 1e9}
    pre = f"fx_{t0:g}_{integ}_{dt:g}_"
    if ck is None:
        return recorded_run(over, prefix=pre)
    d1 = tmp / f"r{t0:g}_{integ}_{dt:g}"
    shutil.copytree(ck.parent, d1)
    restart_with_fixed_dt(d1 / "checkpoint.h5", dt, over)
    return recorded_run(over, outdir=d1, resume=True, prefix=pre)


def _fixed_dt_sweep(base: dict, t_ad: np.ndarray,
                    ref: NpzFile) -> tuple[list[dict], dict[tuple[str, float], Trace]]:
    """All raw fixed-dt runs, t0 in RESTART_TIMES x (BDF1, BDF2) x dt in FIXED_DTS, each row
    printed as it comes; and the traces of the completed runs from rest (t0 = 0)."""
    import tempfile

    traces, table = {}, []
    with tempfile.TemporaryDirectory() as tmp:
        for t0 in RESTART_TIMES:
            ck = _checkpoint(base, t_ad, t0, Path(tmp)) if t0 > 0 else None
            for integ in ("bdf1", "bdf2"):
                for dt in FIXED_DTS:
                    run = _fixed_dt_run(base, integ, dt, t0, ck, Path(tmp))
                    row = _fixed_row(run, integ, t0, dt, ref)
                    table.append(row)
                    print(row, flush=True)
                    if t0 == 0.0 and run.completed:
                        acc = run.accepted
                        traces[(integ, dt)] = (run.accepted_array("t_new"),
                                               np.array([a.ycom["light"] / a.h for a in acc]),
                                               run.accepted_array("fmin"))
    return table, traces


def _fixed_dt_result(table: list[dict], integ: str, t0: float, dt: float) -> dict:
    """The row of ``table`` for (integrator, t0, dt)."""
    return next(r for r in table if r["integrator"] == integ and r["t0"] == t0
                and r["dt"] == dt)


def _critical_dt(table: list[dict]) -> dict[tuple[str, float], float]:
    """D*(t0): the largest dt that, with every smaller dt, stays bounded and monotone (nan if
    the smallest does not), per integrator and restart time."""
    crit = {}
    for integ in ("bdf1", "bdf2"):
        for t0 in RESTART_TIMES:
            best = math.nan
            for dt in FIXED_DTS:
                r = _fixed_dt_result(table, integ, t0, dt)
                if not (r["bounded"] and r["monotone"]):
                    break
                best = dt
            crit[(integ, t0)] = best
    return crit


def _adaptive_row(run: RecordedRun, integ: str, tol: float,
                  crit: dict[tuple[str, float], float]) -> dict:
    """The adaptive run's steps, rejections and bounds, and its largest dt / D*(t0) ratio, with
    the D* of the latest restart time t0 <= the step's start t - dt."""
    t, dt = run.accepted_array("t_new"), run.accepted_array("dt")
    t_prev = t - dt
    # the limit that applies to a step starting at t_prev: D* of the latest t0 <= t_prev
    lim = np.array([crit[(integ, max(t0 for t0 in RESTART_TIMES if t0 <= tp))]
                    for tp in t_prev])
    mono, _ = monotone_light(run)
    return {"integrator": integ, "tolerance": tol, "steps": len(t),
            "rejected": sum(1 for a in run.attempts if not a.accepted),
            "bounds_rejections": sum(1 for a in run.attempts if not a.accepted
                                     and (a.fmin < -TOL_F or a.fmax > 1 + TOL_F)),
            "dt_max_taken": float(dt.max()),
            "dt_max_before_250": float(dt[t - dt < 250.0].max()),
            "max_dt_over_limit": float(np.max(dt / lim)),
            "f_min": min(a.fmin for a in run.accepted),
            "f_max": max(a.fmax for a in run.accepted), "monotone": mono}


def _limit_rows(table: list[dict], crit: dict[tuple[str, float], float]) -> list[dict]:
    """Per integrator and t0: D*(t0) and the first dt (ascending) that fails, and why."""
    return [{"integrator": integ, "t0": t0, "largest_safe_dt": crit[(integ, t0)],
             "first_failure": next(
                 (f"dt {r['dt']:g}: " + ("not completed" if not r["completed"] else
                                         "f out of bounds" if not r["bounded"]
                                         else "y_com not monotone")
                  for r in table if r["integrator"] == integ and r["t0"] == t0
                  and not (r["bounded"] and r["monotone"])), "none")}
            for integ in ("bdf1", "bdf2") for t0 in RESTART_TIMES]


def _plot_fixed_dt_traces(a1: Axes, a2: Axes, ref: NpzFile,
                          traces: dict[tuple[str, float], Trace], cells: int) -> None:
    """Panels 1-2: y_com,L/h and min f at the accepted steps of the raw runs from rest with
    dt = 25, 100, 200 (and the reference's y_com,L/h)."""
    tr = ref["t"]
    a1.plot(tr, ref["ycom_light"] / ref["h"], "k-", lw=2.5, alpha=0.35,
            label="reference (P2, 1600 cells)")
    for (integ, dt), (t, r, fmin) in traces.items():
        if dt in (25.0, 100.0, 200.0):
            kw = {"ls": "-" if integ == "bdf2" else "--", "marker": ".", "ms": 3,
                  "label": f"{integ.upper()} fixed dt = {dt:g}"}
            a1.plot(np.concatenate([[0], t]), np.concatenate([[0.5], r]), **kw)
            a2.plot(t, fmin, **kw)
    a1.set_xlabel("t")
    a1.set_ylabel(r"$y_{com,L}/h$ at accepted steps")
    a1.legend(fontsize=7)
    a1.set_title(f"raw fixed dt from rest ({cells} cells, P2)")
    a2.axhline(-TOL_F, color="grey", ls=":", label="feseg's bounds tolerance -1e-3")
    a2.set_yscale("symlog", linthresh=1e-6)
    a2.set_xlim(0, 2500)
    a2.set_xlabel("t")
    a2.set_ylabel(r"min over nodes and species of $f$ at accepted steps")
    a2.legend(fontsize=7)
    a2.set_title("undershoot below f = 0")


def _plot_dt_limits(a3: Axes, adaptive: dict[tuple[str, float], RecordedRun],
                    crit: dict[tuple[str, float], float]) -> None:
    """Panel 3: the adaptive runs' dt against the largest safe fixed dt D*(t0) (stairs)."""
    for integ, c in (("bdf1", "tab:blue"), ("bdf2", "tab:red")):
        edges = [*RESTART_TIMES, 6000.0]
        lim = [crit[(integ, t0)] for t0 in RESTART_TIMES]
        a3.stairs(lim, [max(e, 1.0) for e in edges], color=c, lw=2.5, alpha=0.4,
                  label=f"largest safe fixed dt, {integ.upper()} (restart at t0)")
        for tol, ls in ((1e-2, "--"), (1e-3, "-")):
            run = adaptive[(integ, tol)]
            a3.step(run.accepted_array("t_new"), run.accepted_array("dt"), where="post",
                    color=c, ls=ls, lw=1, label=f"adaptive {integ.upper()}, tol {tol:g}")
    a3.set_xscale("log")
    a3.set_yscale("log")
    a3.set_xlim(1.0, 6000)
    a3.set_xlabel("t")
    a3.set_ylabel("dt")
    a3.legend(fontsize=7)
    a3.set_title("adaptive dt against the fixed-dt limit")


def _plot_fixed_dt(ref: NpzFile, traces: dict[tuple[str, float], Trace],
                   adaptive: dict[tuple[str, float], RecordedRun],
                   crit: dict[tuple[str, float], float], cells: int) -> None:
    """The three-panel figure FIGS/fixed_dt.png."""
    plt = _plt()
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(16, 4.4), constrained_layout=True)
    _plot_fixed_dt_traces(a1, a2, ref, traces, cells)
    _plot_dt_limits(a3, adaptive, crit)
    FIGS.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGS / "fixed_dt.png", dpi=75)
    plt.close(fig)


def _print_fixed_dt_tables(crit_rows: list[dict], table: list[dict], rows: list[dict]) -> None:
    """The Markdown tables: the limits D*(t0), the runs from rest, the adaptive runs."""
    print(_markdown(crit_rows, ["integrator", "t0", "largest_safe_dt", "first_failure"]))
    print(_markdown([r for r in table if r["t0"] == 0.0],
                    ["integrator", "dt", "completed", "steps", "f_min", "f_max", "t_worst",
                     "monotone", "max_drop_ycomL_over_h", "ycom_err_max"]))
    print(_markdown(rows, ["integrator", "tolerance", "steps", "rejected", "bounds_rejections",
                           "dt_max_before_250", "dt_max_taken",
                           "max_dt_over_limit", "f_min", "f_max", "monotone"]))


def study_fixed_dt(cells: int = 50) -> list[dict]:
    """Raw fixed-dt runs for BDF1/BDF2 over dt, from rest and restarted at later times t0
    from the adaptive solution; and the dt the adaptive controller takes."""
    ref = np.load(REF_PATH)
    base = {"numerics.cells": cells, "output.every": 10.0}
    # the adaptive controller (default tolerance 1e-3, and a loose 1e-2)
    adaptive = _adaptive_runs(base)
    t_ad = adaptive[("bdf2", 1e-3)].accepted_array("t_new")
    table, traces = _fixed_dt_sweep(base, t_ad, ref)
    crit = _critical_dt(table)
    rows = []
    for (integ, tol), run in adaptive.items():
        rows.append(_adaptive_row(run, integ, tol, crit))
        print(rows[-1], flush=True)
    crit_rows = _limit_rows(table, crit)
    _write("fixed_dt", table)
    _write("fixed_dt_limits", crit_rows)
    _write("fixed_dt_adaptive", rows)
    _plot_fixed_dt(ref, traces, adaptive, crit, cells)
    _print_fixed_dt_tables(crit_rows, table, rows)
    return table


# ------------------------------------------------------------------------ interface
def peer_interface(cells: int, width: float, t_end: float) -> dict:
    """The peer on heavy-near-base: min/max f over its accepted steps (all intervals)."""
    from benchmarks.baselines import mol_chute

    fmin, fmax = [1.0], [0.0]
    orig = mol_chute.solve_ivp

    def wrapped(*args, **kwargs):
        sol = orig(*args, **kwargs)
        n = cells
        fs = sol.y[:n]  # the heavy species (solved), internal order heavy first
        fmin.append(float(fs.min()))
        fmax.append(float(fs.max()))
        fmin.append(float((1 - fs).min()))
        fmax.append(float((1 - fs).max()))
        return sol

    mol_chute.solve_ivp = wrapped
    try:
        t0 = time.perf_counter()
        res = mol_chute.solve(cells=cells, initial="heavy_base", width=max(width, 1e-9),
                              t_end=t_end, h_update_interval=1.0, rtol=1e-4, atol=1e-6,
                              eps=1e-5, output_times=[0.0, 15.0, 20.0, 50.0, t_end])
        wall = time.perf_counter() - t0
    finally:
        mol_chute.solve_ivp = orig
    return {"f_min": min(fmin), "f_max": max(fmax), "wall_s": wall, "res": res}


def study_interface(cells: int = 50, t_end: float = 300.0) -> list[dict]:
    """Heavy-near-base with interface widths 0.5, 0.1, 0: raw and protected runs."""
    rows = []
    snaps = {}
    cases = [(cells, w, d, i) for w in (0.5, 0.1, 0.0) for d in (1, 2) for i in ("bdf1", "bdf2")]
    cases += [(4 * cells, w, d, "bdf2") for w in (0.1, 0.0) for d in (1, 2)]
    for n, width, degree, integ in cases:
        for mode in ("raw", "default"):
            over = {"mixture.initial": "heavy-near-base",
                    "mixture.interface_width": width, "numerics.cells": n,
                    "numerics.degree": degree, "numerics.integrator": integ,
                    "numerics.t_end": t_end, "output.every": 10.0}
            if mode == "raw":
                over.update({"numerics.bounds_tolerance": 0.5})
            run = recorded_run(over, scalars=False, keep_states=True,
                               prefix=f"if_{n}_{width:g}_{degree}_{integ}_{mode}_")
            acc = run.accepted
            fmin = min((a.fmin for a in acc), default=math.nan)
            fmax = max((a.fmax for a in acc), default=math.nan)
            worst = max(acc, key=lambda a: excursion(a.fmin, a.fmax)) if acc else None
            rej = [a for a in run.attempts if not a.accepted]
            tol_b = 0.5 if mode == "raw" else TOL_F
            row = {"width": width, "cells": n,
                   "scheme": f"feseg P{degree} {integ.upper()}",
                   "mode": mode, "completed": run.completed,
                   "t_reached": acc[-1].t_new if acc else 0.0, "f_min": fmin,
                   "f_max": fmax, "excursion": excursion(fmin, fmax),
                   "t_worst": worst.t_new if worst else math.nan,
                   "steps": len(acc), "rejected": len(rej),
                   "bounds_rejections": sum(1 for a in rej if a.reason > 0 and (
                       a.fmin < -tol_b or a.fmax > 1 + tol_b)),
                   "first_dt": acc[0].dt if acc else math.nan}
            if not run.completed:
                row["error"] = run.error[:100]
            rows.append(row)
            print(row, flush=True)
            if mode == "raw" and width == 0.0 and run.completed and n == cells:
                prof = run.profiles(worst)
                snaps[(degree, integ)] = (prof["y"], prof["f_heavy"], worst.t_new)
    for width in (0.5, 0.1, 0.0):
        pr = peer_interface(cells, width, t_end)
        rows.append({"width": width, "cells": cells,
                     "scheme": "peer FV-SG + solve_ivp BDF (orders 1-5)",
                     "mode": "raw", "completed": True, "t_reached": t_end,
                     "f_min": pr["f_min"], "f_max": pr["f_max"],
                     "excursion": excursion(pr["f_min"], pr["f_max"])})
        print(rows[-1], flush=True)
        if width == 0.0:
            k = int(np.argmin(np.abs(pr["res"]["t"] - 15.0)))
            y_k = (np.arange(cells) + 0.5) * pr["res"]["h"][k] / cells
            snaps["peer"] = (y_k, pr["res"]["f_hist"][k, 1], pr["res"]["t"][k])
    _write("interface", rows)
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    for ax, ylim in zip(axes, ((-0.05, 1.05), (-0.025, 0.025)), strict=True):
        for key, (y, f, tk) in snaps.items():
            lab = (f"peer (FV, exponential fitting), t = {tk:g}" if isinstance(key, str)
                   else f"feseg P{key[0]} {key[1].upper()}, t = {tk:.3g} (worst step)")
            ax.plot(y, f, marker=".", ms=4, label=lab)
        ax.axhline(0, color="k", lw=0.5)
        ax.axhline(1, color="k", lw=0.5)
        ax.axhline(-TOL_F, color="grey", ls=":", lw=0.8)
        ax.set_xlim(8, 16)
        ax.set_ylim(*ylim)
        ax.set_xlabel("y (d)")
        ax.set_ylabel(r"$f_H$")
    axes[0].set_title(f"heavy-near-base, step interface (width 0), {cells} cells, raw")
    axes[1].set_title("zoom: the undershoot below f = 0 (dotted: -1e-3)")
    axes[0].legend(fontsize=8)
    FIGS.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGS / "interface.png", dpi=80)
    plt.close(fig)
    print(_markdown(rows, ["width", "cells", "scheme", "mode", "completed", "t_reached", "f_min",
                           "f_max", "t_worst", "steps", "rejected", "bounds_rejections"]))
    return rows


# -------------------------------------------------------------------------- surface
def top_peclet(model, prof: dict) -> float:
    """max over nodes of the cell Peclet number g cos |m_H - m_mix| dy / (c pi mu P_s b)."""
    cfg = model.cfg
    rh = cfg.sections["rheology"]
    inertial = prof["I"]
    mu = rh["mu_s"] + (rh["mu_m"] - rh["mu_s"]) * inertial / (inertial + rh["I0"])
    p = np.maximum(prof["P"], 1e-300)
    floor = model.pressure_floor
    ps = (p**4 + floor**4) ** 0.25 if floor > 0 else p
    m_mix = 1.0 * prof["f_light"] + 2.0 * prof["f_heavy"]
    dy = np.gradient(prof["y"])
    pe = math.cos(cfg.theta) * np.abs(2.0 - m_mix) * dy / (
        cfg["segregation.c"] * math.pi * mu * ps * cfg["segregation.b"])
    return float(pe[:-1].max())  # the top vertex has P = 0


def study_surface() -> list[dict]:
    """Coarse meshes near the free surface: floor auto / 0, grading 0 / 0.5, raw / default."""
    ref = np.load(REF_PATH)
    from benchmarks.work_precision import XI

    rows, snaps = [], {}
    variants = [("auto", 0.0), ("0", 0.0), ("0", 0.5), ("auto", 0.5)]
    cases = [(2, cells, fl, gr) for cells in (12, 25, 50, 100) for fl, gr in variants]
    # P1 on fine grids: the node below the surface, with the default floor
    cases += [(1, cells, "auto", 0.0) for cells in (100, 200, 400, 800)]
    cases += [(1, 800, "auto", 0.5)]
    for degree, cells, floor, grading in cases:
        for mode in ("raw", "default"):
            over = {"numerics.cells": cells, "segregation.pressure_floor":
                    "auto" if floor == "auto" else 0.0, "numerics.degree": degree,
                    "numerics.surface_grading": grading, "output.every": 100.0}
            if mode == "raw":
                over.update({"numerics.bounds_tolerance": 0.5})
            keep = mode == "raw" and cells == 25 and degree == 2
            run = recorded_run(over, scalars=False, keep_states=keep,
                               prefix=f"sf_{degree}_{cells}_{floor}_{grading:g}_{mode}_")
            acc = run.accepted
            fmin = min((a.fmin for a in acc), default=math.nan)
            worst = min(acc, key=lambda a: a.fmin) if acc else None
            row = {"degree": degree, "cells": cells, "pressure_floor": floor,
                   "grading": grading,
                   "mode": mode, "completed": run.completed,
                   "t_reached": acc[-1].t_new if acc else 0.0, "f_min": fmin,
                   "t_fmin": worst.t_new if worst else math.nan, "steps": len(acc),
                   "rejected": sum(1 for a in run.attempts if not a.accepted)}
            if run.completed:
                res = run.result
                last = res.rows[-1]
                row["ycomH_err_6000"] = abs(last["ycom_heavy"] - float(ref["ycom_heavy"][-1]))
                prof = res.model.profiles(res.model.w.x.array)
                row["f_heavy_top"] = float(prof["f_heavy"][-1])
                row["Pe_top"] = top_peclet(res.model, prof)
                fl = np.interp(XI, prof["y"] / res.model.h, prof["f_light"])
                row["fL_L2_6000"] = float(math.sqrt(ref["h"][-1] * np.mean(
                    (fl - ref["prof_fL"][1]) ** 2)))
                if keep:
                    snaps[(floor, grading)] = run
            else:
                row["error"] = run.error[:100]
            rows.append(row)
            print(row, flush=True)
    _write("surface", rows)
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    worst_run = snaps[("0", 0.0)]
    t_star = min(worst_run.accepted, key=lambda a: a.fmin).t_new
    for (floor, grading), run in snaps.items():
        acc = run.accepted
        lab = f"floor {floor}, grading {grading:g}"
        a2.plot([a.t_new for a in acc], [a.fmin for a in acc], marker=".", ms=3, label=lab)
        rec = min(acc, key=lambda a: abs(a.t_new - t_star))
        prof = run.profiles(rec)
        a1.plot(rec.h - prof["y"], prof["f_heavy"], marker="o", ms=3,
                label=f"{lab}, t = {rec.t_new:.0f}")
    a1.axhline(0, color="k", lw=0.5)
    a1.set_xlim(0, 6)
    a1.set_xlabel("depth below the surface h - y (d)")
    a1.set_ylabel(r"$f_H$")
    a1.set_title("25 cells, P2 BDF2, raw: profile when the top node is lowest")
    a1.legend(fontsize=8)
    a2.axhline(-TOL_F, color="grey", ls=":", lw=0.8, label="bounds tolerance -1e-3")
    a2.set_xscale("log")
    a2.set_yscale("symlog", linthresh=1e-6)
    a2.set_xlabel("t")
    a2.set_ylabel("min f over nodes and species, accepted steps")
    a2.set_title("25 cells, raw (bounds check off)")
    a2.legend(fontsize=8)
    FIGS.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGS / "surface.png", dpi=80)
    plt.close(fig)
    print(_markdown(rows, ["degree", "cells", "pressure_floor", "grading", "mode", "completed",
                           "t_reached", "f_min", "t_fmin", "f_heavy_top", "Pe_top",
                           "ycomH_err_6000", "fL_L2_6000", "steps", "rejected"]))
    return rows


# ----------------------------------------------------------------------------- rest
def study_rest(cells: int = 50, t_end: float = 50.0) -> list[dict]:
    """The start from rest: shear_rate_eps against the early velocity and Newton iterations."""
    from feseg.params import DEFAULTS
    from feseg.reference import analytic

    rh = DEFAULTS["rheology"]
    theta = math.radians(25.0)
    a_plug = analytic.plug_acceleration(theta, rh["mu_s"], 0.35 / 3.0)
    rows, traces = [], {}
    for eps in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-8, 1e-10):
        for dt0 in (0.05, 1.0):
            t0 = time.perf_counter()
            run = recorded_run({"numerics.cells": cells, "rheology.shear_rate_eps": eps,
                                "numerics.t_end": t_end, "numerics.dt": dt0,
                                "output.every": 0.25}, prefix=f"rest_{eps:g}_{dt0:g}_")
            wall = time.perf_counter() - t0
            acc = run.accepted
            row = {"eps": eps, "dt0": dt0, "completed": run.completed, "steps": len(acc),
                   "rejected": sum(1 for a in run.attempts if not a.accepted),
                   "newton_total": sum(a.its for a in run.attempts),
                   "newton_max": max((a.max_its for a in run.attempts), default=0),
                   "newton_first5": "/".join(str(a.its) for a in run.attempts[:5]),
                   "wall_s": wall}
            if run.completed:
                rr = run.result.rows
                t = np.array([r["t"] for r in rr])
                vs = np.array([r["v_surface"] for r in rr])
                for tk in (1.0, 5.0, 10.0):
                    k = int(np.argmin(np.abs(t - tk)))
                    row[f"vs/plug_t{tk:g}"] = float(vs[k] / (a_plug * tk))
                row["v_avg_t50"] = float(rr[-1]["v_avg"])
                if dt0 == 0.05:
                    traces[eps] = (t, vs, [a.its for a in run.attempts])
            else:
                row["error"] = run.error[:100]
            rows.append(row)
            print(row, flush=True)
    _write("rest", rows)
    plt = _plt()
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(16, 4.2), constrained_layout=True)
    for eps, (t, vs, its) in traces.items():
        a1.plot(t, vs, label=f"eps = {eps:g}")
        a2.plot(t[1:], vs[1:] / (a_plug * t[1:]), label=f"eps = {eps:g}")
        a3.plot(np.arange(1, len(its) + 1)[:30], its[:30], marker=".", label=f"eps = {eps:g}")
    tt = np.linspace(0, 15, 50)
    a1.plot(tt, a_plug * tt, "k:", label=f"plug, a = {a_plug:.4f}")
    a1.set_xlim(0, 15)
    a1.set_ylim(0, 2.5)
    a1.set_xlabel("t")
    a1.set_ylabel("surface velocity")
    a1.legend(fontsize=8)
    a1.set_title(f"start from rest, {cells} cells, P2 BDF2 adaptive, dt0 = 0.05")
    a2.set_xscale("log")
    a2.set_xlim(0.25, t_end)
    a2.set_ylim(0.9, 1.5)
    a2.set_xlabel("t")
    a2.set_ylabel(r"$v_{surface} / (a_{plug} t)$")
    a2.axhline(1, color="k", lw=0.5)
    a2.legend(fontsize=8)
    a2.set_title("surface velocity against the exact plug")
    a3.axhline(25, color="grey", ls=":", lw=0.8, label="snes_max_it = 25 (step rejected)")
    a3.set_xlabel("step attempt")
    a3.set_ylabel("Newton iterations")
    a3.legend(fontsize=8)
    a3.set_title("Newton iterations of the first 30 attempts")
    FIGS.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGS / "rest.png", dpi=80)
    plt.close(fig)
    print(_markdown(rows, ["eps", "dt0", "completed", "steps", "rejected", "newton_total",
                           "newton_max", "newton_first5", "vs/plug_t1", "vs/plug_t5",
                           "vs/plug_t10", "v_avg_t50"]))
    return rows


STUDIES = {"fixed-dt": study_fixed_dt, "interface": study_interface, "surface": study_surface,
           "rest": study_rest}


def main(argv: list[str] | None = None) -> None:
    """CLI (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="*", choices=[*STUDIES, []], default=[])
    args = ap.parse_args(argv)
    if not REF_PATH.exists():
        sys.exit(f"{REF_PATH} missing: run python -m benchmarks.work_precision first")
    for name in args.studies or list(STUDIES):
        t0 = time.perf_counter()
        STUDIES[name]()
        print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
