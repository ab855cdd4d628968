"""Running a model in time: initial state, the adaptive step loop, outputs, checkpoints, resume.

:func:`simulate` builds the model, sets its initial state (or reads a checkpoint), and drives
it with the shared :class:`feseg.stepping.stepper.Stepper` from ``numerics.t_start`` to ``t_end``:

* every rejection (SNES failure, f out of bounds, error estimate > 1, height not converged) is
  logged with its reason, t and dt; after ``numerics.max_rejections`` consecutive rejections,
  or dt below ``numerics.dt_min``, the run stops with :class:`SimulationError`, and everything
  written so far stays on disk;
* outputs fall at exact times, on the integrator's interpolating polynomial
  (:mod:`feseg.stepping.recorder`);
* a checkpoint is written every ``output.checkpoint_every`` (one that falls less than
  ``output.checkpoint_wall_s`` wall seconds after the last is kept in memory and written only
  if no later one replaces it before the run fails: a run of a few seconds writes one, not a
  dozen), at t_end (a longer run resumes from the end, not from the last multiple), and on
  Ctrl-C (SIGINT) or SIGTERM: the run then stops after the current step with
  :class:`Interrupted`, and ``--resume`` goes on from there. A second signal (either) stops
  within the current Newton iteration (a box step can take minutes), keeping the last
  checkpoint.
"""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI
from petsc4py import PETSc

import feseg
from feseg.fem.newton import reason_name
from feseg.models.base import Model
from feseg.models.column import ChuteModel
from feseg.models.initial import InventoryWarning, Profile
from feseg.parallel import OutputError, SimulationError, on_root
from feseg.params import Config, ConfigError
from feseg.stepping import checkpoint
from feseg.stepping.recorder import Recorder, RunStats, UnstableStratificationWarning
from feseg.stepping.stepper import Attempt, History, State, Stepper

log = logging.getLogger("feseg")

__all__ = ["Interrupted", "InventoryWarning", "OutputError", "Result", "RunStats",
           "SimulationError", "UnstableStratificationWarning", "simulate"]

_on_root = on_root  # the collective rank-0 error path (kept under its old name)


class Interrupted(SimulationError):
    """The run was stopped by SIGINT/SIGTERM after an accepted step (a checkpoint was written)."""


@dataclass
class Result:
    """What :func:`simulate` returns: final time, diagnostics rows, stats and the model."""

    t: float
    rows: list[dict]
    stats: RunStats
    model: Model
    outdir: Path | None


def model_for(cfg: Config) -> type[Model]:
    """The model class of ``domain.kind``: the 1D column, the 2D (y-z) cross-section or the 3D
    box."""
    if cfg["domain.kind"] == "box":
        from feseg.models.box import BoxModel

        return BoxModel
    if cfg["domain.kind"] == "cross-section":
        from feseg.models.section import CrossSectionModel

        return CrossSectionModel
    return ChuteModel


class _Progress:
    """One progress line on stderr every ``output.progress_every_s`` seconds (rank 0)."""

    def __init__(self, comm: MPI.Comm, every_s: float, t_start: float, t_end: float):
        self.on = comm.rank == 0 and every_s > 0
        self.tty = sys.stderr.isatty()
        self.every, self.t0, self.t_end, self.last = every_s, t_start, t_end, -1e9
        self.wall0 = time.perf_counter()

    def __call__(self, t: float, dt: float, its: int, stats: RunStats, force: bool = False):
        now = time.perf_counter()
        if not self.on or (now - self.last < self.every and not force):
            return
        self.last = now
        frac = min(1.0, max(0.0, (t - self.t0) / max(self.t_end - self.t0, 1e-300)))
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        msg = (f"[{bar}] t = {t:9.2f}/{self.t_end:g}  dt = {dt:8.3g}  newton = {its:2d}  "
               f"steps = {stats.steps}  rejected = {stats.rejected}  "
               f"wall = {now - self.wall0:6.1f} s")
        if self.tty:
            print("\r" + msg, end="\n" if force else "", file=sys.stderr, flush=True)
        else:
            print(msg, file=sys.stderr, flush=True)


