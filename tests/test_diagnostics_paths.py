"""The one-assembly diagnostics of :class:`feseg.models.column.ChuteModel` equal the per-quantity
ones.

``scalars`` assembles every functional as one vector form, ``profiles``/``xdmf_fields`` evaluate
every profile field with one Expression: the numbers must be the same, bit for bit, as one
``assemble_scalar`` per functional and one ``Function.interpolate`` per field (the outputs of a
run stay the same files). Marked ``mpi``: under ``mpiexec -n 2`` the partitioned assembly and
the gather are compared too.
"""

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem
from helpers import BINARY, run

N_SPECIES = {
    1: {"names": ["grain"], "density_ratios": [1.0], "composition": [1.0]},
    2: {**BINARY},
    3: {"names": ["a", "b", "c"], "density_ratios": [1.0, 1.5, 2.0],
        "composition": [0.3, 0.3, 0.4]},
}


def _old_scalars(model) -> tuple[np.ndarray, float]:
    """The functionals as before (one assemble_scalar each, summed over ranks) and v_surface
    (v_x interpolated on V1, at the top vertex)."""
    cl = model.closures(model.w_tmp)
    dx = ufl.Measure("dx", domain=model.msh, metadata={"quadrature_degree": 3 * model.k + 2})
    y = ufl.SpatialCoordinate(model.msh)[0]
    forms = [1.0 * dx(domain=model.msh), cl.u[0] * dx, cl.phi * dx,
             model.illposed_indicator(cl.I) * dx]
    for fi in cl.f:
        forms += [cl.phi * fi * dx, y * cl.phi * fi * dx, fi * dx]
    loc = np.array([fem.assemble_scalar(fem.form(F)) for F in forms])
    glob = np.empty_like(loc)
    model.comm.Allreduce(loc, glob, op=MPI.SUM)
    vx = fem.Function(model.V1)
    vx.interpolate(fem.Expression(cl.u[0], model.V1.element.interpolation_points,
                                  comm=model.comm))
    vs = vx.x.array[model._top] if model._top >= 0 else -np.inf
    return glob, model.comm.allreduce(vs, op=MPI.MAX)


def _old_fields(model) -> dict[str, np.ndarray]:
    """Each profile field interpolated on its own (every local dof)."""
    cl = model.closures(model.w_tmp)
    fields = {"v_x": cl.u[0], "P": cl.p, "tau": cl.tau[0, 1], "I": cl.I, "phi": cl.phi,
              "rho_mix": cl.rho_mix}
    for name, fi in zip(model.cfg.names, cl.f, strict=True):
        fields[f"f_{name}"] = fi
    out = {}
    for n, e in fields.items():
        fn = fem.Function(model.V1)
        fn.interpolate(fem.Expression(e, model.V1.element.interpolation_points,
                                      comm=model.comm))
        out[n] = fn.x.array.copy()
    return out


@pytest.mark.mpi
@pytest.mark.parametrize("n", [1, 2, 3])
def test_one_assembly_equals_one_form_each(n):
    """scalars(), profiles() and xdmf_fields() on a developed (sheared, segregating) state and
    on a rescaled one equal the per-quantity evaluations exactly."""
    base = {"mixture": N_SPECIES[n], "output": {"progress_every_s": 0.0}}
    res = run(base, numerics__t_end=60.0, numerics__cells=24, prefix=f"paths{n}_")
    model = res.model
    for state in (model.w.x.array.copy(), 1.01 * model.w.x.array):
        model.w_tmp.x.array[:] = state
        ref, vs = _old_scalars(model)
        glob = np.empty_like(ref)
        model.comm.Allreduce(model._scalar_integrals(), glob, op=MPI.SUM)
        np.testing.assert_array_equal(glob, ref)
        sc = model.scalars()
        assert sc["v_surface"] == vs
        assert sc["v_avg"] == ref[1] / ref[0] and sc["phi_avg"] == ref[2] / ref[0]
        old = _old_fields(model)
        for fn in model.xdmf_fields():
            np.testing.assert_array_equal(fn.x.array, old[fn.name], err_msg=fn.name)
        prof = model.profiles()
        n_owned = model.n_owned
        gathered = {k: model.comm.gather(v[:n_owned], root=0) for k, v in old.items()}
        if model.comm.rank == 0:
            assert list(prof) == [*old, "y"]
            for k, v in gathered.items():
                np.testing.assert_array_equal(prof[k], np.concatenate(v)[model._order],
                                              err_msg=k)
            f_only = model.profiles(fields=[f"f_{name}" for name in model.cfg.names])
            assert list(f_only) == [f"f_{name}" for name in model.cfg.names] + ["y"]
        else:
            assert prof is None
            model.profiles(fields=[f"f_{name}" for name in model.cfg.names])


