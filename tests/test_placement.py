"""implant/placement.py: the default lattice placement moves off near-tangent cut planes (the
diamond tube's lattice was lost by OCCT's cut 0.025 mm from one) and leaves exact ones alone."""

from __future__ import annotations

import numpy as np
import pytest

from tpms_cad.implant import bodies
from tpms_cad.implant.fill import plan_fill
from tpms_cad.implant.placement import EXACT, MAX_SHIFT, PLANE_CLEARANCE, clear_corner, face_extremes, gaps

DIAMOND_PLANES = np.array([0, 1 / 8, 3 / 8, 5 / 8, 7 / 8])


def test_face_extremes_of_the_tubes_inside_are_its_cylinders_and_ends():
    """The skin's inside of a tube D 12 / 6 x 8 with a 0.4 mm skin: radii 5.6 and 3.4 round (6, 6),
    from z 0.4 to 7.6."""
    x, _, z = face_extremes(bodies.tube(12, 6, 8).inset(0.4))
    assert x == pytest.approx([0.4, 2.6, 9.4, 11.6], abs=1e-7)
    assert z == pytest.approx([0.4, 7.6], abs=1e-12)


def test_exact_and_clear_extremes_keep_the_corner():
    on_planes = [np.array([0.0, 3.0 / 8]), np.array([6.0]), np.array([])]
    assert clear_corner((0.0, 0.0, 0.0), on_planes, 1.0, DIAMOND_PLANES) == (0.0, 0.0, 0.0)
    clear = [np.array([0.25]), np.array([0.5]), np.array([0.06])]
    assert clear_corner((0.0, 0.0, 0.0), clear, 1.0, DIAMOND_PLANES) == (0.0, 0.0, 0.0)


def test_a_near_tangent_extreme_moves_the_corner_by_the_least_clearing_shift():
    """Extremes 0.008 cell off the planes 1/8 and 7/8 (the tube's case, in cells of 1): the
    corner moves until every gap is at least PLANE_CLEARANCE, by no more than needed."""
    near = np.array([1 / 8 + 0.008, 7 / 8 - 0.008])
    x0, _, _ = clear_corner((0.0, 0.0, 0.0), [near, np.array([]), np.array([])], 1.0, DIAMOND_PLANES)
    assert 0 < abs(x0) <= MAX_SHIFT
    assert gaps(near, x0, 1.0, DIAMOND_PLANES).min() >= PLANE_CLEARANCE
    assert abs(x0) <= PLANE_CLEARANCE + 0.008 + 2 * MAX_SHIFT / 200  # the least shift, to the grid's step


def test_the_tubes_default_placement_is_clear_and_an_origin_is_kept():
    from tpms_cad.brep.cells import build_skeleton

    plan = plan_fill(bodies.tube(12, 6, 8), "diamond", porosity=0.6, cell_size=3, skin=0.4)
    planes = build_skeleton(plan.spec).planes
    assert np.allclose(planes[:-1] / planes[-1], DIAMOND_PLANES)
    extremes = [np.array([0.4, 2.6, 9.4, 11.6])] * 2 + [np.array([0.4, 7.6])]  # the inside's, as above
    for axis in range(3):
        g = gaps(extremes[axis], plan.corner[axis], 3.0, DIAMOND_PLANES)
        assert np.all((g <= EXACT) | (g >= PLANE_CLEARANCE)), (axis, g)
    assert plan.corner[0] != 0.0  # centred, the inside's x extreme 0.4 was 0.025 mm from the plane 0.375
    given = plan_fill(bodies.tube(12, 6, 8), "diamond", porosity=0.6, cell_size=3, skin=0.4, origin=(0, 0, 0))
    assert given.corner[:2] == (0.0, 0.0)
