"""MPI hygiene in one place: rank-0 work whose failure is raised on every rank.

Files are written by rank 0 only. If such a write fails (disk full, permissions, a folder where
a file should be), the other ranks would otherwise wait forever in the next collective; so every
rank-0 file operation goes through :func:`on_root`, which broadcasts the error and raises it on
all ranks together.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mpi4py import MPI


class SimulationError(RuntimeError):
    """A numerical or output failure the run could not recover from (t and dt in the message)."""


class OutputError(SimulationError):
    """A file operation on rank 0 failed (raised on every rank)."""


def on_root(comm: MPI.Comm, fn: Callable[[], Any],
            error: Callable[[str], Exception] | None = None) -> Any:
    """Run ``fn()`` on rank 0 and raise its error on every rank; returns fn's value on rank 0.

    ``error(msg)`` builds the exception raised everywhere (default: :class:`OutputError`
    "writing output failed on rank 0: ..."). Collective.
    """
    err, value = None, None
    if comm.rank == 0:
        try:
            value = fn()
        except Exception as e:  # re-raised on all ranks below
            err = f"{type(e).__name__}: {e}" if error is None else _plain(e)
    err = comm.bcast(err, root=0)
    if err is not None:
        if error is not None:
            raise error(err)
        raise OutputError(f"writing output failed on rank 0: {err}")
    return value


def _plain(e: Exception) -> str:
    """An OSError as 'strerror: filename', anything else as its text."""
    if isinstance(e, OSError) and e.strerror:
        return f"{e.strerror}: {e.filename}" if e.filename else e.strerror
    return str(e)