class _Abort(BaseException):
    """Raised by a second SIGINT/SIGTERM wherever Python runs (inside a SNES callback PETSc
    turns it into a ``PETSc.Error``): the run ends within the current Newton iteration."""


class _StopSignal:
    """The first SIGINT/SIGTERM sets a flag that the step loop checks after each step; a
    second one (either) raises :class:`_Abort`, which ends the step at once (``abort``). Only
    installed in the main thread."""

    def __init__(self, comm: MPI.Comm):
        self.comm, self.flag, self.abort, self.old = comm, False, False, {}

    def __enter__(self) -> _StopSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum: int, frame: object) -> None:
        if self.flag:
            self.abort = True
            raise _Abort
        self.flag = True
        if self.comm.rank == 0:
            print("\nfeseg: interrupt: waiting for the current step to finish, then writing a "
                  "checkpoint (a second Ctrl-C or SIGTERM stops within the current Newton "
                  "iteration and keeps the last checkpoint)", file=sys.stderr, flush=True)

    def requested(self) -> bool:
        """Did any rank receive the signal? (collective; on one rank no MPI call: a pickled
        allreduce after every step attempt costs ~20 us even there)"""
        if self.comm.size == 1:
            return self.flag
        return bool(self.comm.allreduce(self.flag, op=MPI.LOR))

    def __exit__(self, *exc: object) -> None:
        for sig, h in self.old.items():
            signal.signal(sig, h)


def _prepare_outdir(outdir: str | Path | None, comm: MPI.Comm) -> Path | None:
    """Create the output folder (rank 0); a file in the way or no permission -> ConfigError."""
    if outdir is None:
        return None
    out = Path(outdir)

    def make() -> None:
        if out.exists() and not out.is_dir():
            raise OSError(f"{out} exists and is not a folder")
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".feseg_write_test"
        probe.write_text("")
        probe.unlink()

    on_root(comm, make, error=lambda msg: ConfigError("--out", f"cannot write to {out}: {msg}"))
    return out


