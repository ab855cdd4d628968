"""Command line: ``feseg run CONFIG.toml [--set section.key=value ...] [--out DIR] [--resume]``,
``feseg plot DIR``, ``feseg profile DIR --time T --csv F`` and
``feseg stability CONFIG.toml --times T1,T2,... [--kx KX1,KX2,...]``.

User errors (bad config, unreadable files) print one line naming the key and exit with
status 2, without a traceback; numerical failures exit with status 3 and keep the outputs.
"""

from __future__ import annotations

import argparse
import gc
import logging
import sys
import time
from pathlib import Path

from mpi4py import MPI

from feseg.params import ConfigError, load_config


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="feseg", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"feseg {_version()}")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a chute case from a TOML config")
    r.add_argument("config", type=Path)
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="override a config key (repeatable)")
    r.add_argument("--out", type=Path, default=None, help="output folder (default out/<config>)")
    r.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.h5")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.add_argument("--plot", action="store_true", help="make the plots at the end")
    r.add_argument("-v", "--verbose", action="store_true",
                   help="log rejected steps even with --quiet")
    pl = sub.add_parser("plot", help="make PNG figures from a run folder")
    pl.add_argument("outdir", type=Path)
    ex = sub.add_parser("profile", help="write a run's (width-averaged) profile at time T as "
                        "a CSV y,f_1..f_N, the initial state of another run (the hand-off)")
    ex.add_argument("outdir", type=Path)
    ex.add_argument("--time", type=float, required=True, help="a profile time of the run")
    ex.add_argument("--average", action="store_true",
                    help="the 20-snapshot average instead of the raw profile")
    ex.add_argument("--csv", type=Path, required=True, help="the CSV file to write")
    st = sub.add_parser("stability", help="linear stability of the column's states to "
                        "cross-slope (and oblique) modes: growth rate against wavelength")
    st.add_argument("config", type=Path)
    st.add_argument("--times", required=True, help="base times, e.g. 50,100,150")
    st.add_argument("--wavelengths", default="5:100:40",
                    help="LO:HI:N (log-spaced) or a comma list, in d (default 5:100:40)")
    st.add_argument("--kx", default="0",
                    help="downslope wavenumbers k_x >= 0 (1/d), a comma list, e.g. 0,0.1,0.3 "
                    "(default 0: cross-slope modes; else oblique modes e^{i(k_x x + k_z z)})")
    st.add_argument("--target", type=float, default=0.5,
                    help="an upper bound of the growth rates (the eigen-solver's shift)")
    st.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="SECTION.KEY=VALUE", help="override a config key (repeatable)")
    st.add_argument("--out", type=Path, default=None,
                    help="output folder (default out/<config>_stability)")
    mp = sub.add_parser("map", help="a regime map: the column (and the verdict 'needs the "
                        "cross-section?') at every point of a grid of config values")
    mp.add_argument("config", type=Path)
    mp.add_argument("--vary", action="append", default=[], metavar="KEY=LO:HI:N|KEY=a,b,c",
                    help="a varied key (repeatable): N values from LO to HI, or a list; "
                    "density_ratio is the heaviest species' ratio")
    mp.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="SECTION.KEY=VALUE", help="override a config key (repeatable)")
    mp.add_argument("--stability-times", default="auto",
                    help="base times of the linear stability, e.g. 50,200 (default auto: "
                    "25, 50, 100, ... and the end of the column's unstable period)")
    mp.add_argument("--no-stability", action="store_true",
                    help="the 1D columns only (the verdict columns are left out)")
    mp.add_argument("--keep-runs", action="store_true",
                    help="keep each point's run folder in DIR/runs/point_<i>")
    mp.add_argument("--no-plots", action="store_true", help="no figures")
    mp.add_argument("--out", type=Path, default=None, help="output folder (default "
                    "out/<config>_map)")
    mp.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def _version() -> str:
    """feseg's version with DOLFINx's (read without importing dolfinx)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        dolfinx_v = version("dolfinx-solver-real")
    except PackageNotFoundError:
        dolfinx_v = "?"
    try:
        return f"{version('feseg')} (dolfinx-solver-real {dolfinx_v})"
    except PackageNotFoundError:
        return "unknown"


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line 'feseg: warning: ...' (rank 0 issues them)."""
    print(f"feseg: warning: {message}", file=sys.stderr, flush=True)


