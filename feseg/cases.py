"""The paper's cases as the demos (``demos/demo_*.py``) run them: run a shipped config, measure
it, plot it, check it.

The demos import it as ``from feseg import cases as ct``; so can a test, a benchmark or a
notebook. The shipped configs are those of the source checkout (``demos/configs``, as
:mod:`feseg.fem.gmsh_mesh` finds ``meshes/``). What it provides:

* :data:`FAST`: true when the environment variable ``CI`` or ``FESEG_FAST`` is set; the demos then
  end their paper-length runs early (:func:`paper_t_end`);
* :func:`output_root`: ``out_<demo>/``, or the folder given as ``--out DIR`` or in
  ``FESEG_DEMO_OUT`` (which :mod:`paper_1d` sets);
* :func:`run_case`: a paper-length run with full outputs and figures, plus a cheap run to
  ``T_STEADY`` with sparse output for the steady state; returns a :class:`Case` with the
  diagnostics as arrays, the warnings raised, wall times and the derived numbers
  (:meth:`Case.metrics`);
* :func:`exact_steady_ycom`: centres of mass of the exact zero-flux steady state
  (:func:`feseg.reference.analytic.steady_segregation`, uniform phi = phi(I_theta));
* :func:`case_figure`: one compact paper-style figure per case (f(y, t) map, y_com(t), v_avg(t));
* :class:`Checks`: named numerical checks, written to ``summary_<demo>.json`` before they are
  asserted, so that a failing demo still leaves its numbers behind.

Units: lengths in d, times in sqrt(d/g), velocities in sqrt(g d).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from feseg.io.plotting import (
    T_LABEL,
    V_AVG_LABEL,
    Y_LABEL,
    YCOM_LABEL,
    concentration_label,
    plot_run,
    pyplot,
    spacetime_map,
    velocity_peak,
)
from feseg.io.timeseries import crossing
from feseg.params import Config, load_config
from feseg.reference import analytic
from feseg.run import UnstableStratificationWarning, simulate

#: the shipped configs (of the source checkout: pip install -e .)
CONFIGS = Path(__file__).resolve().parents[1] / "demos" / "configs"
FAST = any(os.environ.get(k, "").strip().lower() not in ("", "0", "false", "no")
           for k in ("CI", "FESEG_FAST"))
#: end time of the "steady" runs: y_com changes by < 2e-3 d between t = 20000 and 30000
T_STEADY = 20000.0
#: end of the shortened paper-length runs under CI / FESEG_FAST
T_FAST = 1000.0
DPI = 100  # figures: keep the PNGs small
#: tolerance of "steady y_com = exact steady state", relative to h. Error budget: the
#: surface pressure floor (docs/numerics-1d.md: 2.7e-6 h on 100 cells for the main case) and
#: the transient left at T_STEADY (y_com moves < 1e-3 d = 4e-5 h from t = 20000 to 30000);
#: 1e-3 h keeps a margin of ten over both.
STEADY_RTOL = 1.0e-3


def paper_t_end(t_paper: float) -> float:
    """The paper's horizon, or :data:`T_FAST` under CI."""
    return min(t_paper, T_FAST) if FAST else t_paper


def parallel_safe(comm) -> None:
    """Make an uncaught exception on one rank (a failed check on rank 0) abort every rank of a
    demo run under ``mpiexec``, instead of leaving the others in a collective for ever."""
    if comm.size == 1:
        return
    hook = sys.excepthook

    def abort(*exc):
        hook(*exc)
        sys.stderr.flush()
        comm.Abort(1)

    sys.excepthook = abort



def output_root(demo: str) -> Path:
    """Output folder of a demo: ``--out DIR``, else ``$FESEG_DEMO_OUT``, else ``out_<demo>``."""
    p = argparse.ArgumentParser(description=f"feseg demo {demo}")
    p.add_argument("--out", type=Path, default=None, help="output folder")
    args, _ = p.parse_known_args()
    root = args.out or Path(os.environ.get("FESEG_DEMO_OUT") or f"out_{demo}")
    root.mkdir(parents=True, exist_ok=True)
    return root


_plotted = False  # feseg's standard plots made once already in this process


