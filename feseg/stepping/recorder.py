"""Outputs at exact times: the schedule of output events and the files they go to.

Events (diagnostics rows, raw and 20-snapshot-averaged profiles, XDMF frames) fall at fixed
times. Between two accepted steps they are evaluated on the state of the integrator's own
interpolating polynomial (:meth:`feseg.stepping.stepper.History.polynomial`), so output times never
constrain the step size. Rank 0 writes the CSV and HDF5 files, every rank the XDMF under MPI
(a serial run writes it with :class:`feseg.io.output.FieldsXDMF`); every rank-0 file operation goes
through :func:`feseg.parallel.on_root`.

What is written is buffered in memory and reaches the disk at every checkpoint, at the end of the
run (also an interrupted or failed one: :meth:`Recorder.close`) and at least every
:data:`FLUSH_EVERY_S` wall seconds. A run without an output folder skips the XDMF frames and
does not gather the f profile of a diagnostics row unless the stratification check needs it
(the raw and averaged profiles are still evaluated: instrumented models observe them).
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from mpi4py import MPI

import numpy as np
from dolfinx.cpp.io import extract_vtk_connectivity
from dolfinx.io import XDMFFile
from dolfinx.mesh import to_string

import feseg
from feseg.io.output import DiagnosticsCSV, FieldsXDMF, ProfileStore
from feseg.parallel import OutputError, on_root
from feseg.params import Config
from feseg.stepping.stepper import History

log = logging.getLogger("feseg")

#: spacing and count of the snapshots averaged for a profile (as the paper's DEM averages)
AVG_SPACING, AVG_COUNT = 0.1, 20

#: wall seconds after which buffered rows are written even without a checkpoint
FLUSH_EVERY_S = 10.0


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


def schedule(cfg: Config, t_start: float) -> list[tuple[float, str, int]]:
    """Sorted events (t, kind, k) in [t_start, t_end]: 'diag' every ``output.every`` (and at
    t_start, t_end), 'raw'/'avg' profiles (k = index of the profile time), 'xdmf' frames."""
    t_end, out = cfg["numerics.t_end"], cfg.sections["output"]

    def grid(step: float) -> list[float]:
        k0 = math.ceil(t_start / step - 1e-9)
        ts = [k * step for k in range(k0, math.floor(t_end / step + 1e-9) + 1)]
        return sorted({t_start, *ts})

    diag = grid(out["every"])
    if diag[-1] < t_end - 1e-9:
        diag.append(t_end)
    events = [(td, "diag", 0) for td in diag]
    for k, tp in enumerate(profile_times(cfg, t_start)):
        events.append((tp, "raw", k))
        if out["profile_average"]:
            for j in range(AVG_COUNT):
                ts = round(tp - AVG_SPACING * (AVG_COUNT - 1 - j), 10)
                if ts >= t_start - 1e-9:
                    events.append((ts, "avg", k))
    events += [(tx, "xdmf", 0) for tx in grid(out["xdmf_every"])]
    events.sort(key=lambda e: (e[0], e[1]))
    return events


def profile_times(cfg: Config, t_start: float) -> list[float]:
    """The configured profile times inside [t_start, t_end]."""
    t_end = cfg["numerics.t_end"]
    return [tp for tp in cfg["output.profile_times"] if t_start - 1e-9 <= tp <= t_end + 1e-9]


def density_inversion(y: np.ndarray, f: np.ndarray,
                      masses: np.ndarray) -> tuple[float, float]:
    """Largest rise of m_mix = sum m_i f_i over a height of at least a quarter of the layer,
    relative to the species contrast; and the height where that rise is steepest.

    A quarter of the contrast over a quarter of the layer is needed, so that the thin heavy-rich
    band that segregation builds under the light surface skin of a well-mixed start (1-3 d, ~10 %
    of the contrast) is not mistaken for the layer-scale inversion of a light-near-base start.
    """
    m = masses @ f
    if (m[1:] <= m[:-1]).all():  # never rises with height (the common case): no inversion
        return 0.0, float(y[0])
    rise = 0.25 * (y[-1] - y[0])
    run_min = np.minimum.accumulate(m)
    below = np.searchsorted(y, y - rise, side="right") - 1
    excess = np.where(below >= 0, m - run_min[np.maximum(below, 0)], 0.0)
    k = int(excess.argmax())
    contrast = masses.max() - masses.min()
    if contrast <= 0 or excess[k] <= 0:
        return 0.0, float(y[0])
    j = int(np.flatnonzero(m[: k + 1] == run_min[below[k]])[-1])  # where the rise starts
    slope = np.diff(m[j: k + 1]) / np.diff(y[j: k + 1])
    s = int(slope.argmax()) if slope.size else 0
    return float(excess[k] / contrast), float(0.5 * (y[j + s] + y[min(j + s + 1, k)]))


class RecordedModel(Protocol):
    """What :class:`Recorder` needs from a model (:class:`feseg.models.base.Model`)."""

    msh: Any
    masses: list[float]
    xi: Any  # the profiles' relative heights y / h (rank 0)
    captures_overturning: bool
    #: ParaView's (X, Y, Z) of the frames: (geometry columns, vector components, their signs),
    #: or None for the mesh's own axes
    paraview_frame: tuple[tuple[int, ...], tuple[int, ...], tuple[float, ...]] | None

    def state_at(self, state: np.ndarray, h: float) -> contextlib.AbstractContextManager: ...
    def diagnostic_columns(self) -> list[str]: ...
    def scalars(self, state: np.ndarray | None = None) -> dict[str, float]: ...
    def profiles(self, state: np.ndarray | None = None,
                 fields: list[str] | None = None) -> dict[str, np.ndarray] | None: ...
    def snapshot(self, state: np.ndarray | None = None) -> dict[str, np.ndarray] | None: ...
    def xdmf_fields(self) -> list[Any]: ...
    def true_geometry(self) -> contextlib.AbstractContextManager: ...


class Recorder:
    """Evaluates the scheduled events on interpolated states and writes them."""

    def __init__(self, model: RecordedModel, cfg: Config, outdir: Path | None, comm: MPI.Comm,
                 stats: RunStats, t_start: float, resume_t: float | None, avg_acc: dict,
                 last_dt: float | None = None):
        """``last_dt``: the size of the last accepted step (a resumed run's; the ``dt`` column
        of the rows), by default numerics.dt."""
        self.model, self.cfg, self.outdir, self.comm, self.stats = model, cfg, outdir, comm, stats
        self.names = cfg.names
        self._f_fields = [f"f_{n}" for n in self.names]
        self._masses = np.asarray(model.masses)
        self.events = schedule(cfg, t_start)
        self.prof_times = profile_times(cfg, t_start)
        self.ev_i = 0
        if resume_t is not None:
            while self.ev_i < len(self.events) and self.events[self.ev_i][0] <= resume_t + 1e-9:
                self.ev_i += 1
        self.avg_acc = avg_acc
        self.n_avg = {k: sum(1 for e in self.events if e[1] == "avg" and e[2] == k)
                      for k in range(len(self.prof_times))}
        self.rows: list[dict] = []
        self.last_dt = cfg["numerics.dt"] if last_dt is None else last_dt
        self.warned = False
        self.csv = self.store = self.xdmf = self.fields = None
        self._flushed = time.perf_counter()
        if outdir is not None:
            self._open(resume_t)

    def _open(self, resume_t: float | None) -> None:
        """Open (rank 0) the CSV, profiles.h5 and the XDMF series; write config.toml."""
        names, outdir, model = self.names, self.outdir, self.model
        columns = ["t", *model.diagnostic_columns()]
        columns += ["dt", "steps", "newton_its", "linear_its", "rejected"]

        def open_files() -> None:
            self.csv = DiagnosticsCSV(outdir / "diagnostics.csv", columns, resume_t)
            self.store = ProfileStore(outdir / "profiles.h5", names, model.xi, resume_t)
            (outdir / "config.toml").write_text(
                self.cfg.to_toml(f"# resolved configuration, feseg {feseg.__version__}\n"))

        on_root(self.comm, open_files)
        # a killed writer can leave fields.h5 unopenable: a resumed run starts a new series
        name = "fields.xdmf" if resume_t is None else f"fields_resumed_t{resume_t:g}.xdmf"
        self.frames = 0
        self._layout = self._frame_layout() if self.comm.size == 1 else None
        if self._layout is not None:
            self.fields = on_root(self.comm, lambda: FieldsXDMF(outdir / name))
        else:
            self.xdmf = XDMFFile(self.comm, str(outdir / name), "w")

    def _frame_layout(self) -> tuple[str, np.ndarray, dict] | None:
        """(cell name, VTK-ordered topology, {field: (node -> dof map, block size)}) for the
        serial XDMF writer, or None (use DOLFINx's writer) if an output field is not a P1-type
        Lagrange function on the mesh nodes."""
        msh = self.model.msh
        gdm = np.asarray(msh.geometry.dofmaps[0])
        n_nodes = msh.geometry.x.shape[0]
        perms = {}
        for fn in self.model.xdmf_fields():
            V = fn.function_space
            dm = np.asarray(V.dofmap.list)
            n_dofs = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
            if dm.shape != gdm.shape or n_dofs != n_nodes or V.dofmap.index_map_bs > 3:
                return None
            perm = np.empty(n_nodes, dtype=np.int64)
            perm[gdm.ravel()] = dm.ravel()
            perms[fn.name] = (perm, V.dofmap.index_map_bs)
        topology = extract_vtk_connectivity(gdm, msh.topology.cell_type)
        return to_string(msh.topology.cell_type), topology, perms

    def emit_until(self, hist: History, t_hi: float) -> None:
        """Emit every event with time <= t_hi on the polynomial through ``hist`` (events at the
        same time share one evaluation of it and one rescaling of the grid; XDMF frames only
        with an output folder). Everything here, the polynomial included, is output time."""
        events, model = self.events, self.model
        if self.ev_i >= len(events) or events[self.ev_i][0] > t_hi + 1e-9:
            return
        tt = time.perf_counter()
        s = None
        try:
            while self.ev_i < len(events) and events[self.ev_i][0] <= t_hi + 1e-9:
                tk, kind, k = events[self.ev_i]
                self.ev_i += 1
                if kind == "xdmf" and self.outdir is None:
                    continue
                if s is None or s.t != tk:
                    s = hist.polynomial(tk)
                with model.state_at(s.x, s.h):
                    self._event(tk, kind, k, s.h)
        finally:
            self.stats.output_s += time.perf_counter() - tt

    def emit(self, tk: float, kind: str, k: int, state: np.ndarray, hk: float) -> None:
        """Evaluate one output event on ``state`` at grid height ``hk`` (timed as output)."""
        tt = time.perf_counter()
        try:
            with self.model.state_at(state, hk):
                self._event(tk, kind, k, hk)
        finally:
            self.stats.output_s += time.perf_counter() - tt

    def step_accepted(self, dt: float) -> None:
        """The size of the step just accepted (the ``dt`` column of the next rows)."""
        self.last_dt = dt

    def _event(self, tk: float, kind: str, k: int, hk: float) -> None:
        """One output event on the model's evaluation state (:meth:`RecordedModel.state_at`)."""
        if kind == "diag":
            self._diag_row(tk, hk)
        elif kind in ("raw", "avg"):
            self._profile(tk, kind, k)
        elif kind == "xdmf" and (self.xdmf is not None or self._layout is not None):
            self._frame(tk)

    def _on_root(self, fn: Callable[[], Any]) -> Any:
        """:func:`feseg.parallel.on_root`, without its broadcast on one rank (the same
        :class:`OutputError` for a failure)."""
        if self.comm.size > 1:
            return on_root(self.comm, fn)
        try:
            return fn()
        except Exception as e:  # as on_root: every failure of a rank-0 write is an OutputError
            raise OutputError(f"writing output failed on rank 0: {type(e).__name__}: {e}") from e

    def _frame(self, tk: float) -> None:
        """One ParaView frame on the true geometry: the mesh at this frame's h(t) is written
        under its own name (mesh_<n>) and the fields refer to it, so the layer dilates."""
        if self._layout is not None:
            self._queue_frame(tk)
            return
        msh, name = self.model.msh, self.model.msh.name
        grid = f"mesh_{self.frames}"
        msh.name = grid
        fields = self.model.xdmf_fields()
        with self.model.true_geometry(), self._in_paraview_frame(msh.geometry.x, fields):
            try:
                self.xdmf.write_mesh(msh)
            finally:
                msh.name = name
            xpath = f"/Xdmf/Domain/Grid[@GridType='Uniform'][@Name='{grid}']"
            for fn in fields:
                self.xdmf.write_function(fn, tk, mesh_xpath=xpath)
        self.frames += 1

    @contextlib.contextmanager
    def _in_paraview_frame(self, x: np.ndarray, fields: list[Any]) -> Iterator[None]:
        """The mesh nodes ``x`` and the 3-vector ``fields`` in ParaView's axes
        (``model.paraview_frame``) while DOLFINx's writer reads them; restored after."""
        frame = self.model.paraview_frame
        if frame is None:
            yield
            return
        cols, comps, signs = frame
        vectors = [fn.x.array.reshape(-1, 3) for fn in fields
                   if fn.function_space.dofmap.index_map_bs == 3]
        saved_x, saved_v = x[:, : len(cols)].copy(), [v.copy() for v in vectors]
        x[:, : len(cols)] = saved_x[:, list(cols)]
        for v, old in zip(vectors, saved_v, strict=True):
            v[:] = old[:, list(comps)] * np.asarray(signs)
        try:
            yield
        finally:
            x[:, : len(cols)] = saved_x
            for v, old in zip(vectors, saved_v, strict=True):
                v[:] = old

    def _queue_frame(self, tk: float) -> None:
        """A frame of a serial run: nodal values and geometry copied into the XDMF buffer."""
        cell, topology, perms = self._layout
        x = self.model.msh.geometry.x
        frame = self.model.paraview_frame
        fields = []
        with self.model.true_geometry():
            geometry = (x[:, :3 if self.model.msh.geometry.dim == 3 else 2] if frame is None
                        else x[:, list(frame[0])]).copy()
        for fn in self.model.xdmf_fields():
            perm, bs = perms[fn.name]
            v = fn.x.array.reshape(-1, bs)[perm]
            if bs == 2:  # XDMF vectors have three components
                v = np.hstack([v, np.zeros((v.shape[0], 1))])
            if bs == 3 and frame is not None:
                v = v[:, list(frame[1])] * np.asarray(frame[2])
            fields.append((fn.name, v))
        grid = f"mesh_{self.frames}"
        self._on_root(lambda: self.fields.write_frame(grid, cell, topology, geometry, tk,
                                                      fields))
        self.frames += 1

    def _diag_row(self, tk: float, hk: float) -> None:
        """One diagnostics row: the model's scalars, and the f profile for the space-time map
        and the stratification check (the profile first: v_surface then reuses its
        evaluation)."""
        st = self.stats
        check = not self._stratification_known()
        # without a folder and a check the f profile would be neither written nor checked
        prof = (self.model.profiles(fields=self._f_fields)
                if self.outdir is not None or check else None)
        row = {"t": tk, **self.model.scalars()}
        row.update(dt=self.last_dt, steps=st.steps, newton_its=st.newton_its,
                   linear_its=st.linear_its, rejected=st.rejected)
        self.rows.append(row)
        if self.outdir is None and not check:
            return

        def write() -> None:
            if self.csv is not None:
                self.csv.write(row)
            f = np.array([prof[n] for n in self._f_fields])
            if self.store is not None:
                self.store.append_spacetime(tk, hk, f)
            if check:
                self._check_stratification(prof["y"], f, tk)
            if time.perf_counter() - self._flushed > FLUSH_EVERY_S:
                self._flush_root()

        self._on_root(write)
        if check and self.comm.size > 1:
            self.warned = self.comm.bcast(self.warned, root=0)

    def _stratification_known(self) -> bool:
        """No check needed: already warned, a single species, or a model that resolves the
        overturning (the same on every rank)."""
        return self.warned or len(self.names) < 2 or self.model.captures_overturning

    def _profile(self, tk: float, kind: str, k: int) -> None:
        prof = self.model.profiles()
        snap = self.model.snapshot() if kind == "raw" else None

        def write() -> None:
            if self.store is None:
                return
            if kind == "raw":
                self.store.write_profile("raw", tk, prof)
                if snap is not None:
                    self.store.write_profile("snapshots", tk, snap)
                return
            n, acc = self.avg_acc.get(k, (0, {}))
            acc = {key: acc.get(key, 0.0) + v for key, v in prof.items()}
            n += 1
            self.avg_acc[k] = (n, acc)
            if n == self.n_avg[k]:
                self.store.write_profile("avg", self.prof_times[k],
                                         {key: v / n for key, v in acc.items()}, n)
                del self.avg_acc[k]

        self._on_root(write)

    def _check_stratification(self, y: np.ndarray, f: np.ndarray, when: float) -> None:
        """Warn once (rank 0) when a layer-scale density inversion is present."""
        if self._stratification_known():
            return
        inv, ywhere = density_inversion(y, f, self._masses)
        if inv > 0.25:
            self.warned = True
            warnings.warn(
                f"unstable stratification at t = {when:g}: the mixture density rises with height "
                f"by {100 * inv:.0f}% of the species contrast (steepest near y = {ywhere:.1f}). "
                "DEM shows a Rayleigh-Taylor-like overturning in the cross-slope (y-z) plane "
                "here, which the 1D column model cannot capture: its mixing is much slower. The "
                'cross-section model (domain.kind = "cross-section", docs/model-2d.md) '
                "resolves it.",
                UnstableStratificationWarning, stacklevel=2)

    def _flush_root(self) -> None:
        """Write every buffered row and frame (rank 0)."""
        for out in (self.csv, self.store, self.fields):
            if out is not None:
                out.flush()
        self._flushed = time.perf_counter()

    def flush(self) -> None:
        """Push the buffered rows, profiles and frames to disk (before a checkpoint).
        Collective: the files exist on rank 0 only, so the conditions are evaluated inside the
        rank-0 function."""
        tt = time.perf_counter()
        try:
            on_root(self.comm, self._flush_root)
        finally:
            self.stats.output_s += time.perf_counter() - tt

    def close(self) -> None:
        """Write what is buffered and close every file (collective); every file is closed even
        if one of them fails."""
        def close_root() -> None:
            errors = []
            for out in (self.csv, self.store, self.fields):
                try:
                    if out is not None:
                        out.close()
                except Exception as e:  # close the others, then report the first
                    errors.append(e)
            if errors:
                raise errors[0]

        tt = time.perf_counter()
        try:
            on_root(self.comm, close_root)
        finally:
            if self.xdmf is not None:
                self.xdmf.close()
            self.stats.output_s += time.perf_counter() - tt
