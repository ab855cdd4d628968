"""Where the solve time of the main 1D case goes: assembly, LU, Python, outputs.

    python -m benchmarks.profile_main [--cells 100 800] [--degree 2] [--tol 1e-3] [--pyinstrument]
    python -m benchmarks.profile_main --cells 50 --tol 1e-2 --lu mumps   # an experiment, below

Runs the main case to t = 6000 once to warm the JIT cache, then again under cProfile, and
splits the wall time of :func:`feseg.run.simulate` into

* assembly: the SNES residual and Jacobian callbacks (dolfinx ``assemble_residual`` /
  ``assemble_jacobian``: kernels, scatter, lifting, boundary conditions);
* PETSc: ``SNES.solve`` itself minus those callbacks (LU factorisation and solve, line
  search, norms);
* outputs: diagnostics rows and profiles at ``output.every`` (``emit``);
* Python time-stepping overhead: everything else (predictor, BDF weights, error norm, bounds
  check, mesh rescaling, set-up of each step).

``--pyinstrument`` also prints pyinstrument's call tree (pyinstrument must be installed).
``--outputs`` instead runs the demo case as ``feseg run`` does (default outputs, an output folder)
and splits the CPU time of its outputs (diagnostics rows, profile sets, XDMF frames, flushes,
checkpoints, the interpolating polynomial) by timing those functions (thread CPU seconds, a
timer around each call: ~1 us per call of overhead, no profiler).
``--lu mumps`` replaces feseg's choice of direct solver (PETSc's own LU in serial) by another
factorisation package, through a :class:`~feseg.models.column.ChuteModel` subclass passed as
``model_class`` (it sets the LU package of the SNES's PC after set-up): an experiment for the
serial case, where MUMPS' per-factorisation overhead dominates these small banded systems.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

from benchmarks.work_precision import MAIN_CASE, feseg_overrides
from feseg.models.column import ChuteModel
from feseg.params import load_config
from feseg.run import simulate


def model_with_lu(package: str | None) -> type | None:
    """A ChuteModel subclass whose LU uses ``package`` (None: feseg's choice)."""
    if not package:
        return None

    class LUModel(ChuteModel):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.snes.getKSP().getPC().setFactorSolverType(package)

    return LUModel


def _cum(stats: pstats.Stats, match) -> float:
    """Summed cumulative time of the functions matching ``match(file, name)``."""
    total = 0.0
    for (file, _line, name), (_cc, _nc, _tt, ct, _callers) in stats.stats.items():
        if match(file, name):
            total += ct
    return total


def _tot(stats: pstats.Stats, match) -> float:
    total = 0.0
    for (file, _line, name), (_cc, _nc, tt, _ct, _callers) in stats.stats.items():
        if match(file, name):
            total += tt
    return total


def profile(cells: int, degree: int, tol: float, every: float = 10.0,
            lu: str | None = None) -> dict:
    """Profile one run (after a warm-up run); returns the time split in seconds."""
    p = {"cells": cells, "degree": degree, "integrator": "bdf2", "adaptive": True, "tol": tol}
    over = [o for o in feseg_overrides(p) if not o.startswith("output.every")]
    cfg = load_config(MAIN_CASE, [*over, f"output.every={every}"])
    mc = model_with_lu(lu)
    simulate(cfg, None, comm=MPI.COMM_SELF, progress=False, prefix="prof_warm_", model_class=mc)
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    res = simulate(cfg, None, comm=MPI.COMM_SELF, progress=False, prefix="prof_run_",
                   model_class=mc)
    prof.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(prof, stream=io.StringIO())
    asm = _cum(st, lambda f, n: f.endswith("fem/petsc.py") and n in ("assemble_residual",
                                                                      "assemble_jacobian"))
    snes = _cum(st, lambda f, n: "SNES" in n and "solve" in n) or _cum(
        st, lambda f, n: n == "solve" and "petsc" in f.lower())
    if snes == 0.0:  # cProfile names builtins "<method 'solve' of 'petsc4py.PETSc.SNES' ...>"
        snes = _cum(st, lambda f, n: "petsc4py.PETSc.SNES" in n and "solve" in n)
    emit = _cum(st, lambda f, n: f.endswith("feseg/stepping/recorder.py") and n == "emit")
    s = res.stats
    out = {"cells": cells, "degree": degree, "tol": tol, "wall_s": wall, "setup_s": s.setup_s,
           "solve_s": s.solve_s, "output_s": s.output_s, "steps": s.steps,
           "newton_its": s.newton_its, "assembly_s": asm, "petsc_s": max(snes - asm, 0.0),
           "emit_s": emit}
    out["python_s"] = max(s.solve_s - out["assembly_s"] - out["petsc_s"], 0.0)
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
    out["top"] = buf.getvalue()
    return out


#: the output parts of ``--outputs``: (label, module, class or None, function)
OUTPUT_PARTS = [
    ("diagnostics rows", "feseg.stepping.recorder", "Recorder", "_diag_row"),
    ("  of which ChuteModel.scalars", "feseg.models.column", "ChuteModel", "scalars"),
    ("  ChuteModel.profiles (f rows and profile sets)", "feseg.models.column", "ChuteModel",
     "profiles"),
    ("  of which density_inversion", "feseg.stepping.recorder", None, "density_inversion"),
    ("  of which DiagnosticsCSV.write", "feseg.io.output", "DiagnosticsCSV", "write"),
    ("raw and averaged profiles", "feseg.stepping.recorder", "Recorder", "_profile"),
    ("XDMF frames (queue)", "feseg.stepping.recorder", "Recorder", "_queue_frame"),
    ("flushes at checkpoints", "feseg.stepping.recorder", "Recorder", "flush"),
    ("  of which fields.h5/.xdmf", "feseg.io.output", "FieldsXDMF", "flush"),
    ("checkpoint writes", "feseg.stepping.checkpoint", None, "write"),
    ("interpolating polynomial (outputs and predictor)", "feseg.stepping.stepper", "History",
     "polynomial"),
    ("close (last flush)", "feseg.stepping.recorder", "Recorder", "close"),
]


def output_parts(config: str) -> list[tuple[str, int, float]]:
    """Run ``config`` with its outputs into a temporary folder (after a warm-up run) and
    return (label, calls, thread CPU seconds) of each part of :data:`OUTPUT_PARTS`, then
    feseg's own split (set-up, solve, outputs: wall seconds of run_summary.json)."""
    import functools
    import importlib
    import tempfile

    from feseg.params import load_config as load

    cfg = load(config)
    with tempfile.TemporaryDirectory() as tmp:
        simulate(cfg, f"{tmp}/warm", comm=MPI.COMM_SELF, progress=False)
        acc = {label: [0, 0.0] for label, *_ in OUTPUT_PARTS}
        undo = []
        for label, mod, cls, fn in OUTPUT_PARTS:
            owner = importlib.import_module(mod)
            owner = getattr(owner, cls) if cls else owner
            orig = getattr(owner, fn)

            def timed(*a, _f=orig, _e=acc[label], **k):
                t = time.thread_time()
                try:
                    return _f(*a, **k)
                finally:
                    _e[0] += 1
                    _e[1] += time.thread_time() - t

            setattr(owner, fn, functools.wraps(orig)(timed))
            undo.append((owner, fn, orig))
        try:
            res = simulate(cfg, f"{tmp}/run", comm=MPI.COMM_SELF, progress=False)
        finally:
            for owner, fn, orig in undo:
                setattr(owner, fn, orig)
    s = res.stats
    rows = [(label, n, t) for label, (n, t) in acc.items()]
    return [*rows, ("feseg: set-up + JIT (wall)", 1, s.setup_s),
            ("feseg: solve (wall)", 1, s.solve_s), ("feseg: outputs (wall)", 1, s.output_s)]


def main() -> None:
    """CLI (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[100, 800])
    ap.add_argument("--degree", type=int, default=2)
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--pyinstrument", action="store_true")
    ap.add_argument("--top", action="store_true", help="print cProfile's top functions")
    ap.add_argument("--lu", default=None, help="LU package instead of feseg's (e.g. mumps)")
    ap.add_argument("--outputs", nargs="?", const="demos/configs/binary_r2_25deg_mixed.toml",
                    default=None, metavar="CONFIG",
                    help="split the output time of CONFIG run with its outputs (default: the "
                    "demo case)")
    args = ap.parse_args()
    if args.outputs:
        print("| part | calls | CPU (ms) | per call (us) |\n|---|---|---|---|")
        for label, n, t in output_parts(args.outputs):
            print(f"| {label} | {n} | {1e3 * t:.1f} | {1e6 * t / max(n, 1):.1f} |")
        return
    print("| cells | steps | Newton | solve (s) | assembly | PETSc (LU) | Python | "
          "outputs (s, not in solve) | per Newton it (ms) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for cells in args.cells:
        r = profile(cells, args.degree, args.tol, lu=args.lu)
        sv = r["solve_s"]
        print(f"| {cells} | {r['steps']} | {r['newton_its']} | {sv:.3f} | "
              f"{r['assembly_s']:.3f} ({100 * r['assembly_s'] / sv:.0f} %) | "
              f"{r['petsc_s']:.3f} ({100 * r['petsc_s'] / sv:.0f} %) | "
              f"{r['python_s']:.3f} ({100 * r['python_s'] / sv:.0f} %) | "
              f"{r['output_s']:.3f} | {1e3 * sv / r['newton_its']:.2f} |", flush=True)
        if args.top:
            print(r["top"])
    if args.pyinstrument:
        from pyinstrument import Profiler

        p = {"cells": args.cells[0], "degree": args.degree, "integrator": "bdf2",
             "adaptive": True, "tol": args.tol}
        cfg = load_config(MAIN_CASE, feseg_overrides(p))
        prof = Profiler(interval=0.0005)
        prof.start()
        simulate(cfg, None, comm=MPI.COMM_SELF, progress=False, prefix="prof_pyi_",
                 model_class=model_with_lu(args.lu))
        prof.stop()
        print(prof.output_text(unicode=False, color=False, show_all=False))


if __name__ == "__main__":
    main()
