"""Finite-element plumbing without physics: periodic constraints, linear and Newton solver
options, gmsh meshes."""
