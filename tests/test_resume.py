"""A killed run keeps what it wrote, and --resume ends with the uninterrupted diagnostics."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from feseg.output import read_csv

CONFIG = """[mixture]
names = ["light", "heavy"]
density_ratios = [1.0, 2.0]
composition = [0.5, 0.5]
[numerics]
t_end = 3000.0
cells = 40
[output]
every = 20.0
checkpoint_every = 200.0
profile_times = [100.0, 2500.0]
progress_every_s = 0.0
"""


def _feseg(*args):
    return [sys.executable, "-m", "feseg.cli", "run", *args, "--quiet"]


@pytest.mark.slow
@pytest.mark.serial
def test_resume_after_kill_matches_uninterrupted(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    full, killed = tmp_path / "full", tmp_path / "killed"
    subprocess.run(_feseg(str(cfg), "--out", str(full)), check=True)
    # slow the victim down so that it is killed mid-run, after a checkpoint
    p = subprocess.Popen(_feseg(str(cfg), "--out", str(killed), "--set", "output.every=0.5"))
    ck = killed / "checkpoint.h5"
    t0 = time.time()
    while not ck.exists() and time.time() - t0 < 120 and p.poll() is None:
        time.sleep(0.05)
    assert p.poll() is None, "run finished before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    written = read_csv(killed / "diagnostics.csv")
    assert written["t"].size > 1  # what was written before the kill survives
    r = subprocess.run(_feseg(str(cfg), "--out", str(killed), "--resume"))
    assert r.returncode == 0
    a, b = read_csv(full / "diagnostics.csv"), read_csv(killed / "diagnostics.csv")
    # the resumed run writes every 20 time units again after the checkpoint; compare there
    sel = np.isin(np.round(b["t"], 6), np.round(a["t"], 6))
    bt = {k: v[sel] for k, v in b.items()}
    keep = bt["t"] > float(written["t"].max()) - 1e-9
    for key in ("h", "v_avg", "ycom_light", "ycom_heavy", "steps", "newton_its"):
        np.testing.assert_allclose(bt[key][keep], a[key][np.isin(a["t"], bt["t"][keep])],
                                   rtol=1e-10, err_msg=key)
    assert a["t"][-1] == b["t"][-1] == 3000.0


def test_resume_refuses_another_layout_or_no_checkpoint(tmp_path):
    """A checkpoint only fits the run that wrote it; the error names the differing key."""
    from feseg.cli import main
    from feseg.params import ConfigError, load_config
    from feseg.run import simulate

    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "o"
    assert main(["run", str(cfg), "--out", str(out), "--resume", "--quiet"]) == 2
    simulate(load_config(cfg, ["numerics.t_end=600"]), out, progress=False,
             prefix="resume_layout_")
    with pytest.raises(ConfigError) as e:
        simulate(load_config(cfg, ["numerics.cells=41"]), out, progress=False, resume=True,
                 prefix="resume_layout2_")
    assert e.value.key == "numerics.cells"
