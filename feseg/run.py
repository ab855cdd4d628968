"""Time integration of the chute model with adaptive BDF, outputs, checkpoints and resume.

Each step: predict (extrapolate the last q+1 states), rescale the grid to the h of the
predicted state, solve the whole coupled system with Newton (SNES), then accept or reject:

* SNES did not converge  -> reject, dt /= 4;
* some f_i (including f_N = 1 - sum) outside [-tol, 1 + tol]  -> reject, dt /= 4;
* adaptive and the Milne error estimate exceeds 1  -> reject, dt from the controller.

Every rejection is logged with its reason, t and dt. After ``numerics.max_rejections``
consecutive rejections, or dt below ``numerics.dt_min``, the run stops with
:class:`SimulationError`; everything written so far stays on disk.

Outputs at exact times (diagnostic rows, profiles, XDMF frames) are evaluated on the state
interpolated with the integrator's own polynomial between accepted steps.
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

import h5py
import numpy as np
from dolfinx import fem
from dolfinx.io import XDMFFile

import feseg
from feseg import initial
from feseg.chute import ChuteModel, reason_name
from feseg.output import DiagnosticsCSV, ProfileStore
from feseg.params import Config, ConfigError
from feseg.timestepping import bdf_weights, lagrange_weights, milne_factor, next_step

log = logging.getLogger("feseg")

#: spacing and count of the snapshots averaged for a profile (as the paper's DEM averages)
AVG_SPACING, AVG_COUNT = 0.1, 20


class SimulationError(RuntimeError):
    """A numerical failure the run could not recover from (reason, t and dt in the message)."""


class UnstableStratificationWarning(UserWarning):
    """Heavier mixture above lighter: the 1D model cannot capture the overturning."""


@dataclass
class RunStats:
    """Counters and timings of a run."""

    steps: int = 0
    newton_its: int = 0
    linear_its: int = 0
    rejected: int = 0
    setup_s: float = 0.0
    solve_s: float = 0.0
    output_s: float = 0.0
    rejections: list = field(default_factory=list)


@dataclass
class Result:
    """What :func:`simulate` returns: final time, diagnostics rows, stats and the model."""

    t: float
    rows: list[dict]
    stats: RunStats
    model: ChuteModel
    outdir: Path | None


def set_initial_state(model: ChuteModel, cfg: Config) -> float:
    """Write the initial v, f, P into ``model.w``; returns the initial layer height."""
    W = model.W
    h = cfg["chute.h_min"]
    vel_kind = cfg["mixture.initial_velocity"]
    if vel_kind == "bagnold" and cfg["numerics.layer_height"] == "dilatant":
        _, phi, _ = initial.steady_state(cfg)
        h = cfg["chute.h_min"] * cfg["rheology.phi_max"] / phi
    model.set_height(h)
    arr = model.w.x.array
    Vu, mu = W.sub(0).collapse()
    fu = fem.Function(Vu)
    if vel_kind == "bagnold":
        fu.interpolate(lambda x: initial.bagnold_velocity(cfg, x[0], h)[None, :])
    arr[mu] = fu.x.array
    comp = np.asarray(cfg["mixture.composition"])
    if model.N > 1:
        Vf, mf = W.sub(1).collapse()
        ff = fem.Function(Vf)
        ff.interpolate(lambda x: initial.concentrations(cfg, x[0], h)[:-1])
        arr[mf] = ff.x.array
    Vp, mp = W.sub(W.num_sub_spaces - 1).collapse()
    fp = fem.Function(Vp)
    rho = 6.0 / math.pi * float(np.dot(comp, model.masses))
    c = math.cos(cfg.theta) * cfg["rheology.phi_max"] * rho
    fp.interpolate(lambda x: c * (h - x[0]))
    arr[mp] = fp.x.array
    model.w.x.scatter_forward()
    return h


def _density_inversion(y: np.ndarray, f: np.ndarray, masses: np.ndarray) -> tuple[float, float]:
    """Largest increase of rho_mix over a rise of at least a quarter of the layer, relative to
    the species density contrast; and where it ends.

    The warning needs more than a quarter of the contrast over a quarter of the layer, so that
    the thin heavy-rich band that segregation itself builds under the light surface skin of a
    well-mixed start (1-3 d, ~10 % of the contrast) is not mistaken for the layer-scale
    inversion of a light-near-base start (100 %).
    """
    rise = 0.25 * (y[-1] - y[0])
    m = masses @ f
    run_min = np.minimum.accumulate(m)
    below = np.searchsorted(y, y - rise, side="right") - 1
    excess = np.where(below >= 0, m - run_min[np.clip(below, 0, None)], 0.0)
    k = int(np.argmax(excess))
    contrast = masses.max() - masses.min()
    return (float(excess[k] / contrast) if contrast > 0 else 0.0), float(y[k])


class _Progress:
    def __init__(self, comm: MPI.Comm, every_s: float, t_end: float):
        self.on = comm.rank == 0 and every_s > 0
        self.tty = sys.stderr.isatty()
        self.every, self.t_end, self.last = every_s, t_end, -1e9

    def __call__(self, t: float, dt: float, its: int, stats: RunStats, force: bool = False):
        now = time.perf_counter()
        if not self.on or (now - self.last < self.every and not force):
            return
        self.last = now
        frac = t / self.t_end
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        msg = (f"[{bar}] t = {t:9.2f}/{self.t_end:g}  dt = {dt:8.3g}  newton = {its:2d}  "
               f"steps = {stats.steps}  rejected = {stats.rejected}  wall = {stats.solve_s:6.1f} s")
        if self.tty:
            print("\r" + msg, end="\n" if force else "", file=sys.stderr, flush=True)
        else:
            print(msg, file=sys.stderr, flush=True)


def simulate(
    cfg: Config,
    outdir: str | Path | None = None,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    resume: bool = False,
    progress: bool = True,
    stop_after_steps: int | None = None,
    prefix: str = "feseg_chute_",
) -> Result:
    """Run the chute model described by ``cfg``; write outputs to ``outdir`` (if given).

    ``stop_after_steps`` ends the run early (used by the tests to emulate a killed run).
    """
    nu, out = cfg.sections["numerics"], cfg.sections["output"]
    stats = RunStats()
    t0 = time.perf_counter()
    model = ChuteModel(cfg, comm, prefix=prefix)
    stats.setup_s = time.perf_counter() - t0
    names, N = cfg.names, cfg.n_species
    masses = np.asarray(model.masses)
    outdir = Path(outdir) if outdir is not None else None
    rank0 = comm.rank == 0
    if outdir is not None and rank0:
        outdir.mkdir(parents=True, exist_ok=True)
    comm.Barrier()

    t_end = nu["t_end"]
    q_max = 2 if nu["integrator"] == "bdf2" else 1
    adaptive = nu["adaptive"]
    dt = nu["dt"]
    tol_b = nu["bounds_tolerance"]

    # history of accepted states, newest first: (t, state array, h)
    t = 0.0
    h0 = set_initial_state(model, cfg)
    hist: list[tuple[float, np.ndarray, float]] = []
    ck_path = outdir / "checkpoint.h5" if outdir is not None else None
    resume_t = None
    if resume:
        if ck_path is None or not ck_path.exists():
            raise ConfigError("--resume", f"no checkpoint found in {outdir}")
        t, dt, hist, counters, ctrl = _read_checkpoint(ck_path, model, comm)
        for k, v in counters.items():
            setattr(stats, k, v)
        resume_t = t
        model.set_height(hist[0][2])
        model.w.x.array[:] = hist[0][1]
    else:
        hist = [(0.0, model.w.x.array.copy(), h0)]

    # ---- output schedule (exact times)
    every = out["every"]
    diag_times = [k * every for k in range(math.floor(t_end / every + 1e-9) + 1)]
    if diag_times[-1] < t_end - 1e-9:
        diag_times.append(t_end)
    prof_times = [tp for tp in out["profile_times"] if tp <= t_end + 1e-9]
    events: list[tuple[float, str, int]] = [(td, "diag", 0) for td in diag_times]
    for k, tp in enumerate(prof_times):
        events.append((tp, "raw", k))
        if out["profile_average"]:
            for j in range(AVG_COUNT):
                ts = tp - AVG_SPACING * (AVG_COUNT - 1 - j)
                if ts >= 0:
                    events.append((round(ts, 10), "avg", k))
    xd = out["xdmf_every"]
    events += [(k * xd, "xdmf", 0) for k in range(math.floor(t_end / xd + 1e-9) + 1)]
    events.sort(key=lambda e: (e[0], e[1]))
    ev_i = 0
    if resume_t is not None:
        while ev_i < len(events) and events[ev_i][0] <= resume_t + 1e-9:
            ev_i += 1
    avg_acc: dict[int, tuple[int, dict]] = {}
    if resume_t is not None and rank0 and ck_path is not None:
        avg_acc = _read_avg_acc(ck_path)
    n_avg_expected = {k: sum(1 for e in events if e[1] == "avg" and e[2] == k)
                      for k in range(len(prof_times))}

    columns = ["t", "h", "v_avg", "v_surface", "phi_avg"]
    columns += [f"ycom_{n}" for n in names] + [f"mean_f_{n}" for n in names]
    columns += ["dt", "steps", "newton_its", "linear_its", "rejected"]
    csvw = store = xdmf = None
    if outdir is not None:
        if rank0:
            csvw = DiagnosticsCSV(outdir / "diagnostics.csv", columns, resume_t)
            store = ProfileStore(outdir / "profiles.h5", names, model.xi, resume_t)
            (outdir / "config.toml").write_text(
                cfg.to_toml(f"# resolved configuration, feseg {feseg.__version__}\n"))
        # a killed writer can leave fields.h5 unopenable: a resumed run starts a new series
        name = "fields.xdmf" if resume_t is None else f"fields_resumed_t{resume_t:g}.xdmf"
        xdmf = XDMFFile(comm, str(outdir / name), "w")
        h_now = model.h
        model.set_height(model.h_ref)  # frames live on the reference grid [0, h_min]
        xdmf.write_mesh(model.msh)
        model.set_height(h_now)
    rows: list[dict] = []
    warned = [False]
    last = {"dt": dt}

    def check_stratification(prof_y: np.ndarray, f: np.ndarray, when: float) -> None:
        if warned[0] or N < 2:
            return
        inv, ywhere = _density_inversion(prof_y, f, masses)
        if inv > 0.25:
            warned[0] = True
            msg = (f"unstable stratification at t = {when:g}: the mixture density rises by "
                   f"{100 * inv:.0f}% of the species contrast with height (near y = {ywhere:.1f}). "
                   "The 1D model cannot capture the Rayleigh-Taylor-like overturning that DEM "
                   "shows here; use the 2D (y-z) cross-section model for this scene.")
            warnings.warn(msg, UnstableStratificationWarning, stacklevel=2)
            log.warning(msg)

    def emit(tk: float, kind: str, k: int, state: np.ndarray, hk: float) -> None:
        """Evaluate one output event on the interpolated state."""
        tt = time.perf_counter()
        h_save = model.h
        model.set_height(hk)
        model.w_tmp.x.array[:] = state
        if kind == "diag":
            row = {"t": tk, **model.scalars()}
            row.update(dt=last["dt"], steps=stats.steps, newton_its=stats.newton_its,
                       linear_its=stats.linear_its, rejected=stats.rejected)
            rows.append(row)
            if csvw is not None:
                csvw.write(row)
            prof = model.profiles(fields=[f"f_{n}" for n in names])

            def spacetime() -> None:
                f = np.array([prof[f"f_{n}"] for n in names])
                if store is not None:
                    store.append_spacetime(tk, hk, f)
                check_stratification(prof["y"], f, tk)

            _on_root(comm, spacetime)
            warned[0] = comm.bcast(warned[0], root=0)
        elif kind in ("raw", "avg"):
            prof = model.profiles()

            def profile() -> None:
                if store is None:
                    return
                if kind == "raw":
                    store.write_profile("raw", tk, prof)
                else:
                    n, acc = avg_acc.get(k, (0, {}))
                    acc = {key: acc.get(key, 0.0) + v for key, v in prof.items()}
                    n += 1
                    avg_acc[k] = (n, acc)
                    if n == n_avg_expected[k]:
                        store.write_profile("avg", prof_times[k],
                                            {key: v / n for key, v in acc.items()}, n)
                        del avg_acc[k]

            _on_root(comm, profile)
        elif kind == "xdmf" and xdmf is not None:
            for name, fn in model.out_funcs.items():
                fn.interpolate(model._exprs[name])
                xdmf.write_function(fn, tk)
        model.set_height(h_save)
        stats.output_s += time.perf_counter() - tt

    def emit_until(t_hi: float) -> None:
        """Emit every event with time <= t_hi using the polynomial through the history."""
        nonlocal ev_i
        while ev_i < len(events) and events[ev_i][0] <= t_hi + 1e-9:
            tk, kind, k = events[ev_i]
            nodes = [s[0] for s in hist]
            if len(hist) == 1 or abs(tk - nodes[0]) < 1e-12:
                state, hk = hist[0][1], hist[0][2]
            else:
                wts = lagrange_weights(nodes, tk)
                state = sum(wj * s[1] for wj, s in zip(wts, hist, strict=True))
                hk = float(sum(wj * s[2] for wj, s in zip(wts, hist, strict=True)))
            emit(tk, kind, k, state, hk)
            ev_i += 1

    prog = _Progress(comm, out["progress_every_s"] if progress else 0.0, t_end)
    next_ck = (math.floor(t / out["checkpoint_every"] + 1e-9) + 1) * out["checkpoint_every"]
    consecutive = 0
    err_prev = 1.0
    if resume:
        err_prev, last["dt"] = ctrl["err_prev"], ctrl["last_dt"]
    if not resume:
        emit_until(0.0)
    tic = time.perf_counter()
    try:
        while t < t_end - 1e-9:
            dt = min(dt, nu["dt_max"], t_end - t)
            if t_end - (t + dt) < 1e-3 * dt:
                dt = t_end - t
            t_new = t + dt
            q = max(1, min(q_max, len(hist) - 1))  # order the stored history supports
            # predictor: degree q polynomial through q+1 states (constant for a single state)
            npred = min(q + 1, len(hist))
            pw = lagrange_weights([s[0] for s in hist[:npred]], t_new)
            pred = sum(wj * s[1] for wj, s in zip(pw, hist[:npred], strict=True))
            h_pred = float(sum(wj * s[2] for wj, s in zip(pw, hist[:npred], strict=True)))
            if nu["layer_height"] == "dilatant" and len(hist) > 1:
                model.set_height(hist[0][2])
                phi_mean = model.mean_packing_fraction(pred)
                h_pred = cfg["chute.h_min"] * cfg["rheology.phi_max"] / phi_mean
            elif nu["layer_height"] == "fixed" or len(hist) == 1:
                h_pred = hist[0][2]
            alpha = bdf_weights(t_new, [s[0] for s in hist[:q]])
            for c, a in zip(model.alpha, [*alpha, 0.0, 0.0][:3], strict=True):
                c.value = a
            model.w_n.x.array[:] = hist[0][1]
            if q > 1:
                model.w_nm1.x.array[:] = hist[1][1]
            model.set_height(h_pred)
            model.w.x.array[:] = pred
            reason, its, lits = model.solve()
            stats.newton_its += its
            stats.linear_its += lits
            new = model.w.x.array.copy()
            why = None
            finite = comm.allreduce(bool(np.all(np.isfinite(new))), op=MPI.LAND)
            if reason <= 0 or not finite:
                why = f"SNES {reason_name(reason)} after {its} its"
            elif N > 1:
                fv = model.species_values(new)
                lo = comm.allreduce(fv.min(initial=np.inf), op=MPI.MIN)
                hi = comm.allreduce(fv.max(initial=-np.inf), op=MPI.MAX)
                if lo < -tol_b or hi > 1 + tol_b:
                    why = f"f outside [0, 1] (min {lo:.3g}, max {hi:.3g})"
            err, estimated = 0.0, False
            if why is None and adaptive and len(hist) >= q + 1:
                estimated = True
                fac = milne_factor(t_new, [s[0] for s in hist[: q + 1]])
                err = _error_norm(model, fac * (new - pred), new, nu, comm)
                if err > 1.0:
                    why = f"error estimate {err:.3g} > 1"
            if why is not None:
                stats.rejected += 1
                consecutive += 1
                stats.rejections.append((t, dt, why))
                log.info("step rejected at t = %.6g, dt = %.3g: %s", t, dt, why)
                model.set_height(hist[0][2])
                dt_next = next_step(dt, err, q) if why.startswith("error") else dt / 4.0
                if consecutive >= nu["max_rejections"] or dt_next < nu["dt_min"]:
                    raise SimulationError(
                        f"step failed {consecutive} times in a row at t = {t:.6g} "
                        f"(last dt = {dt:.3g}, next would be {dt_next:.3g}; "
                        f"numerics.dt_min = {nu['dt_min']:.3g}): {why}")
                dt = dt_next
                continue
            consecutive = 0
            stats.steps += 1
            last["dt"] = dt
            t = t_new
            hist.insert(0, (t, new, model.h))
            del hist[q_max + 1:]
            stats.solve_s = time.perf_counter() - tic - stats.output_s
            emit_until(t)
            if not adaptive and dt < nu["dt"]:
                dt = min(2.0 * dt, nu["dt"])  # a fixed-dt run returns to its dt after a retry
            if estimated:
                # PI-flavoured: damp growth after a large estimate
                dt = next_step(dt, max(err, 1e-10) ** 0.7 * max(err_prev, 1e-10) ** 0.3, q)
                if q_max == 2:
                    dt = min(dt, 2.0 * last["dt"])
                err_prev = err
            prog(t, dt, its, stats)
            if outdir is not None and t >= next_ck - 1e-9 and t < t_end - 1e-9:
                if store is not None:
                    store.flush()
                _write_checkpoint(ck_path, model, comm, t, dt, hist, stats, avg_acc,
                                  {"err_prev": err_prev, "last_dt": last["dt"]})
                ce = out["checkpoint_every"]
                next_ck = (math.floor(t / ce + 1e-9) + 1) * ce
            if stop_after_steps is not None and stats.steps >= stop_after_steps:
                break
    finally:
        stats.solve_s = time.perf_counter() - tic - stats.output_s
        prog(t, dt, 0, stats, force=True)
        if csvw is not None:
            csvw.close()
        if store is not None:
            store.close()
        if xdmf is not None:
            xdmf.close()
        if outdir is not None and rank0:
            summary = {
                "feseg": feseg.__version__, "t": t, "t_end": t_end, "ranks": comm.size,
                "steps": stats.steps, "newton_its": stats.newton_its,
                "linear_its": stats.linear_its, "rejected": stats.rejected,
                "setup_jit_s": stats.setup_s, "solve_s": stats.solve_s,
                "output_s": stats.output_s,
                "final": rows[-1] if rows else {},
                "rejections": [list(r) for r in stats.rejections[-50:]],
            }
            (outdir / "run_summary.json").write_text(json.dumps(summary, indent=1))
    return Result(t, rows, stats, model, outdir)


def _error_norm(model: ChuteModel, e: np.ndarray, new: np.ndarray, nu: dict,
                comm: MPI.Comm) -> float:
    """max(|e_v|_inf / (v_rtol max|v|, floor), |e_f|_inf / f_atol) over all ranks."""
    ev = np.abs(e[model.idx_u]).max(initial=0.0)
    vmax = np.abs(new[model.idx_u]).max(initial=0.0)
    ef = np.abs(e[model.idx_f]).max(initial=0.0) if model.idx_f is not None else 0.0
    loc, glob = np.array([ev, vmax, ef], dtype=float), np.empty(3)
    comm.Allreduce(loc, glob, op=MPI.MAX)
    ev, vmax, ef = glob
    return float(max(ev / (nu["v_rtol"] * max(vmax, 1e-2)), ef / nu["f_atol"]))


# ------------------------------------------------------------------ checkpoints
def _owned(model: ChuteModel) -> int:
    im = model.W.dofmap.index_map
    return im.size_local * model.W.dofmap.index_map_bs


def _on_root(comm: MPI.Comm, fn) -> None:
    """Run ``fn()`` (file output) on rank 0 and raise its error on every rank, so that a failed
    write (disk full, permissions) stops the run everywhere instead of leaving ranks waiting."""
    err = None
    if comm.rank == 0:
        try:
            fn()
        except Exception as e:  # re-raised on all ranks below
            err = f"{type(e).__name__}: {e}"
    err = comm.bcast(err, root=0)
    if err is not None:
        raise SimulationError(f"writing output failed on rank 0: {err}")


def _layout(model: ChuteModel, comm: MPI.Comm) -> dict:
    """What a checkpoint's state arrays depend on (keys are config keys with . -> __)."""
    cfg = model.cfg
    return {
        "numerics__cells": cfg["numerics.cells"], "numerics__degree": cfg["numerics.degree"],
        "numerics__surface_grading": cfg["numerics.surface_grading"],
        "mixture__names": ",".join(cfg.names),
        "mixture__density_ratios": np.asarray(cfg["mixture.density_ratios"], dtype=float),
        "chute__h_min": cfg["chute.h_min"],
        "dofs": comm.allreduce(_owned(model), op=MPI.SUM),
    }


