"""feseg.io.plotting and the demos' paper-style figures on small synthetic run folders (no
solver)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from feseg.io import plotting
from feseg.io.output import read_csv
from feseg.io.plotting import plot_run, velocity_peak

DEMOS = Path(__file__).resolve().parents[1] / "demos"

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
T_PEAK = 40.0


def _v_avg(t: np.ndarray) -> np.ndarray:
    """An overshoot with its maximum exactly at T_PEAK (on the grid), then a plateau."""
    return 2.0 * (1 - np.exp(-t / 10)) + np.exp(-((t - T_PEAK) ** 2) / 200)


def write_run(out: Path, names: list[str], profiles: str | None = "both",
              spacetime_f: bool = True) -> np.ndarray:
    """A fake run folder: diagnostics.csv and (unless ``profiles`` is None) profiles.h5."""
    out.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0.0, 100.0, 51)
    h = 20.0 + 0.5 * (1 - np.exp(-t / 20))
    cols = {"t": t, "h": h, "v_avg": _v_avg(t), "v_surface": 1.5 * _v_avg(t),
            "phi_avg": 0.58 - 0.02 * (1 - np.exp(-t / 20))}
    for i, n in enumerate(names):
        cols[f"ycom_{n}"] = h / 2 + (-1) ** i * 3 * (1 - np.exp(-t / 50)) * (len(names) > 1)
    for n in names:
        cols[f"mean_f_{n}"] = np.full_like(t, 1 / len(names))
    for c in ("dt", "steps", "newton_its", "linear_its", "rejected"):
        cols[c] = np.arange(t.size, dtype=float)
    with (out / "diagnostics.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(np.column_stack(list(cols.values())).tolist())
    (out / "config.toml").write_text(
        f'[chute]\ntheta_deg = 25.0\n[mixture]\ninitial = "mixed"\nnames = {names!r}\n'
        f"density_ratios = {[float(i + 1) for i in range(len(names))]!r}\n".replace("'", '"'))
    if profiles is None:
        return t
    xi = np.linspace(0.0, 1.0, 21)
    with h5py.File(out / "profiles.h5", "w") as fh:
        fh.attrs["species"] = names
        kinds = ["raw", "avg"] if profiles == "both" else [profiles]
        for kind in kinds:
            for k, tk in enumerate([10.0, 50.0, 100.0]):
                g = fh.create_group(f"{kind}/{k:03d}")
                g.attrs["t"] = tk
                y = xi * 20.0
                g["y"], g["v_x"] = y, (1 - (1 - xi) ** 1.5) * tk / 10
                g["P"], g["tau"] = 20.0 * (1 - xi), 9.0 * (1 - xi)
                g["I"] = np.where(xi < 1, 0.19, 1.2)  # the surface node is an outlier
                g["phi"] = np.where(xi < 1, 0.56, 0.40)
                g["rho_mix"] = np.full_like(xi, 2.0)
                for i, n in enumerate(names):
                    f = 0.5 + (0.5 - i) * xi * tk / 100 if len(names) > 1 else np.ones_like(xi)
                    g[f"f_{n}"] = f
        st = fh.create_group("spacetime")
        st["t"], st["h"], st["xi"] = t, h, xi
        if spacetime_f:
            for i, n in enumerate(names):
                st[f"f_{n}"] = 0.5 + (0.5 - i) * np.outer(t / 100, xi)
    return t


def _png_text(path: Path) -> dict[str, str]:
    """The tEXt chunks of a PNG."""
    from PIL import Image

    with Image.open(path) as im:
        return dict(im.text)


def _check_pngs(paths: list[Path]) -> None:
    for p in paths:
        data = p.read_bytes()
        assert len(data) > 500 and data[:8] == PNG_SIGNATURE, p


def test_binary_run_writes_five_pngs_and_marks_the_peak(tmp_path):
    import matplotlib.pyplot as plt

    names = ["light", "heavy"]
    t = write_run(tmp_path, names)
    paths = plot_run(tmp_path, dpi=40)
    expected = {"profiles.png", "spacetime_light.png", "spacetime_heavy.png",
                "centre_of_mass.png", "velocity.png"}
    assert {p.name for p in paths} == expected and len(paths) == 5
    assert all(p.parent == tmp_path for p in paths)
    _check_pngs(paths)
    assert plt.get_fignums() == []  # every figure closed
    t_pk, v_pk = (float(x) for x in _png_text(tmp_path / "velocity.png")["v_avg_peak"].split())
    assert t_pk == T_PEAK
    assert v_pk == pytest.approx(_v_avg(np.array([T_PEAK]))[0], rel=1e-9)
    assert (t_pk, v_pk) == velocity_peak(t, read_csv(tmp_path / "diagnostics.csv")["v_avg"])


def test_velocity_peak():
    t = np.linspace(0.0, 10.0, 101)
    v = -((t - 3.7) ** 2)
    assert velocity_peak(t, v) == (pytest.approx(3.7), pytest.approx(0.0))
    v[5] = math.nan
    assert velocity_peak(t, v)[0] == pytest.approx(3.7)
    assert all(math.isnan(x) for x in velocity_peak(t, np.full_like(t, math.nan)))
    assert all(math.isnan(x) for x in velocity_peak(np.empty(0), np.empty(0)))


def test_monodisperse_without_profiles(tmp_path):
    write_run(tmp_path, ["grain"], profiles=None)
    paths = plot_run(tmp_path, dpi=40)
    assert [p.name for p in paths] == ["centre_of_mass.png", "velocity.png"]
    _check_pngs(paths)


def test_monodisperse_raw_profiles_without_spacetime_f(tmp_path):
    write_run(tmp_path, ["grain"], profiles="raw", spacetime_f=False)
    paths = plot_run(tmp_path, dpi=40)
    assert [p.name for p in paths] == ["profiles.png", "centre_of_mass.png", "velocity.png"]
    _check_pngs(paths)


# ------------------------------------------------------------------ the one CSV reader
def test_read_csv_empty_cells_and_header_only(tmp_path):
    """Missing values (DiagnosticsCSV leaves them empty) read as NaN; a header-only CSV as
    empty columns; feseg plot reads with the same function."""
    p = tmp_path / "diagnostics.csv"
    p.write_text("t,h,v_avg\n0,24,0\n10,24.1,\n20,,1.5\n")
    cols = read_csv(p)
    assert list(cols) == ["t", "h", "v_avg"]
    np.testing.assert_array_equal(cols["t"], [0.0, 10.0, 20.0])
    assert np.isnan(cols["v_avg"][1]) and np.isnan(cols["h"][2]) and cols["v_avg"][2] == 1.5
    p.write_text("t,h,v_avg\n")
    assert {k: v.shape for k, v in read_csv(p).items()} == {"t": (0,), "h": (0,), "v_avg": (0,)}
    p.write_text("t,h\n0,24\n10\n")
    with pytest.raises(ValueError, match="line 3"):
        read_csv(p)
    assert plotting.read_csv is read_csv  # no second reader in feseg.io.plotting
    assert not hasattr(plotting, "read_diagnostics")


def test_plot_run_with_empty_cells(tmp_path):
    write_run(tmp_path, ["light", "heavy"], profiles=None)
    p = tmp_path / "diagnostics.csv"
    rows = list(csv.reader(p.open()))
    j = rows[0].index("v_surface")
    for r in rows[1:4]:
        r[j] = ""
    with p.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert {q.name for q in plot_run(tmp_path, dpi=30)} == {"centre_of_mass.png", "velocity.png"}


# ------------------------------------------------------------------ labels and colours
@pytest.fixture
def captured(monkeypatch):
    """The labels, colour maps and legends of every figure plot_run saves, by file name."""
    out: dict[str, dict] = {}
    save = plotting._save

    def spy(fig, path, dpi, metadata=None):
        fig.canvas.draw()
        out[Path(path).name] = _describe(fig)
        return save(fig, path, dpi, metadata)

    monkeypatch.setattr(plotting, "_save", spy)
    return out


def _describe(fig) -> dict:
    from matplotlib.collections import QuadMesh

    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    meshes = [c for a in axes for c in a.collections if isinstance(c, QuadMesh)]
    return {"xlabels": [a.get_xlabel() for a in axes], "ylabels": [a.get_ylabel() for a in axes],
            "colorbar": [b.get_ylabel() for b in bars],
            "cmaps": [m.get_cmap().name for m in meshes], "meshes": meshes}


def test_feseg_plot_labels_and_colours(tmp_path, captured):
    write_run(tmp_path, ["light", "heavy"])
    plot_run(tmp_path, dpi=30)
    st = captured["spacetime_light.png"]
    assert st["xlabels"] == [r"$t\,\sqrt{g/d}$"] and st["ylabels"] == [r"$y/d$"]
    assert st["colorbar"] == ["light concentration $f_L$"]
    assert captured["spacetime_heavy.png"]["colorbar"] == ["heavy concentration $f_H$"]
    assert st["cmaps"] == ["inferno"]
    prof = captured["profiles.png"]
    assert prof["xlabels"][0] == "concentration $f_i$" and "$y/d$" in prof["ylabels"]
    assert r"pressure $P\,d^2/(m_L g)$" in prof["xlabels"]
    assert captured["centre_of_mass.png"]["ylabels"] == [r"$y_{\mathrm{com}}/d$"]
    assert captured["velocity.png"]["xlabels"] == [r"$t\,\sqrt{g/d}$"]


def test_species_symbols():
    assert plotting.concentration_label("light", ["light", "heavy"]) == \
        "light concentration $f_L$"
    assert plotting.species_symbol("medium", ["light", "medium", "heavy"]) == "M"
    assert plotting.species_symbol("s2", ["s1", "s2"]) == r"\mathrm{s2}"  # initials collide
    colours = plotting.time_colours(4)
    assert len(colours) == 4 and colours[0] != colours[-1]


# ------------------------------------------------------------------ space-time maps
def _render(draw, width=3.0, height=6.0, dpi=60):
    """RGB pixels of the axes area of a figure drawn by ``draw(ax)`` (no frame, no ticks)."""
    plt = plotting.pyplot()
    fig = plt.figure(figsize=(width, height), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    draw(ax)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


def test_spacetime_map_has_no_bands():
    """f = xi on 11 vertex rows, drawn 360 px tall: a pixel column changes colour smoothly
    (at least 100 distinct colours), not in 11 constant bands (the old flat cells)."""
    t, xi = np.linspace(0.0, 100.0, 6), np.linspace(0.0, 1.0, 11)
    h = np.full(t.size, 10.0)
    f = np.broadcast_to(xi, (t.size, xi.size)).copy()

    def draw(ax):
        plotting.spacetime_map(ax, t, h, xi, f)
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 10)

    column = _render(draw)[:, 90]
    n_colours = len({tuple(p) for p in column})
    assert n_colours > 100, n_colours

    def flat(ax):  # what feseg plot and casetools drew before: a band per vertex row
        e = plotting.cell_edges
        ax.pcolormesh(e(t), e(xi) * 10.0, f.T, shading="flat", cmap=plotting.CMAP)
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 10)

    assert len({tuple(p) for p in _render(flat)[:, 90]}) <= xi.size + 1


def test_spacetime_mesh_rows_sorted_unique_and_scaled_by_their_h():
    """Non-uniform t, a duplicated row (as a resume may leave) and an unsorted one: the nodes
    are monotone in t, one row per time, y = xi h(t_i) of that row's own h."""
    import matplotlib.pyplot as plt

    t = np.array([0.0, 1.0, 5.0, 20.0, 20.0, 60.0, 40.0])
    h = np.array([24.0, 24.1, 24.5, 25.0, 25.01, 25.3, 25.2])
    xi = np.linspace(0.0, 1.0, 5)
    f = np.arange(t.size)[:, None] * np.ones(xi.size) / t.size
    keep = plotting.spacetime_rows(t, h)
    np.testing.assert_array_equal(keep, [0, 1, 2, 4, 6, 5])
    fig, ax = plt.subplots()
    mesh = plotting.spacetime_map(ax, t, h, xi, f)
    c = mesh.get_coordinates()  # (n_t, n_y, 2) nodes
    plt.close(fig)
    assert mesh._shading == "gouraud"
    assert c.shape == (6, xi.size, 2)
    tt, yy = c[:, :, 0], c[:, :, 1]
    assert np.all(np.diff(tt[:, 0]) > 0)  # monotone, no duplicated row
    np.testing.assert_array_equal(tt[:, 0], [0.0, 1.0, 5.0, 20.0, 40.0, 60.0])
    np.testing.assert_allclose(yy, h[keep][:, None] * xi[None, :])  # each row its own h
    np.testing.assert_array_equal(mesh.get_array().reshape(6, -1), f[keep])
    # one row only: flat cells around it
    fig, ax = plt.subplots()
    m1 = plotting.spacetime_map(ax, t[:1], h[:1], xi, f[:1])
    plt.close(fig)
    assert m1.get_coordinates().shape == (2, xi.size + 1, 2)


