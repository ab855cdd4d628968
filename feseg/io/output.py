"""Files a run writes (rank 0 only). Rows are buffered in memory and reach the files at every
checkpoint, at the end of the run (also an interrupted or failed one), and at least every
``flush_every_s`` wall seconds (:meth:`feseg.stepping.recorder.Recorder.flush`), so a killed run
loses at most the rows since the last flush, which ``--resume`` recomputes:

* ``diagnostics.csv``: one row per ``output.every``;
* ``profiles.h5``: ``/raw/<k>`` and ``/avg/<k>`` groups (attribute ``t``) with datasets y, f_<name>,
  v_x, P, tau, I, phi, rho_mix; ``/spacetime`` with t, h, xi and f_<name> (n_t, n_y) appended at
  every diagnostics row;
* ``fields.xdmf`` (+ .h5): the time series for ParaView (:class:`FieldsXDMF` in serial runs; under
  MPI DOLFINx's XDMFFile, written by all ranks);
* ``checkpoint.h5``: the solver state (see :mod:`feseg.run`).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import h5py
import numpy as np


class DiagnosticsCSV:
    """Append-only CSV with a fixed header; rows are queued and written by :meth:`flush`."""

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
        self._buf: list[list[str]] = []

    def write(self, row: dict) -> None:
        """Queue one row (missing columns are left empty); it reaches the file at :meth:`flush`.
        The cells as :func:`_fmt` writes them (inlined: a call per cell is a third of the
        time)."""
        get = row.get
        self._buf.append([f"{v:.10g}" if isinstance(v, float) else str(v)
                          for v in [get(c, "") for c in self.columns]])

    def flush(self) -> None:
        """Write the queued rows and flush the file."""
        if self._buf:
            self._w.writerows(self._buf)
            self._buf.clear()
        self._fh.flush()

    def close(self) -> None:
        """Flush and close the file."""
        try:
            self.flush()
        finally:
            self._fh.close()


def _fmt(v: object) -> str:
    """A CSV cell: floats with 10 significant digits, anything else as its text."""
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
        # kept open for speed; space-time rows are queued and written in one piece by
        # :meth:`flush` (at checkpoints, the end of the run and every few seconds), profile sets
        # are written as they come and reach the disk at the next flush; a killed run loses at
        # most what came since the last flush (a resume recomputes it)
        self._fh = h5py.File(path, "a")
        self._buf: list = []
        # the /spacetime datasets, opened once (a lookup by name costs ~0.2 ms)
        st = self._fh["spacetime"]
        self._st = {k: st[k] for k in ("t", "h", *(f"f_{n}" for n in names))}
        self._kinds: dict[str, h5py.h5g.GroupID] = {}  # /raw, /avg, /snapshots, once opened

    def close(self) -> None:
        """Flush and close the file."""
        try:
            self.flush()
        finally:
            self._fh.close()

    def append_spacetime(self, t: float, h: float, f: np.ndarray) -> None:
        """Queue f (N, n_y) at time t; the rows reach the file at :meth:`flush`."""
        self._buf.append((t, h, f))

    def flush(self) -> None:
        """Write the queued space-time rows and flush the file."""
        if self._buf:
            self._write_spacetime()
        self._fh.flush()

    def _write_spacetime(self) -> None:
        """Append the queued rows to the /spacetime datasets (each extended, then written as
        one hyperslab through h5py's low-level calls: a third of the time of ``resize`` and
        slice assignment, the same datasets)."""
        st, buf = self._st, self._buf
        n = st["t"].shape[0]
        blocks = {"t": np.array([b[0] for b in buf], dtype=float),
                  "h": np.array([b[1] for b in buf], dtype=float)}
        for i, name in enumerate(self.names):
            blocks[f"f_{name}"] = np.array([b[2][i] for b in buf], dtype=float)
        for ds, block in blocks.items():
            _append_rows(st[ds], n, block)
        buf.clear()

    def write_profile(self, kind: str, t: float, data: dict[str, np.ndarray],
                      n_avg: int = 1) -> None:
        """Write one profile set under /raw, /avg or /snapshots (on disk at the next flush):
        ``require_group(kind).create_group(key)``, two attributes and the datasets, through
        h5py's low-level calls (the same objects, a third of the time)."""
        parent = self._kinds.get(kind)
        if parent is None:
            parent = self._kinds[kind] = self._fh.require_group(kind).id
        key = f"{parent.get_num_objs():03d}"
        gid = h5py.h5g.create(parent, key.encode(), lcpl=_plist("link"), gcpl=_plist("group"))
        _attribute(gid, "t", t)
        _attribute(gid, "snapshots", n_avg)
        for n, v in data.items():
            _dataset(gid, n, v)


