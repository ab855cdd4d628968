"""Regime maps: a grid of scenes over any config keys, each a 1D column run and (optionally) the
verdict of :mod:`feseg.analysis.scene` ("does this scene need the cross-section, and when would
it overturn?"): ``feseg map``.

    feseg map CONFIG --vary density_ratio=1.25:4:8 --vary chute.theta_deg=21:31:6 --out DIR

* ``--vary KEY=LO:HI:N``: N values evenly spaced from LO to HI; ``--vary KEY=a,b,c``: a list
  (TOML values, bare words as strings; lists in brackets, e.g. mixture.composition=[0.3,0.7],...).
  ``density_ratio`` is the heaviest species' ratio (``density_ratio.<name>`` names one);
  ``mixture.composition=x`` for a binary mixture is [x, 1 - x]. Any config key can be varied.
* Every point's config is validated before any run (a bad key or value: ConfigError naming it).
* The points are spread over the MPI ranks (round robin, each on MPI.COMM_SELF, with one column
  per structure compiled once), and each rank appends its rows to ``DIR/map.rank<r>.part.csv``
  as it goes; at the end rank 0 merges them into ``DIR/map.csv`` (one row per point, in grid
  order, the same file whatever the number of ranks). A rerun skips the points already in
  ``map.csv`` or in a part file (resumable).
"""

from __future__ import annotations

import csv
import itertools
import math
import sys
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

import numpy as np

from feseg.params import Config, ConfigError, load_config, parse_override

#: the map's result columns, after the varied keys
RESULT_COLUMNS_1D = ("status", "t90", "t_cross_1d", "v_avg_peak")
#: a point's diagnostics rows: every max(output.every, (t_end - t_start) / ROWS)
ROWS = 100


@dataclass
class Vary:
    """One varied key and its values."""

    key: str
    values: list


def _split_top(text: str) -> list[str]:
    """Split at the commas outside brackets."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return [*out, cur]


def _value(raw: str) -> object:
    """A TOML value, or the bare word."""
    try:
        return tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return raw.strip()


def parse_vary(text: str) -> Vary:
    """``KEY=LO:HI:N`` (N >= 1 evenly spaced numbers) or ``KEY=a,b,c``."""
    if "=" not in text:
        raise ConfigError("--vary", f"must be KEY=LO:HI:N or KEY=a,b,c (got {text!r})")
    key, spec = (s.strip() for s in text.split("=", 1))
    if not key or not spec:
        raise ConfigError("--vary", f"must be KEY=LO:HI:N or KEY=a,b,c (got {text!r})")
    parts = spec.split(":")
    if len(parts) == 3 and "[" not in spec:
        try:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError as e:
            raise ConfigError(f"--vary {key}", f"LO:HI:N must be numbers, N an integer "
                              f"(got {spec!r})") from e
        if n < 1 or n > 10000:
            raise ConfigError(f"--vary {key}", f"N must be in [1, 10000] (got {n})")
        return Vary(key, [float(v) for v in np.linspace(lo, hi, n)])
    values = [_value(v) for v in _split_top(spec)]
    if any(v == "" for v in values):
        raise ConfigError(f"--vary {key}", f"an empty value in {spec!r}")
    return Vary(key, values)


def grid(varies: Sequence[Vary]) -> list[dict]:
    """Every combination of the varied values, the first key slowest."""
    keys = [v.key for v in varies]
    if len(set(keys)) != len(keys):
        raise ConfigError("--vary", f"a key is varied twice: {keys}")
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(v.values for v in varies))]


@dataclass
class MapBase:
    """The map's base scene: its config source (a TOML path or a dict) and overrides, as
    given, and that config validated. Every point is validated from the source, so that its
    "auto" defaults are resolved for the point itself (as a column, at its own tolerances),
    not inherited from the base."""

    source: str | Path | dict
    overrides: dict
    cfg: Config

    @property
    def names(self) -> list[str]:
        """The species names."""
        return self.cfg.names

    @property
    def n_species(self) -> int:
        """The species count."""
        return self.cfg.n_species

    def __getitem__(self, key: str) -> object:
        return self.cfg[key]


def map_base(source: str | Path | dict, overrides: list[str] | dict | None = None) -> MapBase:
    """The :class:`MapBase` of a config source and its ``--set`` overrides (validated)."""
    over = dict(overrides) if isinstance(overrides, dict) else dict(
        parse_override(o) for o in overrides or [])
    return MapBase(source, over, load_config(source, over))


#: what every point's column run sets: the column with the column's solver (a chord method
#: across scenes would carry one scene's Jacobian into the next), no fluctuations (a column
#: has none: the verdict models them), quiet
POINT_SETTINGS = {"domain.kind": "column", "fluctuations.enabled": False,
                  "numerics.jacobian_lag": 1, "numerics.jacobian_lag_persists": False,
                  "output.progress_every_s": 0.0}


def _overrides(base: MapBase, point: dict) -> dict:
    """The config overrides of one point (``density_ratio`` and the binary composition
    shorthand resolved)."""
    over: dict = {}
    for key, value in point.items():
        if key == "density_ratio" or key.startswith("density_ratio."):
            ratios = list(over.get("mixture.density_ratios", base["mixture.density_ratios"]))
            names = base.names
            if key == "density_ratio":
                i = int(np.argmax(ratios))
            elif key.split(".", 1)[1] in names:
                i = names.index(key.split(".", 1)[1])
            else:
                raise ConfigError(key, f"no species {key.split('.', 1)[1]!r}; the species "
                                  f"are {', '.join(names)}")
            ratios[i] = value
            over["mixture.density_ratios"] = ratios
        elif key == "mixture.composition" and isinstance(value, int | float):
            if base.n_species != 2:
                raise ConfigError(key, "a single number is the first species' fraction of a "
                                  "binary mixture; give the list for "
                                  f"{base.n_species} species")
            over[key] = [float(value), 1.0 - float(value)]
        else:
            over[key] = value
    return over


def point_config(base: MapBase, point: dict) -> Config:
    """The column config of one point: the base's source with its overrides, the point's and
    :data:`POINT_SETTINGS` (validated; a ConfigError names the key and the point)."""
    try:
        over = {**base.overrides, **_overrides(base, point), **POINT_SETTINGS}
        cfg = load_config(base.source, over)
        # rows for t90 every t_end/ROWS at the finest (not the run's 10), no profile sets
        every = max(cfg["output.every"], (cfg["numerics.t_end"] - cfg["numerics.t_start"]) / ROWS)
        return load_config(dict(cfg.sections), {"output.every": every,
                                                "output.profile_times": []})
    except ConfigError as e:
        where = ", ".join(f"{k} = {v}" for k, v in point.items())
        raise ConfigError(e.key, f"{e.message} (at the map point {where})") from e


def _fmt(v: object) -> str:
    """A CSV cell: floats with 10 significant digits."""
    if isinstance(v, float | np.floating):
        return "nan" if math.isnan(v) else f"{float(v):.10g}"
    if isinstance(v, list):
        return "[" + ";".join(_fmt(x) for x in v) + "]"
    return str(v)


def point_id(point: dict) -> tuple[str, ...]:
    """A point's identity in the CSV: its varied values as written."""
    return tuple(_fmt(v) for v in point.values())