# ------------------------------------------------------------------ the demos' figures
def _case(tmp_path, names, ratios, ycom_end):
    """A feseg.cases Case with quaternary-like curves and a /spacetime record."""
    from feseg import cases as ct
    from feseg.params import load_config

    n = len(names)
    cfg = load_config({"mixture": {"names": names, "density_ratios": ratios,
                                   "composition": [1.0 / n] * n}})
    t = np.linspace(0.0, 6000.0, 601)
    h = 24.0 + 1.3 * (1 - np.exp(-t / 60.0))
    cols = {"t": t, "h": h, "v_avg": 6.3 * (1 - np.exp(-t / 100)) - 1e-4 * t}
    for name, y1 in zip(names, ycom_end, strict=True):
        cols[f"ycom_{name}"] = 12.0 + (y1 - 12.0) * (1 - np.exp(-t / 1200.0))
    xi = np.linspace(0.0, 1.0, 41)
    out = tmp_path / "case"
    out.mkdir()
    with h5py.File(out / "profiles.h5", "w") as fh:
        st = fh.create_group("spacetime")
        st["t"], st["h"], st["xi"] = t, h, xi
        for name in names:
            st[f"f_{name}"] = np.clip(0.25 + np.outer(t / 6000, xi - 0.5), 0, 1)
    steady = {"v_avg": 5.36, **{f"ycom_{nm}": y for nm, y in zip(names, ycom_end, strict=True)}}
    case = ct.Case(key="q", title="synthetic", cfg=cfg, outdir=out, cols=cols, t_paper=6000.0,
                   wall_s=0, setup_s=0, solve_s=0, steps=1, rejected=0, warnings=[],
                   steady=steady, exact=dict(zip(names, ycom_end, strict=True)))
    return ct, case


