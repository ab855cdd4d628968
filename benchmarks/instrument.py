"""Step-by-step records of a feseg run, through feseg's own hooks.

:func:`recorded_run` runs :func:`feseg.run.simulate` with its two instrumentation hooks, and
changes nothing in feseg:

* ``model_class``: a :class:`~feseg.models.column.ChuteModel` subclass whose ``solve`` notes the
SNES
  reason, the iterations and the grid height of every Newton solve (a step attempt makes one
  solve per iterate of the layer-height fixed point);
* ``on_attempt(t_n, dt, attempt)``: called by the time loop after every step attempt; it
  records the attempt's outcome (``attempt.why`` is None when accepted), min/max of every f_i
  (f_N = 1 - sum included) over the nodes of the solved state, and (optionally) y_com of each
  species and v_surface of that state.

The records let the stability studies look at every attempted and accepted step, not only at
the output times (which interpolate between steps).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

import feseg.run as frun
from benchmarks import BINARY
from feseg.models.column import ChuteModel
from feseg.params import load_config

MAIN_CASE = {
    "chute": {"theta_deg": 25.0},
    "mixture": {**BINARY, "initial": "mixed"},
    "output": {"progress_every_s": 0.0, "xdmf_every": 1e9, "checkpoint_every": 1e9,
               "profile_average": False, "profile_times": []},
}


@dataclass
class StepRecord:
    """One step attempt (one or more Newton solves: the layer-height iterates)."""

    t_n: float
    t_new: float
    reason: int  # SNES reason of the attempt's last Newton solve
    its: int  # Newton iterations of the whole attempt (all height iterates)
    fmin: float
    fmax: float
    h: float  # grid height of the last solve
    max_its: int = 0  # the most Newton iterations of one solve (compare with snes_max_it)
    solves: int = 1
    why: str | None = None  # feseg's reason for rejecting the attempt (None: accepted)
    ycom: dict = field(default_factory=dict)
    v_surface: float = float("nan")
    state: np.ndarray | None = None

    @property
    def accepted(self) -> bool:
        return self.why is None

    @property
    def dt(self) -> float:
        return self.t_new - self.t_n


@dataclass
class RecordedRun:
    """A run and its step attempts; ``error`` is the SimulationError message, if any."""

    attempts: list[StepRecord]
    result: frun.Result | None
    error: str | None
    cfg: object

    @property
    def accepted(self) -> list[StepRecord]:
        return [a for a in self.attempts if a.accepted]

    @property
    def completed(self) -> bool:
        return self.error is None

    def profiles(self, rec: StepRecord) -> dict:
        """Vertex profiles of a recorded attempt (needs ``keep_states`` and a completed run)."""
        model = self.result.model
        model.set_height(rec.h)
        return model.profiles(rec.state)

    def accepted_array(self, key: str) -> np.ndarray:
        """An attribute (or ``ycom_<name>``) of the accepted steps as an array."""
        if key.startswith("ycom_"):
            return np.array([a.ycom[key[5:]] for a in self.accepted])
        return np.array([getattr(a, key) for a in self.accepted])


def _config(overrides: dict, base: dict | None = None):
    """The validated configuration of ``base`` (default: the main case) with ``overrides``."""
    cfg_dict = copy.deepcopy(MAIN_CASE if base is None else base)
    for key, value in overrides.items():
        sec, k = key.split(".", 1)
        cfg_dict.setdefault(sec, {})[k] = value
    return load_config(cfg_dict)


def recorded_run(overrides: dict, base: dict | None = None, scalars: bool = True,
                 prefix: str = "rec_", outdir: str | Path | None = None, resume: bool = False,
                 stop_after_steps: int | None = None, keep_states: bool = False) -> RecordedRun:
    """Run ``base`` (default: the main case) with dotted ``overrides``; record every attempt.

    ``outdir``, ``resume`` and ``stop_after_steps`` are passed to :func:`feseg.run.simulate`;
    ``keep_states`` stores a copy of every attempt's state (for profiles of chosen steps).
    """
    cfg = _config(overrides, base)
    attempts: list[StepRecord] = []
    solves: list[tuple[int, int, float]] = []  # (reason, its, h) of this attempt's solves
    models: list[ChuteModel] = []

    class Instrumented(ChuteModel):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            models.append(self)

        def solve(self, reuse_jacobian: bool = False):
            reason, its, lits = super().solve(reuse_jacobian)
            solves.append((int(reason), int(its), float(self.h)))
            return reason, its, lits

    def on_attempt(t_n: float, dt: float, attempt) -> None:
        model = models[-1]
        arr = model.w.x.array  # the attempt's solved state (also when it was rejected)
        fv = model.species_values(arr)
        reason, _, h = solves[-1]
        rec = StepRecord(float(t_n), float(t_n + dt), reason, int(attempt.its),
                         float(fv.min()), float(fv.max()), h,
                         max_its=max(s[1] for s in solves), solves=len(solves),
                         why=attempt.why)
        if keep_states:
            rec.state = arr.copy()
        if scalars and reason > 0 and np.all(np.isfinite(arr)):
            h_grid = model.h
            model.set_height(h)
            sc = model.scalars(arr.copy())
            model.set_height(h_grid)
            rec.ycom = {n: sc[f"ycom_{n}"] for n in model.cfg.names}
            rec.v_surface = sc["v_surface"]
        attempts.append(rec)
        solves.clear()

    try:
        res = frun.simulate(cfg, outdir, comm=MPI.COMM_SELF, progress=False, prefix=prefix,
                            resume=resume, stop_after_steps=stop_after_steps,
                            model_class=Instrumented, on_attempt=on_attempt)
        error = None
    except frun.SimulationError as e:
        res, error = None, str(e)
    return RecordedRun(attempts, res, error, cfg)


def restart_with_fixed_dt(checkpoint: Path, dt: float, overrides: dict | None = None,
                          base: dict | None = None) -> None:
    """Make a feseg checkpoint restart like a fresh start with step ``dt``.

    Keeps only the newest state of the history (so the first step after the restart is BDF1,
    as at t = 0, and no variable-step BDF2 step ratio enters) and sets the stored dt. With
    ``overrides`` (dotted keys over ``base``, as in :func:`recorded_run`) the configuration
    stored in the checkpoint is replaced by that one: ``--resume`` refuses other numerics, and
    this study deliberately continues the state with another integrator and step.
    """
    import h5py

    with h5py.File(checkpoint, "r+") as fh:
        ht, hh = fh["hist_t"][:1].copy(), fh["hist_h"][:1].copy()
        for name in ("hist_t", "hist_h"):
            del fh[name]
        fh.create_dataset("hist_t", data=ht)
        fh.create_dataset("hist_h", data=hh)
        j = 1
        while f"state_{j}" in fh:
            del fh[f"state_{j}"]
            j += 1
        fh.attrs["dt"] = dt
        if overrides is not None:
            fh.attrs["config"] = _config(overrides, base).to_toml()
