"""Where the 2D (y-z) cross-section methods fail: the studies of docs/stability-2d.md.

Every study runs the binary (ratio 2, 25 deg, 50/50, W = 20 d, h_min = 24) cross-section on
small meshes, one rank, and records every step attempt through feseg's own hooks
(``simulate(model_class=..., on_attempt=...)``): dt, Newton iterations, the SNES / bounds /
error reason of a rejection, min and max of f, and the pressure on the lid.

    .venv/bin/python -m benchmarks.stability_2d rest      # 1. start from rest, mu(I) ill-posedness
    .venv/bin/python -m benchmarks.stability_2d peclet    # 2. Galerkin against SUPG
    .venv/bin/python -m benchmarks.stability_2d dt        # 3. time-step limits in the overturn
    .venv/bin/python -m benchmarks.stability_2d pmin      # 4. the lid pressure floor p_min

Each writes ``benchmarks/results/stability_2d_<study>.csv`` (with the command) and prints the
table that docs/stability-2d.md quotes.
"""

from __future__ import annotations

import argparse
import copy
import csv
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

import feseg.run as frun
from benchmarks import BINARY
from feseg.models.section import CrossSectionModel
from feseg.params import load_config

RESULTS = Path(__file__).parent / "results"

#: the light-near-base case of tests/test_cross_section.py and benchmarks/section_convergence:
#: a 2 d interface (resolved by 2 d cells), a mode-1 displacement of 0.5 d, p_min = 0.5
BASE = {
    "domain": {"kind": "cross-section", "width": 20.0},
    "mixture": {**BINARY, "initial": "light-near-base",
                "interface_width": 2.0, "perturbation": {"amplitude": 0.5, "mode": 1}},
    "rheology": {"pressure_min": 0.5},
    # plane_rtol 0: the step controller of these results (benchmarks.STUDY_CONTROLLER)
    # bounds_tolerance 1e-3: these results' (before the light-near-base "auto" of 5e-3)
    "numerics": {"cells": 12, "cells_z": 10, "t_end": 50.0, "plane_rtol": 0.0,
                 "bounds_tolerance": 1.0e-3},
    "output": {"every": 10.0, "profile_times": [], "xdmf_every": 1e9, "checkpoint_every": 1e9,
               "progress_every_s": 0.0},
}


def section_config(overrides: dict, base: dict | None = None) -> dict:
    """``base`` (default :data:`BASE`) with dotted ``overrides`` ("numerics.cells": 24)."""
    cfg = copy.deepcopy(BASE if base is None else base)
    for key, value in overrides.items():
        sec, k = key.split(".", 1)
        cfg.setdefault(sec, {})[k] = value
    return cfg


@dataclass
class Attempt2D:
    """One step attempt of a cross-section run."""

    t_n: float
    dt: float
    its: int
    why: str | None  # None: accepted
    fmin: float
    fmax: float
    p_lid_min: float  # the pressure dofs on the lid (y = h)
    p_lid_max: float
    p_neg_fraction: float  # fraction of all pressure dofs with p < 0

    @property
    def accepted(self) -> bool:
        """True when the stepper accepted the attempt."""
        return self.why is None


@dataclass
class Run2D:
    """A recorded cross-section run: its attempts, the diagnostics rows, the error (if any)."""

    attempts: list[Attempt2D]
    rows: list[dict]
    error: str | None
    wall_s: float
    stats: object = None
    extras: dict = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        """The run reached t_end."""
        return self.error is None

    @property
    def accepted(self) -> list[Attempt2D]:
        """The accepted attempts."""
        return [a for a in self.attempts if a.accepted]

    def excursion(self) -> tuple[float, float]:
        """(min f, max f) over the accepted steps."""
        acc = self.accepted
        return (min(a.fmin for a in acc), max(a.fmax for a in acc)) if acc else (1.0, 0.0)

    def row_at(self, t: float) -> dict | None:
        """The diagnostics row at time t (None if the run did not get there)."""
        return next((r for r in self.rows if abs(r["t"] - t) < 1e-9), None)


