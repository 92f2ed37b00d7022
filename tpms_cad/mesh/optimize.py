"""The chapter's 3.6 clean-up: repair and isotropic remeshing (pymeshlab), with triangle quality.

Marching cubes leaves slivers (angles near 0 degrees) that tet meshers and FEA dislike;
isotropic remeshing makes near-equilateral triangles while keeping the sharp cap edges
(feature angle) and staying within a set distance of the input surface.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pymeshlab
import trimesh


@dataclass(frozen=True)
class TriangleQuality:
    """Triangle shape statistics: angles in degrees; aspect = R / (2 r), 1 for equilateral."""

    triangles: int
    min_angle: float
    mean_min_angle: float
    max_aspect: float
    mean_aspect: float

    def as_dict(self) -> dict:
        return asdict(self)


def triangle_quality(mesh: trimesh.Trimesh) -> TriangleQuality:
    """Smallest angles and circumradius / (2 x inradius) of every triangle."""
    tri = mesh.triangles
    a = np.linalg.norm(tri[:, 1] - tri[:, 2], axis=1)
    b = np.linalg.norm(tri[:, 2] - tri[:, 0], axis=1)
    c = np.linalg.norm(tri[:, 0] - tri[:, 1], axis=1)
    angles = np.degrees(mesh.face_angles)
    s = 0.5 * (a + b + c)
    area = np.sqrt(np.clip(s * (s - a) * (s - b) * (s - c), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect = np.where(area > 0, (a * b * c / (4 * area)) / (2 * area / s), np.inf)
    finite = aspect[np.isfinite(aspect)]
    min_angles = angles.min(axis=1)
    return TriangleQuality(
        triangles=len(tri),
        min_angle=float(min_angles.min()),
        mean_min_angle=float(min_angles.mean()),
        max_aspect=float(aspect.max()),
        mean_aspect=float(finite.mean()) if finite.size else float("inf"),
    )


def optimize_mesh(mesh: trimesh.Trimesh, edge_length: float, max_deviation: float,
                  iterations: int = 6) -> trimesh.Trimesh:
    """Repair, then remesh to edges of about edge_length, within max_deviation of the input."""
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(mesh.vertices, dtype=np.float64),
                               face_matrix=np.asarray(mesh.faces, dtype=np.int32)))
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    ms.meshing_repair_non_manifold_edges()
    ms.meshing_close_holes()
    ms.meshing_isotropic_explicit_remeshing(
        iterations=iterations,
        targetlen=pymeshlab.PureValue(edge_length),
        featuredeg=30.0,
        checksurfdist=True,
        maxsurfdist=pymeshlab.PureValue(max_deviation),
    )
    out = ms.current_mesh()
    result = trimesh.Trimesh(out.vertex_matrix(), out.face_matrix(), process=True)
    if result.volume < 0:
        result.invert()
    return result
