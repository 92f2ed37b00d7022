"""implant/placement.py: the default lattice placement is the shift whose cut meets the level
surfaces at the widest angle (small angles are the slivers gmsh makes), away from the box planes
that made OCCT lose the tube's lattice; a user's origin is kept."""

from __future__ import annotations

import numpy as np
import pytest

from tpms_cad.implant import bodies
from tpms_cad.implant.fill import plan_fill
from tpms_cad.implant.placement import (EXACT, PLANE_CLEARANCE, plane_gaps, planes_clear, face_extremes,
                                        surface_samples, tangency_angle)
from tpms_cad.spec import make_spec

DIAMOND_PLANES = np.array([0, 1 / 8, 3 / 8, 5 / 8, 7 / 8])


def test_face_extremes_of_the_tubes_inside_are_its_cylinders_and_ends():
    """The skin's inside of a tube D 12 / 6 x 8 with a 0.4 mm skin: radii 5.6 and 3.4 round (6, 6),
    from z 0.4 to 7.6."""
    x, _, z = face_extremes(bodies.tube(12, 6, 8).inset(0.4))
    assert x == pytest.approx([0.4, 2.6, 9.4, 11.6], abs=1e-7)
    assert z == pytest.approx([0.4, 7.6], abs=1e-12)


def test_extremes_on_or_clear_of_the_planes_pass_and_near_ones_do_not():
    none = np.array([])
    assert planes_clear([np.array([0.0, 3.0 / 8]), np.array([6.0]), none], (0, 0, 0), 1.0, DIAMOND_PLANES)
    assert planes_clear([np.array([0.25]), np.array([0.5]), np.array([0.06])], (0, 0, 0), 1.0, DIAMOND_PLANES)
    near = np.array([1 / 8 + 0.008])  # the tube's case, in cells of 1
    assert not planes_clear([near, none, none], (0, 0, 0), 1.0, DIAMOND_PLANES)
    assert plane_gaps(near, 0.0, 1.0, DIAMOND_PLANES) == pytest.approx([0.008])
    assert EXACT < 0.008 < PLANE_CLEARANCE


def test_samples_cover_the_surface_evenly_and_lie_on_it():
    """The tube's inside: samples on its cylinders (radius 3.4 or 5.6 round the axis, normals radial)
    and ends (within spacing / 10 of the annulus: the mesh's chords), as many as its area over
    spacing^2 (within 3 %)."""
    inside = bodies.tube(12, 6, 8).inset(0.4)
    spacing = 0.05
    p, n = surface_samples(inside, spacing)
    area = 2 * np.pi * (5.6 + 3.4) * 7.2 + 2 * np.pi * (5.6 ** 2 - 3.4 ** 2)
    assert len(p) == pytest.approx(area / spacing ** 2, rel=0.03)
    r = np.hypot(p[:, 0] - 6, p[:, 1] - 6)
    on_cylinder = np.minimum(np.abs(r - 3.4), np.abs(r - 5.6)) < 1e-9
    on_end = np.minimum(np.abs(p[:, 2] - 0.4), np.abs(p[:, 2] - 7.6)) < 1e-9
    assert np.all(on_cylinder | (on_end & (r > 3.4 - spacing / 10) & (r < 5.6 + 1e-9)))
    radial = np.abs(np.einsum("ij,ij->i", n[on_cylinder, :2], (p[on_cylinder, :2] - 6) / r[on_cylinder, None]))
    assert radial == pytest.approx(1.0, abs=1e-12) and np.abs(n[on_end, 2]) == pytest.approx(1.0, abs=1e-12)


