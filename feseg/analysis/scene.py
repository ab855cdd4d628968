"""One scene of a regime map: the 1D column run of a config, the linear stability of its states
to the box's cross-slope modes, and the verdict "1D is enough" or "needs the cross-section"
(:mod:`feseg.analysis.onset_prediction`).

The column and its Fourier stability operator are built once per *structure* (species count,
mesh, numerics, the mu(I) law's constants that are compiled in) and re-targeted to every scene
of that structure (:meth:`feseg.models.column.ChuteModel.retarget`: the parameters are
fem.Constants), so a map compiles its forms once.
"""

from __future__ import annotations

import json
import logging
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

import numpy as np

from feseg.analysis import onset_prediction as onset
from feseg.analysis.linear_stability import FourierStability
from feseg.analysis.stability_scan import (
    ColumnState,
    refine_maximum,
    rightmost,
    set_base_from_column,
    state_at,
)
from feseg.models.column import RETARGETABLE, ChuteModel
from feseg.params import Config, load_config
from feseg.stepping.recorder import UnstableStratificationWarning
from feseg.stepping.stepper import Attempt

#: the height of the pool's reference meshes (ColumnPool.factory)
REFERENCE_HEIGHT = 1.0
#: the default base times are FIRST_BASE_TIME * 2^i up to the horizon (adaptive, below)
FIRST_BASE_TIME = 25.0
#: the shift-and-invert target of the eigen-solves (above every growth rate of the model)
TARGET = 0.5
#: wavelengths of the lambda_max scan, in units of the layer height
SCAN_WAVELENGTHS = np.geomspace(0.6, 4.0, 7)


#: config sections the column does not read
_NOT_COLUMN = ("output", "domain", "fluctuations", "handoff")


def structure_key(cfg: Config) -> str:
    """What a compiled column depends on: the config without its :data:`RETARGETABLE` keys
    and without the sections a column does not read."""
    sec = {s: dict(v) for s, v in cfg.sections.items() if s not in _NOT_COLUMN}
    for key in RETARGETABLE:
        s, k = key.split(".", 1)
        sec.get(s, {}).pop(k, None)
    return json.dumps(sec, sort_keys=True, default=str)


@dataclass
class _Built:
    model: ChuteModel
    stab: FourierStability | None = None


@dataclass
class ColumnPool:
    """Columns (and their stability operators) by structure, built on first use, re-targeted
    after. ``factory`` is the ``model_class`` of :func:`feseg.run.simulate`."""

    comm: MPI.Comm = field(default_factory=lambda: MPI.COMM_SELF)
    prefix: str = "feseg_map_"
    built: dict[str, _Built] = field(default_factory=dict)

    def factory(self, cfg: Config, comm: MPI.Comm, prefix: str = "") -> ChuteModel:
        """The pool's column for ``cfg`` (built, or re-targeted to it)."""
        key = structure_key(cfg)
        if key not in self.built:
            tag = f"{self.prefix}{len(self.built)}_"
            # the mesh on [0, REFERENCE_HEIGHT] whatever the first scene: every scene's grid
            # is then the same numbers, whichever scenes the model ran before (a map's rows
            # do not depend on how its points are spread over the ranks)
            canon = load_config(dict(cfg.sections), {"chute.h_min": REFERENCE_HEIGHT})
            self.built[key] = _Built(ChuteModel(canon, self.comm, prefix=tag))
        b = self.built[key]
        b.model.retarget(cfg)
        return b.model

    def stability(self, cfg: Config) -> FourierStability:
        """The Fourier operator on the mesh of ``cfg``'s column (built after that column)."""
        b = self.built[structure_key(cfg)]
        if b.stab is None:
            b.stab = FourierStability(cfg, b.model.msh, b.model.k,
                                      prefix=b.model.prefix + "lsa_")
        b.stab.retarget(cfg)
        return b.stab


def species_order(cfg: Config) -> tuple[str, str]:
    """(lightest, heaviest) species names (the first of equal masses)."""
    m = np.asarray(cfg.masses, dtype=float)
    return cfg.names[int(np.argmin(m))], cfg.names[int(np.argmax(m))]


def segregates(cfg: Config) -> bool:
    """Do the species differ in density (else nothing segregates or overturns)?"""
    m = np.asarray(cfg.masses, dtype=float)
    return cfg.n_species > 1 and float(m.max()) > float(m.min())


