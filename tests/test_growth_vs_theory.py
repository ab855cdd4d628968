"""The cross-section's growth of one Fourier mode against the linear theory, on a coarse mesh
(benchmarks/growth_vs_theory.py; the demo resolution is in
benchmarks/results/growth_vs_theory.md).

The binary light-near-base column of the demo config (ratio 2, 25°, 50/50, h_min = 24,
p_min = 0.5) is run on 12 cells to t0 = 100; the rightmost eigenpair of the frozen-time problem
at lambda = 10 d (:class:`feseg.analysis.linear_stability.FourierStability`) gives sigma and the
mode. The cross-section (W = 10 d, periodic, 12 x 5 Q2 cells, Galerkin transport, fixed h) starts at
t0 from the column state plus that mode (max |df| = 5e-5), with the body force -R(w0) that
keeps the z-invariant base steady: the same frozen base as the theory. The amplitude of z-mode
1 of the depth-averaged f_light must then grow at sigma.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the benchmarks package lives next to tests/
    sys.path.insert(0, str(ROOT))

from benchmarks import growth_vs_theory as gvt  # noqa: E402


def test_frozen_base_mode_grows_at_the_linear_rate_on_a_coarse_mesh(tmp_path):
    """s = ln(A(150)/A(110))/40 against sigma(t0 = 100) on 12 cells. Measured: sigma =
    2.62040e-3, s = 2.55869e-3, s/sigma - 1 = -2.36 %: the 2 d cells give only 5 Q2 cells per
    wavelength in z, which the Fourier theory resolves exactly (lambda = 20 d on the same cells,
    10 per wavelength: +0.02 %; lambda = 10 d on 24 x 10: -0.14 %, on 48 x 20: -0.01 %, the
    benchmark). The local rate drifts by 0.16 % of sigma over the window (the 2D discrete mode
    is not exactly the 1D one on this mesh, so the seed relaxes). Without the body force (the
    base evolving, the same seed) the 48 x 20 run grows 22 % faster over t = 150-250 than the
    mean of sigma along the column's evolution (benchmark): the freezing is what is tested."""
    case = dataclasses.replace(gvt.CASES["l10_n12_a5e-05_dt2_t200_eig100_frozen"],
                               name="ci_l10_n12_frozen", t_end=150.0)
    gvt.run_case(case, tmp_path)
    t, A, meta = gvt.load_run(case.name, tmp_path)
    sigma = meta["sigma_seed"]
    s = gvt.measured_rate(t, A, 110.0, 150.0)
    assert math.isclose(sigma, 2.6204e-3, rel_tol=1e-3), sigma
    # the known error of this coarse mesh (5 Q2 cells a wavelength; measured -2.36 %), pinned
    # from both sides: a regression pin, the convergence to sigma is the benchmark's (above)
    assert -0.026 < s / sigma - 1.0 < -0.021, (s, sigma)
    # the local rate is constant over the window (the base is frozen, the run linear)
    tm, r = gvt.local_rate(t, A)
    inside = (tm > 110.0) & (tm < 150.0)
    # measured 0.16 %
    assert r[inside].max() - r[inside].min() < 2e-3 * sigma, (r[inside].min(), r[inside].max())