def _write_checkpoint(path: Path, model: ChuteModel, comm: MPI.Comm, t: float, dt: float,
                      hist: list, stats: RunStats, avg_acc: dict, ctrl: dict) -> None:
    """State history (gathered in rank order), controller and counters; atomic replace."""
    n = _owned(model)
    layout = _layout(model, comm)  # collective: before the rank-0 branch
    gathered = [comm.gather(s[1][:n].copy(), root=0) for s in hist]

    def write() -> None:
        tmp = path.with_suffix(".tmp")
        with h5py.File(tmp, "w") as fh:
            fh.attrs.update(**layout)
            fh.attrs.update(t=t, dt=dt, ranks=comm.size, steps=stats.steps,
                            newton_its=stats.newton_its, linear_its=stats.linear_its,
                            rejected=stats.rejected, **{f"ctrl_{k}": v for k, v in ctrl.items()})
            fh.create_dataset("hist_t", data=[s[0] for s in hist])
            fh.create_dataset("hist_h", data=[s[2] for s in hist])
            for j, g in enumerate(gathered):
                fh.create_dataset(f"state_{j}", data=np.concatenate(g))
            acc = fh.create_group("avg_acc")
            for k, (cnt, data) in avg_acc.items():
                gk = acc.create_group(str(k))
                gk.attrs["n"] = cnt
                for key, v in data.items():
                    gk.create_dataset(key, data=v)
        os.replace(tmp, path)

    _on_root(comm, write)


