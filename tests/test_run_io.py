"""A failed write on rank 0 stops every rank with a clear error (no rank left waiting)."""

from mpi4py import MPI

import pytest

from feseg.run import SimulationError, _on_root


@pytest.mark.mpi
def test_root_write_failure_raises_on_every_rank():
    def fails():
        raise OSError("No space left on device")

    with pytest.raises(SimulationError, match="No space left on device"):
        _on_root(MPI.COMM_WORLD, fails)
    done = []
    _on_root(MPI.COMM_WORLD, lambda: done.append(1))
    assert done == ([1] if MPI.COMM_WORLD.rank == 0 else [])


@pytest.mark.mpi
def test_setup_write_failure_is_one_error_on_every_rank(outdir, binary, capfd):
    """OUT/diagnostics.csv is a folder: every rank stops with the same OutputError at set-up
    (no MPI abort, no traceback from the CLI, exit status 2)."""
    from feseg.cli import main
    from feseg.params import load_config
    from feseg.run import OutputError, simulate

    if MPI.COMM_WORLD.rank == 0:
        (outdir / "diagnostics.csv").mkdir(parents=True)
    MPI.COMM_WORLD.Barrier()
    cfg = load_config(binary, ["numerics.t_end=10", "numerics.cells=10"])
    with pytest.raises(OutputError, match=r"diagnostics\.csv"):
        simulate(cfg, outdir, progress=False, prefix="setup_io_")
    toml = outdir / "c.toml"
    if MPI.COMM_WORLD.rank == 0:
        toml.write_text(cfg.to_toml())
    MPI.COMM_WORLD.Barrier()
    assert main(["run", str(toml), "--out", str(outdir), "--quiet"]) == 2
    err = capfd.readouterr().err
    if MPI.COMM_WORLD.rank == 0:
        assert "feseg: output error:" in err and "diagnostics.csv" in err
    assert "Traceback" not in err


@pytest.mark.mpi
def test_progress_and_rejection_lines(binary, capfd, caplog):
    """The progress line never shows a negative wall time or a dt above numerics.dt_max, and a
    rejected step is logged once (rank 0), not once per rank."""
    import logging
    import re

    from feseg.params import load_config
    from feseg.run import simulate

    cfg = load_config(binary, ["numerics.t_end=3000", "numerics.cells=20",
                               "numerics.dt_max=150", "output.progress_every_s=1e-9"])
    with caplog.at_level(logging.INFO, logger="feseg"):
        res = simulate(cfg, None, progress=True, prefix="progress_")
    err = capfd.readouterr().err
    rejected = [r for r in caplog.records if "step rejected" in r.getMessage()]
    if MPI.COMM_WORLD.rank == 0:
        lines = [ln for ln in err.replace("\r", "\n").splitlines() if "wall =" in ln]
        assert len(lines) > 10
        walls = [float(re.search(r"wall = +(-?[\d.]+) s", ln).group(1)) for ln in lines]
        dts = [float(re.search(r"dt = +([\d.e+-]+)", ln).group(1)) for ln in lines]
        assert min(walls) >= 0 and "-0.0" not in err
        assert max(dts) <= 150.0
        assert len(rejected) == res.stats.rejected > 0
    else:
        assert "wall =" not in err and not rejected


def test_a_spatial_undershoot_stops_at_once_instead_of_stalling(binary):
    """A step interface on P1 overshoots [0, 1] in space (docs/stability-1d.md): the run stops
    after three bounds cuts with a message that says so, not after dt has fallen to dt_min."""
    from feseg.params import load_config
    from feseg.run import SimulationError, simulate

    cfg = load_config(binary, ["mixture.initial=heavy-near-base", "mixture.interface_width=0",
                               "numerics.degree=1", "numerics.cells=50",
                               "numerics.bounds_tolerance=1e-3", "numerics.t_end=200"])
    with pytest.raises(SimulationError, match="whatever the step") as e:
        simulate(cfg, None, progress=False, prefix="spatial_")
    assert "under-resolved" in str(e.value) and "numerics.cells" in str(e.value)