def _old_mean_phi(model) -> float:
    """mean(phi) as before: the length and phi integrals, one assemble_scalar each."""
    cl = model.closures(model.w_tmp)
    dx = ufl.Measure("dx", domain=model.msh, metadata={"quadrature_degree": 3 * model.k + 2})
    loc = np.array([fem.assemble_scalar(fem.form(F)) for F in (1.0 * dx(domain=model.msh),
                                                                cl.phi * dx)])
    glob = np.empty_like(loc)
    model.comm.Allreduce(loc, glob, op=MPI.SUM)
    return float(glob[1] / glob[0])


@pytest.mark.mpi
@pytest.mark.parametrize("n", [1, 2, 3])
def test_layer_height_and_reused_profile_values(n):
    """mean_packing_fraction (one vector assembly) equals the per-form integrals bit for bit,
    and the profile values evaluated once per state follow every change of the state, the grid
    height and the constants (each time the per-field interpolation, bit for bit)."""
    base = {"mixture": N_SPECIES[n], "output": {"progress_every_s": 0.0}}
    res = run(base, numerics__t_end=60.0, numerics__cells=24, prefix=f"reuse{n}_")
    model = res.model
    state = model.w.x.array.copy()
    for s in (state, 1.01 * state):
        phi = model.mean_packing_fraction(s)
        model.w_tmp.x.array[:] = s
        assert phi == _old_mean_phi(model)

    def check() -> None:
        _, vs = _old_scalars(model)
        old = _old_fields(model)
        assert model.scalars()["v_surface"] == vs  # first of this state: the top cell alone
        model.profiles()  # evaluated and kept
        assert model.scalars()["v_surface"] == vs  # from the kept values
        for fn in model.xdmf_fields():
            np.testing.assert_array_equal(fn.x.array, old[fn.name], err_msg=fn.name)

    h = model.h
    model.w_tmp.x.array[:] = state
    check()
    model.w_tmp.x.array[:] = 0.99 * state  # another state
    check()
    model.set_height(1.02 * h)  # another grid
    check()
    cos = model.par["cos"].value.copy()
    model.par["cos"].value = 0.9 * cos  # another constant
    check()
    model.par["cos"].value = cos
    model.set_height(h)
    check()


def test_reduction_is_the_running_sum():
    """The terms' reduction of the diagnostics (np.add.reduce along axis 0 from -0.0) is the
    running sum np.cumsum(..., axis=0)[-1] bit for bit, signed zeros included, the property the
    one-assembly functionals rest on (a NumPy that summed pairwise here would break it)."""
    rng = np.random.default_rng(3)
    for n_terms in (1, 2, 7, 8, 9, 64, 500, 4097):
        for n in (2, 7, 10, 13):
            t = rng.standard_normal((n_terms, n)) * 10.0 ** rng.integers(-8, 8, (n_terms, n))
            t[rng.random(t.shape) < 0.2] = -0.0
            t[:, 0] = -0.0
            t[:, 1] = 0.0
            a = np.add.reduce(t, axis=0, initial=-0.0)
            b = np.cumsum(t, axis=0)[-1]
            assert a.tobytes() == b.tobytes(), (n_terms, n)


def test_interpolating_polynomial_is_the_plain_sum():
    """History.polynomial (in place, Python-float weights) gives the bits of
    sum(l_j u_j) with timestepping.lagrange_weights, for the states and h (also -0.0)."""
    from feseg.stepping.stepper import History, State
    from feseg.stepping.timestepping import lagrange_weights

    rng = np.random.default_rng(5)
    for _ in range(300):
        hist = History(2)
        times = np.cumsum(rng.random(3) * 10.0 ** rng.integers(-3, 3))
        for tj in times:
            x = rng.standard_normal(40) * 10.0 ** rng.integers(-5, 5)
            x[rng.random(40) < 0.3] = rng.choice([0.0, -0.0])
            hist.push(State(float(tj), x, float(rng.random() * 30)))
        t = float(times[-1] + rng.random() * (times[-1] - times[0] + 1.0))
        for n in (2, 3):
            sts = hist.states[:n]
            w = lagrange_weights([s.t for s in sts], t)
            x = sum(wj * s.x for wj, s in zip(w, sts, strict=True))
            h = float(sum(wj * s.h for wj, s in zip(w, sts, strict=True)))
            p = hist.polynomial(t, n)
            assert p.x.tobytes() == x.tobytes() and np.float64(p.h).tobytes() == \
                np.float64(h).tobytes()