def column_results(cfg: Config, rows: list[dict]) -> dict[str, float]:
    """The 1D columns of a map row: t90 (the time the y_com separation of the heaviest and the
    lightest species reaches 90 % of its change to t_end), the final y_com of each species, the
    v_avg peak, and t_cross_1d (the column's own y_com crossing, nan if none)."""
    t = np.array([r["t"] for r in rows])
    out: dict[str, float] = {}
    light, heavy = species_order(cfg)
    if segregates(cfg):
        sep = np.array([r[f"ycom_{light}"] - r[f"ycom_{heavy}"] for r in rows])
        change = sep - sep[0]
        goal = 0.9 * change[-1]
        sign = 1.0 if goal >= 0 else -1.0
        hit = np.flatnonzero(sign * change >= abs(goal))  # the first node past the goal
        i = int(hit[0]) if hit.size and goal != 0 else -1
        if i > 0:
            s = (goal - change[i - 1]) / (change[i] - change[i - 1])
            out["t90"] = float(t[i - 1] + s * (t[i] - t[i - 1]))
        else:
            out["t90"] = float(t[0]) if i == 0 else math.nan
        # the crossing of an inverted start (the light species below by more than round-off)
        inverted = sep[0] < -1e-6 * cfg["chute.h_min"]
        flips = np.flatnonzero((sep[:-1] < 0) & (sep[1:] >= 0)) if inverted else []
        if len(flips):
            i = int(flips[0])
            out["t_cross_1d"] = float(t[i] - sep[i] * (t[i + 1] - t[i]) / (sep[i + 1] - sep[i]))
        else:
            out["t_cross_1d"] = math.nan
    else:
        out["t90"], out["t_cross_1d"] = math.nan, math.nan
    for n in cfg.names:
        out[f"ycom_{n}"] = float(rows[-1][f"ycom_{n}"])
    out["v_avg_peak"] = float(max(r["v_avg"] for r in rows))
    return out


def horizon(cfg: Config, res1d: dict[str, float]) -> float:
    """The end of the period in which the column can seed an overturn: t_end, or earlier the
    column's own y_com crossing (its stratification restored by 1D segregation)."""
    t_end = cfg["numerics.t_end"]
    tc = res1d.get("t_cross_1d", math.nan)
    return float(tc) if math.isfinite(tc) else float(t_end)


def box_modes(width: float, h: float) -> int:
    """n_max: the box modes lambda = W/n down to 0.4 h (shorter cross-slope modes grow more
    slowly: lambda_max ~ 1.5 h, docs/instability-2d.md section 3)."""
    return max(1, int(width / (0.4 * h)))


@dataclass
class BaseRates:
    """sigma_n(t) of the box modes lambda = W/n (n = 1..n_max) at the base times, and
    q_1 = 2 r_1 a_eq^2, mode 1's noise forcing, at every kept state (mode n's is n^2 q_1: the
    same a_eq^2, a relaxation rate r = k^2 D_w n^2 times mode 1's)."""

    times: list[float] = field(default_factory=list)
    sigma_n: list[np.ndarray] = field(default_factory=list)  # per base time, n = 1..n_max
    q_times: np.ndarray | None = None
    q: np.ndarray | None = None

    @property
    def sigma_W(self) -> np.ndarray:
        """The fastest box mode's rate at each base time."""
        return np.array([s.max() for s in self.sigma_n])


def noise_forcing(cfg: Config, model: ChuteModel, states: Sequence[ColumnState],
                  until: float) -> tuple[np.ndarray, np.ndarray]:
    """q_1(t) = 2 r a_eq^2 of the lightest species at every kept state up to ``until``
    (:func:`feseg.analysis.onset_prediction.noise_variance`, ``relaxation_rate`` at lambda = W)."""
    light, _ = species_order(cfg)
    W, Lx, b = cfg["domain.width"], cfg["fluctuations.length_x"], cfg["segregation.b"]
    ts, qs = [], []
    for s in states:
        if s.t > until + 1e-9:
            break
        model.set_height(s.h)
        p = model.profiles(s.x, fields=["f_" + light, "phi", "v_x"])
        a2 = onset.noise_variance(p["y"], p["f_" + light], p["phi"], s.h, W, Lx)
        r = onset.relaxation_rate(p["y"], p["f_" + light], p["v_x"], b, W)
        ts.append(s.t)
        qs.append(2.0 * r * a2)
    return np.asarray(ts), np.asarray(qs)


