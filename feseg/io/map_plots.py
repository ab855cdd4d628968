"""Figures of a regime map (``DIR/map.csv`` of ``feseg map``), in the style of a regime diagram.

For every pair of varied keys, ``map_<a>__<b>.png``: the 1D time to segregate t90, the e-folds
the box's fastest mode gets from the column (sigma t_mix), and the verdict (1D is enough, or the
cross-section with the predicted overturn time written in the cell), over the two keys, the
other keys at their first value; the paper's cases marked (stars, their label). With one
varied key, ``map_<a>.png``: the same three against it. Failed points are grey crosses.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from feseg.io.plotting import pyplot
from feseg.reference.paper_cases import PAPER_CASES

LABELS = {"density_ratio": r"density ratio $\rho_H/\rho_L$", "chute.theta_deg": r"$\theta$ (deg)",
          "chute.h_min": r"$h_{\min}/d$", "mixture.initial": "initial state",
          "mixture.composition": "first species' fraction"}


def _num(v: str) -> float:
    """A CSV cell as a float (nan if it is not a number)."""
    try:
        return float(v)
    except ValueError:
        return math.nan


def _axis(rows: list[dict], key: str) -> tuple[list[str], np.ndarray, bool]:
    """The distinct values of ``key`` in map order, their plot positions, and numeric?"""
    vals = list(dict.fromkeys(r[key] for r in rows))
    num = np.array([_num(v) for v in vals])
    if np.all(np.isfinite(num)):
        return vals, num, True
    return vals, np.arange(len(vals), dtype=float), False


def _field(rows: list[dict], name: str) -> np.ndarray:
    """One column of the rows as floats."""
    return np.array([_num(r.get(name, "nan")) for r in rows])


def _n_species(rows: list[dict]) -> int:
    """The species count of a map (its ycom_ columns)."""
    return sum(k.startswith("ycom_") for k in rows[0])


def _paper_points(rows: list[dict], a: str, b: str, fixed: dict,
                  base: dict) -> list[tuple]:
    """(value_a, value_b, labels) of the paper's cases on this slice of the map: the cases
    whose a and b lie on the map's values and whose other keys match the slice (``fixed``)
    and the map's base config (``base``: the values of the keys it does not vary), one entry
    per point with the labels joined."""
    at: dict[tuple, list[str]] = {}
    va, vb = {r[a] for r in rows}, {r[b] for r in rows}
    for case in PAPER_CASES:
        if case["n_species"] != _n_species(rows) or a not in case or b not in case:
            continue
        if not (any(_same(case[a], v) for v in va) and any(_same(case[b], v) for v in vb)):
            continue
        others = {**{k: str(v) for k, v in base.items()}, **fixed}
        if all(k not in case or _same(case[k], v) for k, v in others.items()
               if k not in (a, b)):
            at.setdefault((case[a], case[b]), []).append(f"{case['label']} ({case['verdict']})")
    return [(ca, cb, "\n".join(labels)) for (ca, cb), labels in at.items()]


def _same(x: Any, v: str) -> bool:
    """Does a case's value equal a CSV cell (words exactly, numbers to 1e-6)?"""
    if isinstance(x, str):
        return x == v
    return math.isclose(float(x), _num(v), rel_tol=1e-6)


def _pos(value: Any, vals: list[str], pos: np.ndarray, numeric: bool) -> float:
    """A value's position on an axis (numeric, or the index of a word)."""
    if numeric:
        return float(value)
    return float(pos[vals.index(value)]) if value in vals else math.nan


def _panel(ax: Any, fig: Any, X: np.ndarray, Y: np.ndarray, Z: np.ndarray, title: str,
           cmap: str, log: bool = False) -> None:
    """One colour map over the grid (cells centred on the points)."""
    from matplotlib.colors import LogNorm

    ok = np.isfinite(Z) & ((Z > 0) if log else True)
    norm = LogNorm(Z[ok].min(), Z[ok].max()) if log and ok.any() and Z[ok].min() > 0 else None
    m = ax.pcolormesh(X, Y, np.where(ok, Z, np.nan), shading="nearest", cmap=cmap, norm=norm)
    fig.colorbar(m, ax=ax, shrink=0.85)
    ax.set_title(title, fontsize=10)


def _verdict_panel(ax: Any, fig: Any, X: np.ndarray, Y: np.ndarray, need: np.ndarray,
                   tov: np.ndarray) -> None:
    """The verdict: 1D cells light blue, 2D cells coloured by the predicted overturn time
    (written in the cell)."""
    from matplotlib.colors import ListedColormap, LogNorm

    one_d = np.where(need == 0, 1.0, np.nan)
    ax.pcolormesh(X, Y, one_d, shading="nearest", cmap=ListedColormap(["#cfe3f7"]))
    two = (need == 1) & np.isfinite(tov) & (tov > 0)
    if two.any():
        m = ax.pcolormesh(X, Y, np.where(two, tov, np.nan), shading="nearest", cmap="OrRd_r",
                          norm=LogNorm(tov[two].min(), max(tov[two].max(), 1.01 * tov[two].min())))
        fig.colorbar(m, ax=ax, shrink=0.85, label=r"predicted overturn $t\,\sqrt{g/d}$")
    small = X.size > 60
    mid = math.sqrt(tov[two].min() * tov[two].max()) if two.any() else 0.0
    for i, j in itertools.product(range(X.shape[0]), range(X.shape[1])):
        text = f"{tov[i, j]:.0f}" if two[i, j] else ("1D" if need[i, j] == 0 else "")
        if text:
            ax.annotate(text, (X[i, j], Y[i, j]), xytext=(0, -7), textcoords="offset points",
                        ha="center", va="top", fontsize=6 if small else 7,
                        color="white" if two[i, j] and tov[i, j] < mid else "black")
    ax.set_title("verdict: 1D is enough (blue), or the cross-section\n"
                 "overturns at the time in the cell (red)", fontsize=10)