def _read_checkpoint(path: Path, model: ChuteModel, comm: MPI.Comm):
    n = _owned(model)
    offset = comm.exscan(n) or 0
    with h5py.File(path, "r") as fh:
        if int(fh.attrs["ranks"]) != comm.size:
            raise ConfigError(
                "--resume", f"checkpoint {path} was written by {fh.attrs['ranks']} ranks; resume "
                f"with the same number (this run has {comm.size})")
        for key, value in _layout(model, comm).items():
            stored = fh.attrs.get(key)
            same = stored is not None and (
                np.array_equal(np.asarray(stored), np.asarray(value)) if not isinstance(value, str)
                else str(stored) == value)
            if not same:
                raise ConfigError(
                    key.replace("__", "."), f"differs from the checkpoint {path} ({stored!r} "
                    f"there, {value!r} here); --resume needs the original run's configuration")
        t, dt = float(fh.attrs["t"]), float(fh.attrs["dt"])
        counters = {k: int(fh.attrs[k]) for k in ("steps", "newton_its", "linear_its",
                                                   "rejected")}
        ctrl = {k[5:]: float(v) for k, v in fh.attrs.items() if k.startswith("ctrl_")}
        hist = []
        for j, (tj, hj) in enumerate(zip(fh["hist_t"][:], fh["hist_h"][:], strict=True)):
            f = fem.Function(model.W)
            f.x.array[:n] = fh[f"state_{j}"][offset: offset + n]
            f.x.scatter_forward()
            hist.append((float(tj), f.x.array.copy(), float(hj)))
    return t, dt, hist, counters, ctrl


def _read_avg_acc(path: Path) -> dict:
    out = {}
    with h5py.File(path, "r") as fh:
        for k, g in fh["avg_acc"].items():
            out[int(k)] = (int(g.attrs["n"]), {key: g[key][:] for key in g})
    return out