def simulate(
    cfg: Config,
    outdir: str | Path | None = None,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    resume: bool = False,
    progress: bool = True,
    stop_after_steps: int | None = None,
    prefix: str = "feseg_chute_",
    model_class: type[Model] | None = None,
    on_attempt=None,
    initial_profile: Profile | None = None,
    warn_stratification: bool = True,
) -> Result:
    """Run the model described by ``cfg`` from ``numerics.t_start`` to ``t_end``; write outputs
    to ``outdir`` (if given).

    ``stop_after_steps`` ends the run early (used by the tests to emulate a killed run);
    ``model_class`` replaces :class:`~feseg.models.column.ChuteModel` (instrumented subclasses);
    ``on_attempt(t_n, dt, attempt)`` is called after every step attempt; if it returns True
    the run ends there, before the attempt is taken (the hybrid run's switch);
    ``initial_profile`` (:class:`feseg.models.initial.Profile`) is the initial state in place of
    the config's (the hybrid run's column starts from the section's width average in memory);
    ``warn_stratification = False`` skips the recorder's check of an unstable stratification
    (the regime map judges it by the linear theory instead).
    """
    nu = cfg.sections["numerics"]
    stats = RunStats()
    tic0 = time.perf_counter()
    model = (model_class or model_for(cfg))(cfg, comm, prefix=prefix)
    stats.setup_s = time.perf_counter() - tic0
    outdir = _prepare_outdir(outdir, comm)
    stepper = Stepper(model, nu, reason_name)
    h0 = model.set_initial_state(cfg, initial_profile)
    ck_path = outdir / "checkpoint.h5" if outdir is not None else None
    t_start, dt, resume_t, avg_acc = nu["t_start"], nu["dt"], None, {}
    last_dt = dt
    if resume:
        if ck_path is None:
            raise ConfigError("--resume", "needs the output folder (--out) of the run")
        attrs, hist = checkpoint.read(ck_path, model.W, comm, cfg, stepper.q_max)
        for k in ("steps", "newton_its", "linear_its", "rejected"):
            setattr(stats, k, int(attrs[k]))
        dt, last_dt = attrs["dt"], attrs["ctrl_last_dt"]
        stepper.resume(attrs["ctrl_err_prev"])
        resume_t = hist.newest.t
        if comm.rank == 0:
            avg_acc = checkpoint.read_avg_acc(ck_path)
    else:
        hist = History(stepper.q_max)
        hist.push(State(t_start, model.w.x.array.copy(), h0))
    model.set_height(hist.newest.h)
    model.w.x.array[:] = hist.newest.x
    rec = Recorder(model, cfg, outdir, comm, stats, t_start, resume_t, avg_acc, last_dt)
    rec.warned = rec.warned or not warn_stratification
    prog = _Progress(comm, cfg["output.progress_every_s"] if progress else 0.0, t_start,
                     nu["t_end"])

    ck = (_Checkpointer(ck_path, model, comm, cfg, stats, stepper, rec, hist)
          if ck_path is not None else None)
    if ck is not None and resume_t is not None:
        ck.written_t = resume_t  # the checkpoint this run resumed from is on disk
    tic = time.perf_counter()
    try:
        with _StopSignal(comm) as stop:
            if resume_t is None:
                rec.emit_until(hist, t_start)
            try:
                dt = _loop(model, cfg, comm, stepper, hist, rec, stats, prog, stop, dt, ck,
                           tic, stop_after_steps, on_attempt)
            except SimulationError:
                if ck is not None:  # the last good checkpoint on disk, to resume from
                    ck.write_pending()
                raise
            except (_Abort, PETSc.Error):
                if not stop.abort:
                    raise
                _aborted(ck, hist.newest.t)
            if ck is not None and hist.newest.t >= nu["t_end"] - 1e-9:  # not when cut short
                ck.now(dt)  # at t_end: a longer run (--resume, a larger t_end) goes on from it
    finally:
        # whatever ends the run (t_end, an interrupt, a failure), the buffered rows, profiles
        # and frames are written by rec.close(); its time counts as output, not solve
        stats.solve_s = time.perf_counter() - tic - stats.output_s
        prog(hist.newest.t, dt, 0, stats, force=True)
        rec.close()
        if outdir is not None:
            on_root(comm, lambda: _write_summary(outdir, hist.newest.t, cfg, comm, stats, rec))
    return Result(hist.newest.t, rec.rows, stats, model, outdir)


def _loop(model, cfg: Config, comm: MPI.Comm, stepper: Stepper, hist: History, rec: Recorder,
          stats: RunStats, prog: _Progress, stop: _StopSignal, dt: float,
          ck: _Checkpointer | None, tic: float, stop_after_steps: int | None,
          on_attempt) -> float:
    """Step from hist.newest to t_end; returns the dt a further step would take."""
    nu = cfg.sections["numerics"]
    t_end, ce = nu["t_end"], cfg["output.checkpoint_every"]
    t = hist.newest.t
    next_ck = (math.floor(t / ce + 1e-9) + 1) * ce
    consecutive = 0
    bounds_cuts: list[float] = []  # violations of consecutive bounds rejections
    noise = model.fluctuations
    while t < t_end - 1e-9:
        dt = min(dt, nu["dt_max"], t_end - t)
        if t_end - (t + dt) < 1e-3 * dt:
            dt = t_end - t
        if noise is not None:
            dt = noise.landing_step(t, dt, t_end)
        q = stepper.order(hist)
        a = stepper.attempt(hist, dt)
        stats.newton_its += a.its
        stats.linear_its += a.lits
        if on_attempt is not None and on_attempt(t, dt, a):
            break
        if a.why is not None:
            bounds_cuts = [*bounds_cuts, a.violation] if a.why.startswith("f outside") else []
            _spatial_undershoot(bounds_cuts, t, dt)
            dt = _rejected(a, t, dt, q, stepper, stats, consecutive + 1, nu, comm)
            consecutive += 1
            if stop.requested():
                _interrupt(ck, t, dt, comm)
            continue
        consecutive, bounds_cuts = 0, []
        stats.steps += 1
        rec.step_accepted(dt)
        hist.push(a.state)
        t = a.state.t
        stats.solve_s = time.perf_counter() - tic - stats.output_s
        rec.emit_until(hist, t)
        if noise is not None:
            _impulse(noise, model, hist, t)
        dt = stepper.dt_after_acceptance(a, dt, q)
        prog(t, dt, a.its, stats)
        if ck is not None and t >= next_ck - 1e-9 and t < t_end - 1e-9:
            ck.scheduled(dt)
            next_ck = (math.floor(t / ce + 1e-9) + 1) * ce
        if stop.requested():
            _interrupt(ck, t, dt, comm)
        if stop_after_steps is not None and stats.steps >= stop_after_steps:
            break
    return dt