def _slice(rows: list[dict], keys: list[str], a: str, b: str) -> tuple[list[dict], dict]:
    """The rows with every other key at its first value, and those values."""
    fixed = {k: rows[0][k] for k in keys if k not in (a, b)}
    return [r for r in rows if all(r[k] == v for k, v in fixed.items())], fixed


def plot_pair(rows: list[dict], keys: list[str], a: str, b: str, path: Path,
              base: dict | None = None) -> Path:
    """The three maps over (a, b) (module docstring)."""
    plt = pyplot()
    sub, fixed = _slice(rows, keys, a, b)
    va, pa, na = _axis(sub, a)
    vb, pb, nb = _axis(sub, b)
    grid = {(r[a], r[b]): r for r in sub}
    pick = lambda name: np.array([[_num(grid.get((x, y), {}).get(name, "nan")) for x in va]
                                  for y in vb])
    X, Y = np.meshgrid(pa, pb)
    verdict = "needs_2d" in rows[0]
    fig, axes = plt.subplots(1, 3 if verdict else 1, figsize=(15 if verdict else 5.5, 4.4),
                             squeeze=False, constrained_layout=True)
    _panel(axes[0, 0], fig, X, Y, pick("t90"), r"1D: $t_{90}\,\sqrt{g/d}$", "viridis", log=True)
    if verdict:
        _panel(axes[0, 1], fig, X, Y, pick("efolds"),
               r"e-folds $\int\sigma_W\,dt$ of the box mode ($\sigma\,t_{mix}$)", "magma")
        _verdict_panel(axes[0, 2], fig, X, Y, pick("needs_2d"), pick("t_overturn"))
    failed = np.array([[grid.get((x, y), {}).get("status", "ok") != "ok" for x in va]
                       for y in vb])
    cases = _paper_points(sub, a, b, fixed, base or {})
    for ax in axes[0]:
        ax.set_xlabel(LABELS.get(a, a))
        ax.set_ylabel(LABELS.get(b, b))
        if not na:
            ax.set_xticks(pa, va, rotation=15)
        if not nb:
            ax.set_yticks(pb, vb, rotation=60, va="center")
        if failed.any():
            ax.plot(X[failed], Y[failed], "x", color="0.5", ms=8)
        for ca, cb, label in cases:
            x, y = _pos(ca, va, pa, na), _pos(cb, vb, pb, nb)
            ax.plot(x, y, "*", color="white", mec="black", ms=13)
            ax.annotate(label, (x, y), xytext=(4, 6), textcoords="offset points", fontsize=7)
    if fixed:
        fig.suptitle(", ".join(f"{k} = {v}" for k, v in fixed.items()), fontsize=9)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_line(rows: list[dict], key: str, path: Path) -> Path:
    """t90, the e-folds and the predicted overturn against one key."""
    plt = pyplot()
    vals, pos, numeric = _axis(rows, key)
    verdict = "needs_2d" in rows[0]
    fig, axes = plt.subplots(1, 3 if verdict else 1, figsize=(14 if verdict else 5, 3.8),
                             squeeze=False, constrained_layout=True)
    series = [("t90", r"1D: $t_{90}\,\sqrt{g/d}$")]
    if verdict:
        series += [("efolds", r"e-folds $\int\sigma_W\,dt$"),
                   ("t_overturn", r"predicted overturn $t\,\sqrt{g/d}$ (needs 2D)")]
    for ax, (name, label) in zip(axes[0], series, strict=True):
        ax.plot(pos, _field(rows, name), "o-")
        ax.set_xlabel(LABELS.get(key, key))
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if not numeric:
            ax.set_xticks(pos, vals)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def base_values(cfg: Any) -> dict:
    """The paper cases' keys (:data:`PAPER_CASES`) as a config has them."""
    out = {"chute.theta_deg": cfg["chute.theta_deg"], "chute.h_min": cfg["chute.h_min"],
           "density_ratio": float(max(cfg["mixture.density_ratios"])),
           "mixture.initial": cfg["mixture.initial"]}
    if cfg.n_species == 2:
        out["mixture.composition"] = float(cfg["mixture.composition"][0])
    return out


def _safe(key: str) -> str:
    """A key as a file-name part."""
    return key.replace(".", "_")


def plot_map(csv_path: Path, keys: list[str], base: dict | None = None) -> list[Path]:
    """Every figure of a map (module docstring); returns their paths. ``base``: the map's
    base values of the paper cases' keys it does not vary (:func:`base_values`), so that only
    the cases of this map's scene are marked."""
    import csv

    with Path(csv_path).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return []
    out = Path(csv_path).parent
    if len(keys) == 1:
        return [plot_line(rows, keys[0], out / f"map_{_safe(keys[0])}.png")]
    return [plot_pair(rows, keys, a, b, out / f"map_{_safe(a)}__{_safe(b)}.png", base)
            for a, b in itertools.combinations(keys, 2)]


__all__ = ["base_values", "plot_line", "plot_map", "plot_pair"]