def box_rates(stab: FourierStability, model: ChuteModel, states: Sequence[ColumnState],
              t: float, width: float, n_max: int) -> np.ndarray:
    """sigma_n, n = 1..n_max: the rightmost growth rate at lambda = W/n on the column state at
    t (on the integrator's polynomial between the kept states)."""
    x, h = state_at(states, t)
    model.set_height(h)
    model.w.x.array[:] = x
    set_base_from_column(stab, model)
    return np.array([rightmost(stab, width / n, TARGET).real for n in range(1, n_max + 1)])


def most_unstable(stab: FourierStability, model: ChuteModel, states: Sequence[ColumnState],
                  t: float) -> tuple[float, float]:
    """(lambda_max, sigma_max) over every cross-slope wavelength on the state at t (a scan of
    0.6 h to 4 h refined by a parabola in ln lambda)."""
    x, h = state_at(states, t)
    model.set_height(h)
    model.w.x.array[:] = x
    set_base_from_column(stab, model)
    lams = SCAN_WAVELENGTHS * h
    sig = np.array([rightmost(stab, float(lam), TARGET).real for lam in lams])
    return refine_maximum(lams, sig)


def default_base_times(t_start: float, until: float) -> list[float]:
    """FIRST_BASE_TIME * 2^i in (t_start, until), then ``until`` itself (the horizon: sigma
    is then known over the whole unstable period, never extrapolated)."""
    out, t = [], FIRST_BASE_TIME
    while t < until * (1.0 - 1e-9):
        if t > t_start:
            out.append(t)
        t *= 2.0
    return [*out, float(until)]


def _rate_curve(t0: float, times: Sequence[float], sigma: Sequence[float], grid: np.ndarray,
                from_rest: bool) -> np.ndarray:
    """sigma on ``grid``: linear between base times, constant after the last, and before the
    first a ramp from 0 at t0 for a start from rest (no flow, no growth) or constant."""
    bt, bs = np.asarray(times, dtype=float), np.asarray(sigma, dtype=float)
    if from_rest:
        keep = bt > t0
        bt, bs = np.r_[t0, bt[keep]], np.r_[0.0, bs[keep]]
    return np.interp(grid, bt, bs)


def prediction(cfg: Config, rates: BaseRates, until: float) -> tuple[onset.Prediction, int]:
    """The onset prediction on a fine grid to ``until`` (sigma dt <= 0.02 at sigma ~ 0.05) of
    every box mode, each with its own rate and forcing; returns the first to overturn (or,
    if none does, the one with the most e-folds) and its n."""
    t0 = cfg["numerics.t_start"]
    grid = np.linspace(t0, until, max(64, int((until - t0) / 0.4) + 1))
    q1 = np.interp(grid, rates.q_times, rates.q)
    from_rest = cfg["mixture.initial_velocity"] == "rest"
    sig = np.array(rates.sigma_n)  # (base times, modes)
    preds = [(onset.predict(grid, _rate_curve(t0, rates.times, sig[:, n - 1], grid, from_rest),
                            n * n * q1, until), n) for n in range(1, sig.shape[1] + 1)]

    def first(pn: tuple[onset.Prediction, int]) -> tuple[float, float]:
        """Earliest overturn first, then the most e-folds."""
        p = pn[0]
        return (p.t_overturn if math.isfinite(p.t_overturn) else math.inf, -p.efolds)

    return min(preds, key=first)


def _keep_states(states: list[ColumnState]) -> Callable[[float, float, Attempt], None]:
    """An ``on_attempt`` that stores every accepted state."""
    def keep(t_n: float, dt: float, a: Attempt) -> None:
        """Store the state of an accepted attempt."""
        if a.why is None and a.state is not None:
            states.append(ColumnState(a.state.t, a.state.x.copy(), a.state.h))
    return keep


