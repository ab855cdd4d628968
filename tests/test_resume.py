"""A killed run keeps what it wrote, and --resume ends with the uninterrupted diagnostics."""

import os
import signal
import subprocess
import sys
import time

from mpi4py import MPI

import numpy as np
import pytest
from helpers import BINARY

from feseg.io.output import read_csv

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
checkpoint_wall_s = 0.0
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


def test_resume_refuses_other_physics_and_allows_a_longer_run(tmp_path):
    """Only numerics.t_end and output.* may change on --resume; the message names the key and
    shows both values as plain numbers."""
    from feseg.params import ConfigError, load_config
    from feseg.run import simulate

    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "o"
    simulate(load_config(cfg, ["numerics.t_end=600"]), out, progress=False, prefix="rp_")
    for over, key in (("chute.theta_deg=29", "chute.theta_deg"),
                      ("segregation.c=2.5", "segregation.c"),
                      ("numerics.v_rtol=0.01", "numerics.v_rtol")):
        with pytest.raises(ConfigError) as e:
            simulate(load_config(cfg, ["numerics.t_end=800", over]), out, progress=False,
                     resume=True, prefix="rp2_")
        assert e.value.key == key
        assert "np." not in str(e.value)
    with pytest.raises(ConfigError, match=r"numerics.cells: is 41.0 here but 40.0"):
        simulate(load_config(cfg, ["numerics.cells=41"]), out, progress=False, resume=True,
                 prefix="rp3_")
    # a finished run leaves its checkpoint at t_end (not at the last multiple of
    # checkpoint_every, 400), so the longer run goes on from 600: it writes only the rows after
    # 600 and ends where the one-piece run does, to the step control's tolerance (the run to
    # 600 landed a step on t = 600, which the one-piece run steps through)
    import h5py

    with h5py.File(out / "checkpoint.h5") as fh:
        assert fh.attrs["t"] == 600.0 and fh.attrs["steps"] > 0
    res = simulate(load_config(cfg, ["numerics.t_end=800", "output.every=50"]), out,
                   progress=False, resume=True, prefix="rp4_")
    assert res.t == 800.0
    assert "t_end = 800.0" in (out / "config.toml").read_text()
    whole = simulate(load_config(cfg, ["numerics.t_end=800", "output.every=50"]),
                     tmp_path / "whole", progress=False, prefix="rp5_")
    assert [r["t"] for r in res.rows] == [r["t"] for r in whole.rows if r["t"] > 600.0]
    assert abs(res.rows[-1]["steps"] - whole.rows[-1]["steps"]) <= 1
    for key in ("h", "v_avg", "ycom_light"):
        assert res.rows[-1][key] == pytest.approx(whole.rows[-1][key], rel=1e-3), key


