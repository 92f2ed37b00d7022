"""The fill's booleans: the lattice cut to the body (or the pores cut out of the skin's
inside), and the body hollowed by the pores.

A body with an exact signed distance is cut by splitting only the faces that cross its
surface (split_cut.py); OCCT's boolean on the whole lattice otherwise (cut.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid
from OCP.BRepLib import BRepLib
from OCP.TopoDS import TopoDS, TopoDS_Shape

from ..field.protocol import first_order_distance
from ..occtools import shells, solids, volume
from ..progress import Progress
from ..spec import LatticeSpec
from .bodies import Body, Distance
from .cut import common, cut
from .result import FILL_FRACTION_ERROR
from .split_cut import split_boolean


def _material_distance(spec: LatticeSpec, corner) -> Distance:
    """Signed distance (first order, < 0 in the material) to the lattice's level surfaces, the
    lattice's cell corner at `corner`."""
    origin, boundaries = np.asarray(corner, float), spec.boundaries

    def distance(points: np.ndarray) -> np.ndarray:
        return first_order_distance(boundaries, points - origin)

    return distance


def _region_distance(body: Body, skin: float) -> Distance | None:
    """The signed distance of what the lattice is cut to (cut_region), if the body has an exact
    one: a built-in body's inset by t is {d <= -t}, so d + t has its sign everywhere, is exact
    inside it and 1-Lipschitz (outside, near the inset's edges, it is less than the distance),
    which is all split_cut's box test and fuzzy margin need."""
    if body.distance is None:
        return None
    return body.distance if not skin else (lambda p: body.distance(p) + skin)


class LatticePart(NamedTuple):
    """What the first boolean of a fill made."""

    part: TopoDS_Shape  # the lattice the body keeps (no skin), or the pores (a skin)
    volume: float
    share: float  # the lattice's share of the region it fills
    route: str  # "split" (split_cut) or "occt" (OCCT's boolean on the whole lattice)
    volumes: list[float] | None  # of each solid of part, when known
    unclear: str | None  # why the split cut, tried, was not clear


def _lattice_part(placed, region, region_volume: float, fuzzy: float, body: Body, skin: float, spec: LatticeSpec,
                  corner, progress: Progress, split_cut: bool = True) -> LatticePart:
    """The lattice's part in the body, or with a skin the pores.

    No skin: lattice ∩ body (region: the body). A skin: the pores, inset − lattice (region: the
    skin's inset), which the body is hollowed by afterwards (_hollowed); the share is known
    after this first boolean, so a placement that lost the lattice costs one boolean, not two.
    A body with an exact distance is cut by splitting only the faces that cross its surface
    (split_cut); OCCT's boolean when that is not clear, the body has no distance, or not split_cut."""
    what = "cutting the lattice out of the skin's inside" if skin else "cutting the lattice to the body"
    region_distance = _region_distance(body, skin) if split_cut else None
    progress.step(what + (" (OCCT's fuse of the faces that cross its surface)" if region_distance is not None else
                          " (OCCT boolean)"))
    split = None if region_distance is None else split_boolean(
        placed, region, region_distance, _material_distance(spec, corner), pores=bool(skin), fuzzy=fuzzy,
        tolerance=spec.tolerance)
    if split is not None and not isinstance(split, str):
        part, volumes = split
        part_volume, route = sum(volumes), "split"
    else:
        part = cut(region, placed, what, fuzzy) if skin else common(placed, region, what, fuzzy)
        part_volume, volumes, route = volume(part), None, "occt"
    share = 1.0 - part_volume / region_volume if skin else part_volume / region_volume
    return LatticePart(part, part_volume, share, route, volumes, split if isinstance(split, str) else None)


def _hollowed(body: Body, voided_volume: float, pores, region, t: float, fuzzy: float, progress: Progress):
    """body − pores, the pores lying in the skin's inset (region), t inside the body.

    No face of one meets the other, so the result is the body's shells with each pore's shell
    added, reversed, as a void: OCCT's cut gives the same solid, far more slowly
    (docs/fill.md, step 3). The cut is still the route when a pore is not one shell (an
    island of material inside it), the inset comes closer to the body than half the skin, or
    the voids' volume does not add up: voided_volume, the body's less the pores' (both known)."""
    progress.step("hollowing the body by the pores")
    pore_solids = solids(pores)
    if all(len(shells(p)) == 1 for p in pore_solids) and _surfaces_apart(body.shape, region) > 0.5 * t:
        maker = BRepBuilderAPI_MakeSolid()
        for shell in shells(body.shape):
            maker.Add(shell)
        for pore in pore_solids:
            maker.Add(TopoDS.Shell(shells(pore)[0].Reversed()))
        if maker.IsDone():
            solid = maker.Solid()
            # OrientClosedSolid only looks from infinity: a void the wrong way round would add
            # its volume, so the volume must be the body's less the pores' (to 1e-6, far above
            # what integrating the same faces in another solid differs by: docs/fill.md)
            if BRepLib.OrientClosedSolid_s(solid) and abs(volume(solid) - voided_volume) <= 1e-6 * voided_volume:
                return solid
    return cut(body.shape, pores, "hollowing the body by the pores", fuzzy)


def _share_holds(cut_part: LatticePart, spec: LatticeSpec) -> bool:
    """Whether the lattice's share of the region it fills is the target's (FILL_FRACTION_ERROR):
    not, when a boolean lost part of the lattice."""
    return abs(cut_part.share - spec.volume_fraction) <= FILL_FRACTION_ERROR and bool(solids(cut_part.part))


def _surfaces_apart(a, b) -> float:
    """The least distance between two solids' surfaces (their shells: one solid inside the
    other is not distance 0 here)."""
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape

    from ..occtools import as_compound

    try:
        dist = BRepExtrema_DistShapeShape(as_compound(shells(a)), as_compound(shells(b)))
        return dist.Value() if dist.IsDone() else 0.0
    except Exception:  # OCCT's Standard_Failure: not measured, so the caller takes the boolean
        return 0.0
