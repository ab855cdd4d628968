"""Files a run writes (rank 0 only; the CSV is flushed after every row, profiles.h5 as below):

* ``diagnostics.csv``: one row per ``output.every``;
* ``profiles.h5``: ``/raw/<k>`` and ``/avg/<k>`` groups (attribute ``t``) with datasets y, f_<name>,
  v_x, P, tau, I, phi, rho_mix; ``/spacetime`` with t, h, xi and f_<name> (n_t, n_y) appended at
  every diagnostics row (in batches of 64 rows and at every checkpoint, so a killed run loses
  at most the rows since the last checkpoint, which ``--resume`` recomputes);
* ``fields.xdmf`` (+ .h5): the time series for ParaView (written by all ranks);
* ``checkpoint.h5``: the solver state (see :mod:`feseg.run`).
"""

from __future__ import annotations

import csv
from pathlib import Path

import h5py
import numpy as np


class DiagnosticsCSV:
    """Append-only CSV with a fixed header; flushed after every row."""

    def __init__(self, path: Path, columns: list[str], resume_t: float | None = None):
        self.path, self.columns = path, columns
        if resume_t is not None and path.exists():
            rows = list(csv.reader(path.open()))
            keep = [r for r in rows[1:] if r and float(r[0]) <= resume_t + 1e-9]
            self._fh = path.open("w", newline="")
            self._w = csv.writer(self._fh)
            self._w.writerow(columns)
            self._w.writerows(keep)
        else:
            self._fh = path.open("w", newline="")
            self._w = csv.writer(self._fh)
            self._w.writerow(columns)
        self._fh.flush()

    def write(self, row: dict) -> None:
        """Write one row (missing columns are left empty)."""
        self._w.writerow([_fmt(row.get(c, "")) for c in self.columns])
        self._fh.flush()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.10g}"
    return str(v)


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A diagnostics CSV as columns of floats: empty cells (columns a row left out, see
    :meth:`DiagnosticsCSV.write`) become NaN; a header-only file gives empty columns. The one
    reader of these files (``feseg plot`` uses it too)."""
    with Path(path).open(newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0] if rows else []
    body = [r for r in rows[1:] if r]
    for k, r in enumerate(body, start=2):
        if len(r) != len(header):
            raise ValueError(f"{path}, line {k}: {len(r)} values for {len(header)} columns")
    data = np.array([[float(x) if x.strip() else np.nan for x in r] for r in body],
                    dtype=float).reshape(-1, len(header))
    return {c: data[:, i] for i, c in enumerate(header)}


class ProfileStore:
    """profiles.h5: raw and averaged profiles plus the space-time record."""

    def __init__(self, path: Path, names: list[str], xi: np.ndarray, resume_t: float | None):
        self.path, self.names = path, names
        if resume_t is None or not path.exists():
            with h5py.File(path, "w") as fh:
                fh.attrs["species"] = names
                st = fh.create_group("spacetime")
                st.create_dataset("xi", data=xi)
                st.create_dataset("t", shape=(0,), maxshape=(None,), dtype="f8")
                st.create_dataset("h", shape=(0,), maxshape=(None,), dtype="f8")
                for n in names:
                    st.create_dataset(f"f_{n}", shape=(0, xi.size), maxshape=(None, xi.size),
                                      dtype="f8", chunks=(64, xi.size))
                fh.create_group("raw")
                fh.create_group("avg")
        else:
            with h5py.File(path, "a") as fh:
                st = fh["spacetime"]
                keep = int(np.count_nonzero(st["t"][:] <= resume_t + 1e-9))
                for ds in st.values():
                    if ds.name.endswith("/xi"):
                        continue
                    ds.resize(keep, axis=0)
                for grp in ("raw", "avg", "snapshots"):
                    for k in list(fh.get(grp, {}).keys()):
                        if fh[grp][k].attrs["t"] > resume_t + 1e-9:
                            del fh[grp][k]
        # kept open for speed; profile sets are flushed as they are written, space-time rows
        # in batches of ``batch`` rows and at every checkpoint (:meth:`flush`), so a killed run
        # loses at most the rows since the last flush (a resume recomputes them)
        self._fh = h5py.File(path, "a")
        self._buf: list = []
        self.batch = 64

    def close(self) -> None:
        """Flush and close the file."""
        self.flush()
        self._fh.close()

    def append_spacetime(self, t: float, h: float, f: np.ndarray) -> None:
        """Queue f (N, n_y) at time t; rows reach the file in batches (see :meth:`flush`)."""
        self._buf.append((t, h, f))
        if len(self._buf) >= self.batch:
            self.flush()

    def flush(self) -> None:
        """Write the queued space-time rows and flush the file."""
        if not self._buf:
            return
        st = self._fh["spacetime"]
        n, k = st["t"].shape[0], len(self._buf)
        for ds in ("t", "h"):
            st[ds].resize(n + k, axis=0)
        st["t"][n:] = [b[0] for b in self._buf]
        st["h"][n:] = [b[1] for b in self._buf]
        for i, name in enumerate(self.names):
            ds = st[f"f_{name}"]
            ds.resize(n + k, axis=0)
            ds[n:] = np.array([b[2][i] for b in self._buf])
        self._buf.clear()
        self._fh.flush()

    def write_profile(self, kind: str, t: float, data: dict[str, np.ndarray], n_avg: int = 1):
        """Write one profile set under /raw or /avg."""
        fh = self._fh
        grp = fh.require_group(kind)
        key = f"{len(grp):03d}"
        g = grp.create_group(key)
        g.attrs["t"] = t
        g.attrs["snapshots"] = n_avg
        for n, v in data.items():
            g.create_dataset(n, data=v)
        fh.flush()


def read_profiles(path: str | Path, kind: str = "raw") -> list[tuple[float, dict]]:
    """[(t, {field: array})] from profiles.h5, sorted by t."""
    out = []
    with h5py.File(path, "r") as fh:
        for g in fh[kind].values():
            out.append((float(g.attrs["t"]), {k: g[k][:] for k in g}))
    return sorted(out, key=lambda p: p[0])


def export_profile(outdir: str | Path, t: float, csv_path: str | Path, kind: str = "raw") -> Path:
    """Write the profile of the run in ``outdir`` at time ``t`` (``raw`` or ``avg``) as a CSV
    ``y,f_<name>...``: the initial state of another run (1D from a width-averaged 2D state, or
    a 2D section extruded from a 1D one). f is clipped to [0, 1] and rescaled to sum 1 per row
    (round-off excursions). Raises ConfigError if there is no such profile."""
    from feseg.params import ConfigError

    path = Path(outdir) / "profiles.h5"
    if not path.exists():
        raise ConfigError("outdir", f"{outdir} holds no profiles.h5 (is it a feseg run folder?)")
    profiles = read_profiles(path, kind)
    times = [tp for tp, _ in profiles]
    match = [p for tp, p in profiles if abs(tp - t) < 1e-9]
    if not match:
        raise ConfigError("--time", f"no {kind} profile at t = {t:g} in {path}; the run has "
                          f"{', '.join(f'{x:g}' for x in times) or 'none'}")
    with h5py.File(path, "r") as fh:
        names = [str(n) for n in fh.attrs["species"]]
    prof = match[0]
    out = Path(csv_path)
    # round-off excursions outside [0, 1] are clipped and each row rescaled to sum 1
    f = np.clip(np.array([prof[f"f_{n}"] for n in names]), 0.0, 1.0)
    f /= f.sum(axis=0)
    cols = [prof["y"], *f]
    header = "y," + ",".join(f"f_{n}" for n in names)
    np.savetxt(out, np.column_stack(cols), delimiter=",", header=header, comments="",
               fmt="%.12g")
    return out
