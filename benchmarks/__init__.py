"""feseg's benchmarks: each result in ``benchmarks/results`` with the command that made it."""

#: the step controller the 2D/3D studies were measured with: the species and velocity errors
#: only, ``numerics.plane_rtol = 0`` (its default until the in-plane tolerance became "auto",
#: docs/work-precision-2d.md section 2). A study that pins it keeps its documented numbers.
STUDY_CONTROLLER = {"numerics.plane_rtol": 0.0}
