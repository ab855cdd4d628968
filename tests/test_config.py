"""Bad input gives one clear line naming the key, and exit status 2 (no traceback)."""

import subprocess
import sys
from pathlib import Path

import pytest

from feseg.cli import main
from feseg.params import ConfigError, load_config, parse_override

BASE = """[mixture]
names = ["light", "heavy"]
density_ratios = [1.0, 2.0]
composition = [0.5, 0.5]
"""


def test_five_line_config_uses_the_paper_defaults(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    cfg = load_config(p)
    assert cfg["chute.theta_deg"] == 25.0 and cfg["segregation.b"] == 0.041
    assert cfg["rheology.I0"] == 0.434 and cfg.n_species == 2


@pytest.mark.parametrize("override,key", [
    ("mixture.composition=[0.6, 0.5]", "mixture.composition"),
    ("mixture.composition=[1.2, -0.2]", "mixture.composition"),
    ("mixture.density_ratios=[1.0, -2.0]", "mixture.density_ratios"),
    ("mixture.density_ratios=[1.0]", "mixture.density_ratios"),
    ("mixture.initial=sideways", "mixture.initial"),
    ("mixture.initial=/no/such/profile.csv", "mixture.initial"),
    ("chute.theta_deg=15", "chute.theta_deg"),
    ("chute.theta_deg=45", "chute.theta_deg"),
    ("numerics.cells=1", "numerics.cells"),
    ("numerics.integrator=rk4", "numerics.integrator"),
    ("rheology.anisotropy=sometimes", "rheology.anisotropy"),
    ("chute.length=3", "chute.length"),
    ("mixture.composition=[nan, nan]", "mixture.composition"),
    ("mixture.density_ratios=[1.0, inf]", "mixture.density_ratios"),
    ("numerics.dt_min=1.0", "numerics.dt_min"),
    ("output.every=1e-7", "output.every"),
    ("segregation.pressure_floor=none", "segregation.pressure_floor"),
    ("output.profile_times=[nan]", "output.profile_times"),
    ("output.profile_times=[100.0, inf]", "output.profile_times"),
    ("mixture.composition=[1.0, 0.0]", "mixture.composition"),
    ("numerics.t_start=6000.0", "numerics.t_start"),
    ("numerics.t_start=-1.0", "numerics.t_start"),
    ("numerics.h_rtol=0.1", "numerics.h_rtol"),
    ("numerics.h_rtol=tight", "numerics.h_rtol"),
])
def test_bad_input_names_the_key(tmp_path, override, key):
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    with pytest.raises(ConfigError) as e:
        load_config(p, [override])
    assert e.value.key == key
    assert key in str(e.value)


def test_theta_error_states_the_allowed_range(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    with pytest.raises(ConfigError, match=r"theta in \(19\.39, 35\.29\) deg"):
        load_config(p, ["chute.theta_deg=15"])


def test_unreadable_profile_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("y,f1\n0,oops\n")
    p = tmp_path / "c.toml"
    p.write_text(BASE + f'initial = "{bad}"\n')
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 2


def test_cli_exits_2_without_traceback(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    r = subprocess.run([sys.executable, "-m", "feseg.cli", "run", str(p), "--set",
                        "mixture.composition=[0.7, 0.7]"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "mixture.composition" in r.stderr and "Traceback" not in r.stderr


def test_override_parsing():
    assert parse_override("numerics.cells=50") == ("numerics.cells", 50)
    assert parse_override("mixture.initial=heavy-near-base") == ("mixture.initial",
                                                                 "heavy-near-base")


def test_composition_tolerance_is_stated_and_thirds_are_accepted(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(BASE.replace('"heavy"]', '"medium", "heavy"]').replace(
        "[1.0, 2.0]", "[1.0, 2.0, 3.0]").replace("[0.5, 0.5]", "[0.333333, 0.333333, 0.333333]"))
    cfg = load_config(p)
    assert sum(cfg["mixture.composition"]) == pytest.approx(1.0, abs=1e-15)
    with pytest.raises(ConfigError, match=r"must sum to 1 within 0.0001 \(got 0.99\)"):
        load_config(p, ["mixture.composition=[0.33, 0.33, 0.33]"])


def test_profile_path_is_relative_to_the_config_folder(tmp_path, monkeypatch):
    folder = tmp_path / "case"
    folder.mkdir()
    (folder / "start.csv").write_text("y,f_light,f_heavy\n0,0.5,0.5\n24,0.5,0.5\n")
    p = folder / "c.toml"
    p.write_text(BASE + 'initial = "start.csv"\n')
    monkeypatch.chdir(tmp_path)  # not the config's folder
    cfg = load_config(p)
    assert cfg["mixture.initial"] == str((folder / "start.csv").resolve())


def test_profile_inventory_differing_from_composition_warns(tmp_path):
    from feseg.run import InventoryWarning, simulate

    csv = tmp_path / "start.csv"
    csv.write_text("y,f_light,f_heavy\n0,0.3,0.7\n24,0.3,0.7\n")
    p = tmp_path / "c.toml"
    p.write_text(BASE + f'initial = "{csv}"\n')
    with pytest.warns(InventoryWarning, match=r"inventory \[0.3, 0.7\] differs"):
        simulate(load_config(p, ["numerics.t_end=1.0", "numerics.cells=10"]), None,
                 progress=False, prefix="inventory_")


@pytest.mark.parametrize("args,text", [
    (["run", "{tmp}"], "is a folder, not a TOML file"),
    (["run", "{cfg}", "--out", "{cfg}"], "--out: cannot write to"),
    (["run", "{cfg}", "--out", "/proc/nope/out"], "--out: cannot write to"),
    (["plot", "{tmp}/missing"], "no such folder"),
])
def test_cli_user_errors_are_one_line(tmp_path, args, text):
    p = tmp_path / "c.toml"
    p.write_text(BASE + "[numerics]\nt_end = 1.0\ncells = 10\n")
    argv = [a.format(tmp=tmp_path, cfg=p) for a in args]
    r = subprocess.run([sys.executable, "-m", "feseg.cli", *argv, "--quiet"][: None if
                       argv[0] == "run" else -1], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert text in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_version():
    r = subprocess.run([sys.executable, "-m", "feseg.cli", "--version"], capture_output=True,
                       text=True)
    assert r.returncode == 0 and r.stdout.startswith("feseg 0.")


@pytest.mark.parametrize("over, expected", [
    ({}, 0.0),                                                      # the column: no in-plane flow
    ({"domain.kind": "cross-section"}, 1e-3),
    ({"domain.kind": "box"}, 1e-3),
    ({"domain.kind": "cross-section", "fluctuations.enabled": True}, 0.0),  # steps land on kicks
    ({"domain.kind": "cross-section", "numerics.plane_rtol": 3e-4}, 3e-4),
])
def test_plane_rtol_auto_resolves_per_model(tmp_path, over, expected):
    """numerics.plane_rtol = "auto" (the default) is PLANE_RTOL_AUTO in the cross-section and the
    box, 0 in the column and with fluctuations; a number is kept."""
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    cfg = load_config(p, over)
    assert cfg["numerics.plane_rtol"] == expected


def test_plane_rtol_rejects_words_other_than_auto(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    with pytest.raises(ConfigError, match=r'numerics\.plane_rtol.*"auto" or a number in \[0, 1\]'):
        load_config(p, {"domain.kind": "cross-section", "numerics.plane_rtol": "tight"})


LNB = {"mixture.initial": "light-near-base"}
TERNARY = {"mixture.names": ["a", "b", "c"], "mixture.density_ratios": [1.0, 2.0, 3.0],
           "mixture.composition": [0.34, 0.33, 0.33]}


@pytest.mark.parametrize("over, expected", [
    # (rheology.pressure_min, numerics.bounds_tolerance, jacobian_lag, jacobian_lag_persists)
    ({}, (1e-3, 1e-3, 1, False)),                                     # the column
    (LNB, (1e-3, 1e-3, 1, False)),                                    # a column does not overturn
    ({"domain.kind": "cross-section"}, (1e-3, 1e-3, 1, False)),       # mixed: no overturn
    ({"domain.kind": "cross-section", **LNB}, (0.5, 5e-3, 1, False)),
    ({"domain.kind": "cross-section", **LNB, **TERNARY}, (1.0, 5e-3, 1, False)),
    ({"domain.kind": "box"}, (1e-3, 1e-3, 10, True)),
    ({"domain.kind": "box", **LNB}, (0.5, 5e-3, 10, True)),
    ({"domain.kind": "box", **LNB, **TERNARY}, (1.0, 5e-3, 3, True)),
    ({"domain.kind": "box", **LNB, "rheology.pressure_min": 0.7, "numerics.jacobian_lag": 1,
      "numerics.jacobian_lag_persists": False, "numerics.bounds_tolerance": 2e-2},
     (0.7, 2e-2, 1, False)),                                          # a value is kept
])
def test_model_defaults_resolve_per_model_and_start(tmp_path, over, expected):
    """The "auto" defaults take the values that carry each scene (docs: README's key table):
    the light-near-base cross-section and box overturn under a lid in tension (floor 0.5, 1.0
    with three species, bounds 5e-3), the box steps with a chord Newton; the resolved numbers are
    what config.toml keeps, and reading it back gives the same configuration."""
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    cfg = load_config(p, over)
    keys = ("rheology.pressure_min", "numerics.bounds_tolerance", "numerics.jacobian_lag",
            "numerics.jacobian_lag_persists")
    assert tuple(cfg[k] for k in keys) == expected
    back = tmp_path / "resolved.toml"
    back.write_text(cfg.to_toml())
    assert load_config(back).sections == cfg.sections


@pytest.mark.parametrize("key, value, allowed", [
    ("rheology.pressure_min", "low", r"a number in \(0, 1\]"),
    ("numerics.bounds_tolerance", "loose", r"a number in \[0, 0.5\]"),
    ("numerics.jacobian_lag", "often", r"an integer in \[1, 100\]"),
    ("numerics.jacobian_lag_persists", "yes", "true or false"),
])
def test_model_defaults_reject_words_other_than_auto(tmp_path, key, value, allowed):
    p = tmp_path / "c.toml"
    p.write_text(BASE)
    with pytest.raises(ConfigError, match=rf'{key}: must be "auto" or {allowed}'):
        load_config(p, {key: value})


CONFIGS = sorted((Path(__file__).resolve().parent.parent / "demos" / "configs").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_shipped_config_loads(path):
    """Every config in demos/configs is valid as shipped (the walled flume's with the pressure
    floor its lid needs)."""
    cfg = load_config(path)
    assert cfg["numerics.t_end"] > 0.0
    if path.stem.startswith("flume"):
        assert cfg["domain.sides"] == "no-slip" and cfg["rheology.pressure_min"] == 0.5
