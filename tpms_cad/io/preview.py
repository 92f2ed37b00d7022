"""Shaded PNG renders of a mesh, offscreen (matplotlib Agg, no display needed)."""

from __future__ import annotations

import numpy as np
import trimesh

from .files import atomic_output


def render_png(mesh: trimesh.Trimesh, path: str, title: str = "", size_px: int = 800) -> None:
    """A Lambert-shaded isometric view of mesh written to path (PNG); pass a coarse mesh for speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tri = mesh.triangles
    normals = mesh.face_normals
    light = np.array([0.4, -0.5, 0.77])
    light /= np.linalg.norm(light)
    shade = 0.25 + 0.75 * np.clip(normals @ light, 0.0, 1.0)
    base = np.array([0.80, 0.55, 0.30])
    colors = np.clip(shade[:, None] * base[None, :] + 0.08, 0.0, 1.0)
    dpi = 100
    fig = plt.figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    coll = Poly3DCollection(tri, facecolors=colors, edgecolors="none", linewidths=0)
    ax.add_collection3d(coll)
    lo, hi = mesh.bounds
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    ax.view_init(elev=28, azim=-52)
    ax.set_axis_off()
    if title:
        ax.set_title(title)
    fig.subplots_adjust(0, 0, 1, 1)
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)


def shape_mesh(shape, deflection: float) -> trimesh.Trimesh:
    """The B-rep's own triangulation (OCC BRepMesh) as one mesh, faces outward, for rendering."""
    from OCP.TopAbs import TopAbs_REVERSED

    from ..occtools import faces, mesh_faces, triangles, triangulation

    mesh_faces(shape, deflection, 0.5)
    verts, tris, offset = [], [], 0
    for face in faces(shape):
        meshed = triangulation(face)
        if meshed is None:
            continue
        nodes, tri, _ = meshed
        verts.append(nodes)
        t = triangles(tri) + offset
        tris.append(t[:, ::-1] if face.Orientation() == TopAbs_REVERSED else t)
        offset += len(nodes)
    return trimesh.Trimesh(np.concatenate(verts), np.concatenate(tris), process=False)
