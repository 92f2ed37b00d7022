"""The split cut (implant/split_cut.py): the same solid as OCCT's boolean, from splitting only
the faces that cross the body's surface."""

from collections import Counter

import numpy as np
import pytest
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
from OCP.gp import gp_Pnt

from tpms_cad.api import build_brep
from tpms_cad.implant import bodies, booleans, fill
from tpms_cad.implant.cut import common, cut
from tpms_cad.implant.edge_ends import pin_edge_ends
from tpms_cad.implant.split_cut import _by_neighbours, face_sides, split_boolean
from tpms_cad.occtools import faces, solids

from helpers import occ_free_edges, occ_valid, occ_volume


def _kinds(shape) -> dict[int, int]:
    """How many faces of each surface kind (plane, cylinder, B-spline, ...)."""
    return dict(Counter(int(BRepAdaptor_Surface(face).GetType()) for face in faces(shape)))


@pytest.fixture(scope="module")
def small_cylinder_lattice():
    """The D 4 x H 3 mm cylinder's gyroid 0.7 lattice of 2 mm cells, placed, with and without a
    0.4 mm skin (the lattice is the same; the region differs)."""
    body = bodies.cylinder(4, 3)
    plan = fill.plan_fill(body, "gyroid", porosity=0.7, cell_size=2)
    placed = bodies.moved(build_brep(plan.spec).occ, plan.corner)
    return body, plan, placed


@pytest.mark.parametrize("skin", [0.0, 0.4], ids=["common", "pores"])
def test_split_cut_gives_occt_booleans_solid(small_cylinder_lattice, skin):
    """Lattice ∩ body (no skin) and the skin's inside − lattice (the pores): the same faces as
    OCCT's Common / Cut of the whole lattice, each solid valid, closed and outward, and, with the
    cut edges' curve ends pinned to their vertices, the same volume. Unpinned, the volumes differ
    by 4e-4 without a skin: this cylinder touches the lattice's box planes x = 2 and y = 4 along a
    line, and OCCT's common leaves a cut curve ending 0.011 mm from its (tolerant) vertex there,
    where the split's ends within 1e-3 mm."""
    body, plan, placed = small_cylinder_lattice
    spec, fuzzy = plan.spec, fill.FUZZY_SHARE * plan.spec.tolerance
    region = fill.cut_region(body, skin)
    split = split_boolean(placed, region, booleans._region_distance(body, skin),
                          booleans._material_distance(spec, plan.corner), pores=bool(skin), fuzzy=fuzzy,
                          tolerance=spec.tolerance)
    assert not isinstance(split, str), split
    part, volumes = split
    by_occt = cut(region, placed, "the test's cut", fuzzy) if skin else common(placed, region, "the test's common", fuzzy)
    assert len(volumes) == len(solids(by_occt)) and all(v > 0 for v in volumes)
    assert sum(volumes) == pytest.approx(occ_volume(by_occt), rel=1e-3)
    assert _kinds(part) == _kinds(by_occt)
    for mine, theirs in zip(sorted(solids(part), key=occ_volume), sorted(solids(by_occt), key=occ_volume)):
        assert occ_valid(mine) and occ_free_edges(mine) == 0
        pinned, ends = pin_edge_ends(mine)
        assert ends.left == 0 and ends.largest_gap <= spec.tolerance
        assert occ_volume(pinned) == pytest.approx(occ_volume(pin_edge_ends(theirs)[0]), rel=1e-6)


def test_faces_are_sided_by_their_boxes():
    """A unit cube's faces against spheres round its centre: all inside r = 1, all outside a
    small sphere far away, and crossing a sphere through the cube's middle."""
    cube = list(faces(BRepPrimAPI_MakeBox(gp_Pnt(-0.5, -0.5, -0.5), 1, 1, 1).Shape()))

    def sphere(centre, r):
        return lambda p: np.linalg.norm(p - np.asarray(centre), axis=-1) - r

    assert (face_sides(cube, sphere((0, 0, 0), 1.0), 0.01) == -1).all()  # corners at 0.87
    assert (face_sides(cube, sphere((5, 0, 0), 1.0), 0.01) == 1).all()
    assert (face_sides(cube, sphere((0, 0, 0), 0.6), 0.01) == 0).all()  # each face crosses r = 0.6
    # an octant of a face lies 0.388 inside r = 1 and reaches 0.354 (its half-diagonal) + the margin
    assert (face_sides(cube, sphere((0, 0, 0), 1.0), 0.05) == 0).all()


