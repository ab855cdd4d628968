"""The mu(I) well-posedness window (Barker et al. 2015) and the Barker & Gray (2017) partial
regularisation, against the numbers derived independently for the paper's parameters."""

import math

import numpy as np
import pytest

from feseg.params import ConfigError, load_config
from feseg.physics import rheology

MU_S, MU_M, I0 = math.tan(math.radians(20.16)), math.tan(math.radians(37.65)), 0.434


def test_window_of_the_papers_parameters():
    lo, hi = rheology.wellposed_window(MU_S, MU_M, I0)
    assert lo == pytest.approx(0.01603, abs=1e-5) and hi == pytest.approx(1.3065, abs=1e-4)
    C = lambda I: rheology.wellposedness_coefficient(np.asarray(I), MU_S, MU_M, I0)
    # the paper's flows (I_theta = 0.187 at 25 deg, 0.473 at 29 deg) lie inside
    assert C(0.1874) == pytest.approx(-0.376, abs=2e-3) and C(0.4732) == pytest.approx(-0.298,
                                                                                     abs=2e-3)
    assert C(0.5 * lo) > 0 and C(2 * hi) > 0 and C(math.sqrt(lo * hi)) < 0


def test_barker_gray_branch_is_continuous_and_well_posed():
    lo, _ = rheology.wellposed_window(MU_S, MU_M, I0)
    A = rheology.barker_gray_constant(lo, MU_S, MU_M, I0)
    assert A == pytest.approx(7470, rel=1e-3)
    mu = lambda I: rheology.friction_coefficient_regularised(np.asarray(I, dtype=float), MU_S,
                                                             MU_M, I0, lo, A)
    for I, expected in ((1e-3, 0.347), (1e-6, 0.289), (1e-12, 0.228)):
        assert mu(I) == pytest.approx(expected, abs=1e-3)
    assert mu(lo * (1 - 1e-9)) == pytest.approx(float(rheology.friction_coefficient(
        lo, MU_S, MU_M, I0)), rel=1e-7)
    # on the low branch nu = I mu'/mu = mu^2 / (2 alpha): C < 0 down to I -> 0 (alpha < 2)
    I = np.logspace(-12, math.log10(lo) - 1e-6, 200)
    m = mu(I)
    nu = m**2 / (2 * rheology.BG_ALPHA)
    C = 4 * nu**2 - 4 * nu + m**2 * (1 - nu / 2) ** 2
    assert np.all(C < 0) and np.all(np.diff(m) > 0)


def test_ufl_and_numpy_forms_agree():
    import dolfinx_solver  # noqa: F401
    from mpi4py import MPI

    import ufl
    from dolfinx import fem, mesh

    lo, _ = rheology.wellposed_window(MU_S, MU_M, I0)
    A = rheology.barker_gray_constant(lo, MU_S, MU_M, I0)
    msh = mesh.create_interval(MPI.COMM_SELF, 200, [-8.0, 0.0])
    V = fem.functionspace(msh, ("Lagrange", 1))
    s = ufl.SpatialCoordinate(msh)[0]
    I = 10.0**s
    out = fem.Function(V)
    out.interpolate(fem.Expression(rheology.friction_coefficient_regularised(
        I, MU_S, MU_M, I0, lo, A), V.element.interpolation_points))
    x = V.tabulate_dof_coordinates()[:, 0]
    np.testing.assert_allclose(out.x.array, rheology.friction_coefficient_regularised(
        10.0**x, MU_S, MU_M, I0, lo, A), rtol=1e-12)


def test_config_choice_and_the_illposed_fraction_of_a_start_from_rest():
    """At rest (I = 0) the whole JFP layer is ill-posed; the regularised one is not."""
    from feseg.run import simulate

    base = {"mixture": {"names": ["g"], "density_ratios": [1.0], "composition": [1.0]},
            "numerics": {"cells": 10, "t_end": 1.0}, "output": {"progress_every_s": 0.0}}
    with pytest.raises(ConfigError, match=r"rheology\.regularisation"):
        load_config(base, ["rheology.regularisation=tikhonov"])
    fr = {}
    for reg in ("none", "barker-gray-2017"):
        rows = simulate(load_config(base, [f"rheology.regularisation={reg}"]), None,
                        progress=False, prefix=f"wp_{reg.replace('-', '_')}_").rows
        fr[reg] = rows[0]["illposed_fraction"]
    assert fr["none"] == pytest.approx(1.0) and fr["barker-gray-2017"] == 0.0
