"""Step-by-step records of a feseg run, without changing feseg.

:func:`recorded_run` runs :func:`feseg.run.simulate` with two hooks, both undone afterwards:

* ``feseg.run.bdf_weights`` is wrapped to learn (t_n, t_new) of every step attempt;
* ``feseg.run.ChuteModel`` is replaced by a subclass whose ``solve`` records, after every
  Newton solve, the SNES reason and iterations, min/max of every f_i (f_N = 1 - sum included)
  over the nodes, and (optionally) y_com of each species and v_surface of the new state.

An attempt is *accepted* when the next attempt starts from its time (or, for the last one,
when the run reached t_end). The records let the stability studies look at every accepted
step, not only at the output times (which interpolate between steps).
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, field
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

import feseg.run as frun
from feseg.chute import ChuteModel
from feseg.params import load_config

MAIN_CASE = {
    "chute": {"theta_deg": 25.0},
    "mixture": {"names": ["light", "heavy"], "density_ratios": [1.0, 2.0],
                "composition": [0.5, 0.5], "initial": "mixed"},
    "output": {"progress_every_s": 0.0, "xdmf_every": 1e9, "checkpoint_every": 1e9,
               "profile_average": False, "profile_times": []},
}


@dataclass
class StepRecord:
    """One Newton solve (a step attempt)."""

    t_n: float
    t_new: float
    reason: int
    its: int
    fmin: float
    fmax: float
    h: float
    ycom: dict = field(default_factory=dict)
    v_surface: float = float("nan")
    accepted: bool = False
    state: np.ndarray | None = None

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


def recorded_run(overrides: dict, base: dict | None = None, scalars: bool = True,
                 prefix: str = "rec_", outdir: str | Path | None = None, resume: bool = False,
                 stop_after_steps: int | None = None, keep_states: bool = False) -> RecordedRun:
    """Run ``base`` (default: the main case) with dotted ``overrides``; record every attempt.

    ``outdir``, ``resume`` and ``stop_after_steps`` are passed to :func:`feseg.run.simulate`;
    ``keep_states`` stores a copy of every attempt's state (for profiles of chosen steps).
    """
    cfg_dict = copy.deepcopy(MAIN_CASE if base is None else base)
    for key, value in overrides.items():
        sec, k = key.split(".", 1)
        cfg_dict.setdefault(sec, {})[k] = value
    cfg = load_config(cfg_dict)
    attempts: list[StepRecord] = []
    current = {"t_n": 0.0, "t_new": 0.0}
    orig_weights = frun.bdf_weights

    def weights(t_new, history):
        current["t_new"], current["t_n"] = float(t_new), float(history[0])
        return orig_weights(t_new, history)

    class Recorder(ChuteModel):
        def solve(self):
            reason, its, lits = super().solve()
            arr = self.w.x.array
            fv = self.species_values(arr)
            rec = StepRecord(current["t_n"], current["t_new"], int(reason), int(its),
                             float(fv.min()), float(fv.max()), float(self.h))
            if keep_states:
                rec.state = arr.copy()
            if scalars and reason > 0 and np.all(np.isfinite(arr)):
                sc = self.scalars(arr.copy())
                rec.ycom = {n: sc[f"ycom_{n}"] for n in self.cfg.names}
                rec.v_surface = sc["v_surface"]
            attempts.append(rec)
            return reason, its, lits

    frun.bdf_weights, frun.ChuteModel = weights, Recorder
    try:
        res = frun.simulate(cfg, outdir, comm=MPI.COMM_SELF, progress=False, prefix=prefix,
                            resume=resume, stop_after_steps=stop_after_steps)
        error = None
    except frun.SimulationError as e:
        res, error = None, str(e)
    finally:
        frun.bdf_weights, frun.ChuteModel = orig_weights, ChuteModel
    for a, b in itertools.pairwise(attempts):
        a.accepted = abs(b.t_n - a.t_new) < 1e-12 * max(1.0, a.t_new)
    if attempts and error is None:
        attempts[-1].accepted = True
    return RecordedRun(attempts, res, error, cfg)


def restart_with_fixed_dt(checkpoint: Path, dt: float) -> None:
    """Make a feseg checkpoint restart like a fresh start with step ``dt``.

    Keeps only the newest state of the history (so the first step after the restart is BDF1,
    as at t = 0, and no variable-step BDF2 step ratio enters) and sets the stored dt.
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