@pytest.mark.slow
@pytest.mark.serial
def test_ctrl_c_stops_cleanly_and_resumes(tmp_path):
    """SIGINT: one message, exit 130, no traceback, a checkpoint at the current t (before the
    first scheduled one), and --resume ends on the uninterrupted diagnostics."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG.replace("checkpoint_every = 200.0", "checkpoint_every = 2500.0"))
    full, cut = tmp_path / "full", tmp_path / "cut"
    subprocess.run(_feseg(str(cfg), "--out", str(full)), check=True)
    p = subprocess.Popen(_feseg(str(cfg), "--out", str(cut), "--set", "output.every=0.5"),
                         stderr=subprocess.PIPE, text=True)
    csv = cut / "diagnostics.csv"
    t0 = time.time()
    while (not csv.exists() or csv.stat().st_size < 20000) and time.time() - t0 < 120:
        time.sleep(0.05)
    assert p.poll() is None, "run finished before it could be interrupted"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted at t =" in err and "Traceback" not in err and "PETSc" not in err
    assert (cut / "checkpoint.h5").exists()
    r = subprocess.run(_feseg(str(cfg), "--out", str(cut), "--resume"))
    assert r.returncode == 0
    a, b = read_csv(full / "diagnostics.csv"), read_csv(cut / "diagnostics.csv")
    for key in ("h", "v_avg", "ycom_light", "ycom_heavy"):
        np.testing.assert_allclose(b[key][-1], a[key][-1], rtol=1e-9, err_msg=key)


def _partition_case():
    return {"mixture": {**BINARY, "initial": "heavy-near-base"},
            "numerics": {"t_end": 300.0, "cells": 30},
            "output": {"every": 50.0, "checkpoint_every": 100.0, "checkpoint_wall_s": 0.0,
                       "profile_times": [250.0],
                       "progress_every_s": 0.0, "xdmf_every": 1e4}}


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="needs 2 ranks to change the partition")
@pytest.mark.parametrize("first", ["serial", "parallel"])
def test_resume_on_another_number_of_ranks(outdir, first):
    """A checkpoint written on 1 rank resumes on 2, and one written on 2 resumes on 1; both end
    on the uninterrupted serial run (the checkpoint is stored by original cell, not by rank)."""
    from feseg.params import load_config
    from feseg.run import simulate

    world, rank0 = MPI.COMM_WORLD, MPI.COMM_WORLD.rank == 0
    cfg = load_config(_partition_case())
    ref = simulate(cfg, None, comm=MPI.COMM_SELF, progress=False,
                   prefix=f"part_ref_{first}_").rows[-1] if rank0 else None
    comm_a, comm_b = (MPI.COMM_SELF, world) if first == "serial" else (world, MPI.COMM_SELF)
    out = outdir / first
    if comm_a is world or rank0:
        simulate(cfg, out, comm=comm_a, progress=False, stop_after_steps=46,
                 prefix=f"part_a_{first}_")
    world.Barrier()
    if comm_b is world or rank0:
        res = simulate(cfg, out, comm=comm_b, progress=False, resume=True,
                       prefix=f"part_b_{first}_")
        if rank0:
            got = res.rows[-1]
            for key in ("h", "v_avg", "ycom_light", "ycom_heavy", "steps"):
                assert got[key] == pytest.approx(ref[key], rel=1e-9), key
    world.Barrier()


def test_checkpoints_within_checkpoint_wall_s_are_held_back(tmp_path, monkeypatch):
    """``output.checkpoint_wall_s``: a run to t = 500 with checkpoint_every = 100 writes its
    four due checkpoints and the one at t_end with 0 s, and only the one at t_end with 10^6 s
    (the due ones are kept in memory, each replaced by the next); the two files hold the same
    checkpoint (t = 500, the same states, counters and controller), and --resume to 600 from
    either ends on the same row. A run cut short (stop_after_steps, the tests' stand-in for a
    kill) writes none."""
    import h5py

    from feseg.params import load_config
    from feseg.run import simulate
    from feseg.stepping import checkpoint

    writes = []
    real = checkpoint.write
    monkeypatch.setattr(checkpoint, "write", lambda *a: (writes.append(a[4].newest.t), real(*a)))
    raw = {"mixture": {**BINARY},
           "numerics": {"t_end": 500.0, "cells": 20},
           "output": {"every": 50.0, "checkpoint_every": 100.0, "profile_times": [],
                      "progress_every_s": 0.0, "xdmf_every": 1e4}}
    stored, ends = {}, {}
    for wall_s in (0.0, 1e6):
        cfg = {**raw, "output": {**raw["output"], "checkpoint_wall_s": wall_s}}
        writes.clear()
        simulate(load_config(cfg), tmp_path / str(wall_s), progress=False, prefix="ckwall_")
        stored[wall_s] = list(writes)
        with h5py.File(tmp_path / str(wall_s) / "checkpoint.h5", "r") as fh:
            ends[wall_s] = ({k: v for k, v in fh.attrs.items() if k != "config"},
                            [fh[f"state_{j}"][()] for j in range(len(fh["hist_t"]))])
        longer = load_config(cfg, ["numerics.t_end=600"])
        res = simulate(longer, tmp_path / str(wall_s), progress=False, resume=True,
                       prefix="ckwall_")
        ends[wall_s] += (res.rows[-1],)
    assert len(stored[0.0]) == 5 and [int(t // 100) for t in stored[0.0]] == [1, 2, 3, 4, 5]
    assert stored[0.0][-1] == 500.0
    assert stored[1e6] == stored[0.0][-1:]
    (a0, s0, r0), (a1, s1, r1) = ends[0.0], ends[1e6]
    assert a0 == a1 and all(np.array_equal(x, y) for x, y in zip(s0, s1, strict=True))
    assert r0 == r1
    writes.clear()
    cfg = {**raw, "output": {**raw["output"], "checkpoint_wall_s": 1e6}}
    simulate(load_config(cfg), tmp_path / "cut", progress=False, stop_after_steps=20,
             prefix="ckwall_")
    assert writes == [] and not (tmp_path / "cut" / "checkpoint.h5").exists()


def test_a_checkpoint_without_a_newer_sub_key_resumes(tmp_path):
    """A checkpoint written before ``mixture.perturbation.min_wavelength`` existed (its stored
    config lacks the sub-key) resumes when the key is at its default, and is refused when not."""
    import h5py

    from feseg.params import ConfigError, load_config
    from feseg.run import simulate

    raw = {"mixture": {**BINARY},
           "numerics": {"t_end": 200.0, "cells": 20},
           "output": {"every": 50.0, "checkpoint_every": 100.0, "checkpoint_wall_s": 0.0,
                      "profile_times": [], "progress_every_s": 0.0, "xdmf_every": 1e4}}
    simulate(load_config(raw), tmp_path, progress=False, prefix="cknew_")
    with h5py.File(tmp_path / "checkpoint.h5", "r+") as fh:
        toml = fh.attrs["config"]
        assert "min_wavelength = 2.0" in toml
        fh.attrs["config"] = "\n".join(line.replace(", min_wavelength = 2.0", "")
                                        for line in toml.splitlines())
    res = simulate(load_config(raw, ["numerics.t_end=250"]), tmp_path, progress=False,
                   resume=True, prefix="cknew_")
    assert res.rows[-1]["t"] == pytest.approx(250.0)
    other = load_config(raw, ["numerics.t_end=300", "mixture.perturbation={amplitude = 0.0, "
                              "mode = 1, shift = 0.0, seed = 0, min_wavelength = 4.0}"])
    with pytest.raises(ConfigError, match=r"mixture\.perturbation"):
        simulate(other, tmp_path, progress=False, resume=True, prefix="cknew_")


def test_a_second_signal_stops_within_the_newton_iteration(tmp_path):
    """The first SIGTERM waits for the step, a second one ends the run inside the current
    Newton iteration (here from inside SNES's residual callback, which PETSc turns into its
    own error): Interrupted, the checkpoint held in memory (the wall gate shut) written and
    named, the handlers restored."""
    import h5py

    from feseg.models.column import ChuteModel
    from feseg.params import load_config
    from feseg.run import Interrupted, simulate

    armed = [False]

    class Model(ChuteModel):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            vec, (fn, args, kwargs) = self.snes.getFunction()

            def residual(snes, x, f):
                if armed[0]:
                    armed[0] = False
                    os.kill(os.getpid(), signal.SIGTERM)  # the first: wait for the step
                    os.kill(os.getpid(), signal.SIGTERM)  # the second: stop now
                fn(snes, x, f, *(args or ()), **(kwargs or {}))

            self.snes.setFunction(residual, vec)

    def arm(t, dt, a):
        if a.why is None and t > 250.0 and not armed[0] and not hasattr(arm, "done"):
            armed[0], arm.done = True, True

    before = signal.getsignal(signal.SIGTERM)
    import tomllib

    cfg = load_config(tomllib.loads(CONFIG), ["numerics.t_end=600",
                                              "output.checkpoint_every=100",
                                              "output.checkpoint_wall_s=1e6"])
    with pytest.raises(Interrupted, match="stopped during the step from t = ") as e:
        simulate(cfg, tmp_path, progress=False, prefix="abort_", model_class=Model,
                 on_attempt=arm)
    import re

    t_step, t_ck = (float(v) for v in re.search(
        r"from t = ([\d.]+) \(the last checkpoint, t = ([\d.]+), kept", str(e.value)).groups())
    assert t_step > 250.0 and 200.0 <= t_ck <= t_step  # the one due past 200 or 300
    with h5py.File(tmp_path / "checkpoint.h5") as fh:
        assert fh.attrs["t"] == pytest.approx(t_ck, rel=1e-5)  # the message has 6 digits
    assert signal.getsignal(signal.SIGTERM) is before