@dataclass
class Case:
    """One paper case: its config, the paper-length run and the steady run."""

    key: str
    title: str
    cfg: Config
    outdir: Path
    cols: dict[str, np.ndarray]
    t_paper: float
    wall_s: float
    setup_s: float
    solve_s: float
    steps: int
    rejected: int
    warnings: list[str]
    steady: dict[str, float] = field(default_factory=dict)
    steady_wall_s: float = 0.0
    exact: dict[str, float] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return self.cfg.names

    @property
    def t(self) -> np.ndarray:
        return self.cols["t"]

    def at(self, key: str, t: float) -> float:
        """A diagnostics column interpolated at time ``t``."""
        return float(np.interp(t, self.t, self.cols[key]))

    def ycom(self, name: str, t: float) -> float:
        return self.at(f"ycom_{name}", t)

    def profile(self, t: float, kind: str = "avg") -> dict[str, np.ndarray]:
        """The stored profile set at time ``t`` (``avg``: the 20-snapshot average)."""
        from feseg.io.output import read_profiles

        for tk, data in read_profiles(self.outdir / "profiles.h5", kind):
            if abs(tk - t) < 1e-6:
                return data
        raise KeyError(f"{self.key}: no {kind} profile at t = {t:g}")

    def by_density(self) -> list[str]:
        """Species names from the lightest to the heaviest."""
        return [self.names[i] for i in np.argsort(self.cfg.masses, kind="stable")]

    def segregation(self) -> np.ndarray:
        """S(t) = y_com(lightest) - y_com(heaviest)."""
        lo, hi = self.by_density()[0], self.by_density()[-1]
        return self.cols[f"ycom_{lo}"] - self.cols[f"ycom_{hi}"]

    def t90(self) -> float:
        """First time at which S(t) has covered 90 % of its way from S(0) to the steady S.

        NaN for a single species; +inf if not reached within the paper-length run.
        """
        if len(self.names) < 2 or not self.steady:
            return float("nan")
        lo, hi = self.by_density()[0], self.by_density()[-1]
        s_end = self.steady[f"ycom_{lo}"] - self.steady[f"ycom_{hi}"]
        s = self.segregation()
        frac = (s - s[0]) / (s_end - s[0])
        k = np.flatnonzero(frac >= 0.9)
        if k.size == 0:
            return math.inf
        j = int(k[0])
        if j == 0:
            return float(self.t[0])
        # linear interpolation between the two output times around the crossing
        f0, f1 = frac[j - 1], frac[j]
        return float(self.t[j - 1] + (0.9 - f0) / (f1 - f0) * (self.t[j] - self.t[j - 1]))

    def peak(self) -> tuple[float, float, bool]:
        """(t, v) of the v_avg maximum, and whether it is an interior peak (not the run's end)."""
        tp, vp = velocity_peak(self.t, self.cols["v_avg"])
        return tp, vp, bool(self.t[0] + 1e-9 < tp < self.t[-1] - 1e-9)

    def peak_window(self, rtol: float) -> tuple[float, float]:
        """First and last output times with v_avg >= (1 - rtol) max v_avg: the times that the
        run cannot tell apart from the peak at a relative accuracy ``rtol``."""
        v = self.cols["v_avg"]
        w = self.t[v >= (1.0 - rtol) * np.nanmax(v)]
        return float(w.min()), float(w.max())

    def crossing_time(self, a: str, b: str) -> float:
        """First time y_com(a) - y_com(b) goes from negative to non-negative, i.e. species a,
        started below b, reaches it (:func:`feseg.io.timeseries.crossing`); inf if never."""
        return crossing(self.t, self.cols[f"ycom_{a}"], self.cols[f"ycom_{b}"])

    def metrics(self) -> dict:
        """The numbers the validation page reports for this case."""
        tp, vp, interior = self.peak()
        return {
            "key": self.key,
            "title": self.title,
            "t_paper": float(self.t[-1]),
            "ycom_initial": {n: self.ycom(n, 0.0) for n in self.names},
            "ycom_final": {n: self.ycom(n, self.t[-1]) for n in self.names},
            "ycom_steady": {n: self.steady.get(f"ycom_{n}", float("nan")) for n in self.names},
            "ycom_exact_steady": dict(self.exact),
            "h_final": float(self.cols["h"][-1]),
            "v_avg_peak": {"t": tp, "v": vp, "interior": interior},
            "v_avg_final": float(self.cols["v_avg"][-1]),
            "v_avg_steady": self.steady.get("v_avg", float("nan")),
            "t90": self.t90(),
            "warnings": self.warnings,
            "wall_s": self.wall_s, "setup_s": self.setup_s, "solve_s": self.solve_s,
            "steady_wall_s": self.steady_wall_s, "steps": self.steps, "rejected": self.rejected,
        }


