"""gmsh builders of the 2D (y-z) cross-section of the chute, periodic or between side walls.

Quadrilaterals on [0, h] x [0, W] with coordinates (x[0] = y, x[1] = z), the layout of
:func:`feseg.models.section.section_mesh`: ny x nz cells, structured (transfinite + recombine),
graded toward the free surface y = h with the map of :func:`feseg.models.column.interval_mesh`

    y = h [(1 - g) xi + g (1 - (1 - xi)^2)] = h [xi + g xi (1 - xi)],   xi in [0, 1] uniform,

(g = ``grading``: the top cell is (1 - g) times the uniform size, the base cell (1 + g) times)
and, for a flume with side walls, optionally graded toward both walls with the same map on each
half of the width (g_w = ``wall_grading``, symmetric about z = W/2):

    z = W/2 [1 + sign(t) (|t| + g_w |t| (1 - |t|))],   t = 2 s - 1,   s in [0, 1] uniform.

gmsh's transfinite progressions are geometric and cannot give these (arithmetic) spacings, so
the mesh is made uniform and every node is then moved to its mapped position (the maps act on
one coordinate each, so the structure, the periodic node pairs and the physical groups stay).

Physical groups (the ids of :data:`PHYSICAL_GROUPS`): the curves "base" (y = 0), "top" (y = h),
"side_lo" (z = 0), "side_hi" (z = W) and the surface "section". The periodic section declares
side_hi a periodic copy of side_lo (``gmsh.model.mesh.setPeriodic``, translation W in z), so its
nodes on z = 0 and z = W match and the .msh file carries the node pairs ($Periodic).

As a script it writes a .msh file (needs only gmsh and NumPy)::

    python meshes/section.py --ny 48 --nz 40 --grading 0.5 -o section.msh
    python meshes/section.py --walls --wall-grading 0.5 --ny 24 --nz 20 -o flume.msh
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

PHYSICAL_GROUPS = {"base": 1, "top": 2, "side_lo": 3, "side_hi": 4, "section": 10}
GRADING_MAX = 0.9


def surface_map(xi: np.ndarray, grading: float) -> np.ndarray:
    """(1 - g) xi + g (1 - (1 - xi)^2), written xi + g xi (1 - xi) so that 0 and 1 are fixed
    exactly."""
    return xi + grading * xi * (1.0 - xi)


def wall_map(s: np.ndarray, wall_grading: float) -> np.ndarray:
    """The surface map on each half of [0, 1], mirrored: fine cells at both ends, symmetric
    about 1/2 (odd in t = 2 s - 1; 0, 1/2 and 1 are fixed)."""
    t = 2.0 * np.asarray(s) - 1.0
    a = np.abs(t)
    return 0.5 * (1.0 + np.sign(t) * surface_map(a, wall_grading))


def _check(ny: int, nz: int, h: float, width: float, grading: float,
           wall_grading: float) -> None:
    if ny < 1 or nz < 1:
        raise ValueError(f"need ny, nz >= 1 (got {ny}, {nz})")
    if not (h > 0 and width > 0):
        raise ValueError(f"need h, width > 0 (got {h}, {width})")
    for key, g in (("grading", grading), ("wall_grading", wall_grading)):
        if not 0.0 <= g <= GRADING_MAX:
            raise ValueError(f"{key} must be in [0, {GRADING_MAX}] (got {g})")


def translation(dx: float, dy: float, dz: float) -> list[float]:
    """The 4x4 affine matrix (by row) of a translation, for ``gmsh.model.mesh.setPeriodic``."""
    return [1.0, 0.0, 0.0, dx, 0.0, 1.0, 0.0, dy, 0.0, 0.0, 1.0, dz, 0.0, 0.0, 0.0, 1.0]


def entity_at(dim: int, lo: tuple[float, float, float], hi: tuple[float, float, float],
              eps: float) -> int:
    """The one gmsh entity of dimension ``dim`` inside the box [lo - eps, hi + eps]."""
    import gmsh

    found = gmsh.model.getEntitiesInBoundingBox(lo[0] - eps, lo[1] - eps, lo[2] - eps,
                                                hi[0] + eps, hi[1] + eps, hi[2] + eps, dim)
    if len(found) != 1:
        raise RuntimeError(f"expected one entity of dimension {dim} in {lo}..{hi}: {found}")
    return found[0][1]


def map_nodes(fn) -> None:
    """Move every node of the current model to ``fn(xyz)`` ((n, 3) -> (n, 3))."""
    import gmsh

    tags, xyz, _ = gmsh.model.mesh.getNodes()
    new = fn(xyz.reshape(-1, 3).copy())
    for tag, p in zip(tags, new, strict=True):
        gmsh.model.mesh.setNode(int(tag), p.tolist(), [])


def build_section(ny: int, nz: int, h: float, width: float, grading: float = 0.0,
                  wall_grading: float = 0.0, periodic: bool = True,
                  name: str = "section") -> dict[str, int]:
    """Add the meshed cross-section to the current gmsh session as a new model ``name``.

    gmsh must be initialised. The model becomes the current one; the caller writes it
    (``gmsh.write``) or hands it to ``dolfinx.io.gmsh.model_to_mesh`` and removes it.
    ``periodic``: declare z = W a periodic copy of z = 0 (the mesh matches either way).
    Returns :data:`PHYSICAL_GROUPS` (name -> physical tag)."""
    import gmsh

    _check(ny, nz, h, width, grading, wall_grading)
    gmsh.model.add(name)
    occ = gmsh.model.occ
    surf = occ.addRectangle(0.0, 0.0, 0.0, h, width)
    occ.synchronize()
    eps = 1e-6 * min(h, width)
    curves = {"base": entity_at(1, (0, 0, 0), (0, width, 0), eps),
              "top": entity_at(1, (h, 0, 0), (h, width, 0), eps),
              "side_lo": entity_at(1, (0, 0, 0), (h, 0, 0), eps),
              "side_hi": entity_at(1, (0, width, 0), (h, width, 0), eps)}
    mesh = gmsh.model.mesh
    for key, c in curves.items():
        mesh.setTransfiniteCurve(c, (nz if key in ("base", "top") else ny) + 1)
    mesh.setTransfiniteSurface(surf)
    mesh.setRecombine(2, surf)
    if periodic:
        mesh.setPeriodic(1, [curves["side_hi"]], [curves["side_lo"]],
                         translation(0.0, width, 0.0))
    for key, c in curves.items():
        gmsh.model.addPhysicalGroup(1, [c], PHYSICAL_GROUPS[key], name=key)
    gmsh.model.addPhysicalGroup(2, [surf], PHYSICAL_GROUPS["section"], name="section")
    mesh.generate(2)

    def graded(x: np.ndarray) -> np.ndarray:
        x[:, 0] = h * surface_map(x[:, 0] / h, grading)
        if wall_grading > 0:
            x[:, 1] = width * wall_map(x[:, 1] / width, wall_grading)
        return x

    if grading > 0 or wall_grading > 0:
        map_nodes(graded)
    return dict(PHYSICAL_GROUPS)


def build_flume(ny: int, nz: int, h: float, width: float, grading: float = 0.0,
                wall_grading: float = 0.0, name: str = "flume") -> dict[str, int]:
    """The cross-section of a finite-width chute between side walls at z = 0 and z = W
    ("side_lo", "side_hi"): :func:`build_section` without the periodic constraint, graded
    toward both walls by ``wall_grading`` in [0, 0.9] (the wall cells (1 - g_w) times the
    uniform width, the central ones (1 + g_w) times)."""
    return build_section(ny, nz, h, width, grading, wall_grading, periodic=False, name=name)


def write(path: str, build, *args, **kwargs) -> dict[str, int]:
    """Initialise gmsh (if needed), ``build(*args, **kwargs)``, write ``path``, clean up."""
    import gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        groups = build(*args, **kwargs)
        gmsh.write(path)
        gmsh.model.remove()
    finally:
        if own:
            gmsh.finalize()
    return groups


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ny", type=int, default=24, help="cells in y (default 24)")
    p.add_argument("--nz", type=int, default=20, help="cells in z (default 20)")
    p.add_argument("--h", type=float, default=24.0, help="height h in d (default 24)")
    p.add_argument("--width", type=float, default=20.0, help="width W in d (default 20)")
    p.add_argument("--grading", type=float, default=0.0,
                   help="grading toward the surface y = h, in [0, 0.9] (default 0)")
    p.add_argument("--walls", action="store_true",
                   help="side walls: no periodic constraint between z = 0 and z = W")
    p.add_argument("--wall-grading", type=float, default=0.0,
                   help="grading toward both side walls, in [0, 0.9] (default 0)")
    p.add_argument("-o", "--output", default="section.msh", help="the .msh file to write")
    a = p.parse_args(argv)
    try:
        write(a.output, build_section, a.ny, a.nz, a.h, a.width, a.grading, a.wall_grading,
              periodic=not a.walls, name="flume" if a.walls else "section")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    kind = "walled flume" if a.walls else "periodic section"
    print(f"wrote {a.output}: {kind}, {a.ny} x {a.nz} quadrilaterals on [0, {a.h}] x "
          f"[0, {a.width}], grading {a.grading}, wall grading {a.wall_grading}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
