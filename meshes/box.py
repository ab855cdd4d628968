"""gmsh builder of the 3D periodic box of the chute.

Hexahedra on [0, L] x [0, h] x [0, W] with coordinates (x, y, z) (x downslope, y normal to the
base, z cross-slope), the layout of :func:`feseg.models.box.box_mesh`: nx x ny x nz cells,
structured (transfinite + recombine), graded toward the free surface y = h with the map of
:func:`feseg.models.column.interval_mesh`

    y = h [(1 - g) xi + g (1 - (1 - xi)^2)] = h [xi + g xi (1 - xi)],   xi in [0, 1] uniform

(made uniform by gmsh, then every node moved in y: gmsh's geometric progressions cannot give
this spacing). x = L and z = W are declared periodic copies of x = 0 and z = 0
(``gmsh.model.mesh.setPeriodic``, translations L and W), so the nodes on opposite faces match.

Physical groups (:data:`PHYSICAL_GROUPS`): the surfaces "base" (y = 0), "top" (y = h), "x_lo"
(x = 0), "x_hi" (x = L), "z_lo" (z = 0), "z_hi" (z = W) and the volume "box". z_lo and z_hi
have the ids of the section's side_lo and side_hi (:mod:`section`).

As a script it writes a .msh file (needs only gmsh and NumPy)::

    python meshes/box.py --nx 20 --ny 24 --nz 20 --grading 0.5 -o box.msh
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np


def _sibling(name: str):
    """The builder script ``meshes/<name>.py`` next to this one, loaded by its path (this file
    runs as a script and is loaded by path by :func:`feseg.fem.gmsh_mesh.builders`)."""
    spec = importlib.util.spec_from_file_location(f"_feseg_meshes_{name}",
                                                  Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# the surface grading map, the periodic translation and the node mover of the section
section = _sibling("section")
surface_map, GRADING_MAX = section.surface_map, section.GRADING_MAX

PHYSICAL_GROUPS = {"base": 1, "top": 2, "z_lo": 3, "z_hi": 4, "x_lo": 5, "x_hi": 6, "box": 10}


def build_box(nx: int, ny: int, nz: int, length: float, h: float, width: float,
              grading: float = 0.0, periodic: bool = True, name: str = "box") -> dict[str, int]:
    """Add the meshed box to the current gmsh session as a new model ``name``.

    gmsh must be initialised. The model becomes the current one; the caller writes it
    (``gmsh.write``) or hands it to ``dolfinx.io.gmsh.model_to_mesh`` and removes it.
    ``periodic``: declare x = L and z = W periodic copies of x = 0 and z = 0 (the structured
    mesh matches either way). Returns :data:`PHYSICAL_GROUPS` (name -> physical tag)."""
    import gmsh

    if min(nx, ny, nz) < 1:
        raise ValueError(f"need nx, ny, nz >= 1 (got {nx}, {ny}, {nz})")
    if not (length > 0 and h > 0 and width > 0):
        raise ValueError(f"need length, h, width > 0 (got {length}, {h}, {width})")
    if not 0.0 <= grading <= GRADING_MAX:
        raise ValueError(f"grading must be in [0, {GRADING_MAX}] (got {grading})")
    gmsh.model.add(name)
    occ = gmsh.model.occ
    vol = occ.addBox(0.0, 0.0, 0.0, length, h, width)
    occ.synchronize()
    ext = np.array([length, h, width])
    eps = 1e-6 * ext.min()

    def face(axis: int, at: float) -> int:
        lo, hi = np.full(3, -eps), ext + eps
        lo[axis], hi[axis] = at - eps, at + eps
        found = gmsh.model.getEntitiesInBoundingBox(*lo, *hi, 2)
        if len(found) != 1:
            raise RuntimeError(f"expected one face at x[{axis}] = {at}: {found}")
        return found[0][1]

    faces = {"x_lo": face(0, 0.0), "x_hi": face(0, length), "base": face(1, 0.0),
             "top": face(1, h), "z_lo": face(2, 0.0), "z_hi": face(2, width)}
    mesh = gmsh.model.mesh
    n = (nx, ny, nz)
    for _, c in gmsh.model.getEntities(1):
        box = np.array(gmsh.model.getBoundingBox(1, c))
        axis = int(np.argmax(box[3:] - box[:3]))
        mesh.setTransfiniteCurve(c, n[axis] + 1)
    for _, s in gmsh.model.getEntities(2):
        mesh.setTransfiniteSurface(s)
        mesh.setRecombine(2, s)
    mesh.setTransfiniteVolume(vol)
    mesh.setRecombine(3, vol)
    for key, s in faces.items():
        gmsh.model.addPhysicalGroup(2, [s], PHYSICAL_GROUPS[key], name=key)
    gmsh.model.addPhysicalGroup(3, [vol], PHYSICAL_GROUPS["box"], name="box")
    mesh.generate(3)
    if periodic:
        # after meshing: gmsh then records the node pairs of the (matching) structured faces;
        # before, the transfinite constraint of a slave face overrides the copy of its master
        # and only the edge and corner nodes are paired
        mesh.setPeriodic(2, [faces["x_hi"]], [faces["x_lo"]],
                         section.translation(length, 0.0, 0.0))
        mesh.setPeriodic(2, [faces["z_hi"]], [faces["z_lo"]],
                         section.translation(0.0, 0.0, width))
    if grading > 0:
        def graded(x: np.ndarray) -> np.ndarray:
            x[:, 1] = h * surface_map(x[:, 1] / h, grading)
            return x

        section.map_nodes(graded)
    return dict(PHYSICAL_GROUPS)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--nx", type=int, default=20, help="cells in x (default 20)")
    p.add_argument("--ny", type=int, default=24, help="cells in y (default 24)")
    p.add_argument("--nz", type=int, default=20, help="cells in z (default 20)")
    p.add_argument("--length", type=float, default=20.0, help="length L in d (default 20)")
    p.add_argument("--h", type=float, default=24.0, help="height h in d (default 24)")
    p.add_argument("--width", type=float, default=20.0, help="width W in d (default 20)")
    p.add_argument("--grading", type=float, default=0.0,
                   help="grading toward the surface y = h, in [0, 0.9] (default 0)")
    p.add_argument("-o", "--output", default="box.msh", help="the .msh file to write")
    a = p.parse_args(argv)
    import gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        build_box(a.nx, a.ny, a.nz, a.length, a.h, a.width, a.grading)
        gmsh.write(a.output)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        if own:
            gmsh.finalize()
    print(f"wrote {a.output}: {a.nx} x {a.ny} x {a.nz} hexahedra on [0, {a.length}] x "
          f"[0, {a.h}] x [0, {a.width}], grading {a.grading}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