def entry() -> None:
    """The ``feseg`` console script and ``python -m feseg.cli``: :func:`main` in a process of
    its own, after freezing the imports' long-lived objects so that no garbage collection walks
    them again (feseg/__init__.py; a library caller's objects are never frozen; the ~150
    unreachable objects the imports leave are kept rather than paying a full collection)."""
    gc.freeze()
    sys.exit(main())


def main(argv: list[str] | None = None) -> int:
    """The command line (also callable in-process, e.g. from the tests)."""
    args = _parser().parse_args(argv)
    comm = MPI.COMM_WORLD
    # rejected steps are logged at INFO: shown by default, hidden by --quiet
    quiet = getattr(args, "quiet", False) and not getattr(args, "verbose", False)
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO,
                        format="feseg: %(message)s")
    try:
        if args.cmd == "run":
            return _run(args, comm)
        if args.cmd == "profile":
            return _profile(args)
        if args.cmd == "stability":
            return _stability(args)
        if args.cmd == "map":
            return _map(args, comm)
        return _plot(args.outdir)
    except ConfigError as e:
        if comm.rank == 0:
            print(f"feseg: config error: {e}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace, comm: MPI.Comm) -> int:
    import warnings

    from feseg.run import Interrupted, OutputError, SimulationError, simulate

    warnings.showwarning = _show_warning
    cfg = load_config(args.config, args.overrides)
    out = args.out or Path("out") / args.config.stem
    try:
        if cfg["handoff.to_column"]:
            return _hybrid(cfg, out, args, comm)
        res = simulate(cfg, out, comm=comm, resume=args.resume, progress=not args.quiet)
    except Interrupted as e:
        if comm.rank == 0:
            print(f"feseg: {e}\nfeseg: outputs written so far are in {out}", file=sys.stderr)
        return 130
    except OutputError as e:
        if comm.rank == 0:
            print(f"feseg: output error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        if comm.rank == 0:
            print(f"feseg: numerical failure: {e}\nfeseg: outputs written so far are in {out}",
                  file=sys.stderr)
        return 3
    if comm.rank == 0:
        s = res.stats
        final = res.rows[-1] if res.rows else {}
        ycom = "  ".join(f"ycom_{n} = {final.get(f'ycom_{n}', float('nan')):.3f}"
                         for n in cfg.names)
        print(f"feseg: t = {res.t:g} in {s.steps} steps ({s.rejected} rejected), "
              f"{s.newton_its} Newton its; setup+JIT {s.setup_s:.2f} s, solve {s.solve_s:.2f} s, "
              f"output {s.output_s:.2f} s\nfeseg: {ycom}  v_avg = {final.get('v_avg', 0):.3f}"
              f"\nfeseg: outputs in {out}")
    if args.plot and comm.rank == 0:
        _plot(out)
    return 0


def _hybrid(cfg, out: Path, args: argparse.Namespace, comm: MPI.Comm) -> int:
    """The cross-section, then the column (``handoff.to_column``, :mod:`feseg.handoff`)."""
    from feseg.handoff import simulate_hybrid

    if args.resume:
        raise ConfigError("--resume", "a hybrid run (handoff.to_column = true) cannot be "
                          "resumed yet: resume its parts (DIR, DIR/column) as plain runs")
    res = simulate_hybrid(cfg, out, comm=comm, progress=not args.quiet)
    if comm.rank == 0:
        last = res.column if res.column is not None else res.section
        final = last.rows[-1] if last.rows else {}
        ycom = "  ".join(f"ycom_{n} = {final.get(f'ycom_{n}', float('nan')):.3f}"
                         for n in cfg.names)
        when = (f"hand-off to the column at t = {res.t_switch:.6g}" if res.t_switch is not None
                else "no hand-off (the criterion never held)")
        print(f"feseg: t = {last.t:g}; {when}\nfeseg: {ycom}\nfeseg: outputs in {out} "
              f"(the column's in {out / 'column'}; both in {out / 'hybrid.csv'})")
    if args.plot and comm.rank == 0:
        _plot(out)
    return 0


def _plot(outdir: Path) -> int:
    if MPI.COMM_WORLD.rank != 0:
        return 0
    if not outdir.is_dir():
        raise ConfigError("outdir", f"no such folder: {outdir}")
    if not (outdir / "diagnostics.csv").exists():
        raise ConfigError("outdir", f"{outdir} holds no diagnostics.csv (is it a feseg run "
                          "folder? `feseg run CONFIG --out DIR` makes one)")
    from feseg.io.plotting import plot_run

    for p in plot_run(outdir):
        print(f"feseg: wrote {p}")
    return 0


def _stability(args: argparse.Namespace) -> int:
    """``feseg stability``: sigma(k_x, lambda) at each base time; CSV and PNG (rank 0: the 1D
    problems are small and serial)."""
    if MPI.COMM_WORLD.rank != 0:
        return 0
    import numpy as np

    from feseg.analysis.stability_scan import parse_kx, parse_wavelengths, scan, write

    cfg = load_config(args.config, args.overrides)
    logging.getLogger().setLevel(logging.WARNING)  # the base runs' rejected steps
    try:
        times = [float(v) for v in args.times.split(",")]
        lams = parse_wavelengths(args.wavelengths)
        kx = parse_kx(args.kx)
    except ValueError as e:
        raise ConfigError("--times/--wavelengths/--kx", f"not numbers: {e}") from e
    if not times or min(times) <= 0 or max(times) > 1e7:
        raise ConfigError("--times", f"base times must be in (0, 1e7] (got {args.times})")
    if lams.size == 0 or lams.min() <= 0:
        raise ConfigError("--wavelengths", f"must be > 0 (got {args.wavelengths})")
    if not np.all(np.isfinite(kx)) or kx.min() < 0:
        raise ConfigError("--kx", f"must be finite and >= 0 (got {args.kx}; k_x < 0 is the "
                          "mirror image of |k_x|)")
    if args.target <= 0:
        raise ConfigError("--target", f"must be > 0 (got {args.target})")
    out = args.out or Path("out") / f"{args.config.stem}_stability"
    res = scan(cfg, times, lams, out, target=args.target, kx=kx)
    write(res, out)
    print(f"feseg: wrote {out / 'dispersion.csv'}, {out / 'most_unstable.csv'}, "
          f"{out / 'dispersion.png'} (the 1D base run in {out / 'base'})")
    return 0


def _map(args: argparse.Namespace, comm: MPI.Comm) -> int:
    """``feseg map``: the grid's rows in DIR/map.csv (resumable) and its figures."""
    from feseg.analysis.regime_map import map_base, parse_vary, run_map

    if not args.vary:
        raise ConfigError("--vary", "give at least one varied key, e.g. --vary "
                          "density_ratio=1.25:4:8")
    base = map_base(args.config, args.overrides)
    varies = [parse_vary(v) for v in args.vary]
    times = None
    if args.stability_times != "auto":
        try:
            times = [float(v) for v in args.stability_times.split(",")]
        except ValueError as e:
            raise ConfigError("--stability-times", f"not numbers: {args.stability_times!r} "
                              "(e.g. 50,200 or auto)") from e
        if not times or min(times) <= 0:
            raise ConfigError("--stability-times", f"must be > 0 (got {args.stability_times})")
    out = args.out or Path("out") / f"{args.config.stem}_map"
    tic = time.perf_counter()
    rows = run_map(base, varies, out, comm, stability=not args.no_stability, base_times=times,
                   keep_runs=args.keep_runs, progress=not args.quiet)
    if comm.rank == 0:
        bad = sum(r["status"] != "ok" for r in rows)
        print(f"feseg: {len(rows)} points in {out / 'map.csv'} ({bad} failed), "
              f"{time.perf_counter() - tic:.1f} s")
        if not args.no_plots:
            from feseg.io.map_plots import base_values, plot_map

            for p in plot_map(out / "map.csv", [v.key for v in varies],
                              base_values(base.cfg)):
                print(f"feseg: wrote {p}")
    return 0


def _profile(args: argparse.Namespace) -> int:
    """Write the profile of ``args.outdir`` at ``args.time`` as a CSV (rank 0)."""
    if MPI.COMM_WORLD.rank != 0:
        return 0
    from feseg.io.output import export_profile

    path = export_profile(args.outdir, args.time, args.csv, "avg" if args.average else "raw")
    print(f"feseg: wrote {path} (use it as mixture.initial, with numerics.t_start = "
          f"{args.time:g})")
    return 0


if __name__ == "__main__":
    entry()
