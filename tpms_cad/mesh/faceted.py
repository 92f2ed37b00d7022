"""A triangle mesh as a faceted B-rep solid: what other tools export as "STEP".

Used to compare: `check` and `mesh` on such a file show what faceted exports cost (chord
deviation at the facet centres, poorly shaped tetrahedra on thousands of planar faces).
"""

from __future__ import annotations

import os

from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid, BRepBuilderAPI_Sewing
from OCP.StlAPI import StlAPI_Reader
from OCP.TopoDS import TopoDS, TopoDS_Shape


def faceted_solid(stl_path: str | os.PathLike, tolerance: float = 1e-6):
    """The closed STL's triangles as planar faces, sewn into one solid (TopoDS_Solid)."""
    soup = TopoDS_Shape()
    if not StlAPI_Reader().Read(soup, str(stl_path)):
        raise ValueError(f"cannot read STL '{stl_path}'")
    sewing = BRepBuilderAPI_Sewing(tolerance)
    sewing.Add(soup)
    sewing.Perform()
    return BRepBuilderAPI_MakeSolid(TopoDS.Shell(sewing.SewedShape())).Solid()