def _append_rows(ds: h5py.Dataset, n: int, block: np.ndarray) -> None:
    """Extend the dataset ``ds`` (n rows so far, unlimited along axis 0) by ``block`` (as
    ``ds.resize(n + k, axis=0); ds[n:] = block``)."""
    block = np.ascontiguousarray(block)
    dsid = ds.id
    dsid.set_extent((n + block.shape[0], *block.shape[1:]))
    fspace = dsid.get_space()
    fspace.select_hyperslab((n,) + (0,) * (block.ndim - 1), block.shape)
    dsid.write(h5py.h5s.create_simple(block.shape), fspace, block)


def _dataset(parent: h5py.Group | h5py.h5g.GroupID, name: str, values: np.ndarray) -> None:
    """``parent.create_dataset(name, data=values)`` (contiguous, the array's dtype, missing
    groups created) through h5py's low-level calls, about 4x faster for small arrays (the
    link property list and the file types are made once: a third of the time that is left).
    ``parent``: a group or its low-level id."""
    arr = np.ascontiguousarray(values)
    ftype = _FILE_TYPES.get(arr.dtype)
    if ftype is None:
        ftype = _FILE_TYPES[arr.dtype] = h5py.h5t.py_create(arr.dtype)
    pid = parent.id if isinstance(parent, h5py.Group) else parent
    d = h5py.h5d.create(pid, name.encode(), ftype, h5py.h5s.create_simple(arr.shape),
                        lcpl=_plist("link"))
    d.write(h5py.h5s.ALL, h5py.h5s.ALL, arr, mtype=ftype)


def _attribute(oid: h5py.h5g.GroupID, name: str, value: float | int) -> None:
    """``attrs[name] = value`` of a new object, for a number: h5py's ``attrs.create`` (the
    array's logical type in the file, its bits in memory) without its checks."""
    data = np.asarray(value, order="C")
    attr = h5py.h5a.create(oid, name.encode(), h5py.h5t.py_create(data.dtype, logical=True),
                           h5py.h5s.create_simple(data.shape))
    try:
        attr.write(data, mtype=h5py.h5t.py_create(data.dtype))
    finally:
        attr.close()


_FILE_TYPES: dict[np.dtype, h5py.h5t.TypeID] = {}
_PLISTS: dict[str, Any] = {}


def _plist(kind: str) -> Any:
    """A property list made once: "group" is the group creation of h5py's ``create_group`` (no
    time stamps), "link" the link creation that makes the missing groups on the way."""
    if kind not in _PLISTS:
        if kind == "group":
            pl = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
            pl.set_obj_track_times(False)
        else:
            pl = h5py.h5p.create(h5py.h5p.LINK_CREATE)
            pl.set_create_intermediate_group(True)
        _PLISTS[kind] = pl
    return _PLISTS[kind]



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
    return write_profile_csv(match[0], names, csv_path)


def normalised_fractions(prof: dict[str, np.ndarray], names: list[str]) -> np.ndarray:
    """f_<name> of a profile as (N, n), the round-off excursions outside [0, 1] clipped and
    each level rescaled to sum 1 (an initial state's concentrations)."""
    f = np.clip(np.array([prof[f"f_{n}"] for n in names]), 0.0, 1.0)
    return f / f.sum(axis=0)


def write_profile_csv(prof: dict[str, np.ndarray], names: list[str],
                      csv_path: str | Path) -> Path:
    """``y,f_<name>...`` of a profile as a CSV (an initial state: ``mixture.initial``); the
    round-off excursions outside [0, 1] are clipped and each row rescaled to sum 1."""
    out = Path(csv_path)
    f = normalised_fractions(prof, names)
    header = "y," + ",".join(f"f_{n}" for n in names)
    np.savetxt(out, np.column_stack([prof["y"], *f]), delimiter=",", header=header,
               comments="", fmt="%.12g")
    return out


#: XDMF topology types of the DOLFINx cell names
_XDMF_TOPOLOGY = {"interval": "PolyLine", "triangle": "Triangle", "quadrilateral": "Quadrilateral",
                  "tetrahedron": "Tetrahedron", "hexahedron": "Hexahedron"}


def _time_str(t: float) -> str:
    """A time as DOLFINx's XDMF writer spells it (17 significant digits, as %.17g)."""
    return f"{t:.17g}"


