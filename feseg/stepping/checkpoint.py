"""Checkpoints: the stepper's history, counters and resolved configuration, in one HDF5 file.

The state arrays are stored cell by cell in the mesh's *original* (input) cell order: row c of
``state_j`` holds the dof values of input cell c in the reference cell's dof order (block size
expanded). That layout does not depend on the partition, so a checkpoint written by any number
of ranks resumes on any other (each rank reads the rows of its own cells).

The resolved configuration is stored as TOML. ``--resume`` continues the *same* run: any
difference from the stored configuration except ``numerics.t_end`` and ``output.*`` is refused
with a :class:`~feseg.params.ConfigError` naming the key.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

from mpi4py import MPI

import h5py
import numpy as np
from dolfinx import fem

from feseg.parallel import on_root
from feseg.params import DEFAULTS, Config, ConfigError
from feseg.stepping.stepper import History, State

#: keys a resume may change (everything else is the physics or the discretisation): the end
#: time, the outputs, and how the Newton systems are solved (the linear solver and the Jacobian
#: reuse change the solution only to the solver tolerances)
RESUMABLE = ("numerics.t_end", "output.", "numerics.linear_solver", "numerics.jacobian_lag",
             "numerics.jacobian_lag_persists", "numerics.jacobian_contraction")


def cell_layout(V: fem.FunctionSpace) -> tuple[np.ndarray, np.ndarray]:
    """(dof indices (n_owned_cells, ndofs * bs) into the local array, original cell indices)."""
    msh = V.mesh
    tdim = msh.topology.dim
    nc = msh.topology.index_map(tdim).size_local
    bs = V.dofmap.bs
    dm = np.asarray(V.dofmap.list[:nc])
    idx = (dm[:, :, None] * bs + np.arange(bs)).reshape(nc, -1)
    orig = np.asarray(msh.topology.original_cell_index[:nc], dtype=np.int64)
    return idx, orig


def check_config(stored_toml: str, cfg: Config, path: Path) -> None:
    """Refuse a resume whose configuration differs in any key but the resumable ones."""
    stored = tomllib.loads(stored_toml)
    for sec, vals in cfg.sections.items():
        for key, value in vals.items():
            dotted = f"{sec}.{key}"
            if any(dotted == r or (r.endswith(".") and dotted.startswith(r)) for r in RESUMABLE):
                continue
            old = stored.get(sec, {}).get(key, "<absent>")
            default = DEFAULTS.get(sec, {}).get(key)
            if old == "<absent>" and _plain(default) == _plain(value):
                continue  # a key newer than the checkpoint, at its default: the same run
            if isinstance(old, dict) and isinstance(default, dict):
                old = {**default, **old}  # the same for a newer sub-key (mixture.perturbation)
            if _plain(old) != _plain(value):
                raise ConfigError(
                    dotted, f"is {_show(value)} here but {_show(old)} in the checkpoint {path}; "
                    "--resume continues the same run, so only numerics.t_end, output.* and the "
                    "solver settings (numerics.linear_solver, numerics.jacobian_lag*) may change "
                    "(start a new run in another --out folder instead)")


def _plain(v: Any) -> Any:
    """Values as plain Python (numpy scalars and tuples normalised) for comparison."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (np.integer, np.floating)):
        return v.item()
    if isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


def _show(v: Any) -> str:
    p = _plain(v)
    return repr(p) if isinstance(p, str) else str(p)


def write(path: Path, V: fem.FunctionSpace, comm: MPI.Comm, cfg: Config, hist: History,
          attrs: dict, avg_acc: dict) -> None:
    """Write the history, ``attrs`` (t, dt, counters, controller) and the config; atomic."""
    idx, orig = cell_layout(V)
    o = comm.gather(orig, root=0)
    rows = [comm.gather(s.x[idx], root=0) for s in hist.states]

    def _write() -> None:
        order = np.argsort(np.concatenate(o))
        tmp = path.with_suffix(".tmp")
        with h5py.File(tmp, "w") as fh:
            fh.attrs.update(**attrs, ranks=comm.size, config=cfg.to_toml())
            fh.create_dataset("hist_t", data=[s.t for s in hist.states])
            fh.create_dataset("hist_h", data=[s.h for s in hist.states])
            for j, r in enumerate(rows):
                fh.create_dataset(f"state_{j}", data=np.concatenate(r)[order])
            acc = fh.create_group("avg_acc")
            for k, (cnt, data) in avg_acc.items():
                gk = acc.create_group(str(k))
                gk.attrs["n"] = cnt
                for key, v in data.items():
                    gk.create_dataset(key, data=v)
        os.replace(tmp, path)

    on_root(comm, _write)


def read(path: Path, V: fem.FunctionSpace, comm: MPI.Comm, cfg: Config,
         q_max: int) -> tuple[dict, History]:
    """(attrs, history) of a checkpoint, after checking it belongs to this run. Collective."""
    def _check() -> None:
        if not path.exists():
            raise ConfigError("--resume", f"no checkpoint found: {path} does not exist")
        try:
            with h5py.File(path, "r") as fh:
                stored = fh.attrs.get("config")
        except OSError as e:
            raise ConfigError("--resume", f"cannot read the checkpoint {path}: {e}") from e
        if stored is None:
            raise ConfigError("--resume", f"{path} was written by an older feseg (no stored "
                              "configuration); start a new run")
        check_config(str(stored), cfg, path)

    on_root(comm, _check, error=_reraise)
    idx, orig = cell_layout(V)
    order = np.argsort(orig)
    f = fem.Function(V)
    hist = History(q_max)
    with h5py.File(path, "r") as fh:
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in fh.attrs.items()}
        ncols = fh["state_0"].shape[1]
        if ncols != idx.shape[1] or fh["state_0"].shape[0] != comm.allreduce(orig.size):
            raise ConfigError("--resume", f"{path} does not fit this mesh and space")
        for j, (tj, hj) in enumerate(zip(fh["hist_t"][:], fh["hist_h"][:], strict=True)):
            rows = np.empty((orig.size, ncols))
            rows[order] = fh[f"state_{j}"][orig[order]] if orig.size else rows
            f.x.array[idx] = rows
            f.x.scatter_forward()
            hist.states.append(State(float(tj), f.x.array.copy(), float(hj)))
    return attrs, hist


def _reraise(msg: str) -> ConfigError:
    """A ConfigError message 'key: text' raised again on every rank with its key."""
    key, _, text = msg.partition(": ")
    return ConfigError(key, text)


def read_avg_acc(path: Path) -> dict:
    """The partial 20-snapshot profile sums stored for the averaged profiles (rank 0)."""
    out = {}
    with h5py.File(path, "r") as fh:
        for k, g in fh["avg_acc"].items():
            out[int(k)] = (int(g.attrs["n"]), {key: g[key][:] for key in g})
    return out
