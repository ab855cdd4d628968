"""Small helpers shared by the tests."""

from __future__ import annotations

import copy

from mpi4py import MPI

from feseg.params import load_config
from feseg.run import simulate


def run(base: dict, comm: MPI.Comm = MPI.COMM_SELF, outdir=None, prefix: str = "t_", **over):
    """Run ``base`` with dotted overrides ``section__key=value``; returns the Result."""
    cfg = copy.deepcopy(base)
    for k, v in over.items():
        sec, key = k.split("__", 1)
        cfg.setdefault(sec, {})[key] = v
    return simulate(load_config(cfg), outdir, comm=comm, progress=False, prefix=prefix)


def column(rows: list[dict], key: str):
    """One diagnostics column as a list."""
    return [r[key] for r in rows]
