"""The hybrid run: the cross-section while the flow needs it, then the 1D column.

A light-near-base start overturns in the y-z plane within a few hundred time units; after
that the mixture is stably stratified and nearly uniform across the slope, and the column (1D)
model, a thousand times cheaper, carries on (docs/instability-2d.md). ``[handoff] to_column =
true`` in a cross-section config runs the section until, at a check (every
``handoff.check_every``), all of these hold:

* the overturning is over: the in-plane kinetic energy ke_plane has fallen below
  ``ke_fraction`` times its peak so far;
* the width-averaged state is stably stratified: its density inversion
  (:func:`feseg.stepping.recorder.density_inversion`, relative to the species contrast) is at most
  ``inversion_max``;
* the state is nearly uniform across the slope: every species' mode-1 and mode-2 amplitudes
  (``amp_<name>_<n>``) are at most ``amplitude_max``, so the width average loses little.

``handoff.at = T`` > 0 switches instead at the first accepted step at or after T, whatever the
state (as the paper restarts its 1D model from DEM profiles at a chosen time).

The section's run ends there (its step callback returns True), and its width average at the
node levels at that time t_s, the concentrations and the downslope velocity
(:class:`feseg.models.initial.Profile`), is the column's initial state, handed over in memory,
with ``numerics.t_start = t_s`` and the section's h(t_s). ``handoff_profile.csv`` and
``handoff_profile_velocity.csv`` record it; the column's config.toml names them, so the column
can be rerun alone from the same start (to the files' 12 digits).

Folders: the section's outputs in ``DIR``, the column's in ``DIR/column``, the switch in
``DIR/handoff.json``, and both parts' common columns (t, h, v_avg, v_surface, phi_avg, ycom_*,
mean_f_*, and ``dimension``: 2 or 1) in ``DIR/hybrid.csv``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

import numpy as np

from feseg.io.output import write_profile_csv as write_f
from feseg.models.initial import Profile
from feseg.params import COLUMN_OFF, Config, load_config
from feseg.run import Result
from feseg.stepping.recorder import density_inversion

COMMON = ("t", "h", "v_avg", "v_surface", "phi_avg")


@dataclass
class HybridResult:
    """What :func:`simulate_hybrid` returns: the switch time (None: the section ran to t_end),
    the reason, and the two runs' :class:`feseg.run.Result` (column None without a switch)."""

    t_switch: float | None
    reason: str
    section: Result
    column: Result | None
    at_switch: dict | None = None  # the section's scalars (diagnostics) at t_switch


def criterion(scal: dict, inversion: float, ke_peak: float, cfg: Config) -> tuple[bool, str]:
    """(switch?, why) from the section's scalars at a check (see the module docstring)."""
    ho = cfg.sections["handoff"]
    amp = max(scal[f"amp_{n}_{m}"] for n in cfg.names for m in (1, 2))
    ke = scal["ke_plane"]
    tests = [(ke_peak > 0 and ke <= ho["ke_fraction"] * ke_peak,
              f"ke_plane {ke:.3g} <= {ho['ke_fraction']:g} x peak {ke_peak:.3g}"),
             (inversion <= ho["inversion_max"],
              f"density inversion {inversion:.3g} <= {ho['inversion_max']:g}"),
             (amp <= ho["amplitude_max"], f"largest mode amplitude {amp:.3g} <= "
              f"{ho['amplitude_max']:g}")]
    return all(ok for ok, _ in tests), "; ".join(why for _, why in tests)


class _Watch:
    """The step callback: checks the criterion on accepted states every check_every, and ends
    the section's run (returns True) where it holds."""

    def __init__(self, cfg: Config, comm: MPI.Comm, models: list):
        self.cfg, self.comm, self.models = cfg, comm, models
        at = cfg["handoff.at"]
        self.next_check = at if at > 0 else cfg["numerics.t_start"] + cfg["handoff.check_every"]
        self.ke_peak = 0.0
        self.state = self.profile = self.scalars = None
        self.reason = ""

    def __call__(self, t: float, dt: float, attempt) -> bool:
        """Collective: every rank runs the same attempts. True: switch at this state."""
        if attempt.why is not None or attempt.state.t < self.next_check - 1e-9:
            return False
        self.next_check = attempt.state.t + self.cfg["handoff.check_every"]
        model = self.models[-1]
        x = attempt.state.x
        scal = model.scalars(x)
        self.ke_peak = max(self.ke_peak, scal["ke_plane"])
        prof = model.nodal_width_average(x)
        decision = None
        if self.comm.rank == 0:
            f = np.array([prof[f"f_{n}"] for n in self.cfg.names])
            inv, _ = density_inversion(prof["y"], f, np.asarray(self.cfg.masses))
            decision = criterion(scal, inv, self.ke_peak, self.cfg)
            if self.cfg["handoff.at"] > 0:
                decision = (True, f"handoff.at = {self.cfg['handoff.at']:g} ({decision[1]})")
        ok, why = self.comm.bcast(decision, root=0)
        if ok:
            self.state, self.reason, self.scalars = attempt.state, why, scal
            prof = self.comm.bcast(prof, root=0)  # the column's start, on every rank
            self.profile = Profile.from_average(prof, self.cfg.names)
        return ok