def _columns(rows: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}


def _quiet(t_end: float, every: float, profile_times: list[float]) -> list[str]:
    pt = ", ".join(f"{x:g}" for x in profile_times if x <= t_end)
    return [f"numerics.t_end={t_end!r}", f"output.every={every!r}",
            f"output.profile_times=[{pt}]", "output.progress_every_s=0",
            f"output.xdmf_every={t_end!r}", f"output.checkpoint_every={2 * t_end!r}"]


def _simulate(cfg: Config, outdir: Path | None):
    """simulate() that records (rather than prints) the UnstableStratificationWarning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnstableStratificationWarning)
        res = simulate(cfg, outdir, progress=False)
    msgs = []
    for w in caught:
        if issubclass(w.category, UnstableStratificationWarning):
            msgs.append(str(w.message))
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return res, msgs


def run_case(key: str, config: str | Path, root: Path, t_paper: float, *, title: str = "",
             overrides: list[str] = (), profile_times: list[float] = (), every: float = 10.0,
             steady: bool = True, plots: bool | None = None) -> Case:
    """Run ``config`` to ``t_paper`` (shortened under CI) in ``root/key`` and to T_STEADY.

    The paper-length run writes every feseg output (diagnostics every ``every``, profiles at
    ``profile_times``) and, with ``plots``, feseg's standard PNGs (default: always, but under
    CI only for the first case of a demo, to keep CI short). The steady run writes nothing and
    keeps ten diagnostic rows; its last row is the steady state.
    """
    global _plotted
    if plots is None:
        plots = not (FAST and _plotted)
    config = Path(config)
    if not config.is_absolute():
        config = CONFIGS / config
    t_end = paper_t_end(t_paper)
    outdir = root / key
    cfg = load_config(config, [*overrides, *_quiet(t_end, every, list(profile_times))])
    tic = time.perf_counter()
    res, msgs = _simulate(cfg, outdir)
    wall = time.perf_counter() - tic
    case = Case(key=key, title=title or key, cfg=cfg, outdir=outdir, cols=_columns(res.rows),
                t_paper=t_paper, wall_s=wall, setup_s=res.stats.setup_s,
                solve_s=res.stats.solve_s, steps=res.stats.steps, rejected=res.stats.rejected,
                warnings=msgs)
    if steady:
        cfg_s = load_config(config, [*overrides, *_quiet(T_STEADY, T_STEADY / 10, [])])
        tic = time.perf_counter()
        res_s, _ = _simulate(cfg_s, None)
        case.steady_wall_s = time.perf_counter() - tic
        case.steady = dict(res_s.rows[-1])
        if cfg.n_species > 1:
            case.exact = exact_steady_ycom(cfg)
    if plots:
        plot_run(outdir, dpi=DPI)
        _plotted = True
    print(f"{key:28s} t_end = {t_end:6g}: {wall:5.1f} s ({case.steps} steps, "
          f"JIT/setup {case.setup_s:.1f} s); steady run to {T_STEADY:g}: "
          f"{case.steady_wall_s:.1f} s", flush=True)
    return case


def say(*args) -> None:
    """print on rank 0 of COMM_WORLD (flushed): the demos' progress lines."""
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        print(*args, flush=True)


def completed(outdir: Path, cfg: Config) -> bool:
    """True if ``outdir`` holds a completed run of exactly ``cfg`` (a demo may then reuse it;
    ``--fresh`` on the command line reruns everything)."""
    summary, stored = outdir / "run_summary.json", outdir / "config.toml"
    if "--fresh" in sys.argv or not (summary.exists() and stored.exists()):
        return False
    done = json.loads(summary.read_text())
    same = load_config(stored).sections == cfg.sections
    return same and done.get("t", -1) >= cfg["numerics.t_end"] - 1e-9