@pytest.mark.parametrize(("names", "ratios", "ycom_end", "marks"), [
    (["s1", "s2", "s3", "s4"], [1.0, 2.0, 3.0, 4.0], [21.5, 14.4, 8.9, 5.7], []),
    (["light", "heavy"], [1.0, 1.5], [17.0, 8.2],
     [("ycom", 0.0, 6.0, "≈6"), ("ycom", 4000.0, 8.0, "≈8")]),
], ids=["quaternary", "hnb_binary"])
def test_case_figure_legends_cover_no_curve(tmp_path, monkeypatch, names, ratios, ycom_end,
                                            marks):
    """Panels (b) and (c): no point of any curve lies under a legend, no legend overlaps
    the axes; the labels and colour map are those of feseg plot."""
    ct, case = _case(tmp_path, names, ratios, ycom_end)
    figs = {}
    plt = ct.pyplot()
    monkeypatch.setattr(plt, "close", lambda fig: figs.setdefault("fig", fig))
    ct.case_figure(case, tmp_path / "fig.png", paper_marks=marks)
    fig = figs["fig"]
    fig.canvas.draw()
    try:
        axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
        info = _describe(fig)
        assert info["cmaps"] == [plotting.CMAP]
        assert info["xlabels"] == [plotting.T_LABEL] * 3
        assert info["ylabels"] == [plotting.Y_LABEL, plotting.YCOM_LABEL, plotting.V_AVG_LABEL]
        assert info["colorbar"] == [plotting.concentration_label(names[0], names)]
        r = fig.canvas.get_renderer()
        for ax in axes[1:]:
            leg = ax.get_legend()
            assert leg is not None
            box = leg.get_window_extent(r)
            assert not box.overlaps(ax.get_window_extent(r))
            assert not box.overlaps(ax.xaxis.label.get_window_extent(r))
            for line in ax.get_lines():
                xy = line.get_xydata()
                if xy.size == 0:
                    continue
                pts = ax.transData.transform(xy)
                inside = ((pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1)
                          & (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1))
                assert not inside.any(), line.get_label()
    finally:
        plt.close("all")
