"""Small helpers shared by the tests."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

from mpi4py import MPI

from feseg.params import load_config
from feseg.run import simulate

CONFIGS = Path(__file__).resolve().parents[1] / "demos" / "configs"


def shipped(name: str) -> dict:
    """The shipped config ``demos/configs/<name>.toml`` as a dict: the paper's cases in one
    place."""
    return tomllib.loads((CONFIGS / f"{name}.toml").read_text())


#: the paper's main mixture (names, density ratios 1 : 2, 50/50), from its shipped config
BINARY = shipped("binary_r2_25deg_mixed")["mixture"]


def run(base: dict, comm: MPI.Comm = MPI.COMM_WORLD, outdir=None, prefix: str = "t_", **over):
    """Run ``base`` with dotted overrides ``section__key=value``; returns the Result.

    On COMM_WORLD by default, as DOLFINx's own tests: a test marked ``mpi`` then runs the model
    in parallel under ``mpiexec -n 2``. Under MPI, ``outdir`` must be the same folder on every
    rank (the ``outdir`` fixture) and ``prefix`` the same string (no rank or id in it).
    """
    cfg = copy.deepcopy(base)
    for k, v in over.items():
        sec, key = k.split("__", 1)
        cfg.setdefault(sec, {})[key] = v
    return simulate(load_config(cfg), outdir, comm=comm, progress=False, prefix=prefix)


def column(rows: list[dict], key: str):
    """One diagnostics column as a list."""
    return [r[key] for r in rows]


def on_root(comm: MPI.Comm, check) -> None:
    """Run ``check()`` (assertions on rank 0's files) on rank 0 and fail on every rank if it
    fails there: a failure on one rank alone would leave the others waiting in the next
    collective call (the teardown barrier) and hang the MPI pass."""
    err = None
    if comm.rank == 0:
        try:
            check()
        except Exception as e:  # re-raised on every rank
            import traceback

            err = "".join(traceback.format_exception(e))
    err = comm.bcast(err, root=0)
    if err is not None:
        raise AssertionError(f"on rank 0:\n{err}")


def interpolate_sub(model, sub: int, expr) -> None:
    """Set sub-space ``sub`` of ``model.w`` to the interpolant of the UFL expression ``expr``
    (a manufactured solution's start)."""
    import numpy as np
    from dolfinx import fem

    V, idx = model.W.sub(sub).collapse()
    f = fem.Function(V)
    f.interpolate(fem.Expression(expr, V.element.interpolation_points))
    model.w.x.array[np.asarray(idx)] = f.x.array