def read_rows(path: Path, cols: Sequence[str] | None = None) -> list[dict[str, str]]:
    """The complete rows of a map CSV (or part file); [] if there is none. A row cut short
    (a run killed while writing it) is dropped: its point is computed again."""
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if rows and cols is not None and list(rows[0]) != list(cols):
        raise ConfigError("--out", f"{path} holds another map (columns {list(rows[0])[:4]}..., "
                          f"not {list(cols)[:4]}...; or with/without --no-stability): use "
                          "another --out")
    return [r for r in rows if None not in r and None not in r.values()
            and r.get("status", "")]


def done_points(out: Path, keys: Sequence[str],
                cols: Sequence[str]) -> dict[tuple[str, ...], dict[str, str]]:
    """The rows already computed (map.csv and the part files of an interrupted run), by point
    id; a point whose run failed is not done (a rerun tries it again). A file of other columns
    (other varied keys or species, or with/without the verdict) is an error: it is another
    map."""
    rows = []
    for path in [out / "map.csv", *sorted(out.glob("map.rank*.part.csv"))]:
        rows += read_rows(path, cols)
    return {tuple(r[k] for k in keys): r for r in rows}


def _append(path: Path, columns: list[str], row: dict) -> None:
    """Append one row to a part file (its header first; after a row cut short, on a line of
    its own), flushed."""
    new = not path.exists() or path.stat().st_size == 0
    if not new:
        with path.open("rb") as fh:
            fh.seek(-1, 2)
            torn = fh.read(1) != b"\n"
    with path.open("a", newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(columns)
        elif torn:
            fh.write("\r\n")
        w.writerow([_fmt(row.get(c, "")) for c in columns])


def columns(base: MapBase, keys: Sequence[str], stability: bool) -> list[str]:
    """The CSV header: the varied keys, the 1D results, then the verdict."""
    from feseg.analysis.scene import VERDICT_COLUMNS

    cols = [*keys, *RESULT_COLUMNS_1D, *(f"ycom_{n}" for n in base.names)]
    return cols + list(VERDICT_COLUMNS) if stability else cols


def run_map(base: MapBase, varies: Sequence[Vary], out: Path, comm: MPI.Comm = MPI.COMM_WORLD,
            stability: bool = True, base_times: Sequence[float] | None = None,
            keep_runs: bool = False, progress: bool = True) -> list[dict[str, str]]:
    """Evaluate every point not yet done (this rank's share), then merge ``out/map.csv`` on
    rank 0 and return its rows (every rank)."""
    from feseg.analysis.scene import ColumnPool

    points = grid(varies)
    keys = [v.key for v in varies]
    cfgs = [point_config(base, p) for p in points]  # every point valid before any run
    if stability and base_times is not None:
        check_base_times(cfgs, points, base_times)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    cols = columns(base, keys, stability)
    # rank 0 reads what is done, before any rank appends (the same list on every rank)
    done = comm.bcast(_done_ids(out, keys, cols) if comm.rank == 0 else None, root=0)
    todo = [i for i, p in enumerate(points) if point_id(p) not in done]
    mine = todo[comm.rank::comm.size]
    part = out / f"map.rank{comm.rank}.part.csv"
    pool = ColumnPool()
    tic = time.perf_counter()
    for n, i in enumerate(mine, 1):
        run_dir = out / "runs" / f"point_{i:04d}" if keep_runs else None
        row = {**points[i], **_evaluate(cfgs[i], pool, stability, base_times, run_dir)}
        _append(part, cols, row)
        if progress and comm.rank == 0:
            _progress(n, len(mine), len(todo), len(points), comm.size,
                      time.perf_counter() - tic, last=n == len(mine))
    comm.Barrier()
    rows = merge(out, points, keys, cols) if comm.rank == 0 else None
    return comm.bcast(rows, root=0)


def check_base_times(cfgs: Sequence[Config], points: Sequence[dict],
                     base_times: Sequence[float]) -> None:
    """Every base time in (t_start, t_end] of every point (else a ConfigError naming the
    point)."""
    for cfg, p in zip(cfgs, points, strict=True):
        lo, hi = cfg["numerics.t_start"], cfg["numerics.t_end"]
        bad = [t for t in base_times if not lo < t <= hi]
        if bad:
            where = ", ".join(f"{k} = {v}" for k, v in p.items())
            raise ConfigError("--stability-times", f"{bad} not in (t_start, t_end] = "
                              f"({lo:g}, {hi:g}] (at the map point {where})")


def _done_ids(out: Path, keys: Sequence[str], cols: Sequence[str]) -> set[tuple[str, ...]]:
    """The ids of the points done (:func:`done_points`) whose status is ``ok``."""
    return {k for k, r in done_points(out, keys, cols).items() if r["status"] == "ok"}


def _evaluate(cfg: Config, pool: object, stability: bool, base_times: Sequence[float] | None,
              run_dir: Path | None) -> dict:
    """:func:`feseg.analysis.scene.evaluate`, and any error of a point a row with its reason
    (an error left to propagate would stop this rank and leave the others waiting)."""
    from feseg.analysis.scene import evaluate

    try:
        return evaluate(cfg, pool, stability, base_times, run_dir)
    except Exception as e:  # any failure of one point is that point's row
        return {"status": f"error: {type(e).__name__}: {e}".replace(",", ";")[:200]}


def _progress(n: int, mine: int, todo: int, total: int, ranks: int, wall: float,
              last: bool) -> None:
    """One progress line on stderr (rewritten in place on a terminal)."""
    msg = (f"feseg map: rank 0 {n}/{mine} points (of {todo} to do, {total} in all on {ranks} "
           f"rank(s)), {wall:.1f} s")
    if sys.stderr.isatty():
        print("\r" + msg, end="\n" if last else "", file=sys.stderr, flush=True)
    elif last or n % max(1, mine // 10) == 0:
        print(msg, file=sys.stderr, flush=True)


def merge(out: Path, points: list[dict], keys: Sequence[str],
          cols: list[str]) -> list[dict[str, str]]:
    """map.csv from the old rows and the part files (rank 0): the grid's points in grid
    order, then the rows of points of an earlier grid that this one does not hold (kept, not
    lost); the part files are then removed. Returns the grid's rows."""
    done = done_points(out, keys, cols)
    ids = [point_id(p) for p in points]
    rows = [done[i] for i in ids if i in done]
    others = [r for k, r in done.items() if k not in set(ids)]
    tmp = out / "map.csv.tmp"
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows + others:
            w.writerow([r.get(c, "") for c in cols])
    tmp.replace(out / "map.csv")
    for p in out.glob("map.rank*.part.csv"):
        p.unlink()
    return rows


__all__ = ["POINT_SETTINGS", "MapBase", "Vary", "check_base_times", "columns", "done_points",
           "grid", "map_base", "merge", "parse_vary", "point_config", "point_id", "read_rows",
           "run_map"]
