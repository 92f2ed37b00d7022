"""STL files of triangle meshes (binary unless asked for ASCII), written atomically."""

from __future__ import annotations

import os

import trimesh

from .files import atomic_output


def write_stl(mesh: trimesh.Trimesh, path: str | os.PathLike, ascii: bool = False) -> None:
    """STL (binary unless ascii), written atomically."""
    data = trimesh.exchange.stl.export_stl_ascii(mesh) if ascii else trimesh.exchange.stl.export_stl(mesh)
    with atomic_output(path, "w" if ascii else "wb") as fh:
        fh.write(data)