def _impulse(noise, model, hist: History, t: float) -> None:
    """At an impulse time, add the grains' noise increment (:mod:`feseg.physics.fluctuations`) to
    every stored state, so the BDF history and the output polynomial go on from the kicked state
    (new State objects: a checkpoint kept in memory holds the old ones)."""
    j = noise.due(t)
    if j is None:
        return
    df = noise.apply(hist.newest.x, j)
    idx = noise.f_dofs
    for k, s in enumerate(hist.states):
        x = s.x.copy()
        x[idx] += df
        hist.states[k] = State(s.t, x, s.h)
    model.w.x.array[:] = hist.newest.x


class _Checkpointer:
    """Writes the checkpoints of a run with an output folder. A checkpoint falls due past each
    multiple of output.checkpoint_every (:meth:`scheduled`); one due less than
    output.checkpoint_wall_s wall seconds after the last write is kept in memory instead (the
    history's states, the counters, the averaging sums: references, nothing is copied) and
    written if the run fails (:meth:`write_pending`). A finished run writes one at t_end, and an
    interrupt one at once (:meth:`now`), so either leaves the same last checkpoint as with
    every one written."""

    def __init__(self, path: Path, model, comm: MPI.Comm, cfg: Config, stats: RunStats,
                 stepper: Stepper, rec: Recorder, hist: History):
        self.path, self.model, self.comm, self.cfg = path, model, comm, cfg
        self.stats, self.stepper, self.rec, self.hist = stats, stepper, rec, hist
        self.last = time.perf_counter()  # the wall time of the last write (the start first)
        self.pending: tuple | None = None
        self.written_t: float | None = None  # the t of the last checkpoint written

    def _snapshot(self, dt_next: float) -> tuple[History, dict, dict]:
        """What a checkpoint now holds (the states are never changed in place)."""
        st, hist = self.stats, self.hist
        attrs = {"t": hist.newest.t, "dt": dt_next, "steps": st.steps,
                 "newton_its": st.newton_its, "linear_its": st.linear_its,
                 "rejected": st.rejected, "ctrl_err_prev": self.stepper.err_prev,
                 "ctrl_last_dt": self.rec.last_dt}
        return History(hist.q_max, list(hist.states)), attrs, dict(self.rec.avg_acc)

    def scheduled(self, dt_next: float) -> None:
        """A checkpoint due by simulated time: written, or kept while the wall gate is shut."""
        if _wall_due(self.comm, self.last, self.cfg["output.checkpoint_wall_s"]):
            self.now(dt_next)
        else:
            self.pending = self._snapshot(dt_next)

    def now(self, dt_next: float) -> None:
        """Flush the buffered outputs and write a checkpoint of the current state."""
        self._write(self._snapshot(dt_next))

    def write_pending(self) -> None:
        """Write the checkpoint kept in memory, if any (collective)."""
        if self.pending is not None:
            self._write(self.pending)

    def _write(self, snap: tuple[History, dict, dict]) -> None:
        """Flush the outputs, then write ``snap`` (timed as output)."""
        self.pending, self.last = None, time.perf_counter()
        self.rec.flush()
        tt = time.perf_counter()
        try:
            checkpoint.write(self.path, self.model.W, self.comm, self.cfg, *snap)
            self.written_t = snap[1]["t"]
        finally:
            self.stats.output_s += time.perf_counter() - tt