def run_resolved(config: str, key: str, root: Path, t_end: float, checks: Checks,
                 extra: list[str] = (), *, reuse: bool = False,
                 note: str = "a numerical failure keeps its outputs") -> tuple[dict | None, float]:
    """A run of ``config`` (in demos/configs) to ``t_end`` in ``root/key``, on COMM_WORLD with
    progress, ``extra`` as ``--set`` overrides; a numerical failure is reported and recorded
    as the failed check "reaches t_end" (its outputs are kept). With ``reuse`` a completed run
    of the same config is read back instead (:func:`completed`). Returns the diagnostics
    columns (rank 0; None elsewhere) and the wall time (nan when reused)."""
    from mpi4py import MPI

    from feseg.io.output import read_csv
    from feseg.run import SimulationError

    rank0 = MPI.COMM_WORLD.rank == 0
    cfg = load_config(CONFIGS / config, [f"numerics.t_end={t_end}",
                                         "output.progress_every_s=30", *extra])
    if reuse and completed(root / key, cfg):
        say(f"{key}: reusing the completed run in {root / key} (--fresh reruns it)")
        return (read_csv(root / key / "diagnostics.csv") if rank0 else None), math.nan
    tic = time.perf_counter()
    try:
        res = simulate(cfg, root / key, progress=True, prefix=f"demo_{key}_")
        say(f"{key}: t = {res.t:g} in {time.perf_counter() - tic:.0f} s ({res.stats.steps} "
            f"steps, {res.stats.newton_its} Newton iterations, on {MPI.COMM_WORLD.size} "
            "rank(s))")
    except SimulationError as e:  # recorded as a failed check below; its outputs are kept
        say(f"{key}: numerical failure: {e}")
    wall = time.perf_counter() - tic
    cols = read_csv(root / key / "diagnostics.csv") if rank0 else None
    if rank0:
        checks.check(f"{key}: reaches t_end = {t_end:g}", float(cols["t"][-1]), t_end - 1e-6,
                     math.inf, note)
    return cols, wall


def exact_steady_ycom(cfg: Config, n: int = 20001) -> dict[str, float]:
    """y_com of every species in the exact zero-flux steady state (uniform phi(I_theta)).

    h = h_min phi_max / phi, the dilated height of the steady uniform flow.
    """
    rh, seg = cfg.sections["rheology"], cfg.sections["segregation"]
    I = analytic.steady_inertial_number(cfg.theta, rh["mu_s"], rh["mu_m"], rh["I0"],
                                        rh["anisotropy"], rh["a_constant"])
    phi = rh["phi_max"] - rh["beta"] * I
    h = cfg["chute.h_min"] * rh["phi_max"] / phi
    y = np.linspace(0.0, h, n)
    comp = np.asarray(cfg["mixture.composition"])
    ratios = np.asarray(cfg["mixture.density_ratios"])
    f = analytic.steady_segregation(y, h, comp, ratios, seg["c"], seg["b"], phi, cfg.theta)
    yc = analytic.centre_of_mass(y, f)
    return {name: float(v) for name, v in zip(cfg.names, np.atleast_1d(yc), strict=True)}


# ----------------------------------------------------------------------------- figures
def spacetime(case: Case, name: str):
    """(t, h, xi, f_name) of the run's /spacetime record (f: n_t x n_y)."""
    import h5py

    with h5py.File(case.outdir / "profiles.h5", "r") as fh:
        st = fh["spacetime"]
        return st["t"][()], st["h"][()], st["xi"][()], st[f"f_{name}"][()]


