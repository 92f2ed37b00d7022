"""lattice ∩ region and region − lattice, splitting only the lattice faces that cross the region's surface.

Why: OCCT's BRepAlgoAPI_Common / Cut intersect every lattice face whose box meets a box of the
region's faces (round a cylinder that is every face inside the cylinder's box) and then
classify every face against the solids, though only the faces near the region's surface can
be cut (docs/fill.md has the times).

How: a face whose bounding box lies wholly on one side of the region's surface is kept or
dropped whole. The region's signed distance is exact (1-Lipschitz), so a box lies on one side
when the distance at each of its eight octants' centres exceeds that octant's half-diagonal.
The other faces and the region's own faces are split against each other by OCCT's General
Fuse (BOPAlgo_Builder, the intersection the Common itself runs), and each split piece is kept by
where a point inside it lies: a lattice piece by the region's distance, a region piece by the
lattice's field (inside the network's material or not). A split piece's edges are the General
Fuse's, shared with its neighbours, and an unsplit edge is the lattice's own, so the kept faces
close into shells without sewing. A piece whose point lies within the fuzzy value of the
region's surface, or within twice the tolerance of a level surface, is decided by its edges
instead (kept if that closes them). Anything unclear returns why, and the caller runs OCCT's
boolean instead: the General Fuse reports an error, a piece has no point inside it or cannot be
decided, nothing is kept, an edge of the kept faces bounds one face or more than two or is used
twice the same way round, or a shell comes out inside out.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from OCP.BOPAlgo import BOPAlgo_Builder
from OCP.BOPTools import BOPTools_AlgoTools3D
from OCP.Bnd import Bnd_Box
from OCP.BRep import BRep_Builder
from OCP.BRepBndLib import BRepBndLib
from OCP.gp import gp_Pnt, gp_Pnt2d
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FORWARD, TopAbs_REVERSED
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Shape, TopoDS_Shell, TopoDS_Solid

from ..occtools import as_compound, edge_face_map, faces, faces_of_edge, occt_threads, volume
from .bodies import Distance


def face_sides(lattice_faces: list, distance: Distance, margin: float) -> np.ndarray:
    """Per face: -1 wholly inside the region, +1 wholly outside, 0 its box crosses the surface
    (or comes within margin of it). Each face's box is cut into its eight octants; an octant
    whose centre lies farther from the surface than its half-diagonal (plus margin) is on one
    side, since the distance is 1-Lipschitz."""
    boxes = np.empty((len(lattice_faces), 6))
    for i, face in enumerate(lattice_faces):
        box = Bnd_Box()
        BRepBndLib.Add_s(face, box, False)
        lo, hi = box.CornerMin(), box.CornerMax()
        boxes[i] = lo.X(), lo.Y(), lo.Z(), hi.X(), hi.Y(), hi.Z()
    lo, size = boxes[:, :3], boxes[:, 3:] - boxes[:, :3]
    octants = np.array([[i, j, k] for i in (0.25, 0.75) for j in (0.25, 0.75) for k in (0.25, 0.75)])
    centres = lo[:, None, :] + octants[None, :, :] * size[:, None, :]
    reach = np.linalg.norm(size, axis=1)[:, None] / 4 + margin
    d = distance(centres.reshape(-1, 3)).reshape(len(lattice_faces), 8)
    sides = np.zeros(len(lattice_faces), int)
    sides[(d < -reach).all(axis=1)] = -1
    sides[(d > reach).all(axis=1)] = 1
    return sides


def _points_in(pieces: list, context) -> np.ndarray | None:
    """A point inside each face (OCCT's PointInFace, as its booleans classify faces), or None
    if one has none."""
    out = np.empty((len(pieces), 3))
    p, p2 = gp_Pnt(), gp_Pnt2d()
    for i, piece in enumerate(pieces):
        if BOPTools_AlgoTools3D.PointInFace_s(TopoDS.Face(piece), p, p2, context) != 0:
            return None
        out[i] = p.X(), p.Y(), p.Z()
    return out


def _indexer(shapes: list) -> Callable[[TopoDS_Shape], int]:
    """shape -> its index in shapes, whatever its orientation (IsSame)."""
    by_hash: dict[int, list[int]] = {}  # a shape's hash ignores its orientation, like IsSame
    for i, shape in enumerate(shapes):
        by_hash.setdefault(hash(shape), []).append(i)
    return lambda shape: next(i for i in by_hash[hash(shape)] if shapes[i].IsSame(shape))


def _by_neighbours(kept: list, unclear: list) -> list[bool] | str:
    """Keep or drop each unclear piece (its point too near the other operand's surface to say) so
    that its edges close: an edge of a kept piece has exactly one other kept face, an edge of a
    dropped piece none or two. Why it is not clear otherwise."""
    index = _indexer(kept + unclear)
    amap = edge_face_map(as_compound(kept + unclear))
    votes: list[set[bool]] = [set() for _ in unclear]
    for e in range(1, amap.Extent() + 1):
        found = [index(f) for f in faces_of_edge(amap, e)]
        mine = {i - len(kept) for i in found if i >= len(kept)}
        if not mine:
            continue
        if len(mine) > 1:
            return "two pieces near the other operand's surface share an edge"
        others = len({i for i in found if i < len(kept)})
        if not others and len(found) > 1:  # a seam of the piece (a cylinder's), inside it
            continue
        votes[mine.pop()].add(others == 1)
    if any(len(v) != 1 for v in votes):
        return "a piece near the other operand's surface closes neither kept nor dropped"
    return [v.pop() for v in votes]


def _shells(kept: list) -> list[list[int]] | None:
    """The kept faces grouped into connected shells by shared edges, in face order; None if an
    edge bounds one face (a gap) or more than two (not a manifold), or its two faces use it the
    same way round (one of them flipped: the shell's volume could still come out positive)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    index = _indexer(kept)
    amap = edge_face_map(as_compound(kept))
    links = np.empty((amap.Extent(), 2), int)  # the two faces of each edge
    for e in range(1, amap.Extent() + 1):
        around = faces_of_edge(amap, e)
        if len(around) != 2:
            return None
        links[e - 1] = index(around[0]), index(around[1])
    turns = np.zeros(amap.Extent() + 1, int)  # per edge: uses forward - uses reversed, 0 when consistent
    for face in kept:
        explorer = TopExp_Explorer(face, TopAbs_EDGE)
        while explorer.More():
            edge = explorer.Current()
            orientation = edge.Orientation()
            if orientation not in (TopAbs_FORWARD, TopAbs_REVERSED):
                return None
            turns[amap.FindIndex(edge)] += 1 if orientation == TopAbs_FORWARD else -1
            explorer.Next()
    if turns.any():
        return None
    graph = coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(len(kept), len(kept)))
    labels = connected_components(graph, directed=False)[1]
    groups: dict[int, list[int]] = {}
    for i, label in enumerate(labels.tolist()):
        groups.setdefault(label, []).append(i)
    return sorted(groups.values(), key=lambda g: g[0])


def split_boolean(lattice: TopoDS_Shape, region: TopoDS_Shape, region_distance: Distance,
                  material_distance: Distance, *, pores: bool, fuzzy: float, tolerance: float
                  ) -> tuple[TopoDS_Compound, list[float]] | str:
    """(the solids of lattice ∩ region, or with pores region − lattice, and their volumes), or
    why the split is not clear (the caller then runs OCCT's boolean).

    region_distance: the region's exact signed distance; material_distance: the signed
    distance to the lattice's level surfaces (< 0 in its material), good to about the
    tolerance. Every shell becomes a solid of its own, as OCCT's common returns floating
    pieces."""
    lattice_faces = list(faces(lattice))
    sides = face_sides(lattice_faces, region_distance, 2 * fuzzy)
    crossing = [f for f, s in zip(lattice_faces, sides) if s == 0]
    region_faces = list(faces(region))
    gf = BOPAlgo_Builder()
    gf.AddArgument(as_compound(crossing))
    gf.AddArgument(as_compound(region_faces))
    gf.SetFuzzyValue(fuzzy)
    gf.SetRunParallel(occt_threads())
    gf.Perform()
    if gf.HasErrors():
        return "OCCT's General Fuse failed"

    images = gf.Images()  # a face split or rebuilt -> its pieces (one map, not a Modified query per face)

    def pieces(face) -> list:
        return list(images.Find(face)) if images.IsBound(face) else [face]

    lattice_pieces = [p for f in crossing for p in pieces(f)]
    region_pieces = [p for f in region_faces for p in pieces(f)]
    points_l, points_r = _points_in(lattice_pieces, gf.Context()), _points_in(region_pieces, gf.Context())
    if points_l is None or points_r is None:
        return "a split face has no point inside it"
    d_l, d_r = region_distance(points_l), material_distance(points_r)
    # a lattice piece is kept inside the region; a region piece inside the material (common) or
    # outside it (pores); a piece whose point lies within the fuzzy value of the region's surface
    # or twice the tolerance of a level surface (the lattice's faces lie within half of it) is unclear
    lattice_keep = np.where(np.abs(d_l) > fuzzy, d_l < 0, -1)
    region_keep = np.where(np.abs(d_r) > 2 * tolerance, (d_r > 0) == pores, -1)
    whole = [f.Reversed() if pores else f for f, s in zip(lattice_faces, sides) if s < 0]
    lattice_pieces = [p.Reversed() for p in lattice_pieces] if pores else lattice_pieces
    kept = whole + [p for p, k in zip(lattice_pieces, lattice_keep) if k == 1] + [
        p for p, k in zip(region_pieces, region_keep) if k == 1]
    unclear = [p for p, k in zip(lattice_pieces, lattice_keep) if k == -1] + [
        p for p, k in zip(region_pieces, region_keep) if k == -1]
    if unclear:
        decided = _by_neighbours(kept, unclear)
        if isinstance(decided, str):
            return decided
        kept += [p for p, k in zip(unclear, decided) if k]
    if not kept:
        return "nothing is kept"
    groups = _shells(kept)
    if groups is None:
        return "the kept faces do not close: an edge bounds one face or more than two, or two the same way round"
    builder = BRep_Builder()
    result = TopoDS_Compound()
    builder.MakeCompound(result)
    volumes = []
    for members in groups:
        shell = TopoDS_Shell()
        builder.MakeShell(shell)
        for i in members:
            builder.Add(shell, kept[i])
        shell.Closed(True)
        solid = TopoDS_Solid()
        builder.MakeSolid(solid)
        builder.Add(solid, shell)
        v = volume(solid)
        if v <= 0:  # a cavity (an island of material in a pore, a closed void): OCCT's boolean nests it
            return "a shell is a cavity"
        builder.Add(result, solid)
        volumes.append(v)
    return result, volumes