def _patch_at_angle(spec, degrees: float, half: float):
    """A square plane patch through a point of the level surface, its normal turned `degrees`
    from grad F there."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.gp import gp_Dir, gp_Pln, gp_Pnt

    L = spec.cell_size
    p = np.array([0.31, 0.17, 0.23]) * L
    for _ in range(50):  # Newton onto F = level
        g = spec.surface.field_gradient(p[None], L)[0]
        p = p - (spec.surface.field(p[None], L)[0] - spec.level) * g / (g @ g)
    g = spec.surface.field_gradient(p[None], L)[0]
    g /= np.linalg.norm(g)
    side = np.cross(g, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    a = np.radians(degrees)
    n = np.cos(a) * g + np.sin(a) * side
    return BRepBuilderAPI_MakeFace(gp_Pln(gp_Pnt(*p), gp_Dir(*n)), -half, half, -half, half).Face()


@pytest.mark.parametrize("degrees", [0.0, 30.0])
def test_the_tangency_angle_is_the_angle_of_the_crossing(degrees):
    """A small patch tangent to a gyroid sheet's surface reads a few degrees at most (the samples'
    spacing); one turned 30 degrees reads 30 (the surface barely bends over the patch)."""
    spec = make_spec("gyroid", porosity=0.7, cell_size=1.0)
    points, normals = surface_samples(_patch_at_angle(spec, degrees, 0.01), 1 / 2000)
    angle = tangency_angle(spec, (0.0, 0.0, 0.0), points, normals)
    if degrees:
        assert angle == pytest.approx(degrees, abs=1.5)
    else:
        assert angle < 2.0


def test_the_tubes_default_placement_is_clear_of_the_planes_and_widest():
    """The tube D 12 / 6 x 8 (diamond 0.6, 3 mm cells, skin 0.4): centred, the inside's x extreme
    0.4 is 0.025 mm from the box plane 0.375 (OCCT lost the lattice there). Every candidate keeps
    the cells (4 x 4 x 3: the slack is 0.4 mm, enough to clear a plane); the plan's corner is the
    widest-angled of those clear of the planes, 10 degrees or more, and the same on a second
    plan. A user's origin is kept as given, with no candidates."""
    tube = bodies.tube(12, 6, 8)
    plan = plan_fill(tube, "diamond", porosity=0.6, cell_size=3, skin=0.4)
    best = plan.placements[0]
    assert plan.corner == best.corner and plan.spec.cells == best.cells == (4, 4, 3)
    assert all(p.cells == (4, 4, 3) for p in plan.placements) and len(plan.placements) == 25
    centred = next(p for p in plan.placements if p.centred)
    assert best.planes_clear and not centred.planes_clear and best.angle >= 10.0
    clear = [p for p in plan.placements if p.planes_clear]
    assert len(clear) >= 2 and best.angle == max(p.angle for p in clear)
    again = plan_fill(tube, "diamond", porosity=0.6, cell_size=3, skin=0.4)
    assert again.corner == plan.corner
    given = plan_fill(tube, "diamond", porosity=0.6, cell_size=3, skin=0.4, origin=(0, 0, 0))
    assert given.corner == (0.0, 0.0, 0.0) and given.placements == ()


def test_a_body_without_slack_may_take_another_cell_to_clear_the_planes():
    """A box 11.87 mm wide in 3 mm diamond cells (no skin: 2 % of a cell to spare each side)
    leaves 0.01 mm of slack in x and y. Centred, its sides lie 0.065 mm (0.022 cell) from a box
    plane, and no shift within the slack clears that; so candidates also shift over a whole cell
    there, and the plan takes one with 5 cells that is clear. Every candidate's cells cover the
    body from its corner, and the ranking puts clear before near, then the fewest cells."""
    from tpms_cad.implant.plan import CUT_MARGIN, covering_margin, lattice_box

    box = bodies.box(11.87, 11.87, 5)
    plan = plan_fill(box, "diamond", porosity=0.6, cell_size=3)
    lo, hi = box.bounds()
    four = [p for p in plan.placements if p.cells[:2] == (4, 4)]
    assert len(four) >= 25 and not any(p.planes_clear for p in four)
    best = plan.placements[0]
    assert best.planes_clear and 5 in best.cells[:2] and plan.spec.cells == best.cells
    for p in plan.placements:
        assert lattice_box(lo, hi, 3, np.array(p.corner), covering_margin(0.0, 3))[1] == p.cells
        assert np.all(np.array(p.corner) <= lo - CUT_MARGIN * 3 + 1e-9)
        assert np.all(np.array(p.corner) + 3 * np.array(p.cells) >= hi + CUT_MARGIN * 3 - 1e-9)
    base = np.prod(next(p for p in plan.placements if p.centred).cells)
    ranks = [(not p.planes_clear, np.prod(p.cells) > base) for p in plan.placements]
    assert ranks == sorted(ranks)


def test_the_note_names_the_placement_cut_and_the_centred_one():
    """After a retry the note is about the placement actually cut (its rank and angle), and it
    says when the centred one was near a box plane; with a user's origin there is no note."""
    from types import SimpleNamespace

    from tpms_cad.implant.fill import _placement_notes
    from tpms_cad.implant.placement import Placement

    ranked = (Placement((0.1, 0.2, 0.3), (4, 4, 3), 16.3, True),
              Placement((0.4, 0.5, 0.6), (4, 4, 3), 12.0, True),
              Placement((0.0, 0.0, 0.0), (4, 4, 3), 13.2, False, centred=True))
    plan = SimpleNamespace(origin_given=False, placements=ranked)
    second = _placement_notes(plan, 1)[0]
    assert "(0.4, 0.5, 0.6) (ranked 2 of 3)" in second and "is 12.0 degrees" in second
    assert second.endswith("centred on the body: 13.2 degrees, near a box plane")
    third = _placement_notes(plan, 2)[0]
    assert third.endswith("lies near a box plane") and "centred on the body" not in third
    near = tuple(Placement(p.corner, p.cells, p.angle, False, p.centred) for p in ranked)
    assert _placement_notes(SimpleNamespace(origin_given=False, placements=near), 0)[0].endswith(
        "(no candidate was clear); centred on the body: 13.2 degrees, near a box plane")
    assert _placement_notes(SimpleNamespace(origin_given=True, placements=ranked), 0) == []