class FieldsXDMF:
    """fields.xdmf + fields.h5 of a serial run, the same XML and datasets as DOLFINx's XDMFFile
    writes (a mesh ``/Mesh/<mesh>/{topology,geometry}`` per frame, each function's values at the
    nodes under ``/Function/<name>/<t>`` in a temporal collection that refers to its frame's
    mesh), but queued in memory and written in one piece by :meth:`flush`. DOLFINx rewrites the
    whole XML file and flushes the HDF5 file at every function written, which cost 10 ms a frame
    in 1D (more than the solve at the default output settings)."""

    def __init__(self, path: Path):
        """Create the (empty) HDF5 file; the XML follows at the first :meth:`flush`."""
        self.path, self.h5 = path, path.with_suffix(".h5")
        self._domain: list[str | list[str]] = []  # mesh grids (str) and collections (lists)
        self._collections: dict[str, list[str]] = {}
        self._pending: list[tuple[str, np.ndarray]] = []  # (dataset, values) to write
        with h5py.File(self.h5, "w"):  # as DOLFINx: the HDF5 file now, the XML at the first frame
            pass

    def write_frame(self, mesh_name: str, cell: str, topology: np.ndarray,
                    geometry: np.ndarray, t: float, fields: list[tuple[str, np.ndarray]]) -> None:
        """Queue one frame: the mesh (topology (n_cells, k) in VTK order, geometry (n, 2 or 3))
        and the fields (name, values (n, 1 or 3)) at time ``t``."""
        h5 = self.h5.name
        mesh = f"/Mesh/{mesh_name}"
        n_c, k = topology.shape
        gtype = "XYZ" if geometry.shape[1] == 3 else "XY"
        self._domain.append(
            f'    <Grid Name="{mesh_name}" GridType="Uniform">\n'
            f'      <Topology TopologyType="{_XDMF_TOPOLOGY[cell]}" NumberOfElements="{n_c}" '
            f'NodesPerElement="{k}">\n'
            f'        <DataItem Dimensions="{n_c} {k}" NumberType="Int" Format="HDF">'
            f'{h5}:{mesh}/topology</DataItem>\n'
            f'      </Topology>\n'
            f'      <Geometry GeometryType="{gtype}">\n'
            f'        <DataItem Dimensions="{geometry.shape[0]} {geometry.shape[1]}" '
            f'Format="HDF">{h5}:{mesh}/geometry</DataItem>\n'
            f'      </Geometry>\n'
            f'    </Grid>\n')
        self._pending += [(f"{mesh}/topology", topology), (f"{mesh}/geometry", geometry)]
        ts = _time_str(t)
        xpath = f"/Xdmf/Domain/Grid[@GridType='Uniform'][@Name='{mesh_name}']"
        for name, values in fields:
            if name not in self._collections:
                self._collections[name] = []
                self._domain.append(self._collections[name])
            ds = f"/Function/{name}/{ts.replace('.', '_')}"
            kind = "Scalar" if values.shape[1] == 1 else "Vector"
            self._collections[name].append(
                f'      <Grid Name="{name}" GridType="Uniform">\n'
                f'        <xi:include xpointer="xpointer({xpath}/*[self::Topology or '
                f'self::Geometry])" />\n'
                f'        <Time Value="{ts}" />\n'
                f'        <Attribute Name="{name}" AttributeType="{kind}" Center="Node">\n'
                f'          <DataItem Dimensions="{values.shape[0]} {values.shape[1]}" '
                f'Format="HDF">{h5}:{ds}</DataItem>\n'
                f'        </Attribute>\n'
                f'      </Grid>\n')
            self._pending.append((ds, values))

    def flush(self) -> None:
        """Write the queued datasets (the HDF5 file is opened and closed here, so it is
        complete between flushes), then the XML that refers to them."""
        if not self._pending:
            return
        with h5py.File(self.h5, "a") as fh:
            for ds, values in self._pending:
                _dataset(fh, ds, values)
        self._pending.clear()
        self._write_xml()

    def _write_xml(self) -> None:
        """fields.xdmf with every frame written so far (replaced atomically)."""
        parts = ['<?xml version="1.0"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
                 '<Xdmf Version="3.0" xmlns:xi="https://www.w3.org/2001/XInclude">\n'
                 '  <Domain>\n']
        for item in self._domain:
            if isinstance(item, str):
                parts.append(item)
            else:
                name = item[0].split('"', 2)[1]
                parts.append(f'    <Grid Name="{name}" GridType="Collection" '
                             'CollectionType="Temporal">\n')
                parts += item
                parts.append("    </Grid>\n")
        parts.append("  </Domain>\n</Xdmf>\n")
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text("".join(parts))
        tmp.replace(self.path)

    def close(self) -> None:
        """Write what is queued."""
        self.flush()