def case_figure(case: Case, path: Path, paper_marks: list[tuple] = (),
                maps: list[str] | None = None) -> Path:
    """(a) f(y, t) maps (the lightest species by default), then y_com(t) and v_avg(t).

    As in the paper's colour maps, y is the height (y = xi h(t)); white is above the surface.
    ``paper_marks``: (panel, t, value, label) markers of what the paper reports, panel "ycom"
    or "v"; drawn as black diamonds. Steady values (t = T_STEADY) are drawn as short dotted
    lines at the right edge of the y_com panel and the exact steady state as crosses. The
    legends sit below their panels, where they cannot cover a curve. Labels, colour map and
    map drawing are those of ``feseg plot`` (:mod:`feseg.io.plotting`).
    """
    plt = pyplot()
    maps = maps or [case.by_density()[0]]
    n_pan = len(maps) + 2
    fig, axes = plt.subplots(1, n_pan, figsize=(4.35 * n_pan, 4.6), layout="constrained")
    letters = "abcdefgh"
    for k, name in enumerate(maps):
        t, h, xi, f = spacetime(case, name)
        ax = axes[k]
        mesh = spacetime_map(ax, t, h, xi, f)
        ax.set_ylim(0, 1.02 * float(h.max()))
        ax.set_xlabel(T_LABEL)
        ax.set_ylabel(Y_LABEL)
        fig.colorbar(mesh, ax=ax, label=concentration_label(name, case.names), pad=0.01)
        ax.set_title(f"({letters[k]}) concentration of {name}", fontsize="medium")
    ax_y, ax_v = axes[len(maps)], axes[len(maps) + 1]
    ax = ax_y
    colours = {n: f"C{i}" for i, n in enumerate(case.by_density())}
    tmax = float(case.t[-1])
    for n in case.by_density():
        ax.plot(case.t, case.cols[f"ycom_{n}"], color=colours[n], label=n)
        if case.steady:
            ys = case.steady[f"ycom_{n}"]
            ax.plot([0.93 * tmax, tmax], [ys, ys], color=colours[n], ls=":", lw=2)
        if n in case.exact:
            ax.plot([tmax], [case.exact[n]], "x", color=colours[n], ms=7)
    if case.steady:
        ax.plot([], [], "k:", lw=2, label=f"steady (t = {T_STEADY:g})")
    if case.exact:
        ax.plot([], [], "kx", label="exact steady")
    ax.plot(case.t, case.cols["h"], color="0.6", lw=0.8, ls="--", label="h")
    ax.set_ylim(0, 1.05 * float(case.cols["h"].max()))
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(YCOM_LABEL)
    ax.set_title(f"({letters[len(maps)]}) centres of mass", fontsize="medium")
    ax = ax_v
    ax.plot(case.t, case.cols["v_avg"], color="C0", label=r"$v_{\mathrm{avg}}$")
    tp, vp, interior = case.peak()
    ax.plot([tp], [vp], "o", color="C3", ms=5,
            label=f"{'peak' if interior else 'max'} {vp:.3g} at t = {tp:g}")
    if case.steady:
        vs = case.steady["v_avg"]
        ax.plot([0.93 * tmax, tmax], [vs, vs], "k:", lw=2, label=f"steady {vs:.3g}")
    ax.set_ylim(0, 1.1 * float(np.nanmax(case.cols["v_avg"])))
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(V_AVG_LABEL)
    ax.set_title(f"({letters[len(maps) + 1]}) depth-averaged velocity", fontsize="medium")
    for panel, tm, val, label in paper_marks:
        a = ax_y if panel == "ycom" else ax_v
        a.plot([tm], [val], "D", mfc="none", mec="k", ms=7)
        a.annotate(label, (tm, val), xytext=(4, 4), textcoords="offset points",
                   fontsize="small")
    for a in {ax_y if m[0] == "ycom" else ax_v for m in paper_marks}:
        a.plot([], [], "D", mfc="none", mec="k", label="paper (text)")
    for a in (ax_y, ax_v):
        a.grid(alpha=0.3)
        a.set_xlim(0, tmax)
        legend_below(a)
    fig.suptitle(case.title, fontsize="medium")
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def legend_below(ax, ncol: int = 3):
    """The legend of ``ax`` under its x label, in ``ncol`` columns (constrained layout makes
    room for it): outside the axes, so that it never covers a curve."""
    return ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.2),
                     ncol=ncol, frameon=False, borderaxespad=0.0)


# ----------------------------------------------------------------------------- checks
@dataclass
class Check:
    name: str
    value: float
    lo: float
    hi: float
    source: str
    ok: bool
    skipped: bool = False