def run_column(cfg: Config, pool: ColumnPool, outdir: Path | None,
               keep: bool) -> tuple[object, list[ColumnState]]:
    """The 1D run of ``cfg`` on the pool's column (quiet: no progress, no stratification
    warning, rejected steps at DEBUG); with ``keep`` its accepted states, the initial first."""
    from feseg.run import simulate

    states: list[ColumnState] = []
    log = logging.getLogger("feseg")
    level = log.level
    log.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableStratificationWarning)
            res = simulate(cfg, outdir, comm=pool.comm, progress=False, prefix=pool.prefix,
                           model_class=pool.factory, warn_stratification=False,
                           on_attempt=_keep_states(states) if keep else None)
    finally:
        log.setLevel(level)
    if keep:  # the initial state, set again (the same numbers) on the same model
        model = res.model
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # warned (or not) by the run already
            h0 = model.set_initial_state(cfg)
        states.insert(0, ColumnState(cfg["numerics.t_start"], model.w.x.array.copy(), h0))
    return res, states


def stability_results(cfg: Config, pool: ColumnPool, model: ChuteModel,
                      states: list[ColumnState], until: float,
                      base_times: Sequence[float] | None) -> dict[str, object]:
    """The verdict columns of a map row. Base times: ``base_times`` (all of them), or the
    default FIRST_BASE_TIME * 2^i and the horizon ``until``, stopping early once
    sigma_W <= 0 at two base times in a row (a stable column stays stable). Between base
    times each sigma_n is linear, after the last one constant (:func:`prediction`)."""
    stab = pool.stability(cfg)
    W = cfg["domain.width"]
    n_max = box_modes(W, cfg["chute.h_min"])
    rates = BaseRates()
    rates.q_times, rates.q = noise_forcing(cfg, model, states, until)
    auto = base_times is None
    times = (default_base_times(cfg["numerics.t_start"], until) if auto
             else sorted(float(t) for t in base_times))
    for t in times:
        rates.times.append(t)
        rates.sigma_n.append(box_rates(stab, model, states, t, W, n_max))
        if auto and len(rates.times) >= 2 and max(rates.sigma_W[-2:]) <= 0.0:
            break
    pred, n = prediction(cfg, rates, until)
    i = int(np.argmax(rates.sigma_W))
    lam_max, sig_max = most_unstable(stab, model, states, rates.times[i])
    return {"sigma_max": sig_max, "lambda_max": lam_max, "sigma_W": float(rates.sigma_W[i]),
            "lambda_W": W / (1 + int(np.argmax(rates.sigma_n[i]))), "mode": n,
            "efolds": pred.efolds, "a_seed": pred.a_seed, "t_amp05": pred.t_amp05,
            "t_overturn": pred.t_overturn, "needs_2d": int(pred.needs_2d),
            "base_times": ";".join(f"{t:g}" for t in rates.times)}


#: the verdict columns, empty (nan) without the stability analysis
VERDICT_COLUMNS = ("sigma_max", "lambda_max", "sigma_W", "lambda_W", "mode", "efolds",
                   "a_seed", "t_amp05", "t_overturn", "needs_2d", "base_times")


def evaluate(cfg: Config, pool: ColumnPool, stability: bool = True,
             base_times: Sequence[float] | None = None,
             outdir: Path | None = None) -> dict[str, object]:
    """One scene: the 1D results of its column run and (``stability``) the verdict; a failed
    run gives ``status`` = its reason and nan results (a map goes on)."""
    from feseg.run import SimulationError

    want = stability and segregates(cfg)
    try:
        res, states = run_column(cfg, pool, outdir, keep=want)
    except SimulationError as e:
        return {"status": "failed: " + str(e).replace(",", ";").replace("\n", " ")[:200]}
    row: dict[str, object] = {"status": "ok", **column_results(cfg, res.rows)}
    if want:
        try:
            row.update(stability_results(cfg, pool, res.model, states,
                                         horizon(cfg, row), base_times))
        except RuntimeError as e:  # SLEPc did not converge
            row["status"] = "stability failed: " + str(e).replace(",", ";")[:200]
    elif stability:  # one species, or equal densities: nothing to overturn
        row.update({k: math.nan for k in VERDICT_COLUMNS}, needs_2d=0, base_times="")
    return row


__all__ = ["FIRST_BASE_TIME", "VERDICT_COLUMNS", "BaseRates", "ColumnPool", "box_modes",
           "box_rates", "column_results", "default_base_times", "evaluate", "horizon",
           "prediction", "run_column", "segregates", "species_order", "stability_results",
           "structure_key"]
