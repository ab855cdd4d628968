"""PNG figures of a run folder, in the style of the paper's figures (matplotlib, Agg backend).

:func:`plot_run` reads ``diagnostics.csv`` and, if present, ``profiles.h5`` and ``config.toml``
(see :mod:`feseg.io.output`) and writes

* ``profiles.png``: f_i, v_x, P, tau, I and phi against depth y at the profile times;
* ``spacetime_<name>.png``: f_<name> over (t, y), y = xi h(t), for each species;
* ``centre_of_mass.png``: the species' centres of mass and the layer height h(t);
* ``velocity.png``: v_avg(t) and v_surface(t), the v_avg peak marked and annotated.

The labels (:data:`T_LABEL`, :func:`concentration_label`, ...), the colours (:data:`CMAP`,
:func:`time_colours`) and the space-time map (:func:`spacetime_map`) are shared with the
paper-style figures of the demos (:mod:`feseg.cases`), so that both look alike.

Units as in :mod:`feseg.params`: lengths in d, times in sqrt(d/g), velocities in sqrt(g d),
stresses in m_L g / d^2. This module uses only numpy, h5py, matplotlib (imported when needed)
and the readers of :mod:`feseg.io.output`; it imports no dolfinx, although importing the ``feseg``
package still loads it (``feseg/__init__.py``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from feseg.io.output import read_csv

#: colour map of the concentration maps and of the profile-time sequences
CMAP = "inferno"
T_LABEL = r"$t\,\sqrt{g/d}$"
Y_LABEL = r"$y/d$"
YCOM_LABEL = r"$y_{\mathrm{com}}/d$"
V_LABEL = r"$v/\sqrt{gd}$"
V_AVG_LABEL = r"$v_{\mathrm{avg}}/\sqrt{gd}$"
PROFILE_FIELDS: list[tuple[str, str]] = [
    ("v_x", r"velocity $v_x/\sqrt{gd}$"),
    ("P", r"pressure $P\,d^2/(m_L g)$"),
    ("tau", r"shear stress $\tau\,d^2/(m_L g)$"),
    ("I", r"inertial number $I$"),
    ("phi", r"packing fraction $\phi$"),
]
ZOOM_BULK = {"I": "I", "phi": "φ"}  # fields whose free-surface node (P = 0) is an outlier
DPI = 150


def species_symbol(name: str, names: list[str] | None = None) -> str:
    """The subscript of a species' concentration: its capitalised initial (light -> L) when
    the initials of ``names`` are distinct, else the name itself (s1 -> s1)."""
    initials = [n[:1].upper() for n in (names or [name])]
    if name[:1].isalpha() and len(set(initials)) == len(initials):
        return name[:1].upper()
    return rf"\mathrm{{{name}}}"


def concentration_label(name: str, names: list[str] | None = None) -> str:
    """'light concentration $f_L$': the colour-bar and axis label of f_<name>."""
    sym = species_symbol(name, names)
    return f"{name} concentration $f_{sym if len(sym) == 1 else '{' + sym + '}'}$"


#: the seed paper's species colours (its DEM snapshots): light blue, medium red, heavy green
SPECIES_COLOURS = {"light": "tab:blue", "medium": "tab:red", "heavy": "tab:green"}


def species_colour(name: str, names: list[str]) -> str:
    """The paper's colour of a species: by name (light, medium, heavy), else by its place in
    ``names`` (lightest first: blue, red, green, then matplotlib's cycle)."""
    if name in SPECIES_COLOURS:
        return SPECIES_COLOURS[name]
    order = ["tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown"]
    i = names.index(name) if name in names else 0
    if len(names) == 2 and i == 1:
        return "tab:green"  # a binary's heavier species is the paper's green
    return order[i % len(order)]


def time_colours(n: int) -> list[Any]:
    """One colour per profile time, dark (early) to light (late), from :data:`CMAP` (without
    its last, pale-yellow fifth, which does not show on white)."""
    plt = pyplot()
    return [plt.get_cmap(CMAP)(x) for x in np.linspace(0.0, 0.8, max(n, 1))]


def velocity_peak(t: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """The (time, value) of the maximum of ``v(t)``, ignoring NaNs; (nan, nan) if none."""
    t, v = np.asarray(t, dtype=float), np.asarray(v, dtype=float)
    ok = np.isfinite(t) & np.isfinite(v)
    if not ok.any():
        return float("nan"), float("nan")
    i = int(np.argmax(np.where(ok, v, -np.inf)))
    return float(t[i]), float(v[i])


def spacetime_rows(t: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Indices of the /spacetime rows to draw: sorted by t, one per time (of rows at the same
    t, the last one written), rows with a non-finite t or h left out."""
    t, h = np.asarray(t, dtype=float), np.asarray(h, dtype=float)
    last: dict[float, int] = {}
    for i in np.flatnonzero(np.isfinite(t) & np.isfinite(h)):
        last[float(t[i])] = int(i)  # in file order: a later row replaces an earlier one
    return np.array([last[k] for k in sorted(last)], dtype=int)


def spacetime_mesh(t: np.ndarray, h: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, ...]:
    """Node coordinates (T, Y), both (n_t, n_y): row i at time t_i, y_ij = xi_j h(t_i)."""
    t, h, xi = (np.asarray(a, dtype=float) for a in (t, h, xi))
    return np.broadcast_to(t[:, None], (t.size, xi.size)), h[:, None] * xi[None, :]


def spacetime_map(ax: Any, t: np.ndarray, h: np.ndarray, xi: np.ndarray, f: np.ndarray,
                  **kwargs: Any) -> Any:
    """Draw f (n_t, n_y) of /spacetime over (t, y = xi h(t)) on ``ax``; returns the QuadMesh.

    The stored values are nodal (the vertex values at y = xi_j h(t_i), t_i the output times),
    so they are drawn with Gouraud shading on these nodes: linear in t between the rows and
    in y between the vertices. (Flat cells around each node, as before, show every vertex row
    as a band of one colour where f changes fast.) The rows are sorted by t and duplicated
    times dropped (:func:`spacetime_rows`); with a single row or vertex, flat cells around it.
    """
    keep = spacetime_rows(t, h)
    t, h = np.asarray(t, dtype=float)[keep], np.asarray(h, dtype=float)[keep]
    xi = np.asarray(xi, dtype=float)
    f = np.ma.masked_invalid(np.asarray(f, dtype=float)[keep])
    opts = {"cmap": CMAP, "vmin": 0.0, "vmax": 1.0, "rasterized": True, **kwargs}
    if t.size > 1 and xi.size > 1:
        T, Y = spacetime_mesh(t, h, xi)
        return ax.pcolormesh(T, Y, f, shading="gouraud", **opts)
    t_e = cell_edges(t)
    h_e = np.interp(t_e, t, h) if t.size > 1 else np.full(t_e.size, h[0])
    T = np.broadcast_to(t_e[:, None], (t_e.size, xi.size + 1))
    return ax.pcolormesh(T, cell_edges(xi)[None, :] * h_e[:, None], f, shading="flat", **opts)


def cell_edges(x: np.ndarray) -> np.ndarray:
    """Cell edges for the sorted centres ``x``: the midpoints, and x[0], x[-1] at the ends
    (a single centre gets the cell x +- 0.5)."""
    x = np.asarray(x, dtype=float)
    if x.size == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    return np.concatenate([x[:1], 0.5 * (x[1:] + x[:-1]), x[-1:]])


def plot_run(outdir: str | Path, dpi: int = DPI) -> list[Path]:
    """Write the PNG figures of the run in ``outdir`` there; returns the paths written.

    Figures whose data are missing are skipped: without profiles.h5 only the CSV-based ones
    (centre_of_mass.png, velocity.png) are written, and spacetime_<name>.png only for the
    species whose f_<name> is recorded in /spacetime.
    """
    outdir = Path(outdir)
    cols = read_csv(outdir / "diagnostics.csv")
    cfg = _read_config(outdir / "config.toml")
    title = _case_title(cfg)
    written: list[Path] = []
    h5path = outdir / "profiles.h5"
    names = _species(cols)
    if h5path.exists():
        import h5py

        with h5py.File(h5path, "r") as fh:
            names = _species(cols, fh)
            written += _profiles_figure(fh, names, outdir / "profiles.png", title, dpi)
            written += _spacetime_figures(fh, names, outdir, title, dpi)
            if "snapshots" in fh and len(fh["snapshots"]):
                written += section_snapshots(fh, names, outdir / "snapshots.png", title, dpi)
                if any("eta" in g for g in fh["snapshots"].values()):
                    written += surface_relief(fh, cols, outdir / "surface_relief.png", title,
                                              dpi)
                if any("xy_x" in g for g in fh["snapshots"].values()):
                    written += box_xy_snapshots(fh, names, outdir / "snapshots_xy.png", title,
                                                dpi)
    written += _centre_of_mass_figure(cols, names, outdir / "centre_of_mass.png", title, dpi)
    written += _velocity_figure(cols, outdir / "velocity.png", title, dpi)
    return written


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend (for demos and benchmarks too)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _time_axes(ax: Any, ylabel: str) -> None:
    """A time series' axes: t along x, ``ylabel`` from 0 up, a light grid, the legend."""
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(ylabel)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def _save(fig: Any, path: Path, dpi: int, metadata: dict[str, str] | None = None) -> list[Path]:
    """Save ``fig`` to ``path`` as PNG and close it."""
    plt = pyplot()
    try:
        fig.savefig(path, dpi=dpi, metadata=metadata)
    finally:
        plt.close(fig)
    return [path]


def _read_config(path: Path) -> dict[str, Any]:
    """The run's resolved config, or {} if missing or unreadable."""
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        return {}


def _case_title(cfg: dict[str, Any]) -> str:
    """A one-line description of the case, e.g. 'light:heavy = 1:2, mixed, θ = 25°'."""
    mix, parts = cfg.get("mixture", {}), []
    names, ratios = mix.get("names", []), mix.get("density_ratios", [])
    if names and len(ratios) == len(names) and len(names) > 1:
        parts.append(":".join(names) + " = " + ":".join(f"{r:g}" for r in ratios))
    elif names:
        parts.append(", ".join(names))
    if "initial" in mix and len(names) > 1:
        parts.append(str(mix["initial"]))
    theta = cfg.get("chute", {}).get("theta_deg")
    if theta is not None:
        parts.append(f"θ = {theta:g}°")
    return ", ".join(parts)


def _species(cols: dict[str, np.ndarray], fh: Any = None) -> list[str]:
    """Species names from profiles.h5's root attribute, else from the ycom_ columns."""
    if fh is not None and "species" in fh.attrs:
        raw = np.atleast_1d(fh.attrs["species"])
        return [n.decode() if isinstance(n, bytes) else str(n) for n in raw]
    return [c.removeprefix("ycom_") for c in cols if c.startswith("ycom_")]


def _suptitle(fig: Any, head: str, title: str) -> None:
    fig.suptitle(f"{head}\n{title}" if title else head, fontsize="medium")


def _profiles_figure(fh: Any, names: list[str], path: Path, title: str,
                     dpi: int = DPI) -> list[Path]:
    """profiles.png from /avg (else /raw): 2x3 panels against y, one colour per time."""
    kind = "avg" if len(fh.get("avg", {})) else "raw"
    groups = sorted(fh.get(kind, {}).values(), key=lambda g: float(g.attrs.get("t", 0.0)))
    if not groups:
        return []
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(12, 7.5), sharey=True, layout="constrained")
    colours, styles = time_colours(len(groups)), ["-", "--", ":", "-."]
    ax_f = axes.flat[0]
    for g, c in zip(groups, colours, strict=True):
        y, label = g["y"][()], f"t = {float(g.attrs.get('t', np.nan)):g}"
        for i, n in enumerate(names):
            if f"f_{n}" in g:
                ax_f.plot(g[f"f_{n}"][()], y, color=c, ls=styles[i % len(styles)])
        for ax, (key, _) in zip(axes.flat[1:], PROFILE_FIELDS, strict=True):
            if key in g:
                ax.plot(g[key][()], y, color=c, label=label)
    for ax, (key, _) in zip(axes.flat[1:], PROFILE_FIELDS, strict=True):
        if key in ZOOM_BULK:
            _zoom_below_surface(ax, [g[key][()] for g in groups if key in g],
                                [g["y"][()] for g in groups if key in g], ZOOM_BULK[key])
    ax_f.set_xlabel(r"concentration $f_i$")
    ax_f.set_xlim(-0.02, 1.02)
    for i, n in enumerate(names):
        ax_f.plot([], [], color="k", ls=styles[i % len(styles)], label=n)
    ax_f.legend(loc="best", fontsize="small", title="species")
    for ax, (_, label) in zip(axes.flat[1:], PROFILE_FIELDS, strict=True):
        ax.set_xlabel(label)
    for ax in axes[:, 0]:
        ax.set_ylabel(Y_LABEL)
    for ax in axes.flat:
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    axes.flat[1].legend(loc="best", fontsize="small", title=T_LABEL)
    head = "instantaneous profiles (/raw)"
    if kind == "avg":
        snaps = groups[0].attrs.get("snapshots")
        each = "" if snaps is None else f", {int(snaps)} snapshots each"
        head = f"time-averaged profiles (/avg{each})"
    _suptitle(fig, head, title)
    return _save(fig, path, dpi)


def _zoom_below_surface(ax: Any, values: list[np.ndarray], ys: list[np.ndarray],
                        symbol: str) -> None:
    """Fit the x range to the nodes below the free surface; note the surface node if off scale.

    At the surface node P = 0, so I (regularised by the pressure floor) is several times its
    bulk value and phi correspondingly low; on a common axis they would hide the bulk profile.
    """
    bulk = [v[np.arange(v.size) != np.argmax(y)] for v, y in zip(values, ys, strict=True)]
    bulk_all = np.concatenate([b for b in bulk if b.size] or [np.empty(0)])
    full = np.concatenate(values or [np.empty(0)])
    bulk_all, full = bulk_all[np.isfinite(bulk_all)], full[np.isfinite(full)]
    if bulk_all.size == 0:
        return
    lo, hi = float(bulk_all.min()), float(bulk_all.max())
    pad = max(0.08 * (hi - lo), 0.02 * max(abs(hi), abs(lo)), 1e-12)
    lo, hi = lo - pad, hi + pad
    if full.min() >= lo and full.max() <= hi:
        return
    ax.set_xlim(lo, hi)
    out = full[(full < lo) | (full > hi)]
    ax.text(0.03, 0.97, f"surface node off scale:\n{symbol} = {out.min():.3g} to {out.max():.3g}"
            if out.size > 1 else f"surface node off scale:\n{symbol} = {out[0]:.3g}",
            transform=ax.transAxes, va="top", ha="left", fontsize="small", color="0.3",
            bbox={"boxstyle": "round", "fc": "white", "ec": "0.8"})


def _spacetime_figures(fh: Any, names: list[str], outdir: Path, title: str,
                       dpi: int = DPI) -> list[Path]:
    """spacetime_<name>.png: f_<name> over (t, y = xi h(t)) for each species recorded."""
    st = fh.get("spacetime")
    if st is None or not {"t", "h", "xi"} <= set(st):
        return []
    t, h, xi = st["t"][()], st["h"][()], st["xi"][()]
    n_t = min(t.size, h.size)
    if n_t == 0 or xi.size == 0:
        return []
    t, h = t[:n_t], h[:n_t]
    keep = spacetime_rows(t, h)
    plt = pyplot()
    written: list[Path] = []
    for n in names:
        key = f"f_{n}"
        if key not in st or st[key].ndim != 2 or st[key].shape[0] < n_t:
            continue
        fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
        mesh = spacetime_map(ax, t, h, xi, st[key][:n_t, :])
        fig.colorbar(mesh, ax=ax, label=concentration_label(n, names))
        ax.plot(t[keep], h[keep], color="k", lw=0.8, label=r"$h(t)$")
        ax.set_xlabel(T_LABEL)
        ax.set_ylabel(Y_LABEL)
        ax.set_ylim(0.0, 1.02 * float(np.nanmax(h)))
        ax.legend(loc="lower right", fontsize="small")
        _suptitle(fig, f"concentration of {n}", title)
        written += _save(fig, outdir / f"spacetime_{n}.png", dpi)
    return written


def _centre_of_mass_figure(cols: dict[str, np.ndarray], names: list[str], path: Path,
                           title: str, dpi: int = DPI) -> list[Path]:
    """centre_of_mass.png: ycom_<name>(t) for each species, h(t) dashed."""
    t = cols.get("t")
    if t is None:
        return []
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    for n in names:
        if f"ycom_{n}" in cols:
            ax.plot(t, cols[f"ycom_{n}"], color=species_colour(n, names), label=n)
    if "h" in cols:
        ax.plot(t, cols["h"], "k--", lw=1.0, label=r"$h$")
        ax.plot(t, 0.5 * cols["h"], color="0.5", ls=":", lw=1.0, label=r"$h/2$")
    _time_axes(ax, YCOM_LABEL)
    _suptitle(fig, "species centres of mass", title)
    return _save(fig, path, dpi)


def _velocity_figure(cols: dict[str, np.ndarray], path: Path, title: str,
                     dpi: int = DPI) -> list[Path]:
    """velocity.png: v_avg(t) and v_surface(t), the v_avg peak marked and annotated.

    The peak is also stored in the PNG's text metadata (key ``v_avg_peak``, "t v").
    """
    t = cols.get("t")
    if t is None:
        return []
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    metadata: dict[str, str] = {}
    if "v_surface" in cols:
        ax.plot(t, cols["v_surface"], color="C1", ls="--", label=r"$v_{\mathrm{surface}}$")
    if "v_avg" in cols:
        ax.plot(t, cols["v_avg"], color="C0", label=r"$v_{\mathrm{avg}}$")
        t_pk, v_pk = velocity_peak(t, cols["v_avg"])
        if np.isfinite(t_pk):
            at_end = t_pk >= np.nanmax(t)  # still rising at the end: a maximum, not a peak
            text = f"{'max' if at_end else 'peak'} {v_pk:.3g} at t = {t_pk:g}"
            right = t_pk > 0.5 * (np.nanmin(t) + np.nanmax(t))
            ax.plot([t_pk], [v_pk], "o", color="C3", ms=6, zorder=3)
            ax.annotate(text + (" (end of run)" if at_end else ""), (t_pk, v_pk),
                        xytext=(-10 if right else 10, -22), textcoords="offset points",
                        ha="right" if right else "left", fontsize="small", color="C3",
                        arrowprops={"arrowstyle": "-", "color": "C3"})
            metadata["v_avg_peak"] = f"{t_pk!r} {v_pk!r}"
    _time_axes(ax, V_LABEL)
    _suptitle(fig, "depth-averaged and surface velocity", title)
    return _save(fig, path, dpi, metadata)


def section_snapshots(fh: Any, names: list[str], path: Path, title: str,
                      dpi: int = DPI) -> list[Path]:
    """f_i(y, z) of the cross-section at each profile time (rows: species, columns: times),
    with the in-plane velocity (u_y, u_z) as arrows: the paper's DEM snapshots (for the box:
    its y-z slice at x = 0)."""
    snaps = sorted(((float(g.attrs["t"]), g) for g in fh["snapshots"].values()),
                   key=lambda p: p[0])

    def plane(g: Any) -> tuple:
        return g["z"][:], g["y"][:], g["u_z"][:], g["u_y"][:], ""

    box = any("xy_x" in g for _, g in snaps)
    return _slice_figure(snaps, names, plane, "$z/d$", path,
                         "y-z slice at x = 0" if box else "cross-section snapshots", title, dpi)


def surface_relief(fh: Any, cols: dict[str, np.ndarray], path: Path, title: str,
                   dpi: int = DPI) -> list[Path]:
    """The free surface: its relief eta(z) = y_surface - h at each profile time (left; for the
    box along its y-z slice at x = 0), and the relief's rms, max |eta| and z-mode 1 against t
    (right, from diagnostics.csv)."""
    snaps = sorted(((float(g.attrs["t"]), g) for g in fh["snapshots"].values()
                    if "eta" in g), key=lambda p: p[0])
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    for (t, g), colour in zip(snaps, time_colours(len(snaps)), strict=True):
        z, eta = g["z"][:], g["eta"][:]
        zs, first = np.unique(np.round(z, 9), return_index=True)
        ax.plot(zs, eta[first], color=colour, label=f"t = {t:g}")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("$z/d$")
    ax.set_ylabel(r"relief $\eta = y_{surface} - h$ $(d)$")
    ax.legend(fontsize=7, ncol=2)
    for key, label in (("relief_max", r"max $|\eta|$"), ("relief_rms", r"rms $\eta$"),
                       ("relief_1", r"$z$-mode 1 of $\eta$")):
        if key in cols:
            bx.semilogy(cols["t"], np.maximum(cols[key], 1e-12), label=label)
    if "relief_max" in cols and cols["relief_max"].max() > 0:
        bx.set_ylim(bottom=1e-5 * cols["relief_max"].max())  # not the flat start's round-off
    _time_axes(bx, "relief $(d)$")
    bx.legend(fontsize=7)
    _suptitle(fig, "free surface", title)
    return _save(fig, path, dpi)


def box_xy_snapshots(fh: Any, names: list[str], path: Path, title: str,
                     dpi: int = DPI) -> list[Path]:
    """f_i(x, y) of the box's x-y slice at z = 0 at each profile time (rows: species, columns:
    times), with the in-plane velocity minus its slice average along x (u_x - <u_x>, u_y) as
    arrows (the downslope shear itself would hide the rolls): the paper's x-y DEM snapshots."""
    snaps = sorted(((float(g.attrs["t"]), g) for g in fh["snapshots"].values()
                    if "xy_x" in g), key=lambda p: p[0])

    def plane(g: Any) -> tuple:
        x, y, ux = g["xy_x"][:], g["xy_y"][:], g["xy_u_x"][:]
        _, inv = np.unique(np.round(y, 6), return_inverse=True)
        once = x < x.max() - 1e-9 * max(x.max(), 1.0)  # x = L repeats x = 0 (periodic)
        mean = np.bincount(inv[once], ux[once]) / np.bincount(inv[once])
        return x, y, ux - mean[inv], g["xy_u_y"][:], "xy_"

    return _slice_figure(snaps, names, plane, "$x/d$ (downslope)", path, "x-y slice at z = 0",
                         title, dpi)


def _slice_figure(snaps: list, names: list[str], plane: Any, xlabel: str, path: Path,
                  what: str, title: str, dpi: int) -> list[Path]:
    """A grid of f_i on a slice (rows: species, columns: times) with velocity arrows;
    ``plane(group) -> (horizontal, y, u_horizontal, u_y, key prefix of f)``."""
    import matplotlib.tri as mtri

    plt = pyplot()
    ns, nt = len(names), len(snaps)
    fig, axes = plt.subplots(ns, nt, figsize=(1.9 * nt + 1.2, 2.3 * ns + 0.6), squeeze=False,
                             sharex=True, sharey=True, layout="constrained")
    for j, (t, g) in enumerate(snaps):
        h, y, uh, uy, pre = plane(g)
        tri = mtri.Triangulation(h, y)
        arrows = _lattice(y, h, 12)
        for i, name in enumerate(names):
            ax = axes[i, j]
            im = ax.tripcolor(tri, g[f"{pre}f_{name}"][:], shading="gouraud", cmap=CMAP,
                              vmin=0.0, vmax=1.0)
            if np.abs(uh).max() + np.abs(uy).max() > 0:
                ax.quiver(h[arrows], y[arrows], uh[arrows], uy[arrows], color="w",
                          alpha=0.7, width=0.006)
            ax.set_aspect("equal")
            if i == 0:
                ax.set_title(f"t = {t:g}", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{concentration_label(name, names)}\n$y/d$", fontsize=8)
            if i == ns - 1:
                ax.set_xlabel(xlabel)
    fig.colorbar(im, ax=axes, shrink=0.8, label="concentration")
    _suptitle(fig, what, title)
    return _save(fig, path, dpi)


def _lattice(y: np.ndarray, z: np.ndarray, n: int) -> np.ndarray:
    """Mask of the nodes on a coarse lattice of about n x n of the node levels (for arrows)."""
    ly, lz = np.round(y, 6), np.round(z, 6)
    ys, zs = np.unique(ly), np.unique(lz)
    keep_y = ys[:: max(1, ys.size // n)]
    keep_z = zs[:: max(1, zs.size // n)]
    return np.isin(ly, keep_y) & np.isin(lz, keep_z)