def _wall_due(comm: MPI.Comm, last: float, wall_s: float) -> bool:
    """now - last >= wall_s on rank 0's clock, the same answer on every rank (a checkpoint is
    collective)."""
    due = time.perf_counter() - last >= wall_s
    return due if comm.size == 1 else comm.bcast(due, root=0)


def _spatial_undershoot(violations: list[float], t: float, dt: float) -> None:
    """Stop when cutting dt does not cure a bounds violation: after three bounds rejections in
    a row (dt / 64) whose violation shrank by less than 10 %, the overshoot is spatial (an
    under-resolved front), and smaller steps would only stall the run."""
    if len(violations) >= 3 and violations[-1] > 0.9 * violations[-3]:
        raise SimulationError(
            f"at t = {t:.6g} f stays outside [0, 1] by {violations[-1]:.3g} whatever the step "
            f"(three cuts to dt = {dt:.3g} did not reduce it): a front is under-resolved in space. "
            "Refine the mesh (numerics.cells, numerics.cells_z), widen "
            "mixture.interface_width, or raise numerics.bounds_tolerance")


def _rejected(a: Attempt, t: float, dt: float, q: int, stepper: Stepper, stats: RunStats,
              consecutive: int, nu: dict, comm: MPI.Comm) -> float:
    """Log a rejection and return the next dt; raise SimulationError when out of retries."""
    stats.rejected += 1
    stats.rejections.append((t, dt, a.why))
    if comm.rank == 0:
        log.info("step rejected at t = %.6g, dt = %.3g: %s", t, dt, a.why)
    dt_next = stepper.dt_after_rejection(a, dt, q)
    if consecutive >= nu["max_rejections"] or dt_next < nu["dt_min"]:
        raise SimulationError(
            f"step failed {consecutive} times in a row at t = {t:.6g} (last dt = {dt:.3g}, next "
            f"would be {dt_next:.3g}; numerics.dt_min = {nu['dt_min']:.3g}, "
            f"numerics.max_rejections = {nu['max_rejections']}): {a.why}")
    return dt_next


def _aborted(ck: _Checkpointer | None, t: float) -> None:
    """After a second signal: keep the last checkpoint (the one held in memory written, if
    any) and stop with :class:`Interrupted`; the step from t is dropped."""
    where = "no output folder, so no checkpoint"
    if ck is not None:
        ck.write_pending()
        where = (f"the last checkpoint, t = {ck.written_t:.6g}, kept; continue with --resume"
                 if ck.written_t is not None else "no checkpoint had been written")
    raise Interrupted(f"stopped during the step from t = {t:.6g} ({where})") from None


def _interrupt(ck: _Checkpointer | None, t: float, dt: float, comm: MPI.Comm) -> None:
    """Write a checkpoint (if there is an output folder) and stop with :class:`Interrupted`."""
    where = "no output folder, so no checkpoint"
    if ck is not None:
        ck.now(dt)
        where = "checkpoint written; continue with --resume"
    raise Interrupted(f"interrupted at t = {t:.6g} ({where})")


def _write_summary(outdir: Path, t: float, cfg: Config, comm: MPI.Comm, stats: RunStats,
                   rec: Recorder) -> None:
    """run_summary.json: counters, JIT/setup, solve and output times, the last row."""
    summary = {
        "feseg": feseg.__version__, "t": t, "t_end": cfg["numerics.t_end"], "ranks": comm.size,
        "steps": stats.steps, "newton_its": stats.newton_its, "linear_its": stats.linear_its,
        "rejected": stats.rejected, "setup_jit_s": stats.setup_s, "solve_s": stats.solve_s,
        "output_s": stats.output_s, "final": rec.rows[-1] if rec.rows else {},
        "rejections": [list(r) for r in stats.rejections[-50:]],
    }
    (outdir / "run_summary.json").write_text(json.dumps(summary, indent=1))