def write_profile_csv(profile: Profile, names: list[str], path: Path) -> tuple[Path, Path]:
    """The record of the hand-off state (the column starts from it in memory, and its
    config.toml names these files, so that the column can be rerun alone): ``path``: y,
    f_<name>..., and beside it ``*_velocity.csv``: y, v_x, the width-averaged downslope
    velocity."""
    write_f({"y": profile.y, **{f"f_{n}": fi for n, fi in zip(names, profile.f, strict=True)}},
            names, path)
    vpath = path.with_name(path.stem + "_velocity.csv")
    np.savetxt(vpath, np.column_stack([profile.y, profile.v_x]), delimiter=",", comments="",
               header="y,v_x", fmt="%.12g")
    return path, vpath


def column_config(cfg: Config, csv: Path, vcsv: Path, t_switch: float) -> Config:
    """The column continuing the section from the profiles ``csv`` (f) and ``vcsv`` (v_x) at
    ``t_switch`` to the same t_end."""
    over = {"domain.kind": "column", **COLUMN_OFF,
            "handoff.to_column": False,
            "mixture.initial": str(csv),
            "mixture.initial_velocity": str(vcsv), "numerics.t_start": float(t_switch)}
    return load_config(dict(cfg.sections), over)


def simulate_hybrid(cfg: Config, outdir: str | Path, *, comm: MPI.Comm = MPI.COMM_WORLD,
                    progress: bool = True, prefix: str = "feseg_hybrid_") -> HybridResult:
    """Run the section, switch to the column when :func:`criterion` holds (see the module
    docstring); write both parts and the merged hybrid.csv."""
    from feseg.models.section import CrossSectionModel
    from feseg.parallel import on_root
    from feseg.run import simulate

    outdir = Path(outdir)
    models: list = []

    def build(c: Config, cm: MPI.Comm, prefix: str = prefix) -> CrossSectionModel:
        models.append(CrossSectionModel(c, cm, prefix=prefix))
        return models[-1]

    watch = _Watch(cfg, comm, models)
    sec = simulate(cfg, outdir, comm=comm, progress=progress, prefix=prefix, model_class=build,
                   on_attempt=watch)
    if watch.state is None:
        on_root(comm, lambda: _write_record(outdir, None, "the criterion never held", cfg))
        return HybridResult(None, "the criterion never held", sec, None)
    t_s = watch.state.t
    csv = (outdir / "handoff_profile.csv").resolve()
    vcsv = csv.with_name(csv.stem + "_velocity.csv")
    on_root(comm, lambda: write_profile_csv(watch.profile, cfg.names, csv))
    if comm.rank == 0 and progress:
        print(f"feseg: hand-off to the column at t = {t_s:.6g} ({watch.reason})", flush=True)
    col = simulate(column_config(cfg, csv, vcsv, t_s), outdir / "column", comm=comm,
                   progress=progress, prefix=prefix + "column_", initial_profile=watch.profile)
    on_root(comm, lambda: _write_record(outdir, t_s, watch.reason, cfg))
    return HybridResult(t_s, watch.reason, sec, col, watch.scalars)


def _write_record(outdir: Path, t_s: float | None, reason: str, cfg: Config) -> None:
    """handoff.json and hybrid.csv (rank 0)."""
    from feseg.io.output import read_csv

    (outdir / "handoff.json").write_text(json.dumps(
        {"t_switch": t_s, "reason": reason, "criterion": cfg.sections["handoff"]}, indent=1))
    keys = [*COMMON, *(f"ycom_{n}" for n in cfg.names), *(f"mean_f_{n}" for n in cfg.names)]
    sec = read_csv(outdir / "diagnostics.csv")
    rows = [[sec[k][i] for k in keys] for i in range(sec["t"].size)
            if t_s is None or sec["t"][i] <= t_s + 1e-9]
    part = [2] * len(rows)
    if t_s is not None:
        col = read_csv(outdir / "column" / "diagnostics.csv")
        more = [[col[k][i] for k in keys] for i in range(col["t"].size)
                if col["t"][i] > t_s + 1e-9]
        rows += more
        part += [1] * len(more)
    with open(outdir / "hybrid.csv", "w") as fh:
        fh.write(",".join([*keys, "dimension"]) + "\n")  # 2: the section, 1: the column
        for r, p in zip(rows, part, strict=True):
            fh.write(",".join(f"{v:.10g}" if math.isfinite(v) else "nan" for v in r)
                     + f",{p}\n")


__all__ = ["HybridResult", "column_config", "criterion", "simulate_hybrid",
           "write_profile_csv"]