class Checks:
    """Named range checks ``lo <= value <= hi``, recorded, written to JSON, then asserted."""

    def __init__(self, demo: str):
        self.demo = demo
        self.items: list[Check] = []
        self.cases: dict[str, dict] = {}
        self.extra: dict[str, object] = {}
        self.tic = time.perf_counter()

    def check(self, name: str, value: float, lo: float = -math.inf, hi: float = math.inf,
              source: str = "", full: bool = False) -> bool:
        """Record ``lo <= value <= hi``. ``full``: needs the paper-length run (skipped, and
        recorded as skipped, under CI / FESEG_FAST)."""
        if full and FAST:
            self.items.append(Check(name, float("nan"), float(lo), float(hi), source, True,
                                    skipped=True))
            print(f"  [skip] {name} (needs the full run)", flush=True)
            return True
        ok = bool(lo <= value <= hi)  # False for NaN
        self.items.append(Check(name, float(value), float(lo), float(hi), source, ok))
        print(f"  [{'ok' if ok else 'FAIL'}] {name}: {value:.6g} in [{lo:.6g}, {hi:.6g}]"
              + (f"  ({source})" if source else ""), flush=True)
        return ok

    def compare(self, name: str, value: float, lo: float, hi: float, source: str = "",
                full: bool = False) -> bool:
        """Record whether ``value`` lands in an *observed* window [lo, hi] (e.g. the DEM's),
        printed as [in]/[out] and written to the summary, but not asserted: a model that
        disagrees with an experiment is a result, not a failure of the demo."""
        if full and FAST:
            print(f"  [skip] {name} (needs the full run)", flush=True)
            return True
        inside = bool(lo <= value <= hi)
        self.extra.setdefault("comparisons", []).append(
            {"name": name, "value": float(value), "lo": float(lo), "hi": float(hi),
             "inside": inside, "source": source})
        print(f"  [{'in' if inside else 'out'}] {name}: {value:.6g} against [{lo:.6g}, "
              f"{hi:.6g}]" + (f"  ({source})" if source else ""), flush=True)
        return inside

    def steady_matches_exact(self, case: Case) -> bool:
        """|y_com(T_STEADY) - y_com(exact)| <= STEADY_RTOL h for every species of ``case``."""
        tol = STEADY_RTOL * case.steady["h"]
        ok = True
        for n in case.names:
            ex = case.exact[n]
            ok &= self.check(f"{case.key}: steady y_com({n}) = exact {ex:.3f}",
                             case.steady[f"ycom_{n}"], ex - tol, ex + tol,
                             f"exact zero-flux steady state, tolerance {STEADY_RTOL:g} h")
        return ok

    def add_case(self, case: Case, paper: str = "", figure: str = "", verdict: str = "",
                 in_paper: bool = True) -> None:
        """Record a case's numbers with the paper's statement, its figure and our verdict
        (``in_paper=False``: a sensitivity run, not a case of the paper)."""
        self.cases[case.key] = {**case.metrics(), "paper": paper, "figure": figure,
                                "verdict": verdict, "in_paper": in_paper}

    def write(self, root: Path) -> Path:
        """Write ``summary_<demo>.json``: cases, extra numbers, checks (with per-case tallies)."""
        path = root / f"summary_{self.demo}.json"
        for key, rec in self.cases.items():
            mine = [c for c in self.items if c.name.startswith(f"{key}:")]
            rec["checks"] = {"ok": sum(c.ok and not c.skipped for c in mine),
                             "failed": sum(not c.ok for c in mine),
                             "skipped": sum(c.skipped for c in mine)}
        data = {"demo": self.demo, "fast": FAST, "wall_s": time.perf_counter() - self.tic,
                "cases": self.cases, "extra": self.extra,
                "checks": [vars(c) for c in self.items]}
        path.write_text(json.dumps(data, indent=1, default=_jsonable))
        return path

    def assert_all(self) -> None:
        failed = [c for c in self.items if not c.ok]
        assert not failed, "failed checks:\n" + "\n".join(
            f"  {c.name}: {c.value:.6g} not in [{c.lo:.6g}, {c.hi:.6g}] ({c.source})"
            for c in failed)
        n_skip = sum(c.skipped for c in self.items)
        print(f"{self.demo}: all {len(self.items) - n_skip} checks passed"
              + (f", {n_skip} skipped (shortened run)" if n_skip else "") + " "
              f"({time.perf_counter() - self.tic:.1f} s)")


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(type(x))
