"""feseg.plotting on small synthetic run folders (no solver run)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from feseg.plotting import plot_run, read_diagnostics, velocity_peak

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
    assert (t_pk, v_pk) == velocity_peak(t, read_diagnostics(tmp_path / "diagnostics.csv")
                                         ["v_avg"])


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