def test_an_unclear_piece_is_kept_or_dropped_so_that_its_edges_close():
    """Five faces of a cube kept: the sixth, unclear, is kept (each of its edges has one kept
    neighbour); a face with no kept neighbour is dropped; two unclear faces that share an edge
    are not decided."""
    cube = list(faces(BRepPrimAPI_MakeBox(1, 1, 1).Shape()))
    other = list(faces(BRepPrimAPI_MakeBox(gp_Pnt(3, 0, 0), 1, 1, 1).Shape()))
    assert _by_neighbours(cube[:5], cube[5:]) == [True]
    assert _by_neighbours(cube[:5], [cube[5], other[0]]) == [True, False]
    assert isinstance(_by_neighbours(cube[:3] + [cube[4]], [cube[3], cube[5]]), str)  # y = 1 and z = 1 meet
    assert isinstance(_by_neighbours(cube[:2], [cube[5]]), str)  # two edges want it kept, two dropped


def _box(lo, hi):
    return BRepPrimAPI_MakeBox(gp_Pnt(*lo), gp_Pnt(*hi)).Shape()


def _box_distance(lo, hi):
    """The exact signed distance of an axis-aligned box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)

    def distance(p):
        q = np.abs(p - (lo + hi) / 2) - (hi - lo) / 2
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)

    return distance


@pytest.mark.parametrize("pores", [False, True])
def test_boxes_split_to_their_common_and_difference(pores):
    """A 'lattice' box [1, 3]^3 crossing a region box [0, 2]^3, its material the box itself:
    the common is the cube [1, 2]^3 (volume 1, 6 faces), region - lattice is 8 - 1 = 7 (9 faces:
    the region's three far faces, its three near ones cut to an L, the lattice's three inside
    it), one valid solid."""
    lattice, region = _box((1, 1, 1), (3, 3, 3)), _box((0, 0, 0), (2, 2, 2))
    split = split_boolean(lattice, region, _box_distance((0, 0, 0), (2, 2, 2)), _box_distance((1, 1, 1), (3, 3, 3)),
                          pores=pores, fuzzy=1e-6, tolerance=1e-3)
    assert not isinstance(split, str), split
    part, volumes = split
    assert volumes == pytest.approx([7.0 if pores else 1.0], rel=1e-12)
    assert occ_valid(part) and occ_free_edges(part) == 0 and len(list(faces(part))) == (9 if pores else 6)


def test_a_pore_round_an_island_goes_to_occt():
    """A hollow 'lattice' (a cube with a cubic cavity) wholly inside the region: its outer shell,
    reversed as a pore's, is a cavity, which the split does not nest; it says so."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut

    hollow = BRepAlgoAPI_Cut(_box((1, 1, 1), (4, 4, 4)), _box((2, 2, 2), (3, 3, 3))).Shape()
    split = split_boolean(hollow, _box((0, 0, 0), (5, 5, 5)), _box_distance((0, 0, 0), (5, 5, 5)),
                          lambda p: np.ones(len(p)), pores=True, fuzzy=1e-6, tolerance=1e-3)
    assert split == "a shell is a cavity"


def test_a_flipped_face_does_not_close_a_shell():
    """Closed, but one face the wrong way round: each edge of it is used twice the same way."""
    from tpms_cad.implant.split_cut import _shells

    cube = list(faces(_box((0, 0, 0), (1, 1, 1))))
    assert _shells(cube) == [list(range(6))]
    assert _shells(cube[:5] + [cube[5].Reversed()]) is None


def test_an_unclear_split_falls_back_to_occt(small_cylinder_lattice, monkeypatch):
    """When the split is not clear, OCCT's boolean cuts the whole lattice and the reason is kept."""
    from tpms_cad.progress import Progress

    body, plan, placed = small_cylinder_lattice
    monkeypatch.setattr(booleans, "split_boolean", lambda *args, **kwargs: "the test's reason")
    cut_part = fill._lattice_part(placed, body.shape, occ_volume(body.shape), 1e-4, body, 0.0, plan.spec,
                                  plan.corner, Progress.quiet())
    assert cut_part.route == "occt" and cut_part.unclear == "the test's reason" and cut_part.volumes is None
    assert cut_part.share == pytest.approx(plan.spec.volume_fraction, abs=booleans.FILL_FRACTION_ERROR)


def test_a_body_without_an_exact_distance_is_cut_by_occt(small_cylinder_lattice):
    """A STEP or mesh body has no exact distance: the split is not tried, OCCT's boolean cuts."""
    body, plan, placed = small_cylinder_lattice
    from tpms_cad.progress import Progress

    step_like = bodies.Body(body.name, body.shape, body.inset)
    cut_part = fill._lattice_part(placed, body.shape, occ_volume(body.shape), 1e-4, step_like, 0.0, plan.spec,
                                  plan.corner, Progress.quiet())
    assert cut_part.route == "occt" and cut_part.volumes is None and cut_part.unclear is None