def recorded_section_run(overrides: dict, base: dict | None = None, prefix: str = "s2d_",
                         outdir: str | Path | None = None, resume: bool = False,
                         profile_times: tuple[float, ...] = (),
                         before_attempt: Callable[[float], None] | None = None) -> Run2D:
    """Run the cross-section ``base`` + ``overrides`` serially; record every attempt
    (``before_attempt(t_n)`` is called first at each, with its start time t_n).

    ``profile_times``: at the first accepted step at or after each of these times, the
    width-averaged profile of I (and y) is stored in ``extras["I_profiles"][t]``, and the
    depth range where mu(I) is ill-posed.
    """
    cfg = load_config(section_config(overrides, base))
    models: list[CrossSectionModel] = []
    attempts: list[Attempt2D] = []
    rows_rec: list[dict] = []
    profiles: dict[float, dict] = {}
    pending = sorted(profile_times)

    class Recorded(CrossSectionModel):
        """The cross-section, remembered so that ``on_attempt`` can read its state."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            models.append(self)
            Vp, _ = self.W.sub(1).collapse()
            self.p_y_ref = Vp.tabulate_dof_coordinates()[:, 0].copy()  # at h = h_ref

    def on_attempt(t_n: float, dt: float, a) -> None:
        if before_attempt is not None:
            before_attempt(t_n)
        m = models[-1]
        arr = m.w.x.array
        if np.all(np.isfinite(arr)):
            fv = m.species_values(arr)
            p = arr[m.idx_p]
            lid = np.isclose(m.p_y_ref, m.h_ref)
            rec = Attempt2D(t_n, dt, int(a.its), a.why, float(fv.min()), float(fv.max()),
                            float(p[lid].min()), float(p[lid].max()), float(np.mean(p < 0)))
        else:
            nan = float("nan")
            rec = Attempt2D(t_n, dt, int(a.its), a.why, nan, nan, nan, nan, nan)
        attempts.append(rec)
        if a.why is None and pending and t_n + dt >= pending[0] - 1e-9:
            m.set_height(a.state.h)
            prof = m.profiles(arr.copy(), ["I"])
            sc = m.scalars(arr.copy())
            lo, hi = m.I_window
            profiles[pending.pop(0)] = {"t": t_n + dt, "y": prof["y"], "I": prof["I"],
                                        "illposed_fraction": sc["illposed_fraction"],
                                        "I_lo": lo, "I_hi": hi}

    tic = time.perf_counter()
    try:
        res = frun.simulate(cfg, outdir, comm=MPI.COMM_SELF, progress=False, prefix=prefix,
                            resume=resume, model_class=Recorded, on_attempt=on_attempt)
        rows, err, stats = res.rows, None, res.stats
    except frun.SimulationError as e:
        rows, err, stats = rows_rec, str(e), None
    run = Run2D(attempts, rows, err, time.perf_counter() - tic, stats)
    run.extras["I_profiles"] = profiles
    return run


def _newton(run: Run2D) -> int:
    """Newton iterations of every attempt (accepted or not)."""
    return sum(a.its for a in run.attempts)


def _rejections(run: Run2D) -> str:
    """The rejected attempts as "t dt: reason" (the reason shortened)."""
    return "; ".join(f"t={a.t_n:.4g} dt={a.dt:.3g}: {a.why.split(' (')[0]}"
                     for a in run.attempts if not a.accepted)


def _write(name: str, rows: list[dict], argv: list[str]) -> Path:
    """benchmarks/results/stability_2d_<name>.csv with the command and a machine row."""
    path = RESULTS / f"stability_2d_{name}.csv"
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as fh:
        fh.write(f"# command: .venv/bin/python -m benchmarks.stability_2d {' '.join(argv)}\n")
        fh.write(f"# machine: {platform.node()} {platform.machine()}, "
                 f"{time.strftime('%Y-%m-%d')} (shared, loaded: wall times are not speeds)\n")
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")
    return path


# ----------------------------------------------------------------------------- 1. rest
REST_TIMES = (0.5, 2.0, 5.0, 10.0, 20.0)


def rest_case(ny: int, regularisation: str, t_end: float = 20.0) -> dict:
    """Heavy-near-base (stably stratified: no physical instability) with a seeded random
    interface displacement (every mode down to lambda = 2 d, max 0.5 d), from rest."""
    return {"numerics.cells": ny, "numerics.cells_z": round(ny * 10 / 12),
            "numerics.t_end": t_end, "output.every": 0.5,
            "mixture.initial": "heavy-near-base",
            "mixture.perturbation": {"amplitude": 0.5, "mode": 0, "seed": 1},
            "rheology.regularisation": regularisation}


def study_rest(meshes: list[int], t_end: float) -> list[dict]:
    """Start from rest on refined meshes, JFP and Barker-Gray: in-plane energy and the
    ill-posed fraction against time."""
    out = []
    for ny in meshes:
        for reg in ("none", "barker-gray-2017"):
            run = recorded_section_run(rest_case(ny, reg, t_end), prefix=f"s2d_rest_{ny}_",
                                       profile_times=REST_TIMES)
            row = {"cells": ny, "cells_z": round(ny * 10 / 12), "regularisation": reg,
                   "status": "ok" if run.completed else f"failed: {run.error}",
                   "steps": sum(a.accepted for a in run.attempts),
                   "rejected": sum(not a.accepted for a in run.attempts),
                   "newton_its": _newton(run), "wall_s": round(run.wall_s, 1),
                   "max_its_attempt": max(a.its for a in run.attempts),
                   "rejections": _rejections(run)}
            for t in (0.0, *REST_TIMES):
                r = run.row_at(t)
                if r is None:
                    continue
                row[f"illposed@{t:g}"] = r["illposed_fraction"]
                row[f"ke_plane@{t:g}"] = r["ke_plane"]
                row[f"umax_plane@{t:g}"] = r["umax_plane"]
                row[f"amp_light_2@{t:g}"] = r["amp_light_2"]
                row[f"v_avg@{t:g}"] = r["v_avg"]
            for t, pr in run.extras["I_profiles"].items():
                bad = (pr["I"] < pr["I_lo"]) | (pr["I"] > pr["I_hi"])
                ys = pr["y"][bad]
                row[f"I_min@{t:g}"] = float(pr["I"].min())
                row[f"I_max@{t:g}"] = float(pr["I"].max())
                row[f"illposed_y@{t:g}"] = (f"{ys.min():.2f}-{ys.max():.2f}" if ys.size
                                            else "-")
            out.append(row)
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                           for k, v in row.items()), flush=True)
    return out


# --------------------------------------------------------------------------- 2. peclet
def peclet_max(overrides: dict) -> float:
    """The largest cell Peclet number |a| h / (2 D) of the initial state (a = u_plane + v e_y,
    the light species' velocity; h = cell diameter / degree; D = b gdot d^2), over the
    quadrature points, at rest with gdot = eps the ratio is meaningless, so it is evaluated on
    the Bagnold start (the developed shear)."""
    import ufl
    from dolfinx import fem

    cfg = load_config(section_config({**overrides, "mixture.initial_velocity": "bagnold"}))
    m = CrossSectionModel(cfg, MPI.COMM_SELF, prefix="s2d_pe_")
    m.set_initial_state(cfg)
    cl = m.closures(m.w)
    a = cl.u_plane + cl.speeds[0] * m.physics.e_n
    h = ufl.CellDiameter(m.msh) / m.k
    pe = ufl.sqrt(ufl.dot(a, a)) * h / (2.0 * cl.D_f)
    V = fem.functionspace(m.msh, ("DG", 0))
    fn = fem.Function(V)
    fn.interpolate(fem.Expression(pe, V.element.interpolation_points))
    return float(fn.x.array.max())


def study_peclet(t_end: float) -> list[dict]:
    """Galerkin (none) against SUPG as the cell Peclet number rises: the interface width and
    the diffusion prefactor b on the 12 x 10 mesh, raw (bounds_tolerance 0.5) and checked."""
    out = []
    cases = [(2.0, 0.041), (0.5, 0.041), (2.0, 0.0041), (0.5, 0.0041)]
    for width, b in cases:
        over = {"mixture.interface_width": width, "segregation.b": b, "numerics.t_end": t_end}
        pe = peclet_max(over)
        checks = (("raw", 0.5), ("checked", 1e-3)) if width < 1 and b < 0.01 else (("raw", 0.5),)
        for st in ("supg", "none"):
            for label, tol in checks:
                run = recorded_section_run({**over, "numerics.stabilisation": st,
                                            "numerics.bounds_tolerance": tol},
                                           prefix=f"s2d_pe_{st}_")
                lo, hi = run.excursion()
                row = {"interface_width": width, "b": b, "pe_cell_max": pe,
                       "stabilisation": st, "bounds": label,
                       "status": "ok" if run.completed else f"failed: {run.error}",
                       "t_reached": max((a.t_n + a.dt for a in run.accepted), default=0.0),
                       "f_min": lo, "f_max": hi,
                       "steps": sum(a.accepted for a in run.attempts),
                       "rejected": sum(not a.accepted for a in run.attempts),
                       "newton_its": _newton(run), "wall_s": round(run.wall_s, 1),
                       "rejections": _rejections(run)}
                r = run.row_at(t_end)
                if r is not None:
                    row.update(amp_light_1=r["amp_light_1"], ycom_light=r["ycom_light"])
                out.append(row)
                print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in row.items()), flush=True)
    return out


# ------------------------------------------------------------------------------ 3. dt
def study_dt(t0: float, t1: float, dts: list[float], work: Path,
             extra: dict | None = None) -> list[dict]:
    """Fixed dt BDF1/BDF2 through the overturn from the adaptive state at t0 to t1, against
    the adaptive run (which also gives the dt the controller picks); ``extra``: dotted
    overrides of every run (e.g. a coarser mesh for the guard test)."""
    import shutil

    from benchmarks.instrument import restart_with_fixed_dt

    if not t0 < t1 < 2 * t0:
        raise ValueError("the fixed-dt window needs t0 < t1 < 2 t0 (one checkpoint, at t0)")
    work.mkdir(parents=True, exist_ok=True)
    over = {"numerics.t_end": t1, "output.every": 5.0, "output.checkpoint_every": t0,
            "output.checkpoint_wall_s": 0.0, **(extra or {})}
    ref_dir = work / "adaptive"
    # the checkpoint at t0 restarts each fixed-dt run; the run also writes one at t_end, so it
    # is copied as soon as it is on disk (at the first attempt from past t0)
    ck = ref_dir / "checkpoint_t0.h5"
    ck.unlink(missing_ok=True)

    def keep_t0(t_n: float) -> None:
        if t_n > t0 and not ck.exists():
            shutil.copy(ref_dir / "checkpoint.h5", ck)

    ref = recorded_section_run(over, prefix="s2d_dt_ad_", outdir=ref_dir, before_attempt=keep_t0)
    out = []
    acc = ref.accepted
    row = {"integrator": "bdf2", "mode": "adaptive", "dt": "", "status":
           "ok" if ref.completed else f"failed: {ref.error}",
           "steps": len(acc), "rejected": len(ref.attempts) - len(acc),
           "newton_its": _newton(ref), "wall_s": round(ref.wall_s, 1)}
    for lo, hi in ((0, t0), (t0, t1)):
        sel = [a.dt for a in acc if lo <= a.t_n < hi]
        row[f"dt_min@{lo:g}-{hi:g}"] = min(sel, default=float("nan"))
        row[f"dt_max@{lo:g}-{hi:g}"] = max(sel, default=float("nan"))
    _obs(row, ref, t1)
    out.append(row)
    print(row, flush=True)
    # each fixed-dt run from the checkpoint at t0, its history cut to one state (BDF1 first,
    # as from t = 0)
    for integ in ("bdf1", "bdf2"):
        for dt in dts:
            d = work / f"{integ}_{dt:g}"
            d.mkdir(exist_ok=True)
            shutil.copy(ck, d / "checkpoint.h5")
            fixed = {**over, "numerics.integrator": integ, "numerics.adaptive": False,
                     "numerics.dt": dt, "numerics.max_rejections": 1,
                     "numerics.bounds_tolerance": 0.5, "output.checkpoint_every": 1e9}
            restart_with_fixed_dt(d / "checkpoint.h5", dt, fixed, section_config({}))
            run = recorded_section_run(fixed, prefix=f"s2d_dt_{integ}_", outdir=d, resume=True)
            acc = run.accepted
            row = {"integrator": integ, "mode": "fixed", "dt": dt,
                   "status": "ok" if run.completed else f"failed: {run.error}",
                   "steps": len(acc), "rejected": len(run.attempts) - len(acc),
                   "newton_its": _newton(run), "wall_s": round(run.wall_s, 1),
                   "max_its_step": max((a.its for a in run.attempts), default=0),
                   "rejections": _rejections(run)}
            _obs(row, run, t1)
            out.append(row)
            print(row, flush=True)
    return out


def _obs(row: dict, run: Run2D, t1: float) -> None:
    """f range, and ke_plane / amp_light_1 / ycom_light at t1 and their oscillation."""
    lo, hi = run.excursion()
    row.update(f_min=lo, f_max=hi)
    r = run.row_at(t1)
    if r is not None:
        row.update(ke_plane=r["ke_plane"], amp_light_1=r["amp_light_1"],
                   ycom_light=r["ycom_light"])
    ke = np.array([x["ke_plane"] for x in run.rows])
    if ke.size > 3:
        s = np.sign(np.diff(ke))
        row["ke_turns"] = int(np.sum(s[1:] != s[:-1]))


# ---------------------------------------------------------------------------- 4. pmin
def study_pmin(values: list[float], t_end: float) -> list[dict]:
    """The lid floor p_min through the overturn (12 x 10, mode 1): failures, where p < 0,
    and the change of the observables."""
    out = []
    for pm in values:
        run = recorded_section_run({"rheology.pressure_min": pm, "numerics.t_end": t_end,
                                    "output.every": 10.0}, prefix="s2d_pmin_")
        acc = run.accepted
        row = {"pressure_min": pm, "status": "ok" if run.completed else f"failed: {run.error}",
               "t_reached": max((a.t_n + a.dt for a in acc), default=0.0),
               "steps": len(acc), "rejected": len(run.attempts) - len(acc),
               "newton_its": _newton(run), "wall_s": round(run.wall_s, 1),
               "p_lid_min": min(a.p_lid_min for a in acc),
               "p_lid_max": max(a.p_lid_max for a in acc),
               "p_neg_fraction_max": max(a.p_neg_fraction for a in acc),
               "rejections": _rejections(run)}
        first_neg = next((a for a in acc if a.p_lid_min < 0), None)
        row["t_first_lid_tension"] = first_neg.t_n + first_neg.dt if first_neg else ""
        for t in (100.0, 150.0, 200.0, 250.0, 300.0):
            r = run.row_at(t)
            if r is not None:
                for k in ("amp_light_1", "ycom_light", "v_avg", "ke_plane"):
                    row[f"{k}@{t:g}"] = r[k]
        out.append(row)
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in row.items()), flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run one study and write its CSV."""
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=["rest", "peclet", "dt", "pmin"])
    ap.add_argument("--meshes", default="12,24,48", help="rest: cells in y (z: 10/12 of it)")
    ap.add_argument("--t-end", type=float, default=None)
    ap.add_argument("--t0", type=float, default=100.0, help="dt: start of the fixed-dt window")
    ap.add_argument("--dts", default="1,2,5,10,20")
    ap.add_argument("--pmin", default="0.001,0.01,0.1,0.5,1.0")
    ap.add_argument("--work", default="/tmp/feseg_stability_2d")
    args = ap.parse_args(argv)
    if args.study == "rest":
        rows = study_rest([int(x) for x in args.meshes.split(",")], args.t_end or 20.0)
    elif args.study == "peclet":
        rows = study_peclet(args.t_end or 50.0)
    elif args.study == "dt":
        rows = study_dt(args.t0, args.t_end or 250.0, [float(x) for x in args.dts.split(",")],
                        Path(args.work))
    else:
        rows = study_pmin([float(x) for x in args.pmin.split(",")], args.t_end or 300.0)
    _write(args.study, rows, argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
