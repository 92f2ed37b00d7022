"""Symmetric images of charts and curves: only true symmetries are used, and what is mapped
lies on the level set, on its own chart's curves, as a fit of its own would."""

import itertools

import numpy as np
import pytest

from tpms_cad.brep import chart_symmetry
from tpms_cad.brep.cells import build_skeleton
from tpms_cad.brep.geometry import curve_distance
from tpms_cad.brep.template import fit_template
from tpms_cad.field.surfaces import SURFACE_NAMES, TWO_PI, get_surface
from tpms_cad.spec import make_spec

CURVE_TARGET, SURFACE_TARGET = 0.25e-3, 0.5e-3  # mm, a 1 mm cell


def signed_permutations(even_flips_only: bool = False):
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            if even_flips_only and np.prod(signs) < 0:
                continue
            R = np.zeros((3, 3))
            R[range(3), perm] = signs
            yield R


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_every_map_found_is_a_symmetry(name):
    s = get_surface(name)
    P = np.random.default_rng(11).uniform(0, TWO_PI, size=(400, 3))  # not the detection's points
    base = s.value(*P.T)
    for R, sign in chart_symmetry.axis_symmetries(s):
        assert np.max(np.abs(s.value(*(P @ R.T).T) - sign * base)) < 1e-12


def test_the_diamonds_maps_are_the_axis_permutations_with_an_even_number_of_flips():
    # F = cXcYcZ - sXsYsZ: cosines are even, and the sine product keeps its sign under two flips
    found = {tuple(R.ravel()) for R, sign in chart_symmetry.axis_symmetries(get_surface("diamond"))}
    expected = {tuple(R.ravel()) for R in signed_permutations(even_flips_only=True)} - {tuple(np.eye(3).ravel())}
    assert found == expected and len(found) == 23


def test_the_gyroids_inversion_swaps_its_levels_and_a_solid_network_cannot_use_it():
    maps = chart_symmetry.axis_symmetries(get_surface("gyroid"))
    assert sorted(sign for _, sign in maps) == [-1, -1, -1, 1, 1]  # cyclic axes, and each with -I
    assert chart_symmetry._level_map([0.4, -0.4], -1) == [1, 0]
    assert chart_symmetry._level_map([0.4], -1) is None


@pytest.fixture(scope="module", params=["diamond", "gyroid", "primitive", "iwp"])
def cell_fit(request):
    spec = make_spec(request.param, porosity=0.7)
    sk = build_skeleton(spec)
    return sk, fit_template(sk, CURVE_TARGET, SURFACE_TARGET)


def test_most_of_the_diamonds_charts_and_curves_are_mapped():
    sk = build_skeleton(make_spec("diamond", porosity=0.7))
    maps = chart_symmetry.cell_maps(sk)
    charts = chart_symmetry.chart_images(sk, maps)
    curves = chart_symmetry.curve_images(sk, maps)
    assert len(charts) >= 0.8 * len(sk.charts) and len(curves) >= 0.9 * len(sk.curves)
    assert all(image.source not in charts for image in charts.values())  # every source is fitted
    assert all(image.source not in curves for image in curves.values())


def test_the_gyroids_level_swapping_maps_carry_charts_between_its_two_surfaces():
    sk = build_skeleton(make_spec("gyroid", porosity=0.7))
    images = chart_symmetry.chart_images(sk, chart_symmetry.cell_maps(sk))
    assert any(sk.charts[i].level != sk.charts[image.source].level for i, image in images.items())


def test_a_mapped_surface_keeps_its_own_charts_level_set_and_faces_outward(cell_fit):
    """The image chart's own marching-cubes vertices, projected on the mapped surface, lie on
    the level set to the surface's target: a wrong frame or a missed u-v swap puts it elsewhere.
    Its frame is right-handed and w points along the chart's outward normals (the assembly
    orients the loop by w), so a flipped image would fail here."""
    sk, fit = cell_fit
    images = chart_symmetry.chart_images(sk, chart_symmetry.cell_maps(sk))
    assert images and any(np.linalg.det(image.R) < 0 for image in images.values())  # reflections too
    surf = sk.spec.surface
    for index in images:
        chart, cs = sk.charts[index], fit.surfaces[index]
        assert np.cross(cs.e1, cs.e2) @ cs.w == pytest.approx(1.0)
        assert np.min(chart.mesh_normals @ cs.w) > 0.0
        points = cs.points(cs.project(chart.mesh_vertices))
        f, g = surf.field_and_gradient(points, 1.0)
        distance = np.abs(f - sk.levels[chart.level]) / np.linalg.norm(g, axis=1)
        assert distance.max() <= SURFACE_TARGET, index
        assert np.linalg.norm(points - chart.mesh_vertices, axis=1).max() < 0.02  # the same piece


def test_mapped_pcurves_run_with_their_curves_on_the_mapped_surface(cell_fit):
    """Each pcurve of an image chart, put on its surface, follows its 3-D curve at the same
    parameters to the gap it records: a reversed or unswapped pcurve would be far off."""
    sk, fit = cell_fit
    L = sk.spec.cell_size
    images = chart_symmetry.chart_images(sk, chart_symmetry.cell_maps(sk))
    for index in images:
        cs = fit.surfaces[index]
        for use in sk.charts[index].loop:
            curve, pcurve = fit.curves[use.key], fit.pcurves[(index, use.key, use.offset)]
            t = curve.samples(32)
            gap = np.linalg.norm(cs.points(pcurve(t)) - (curve(t) + np.array(use.offset) * L), axis=1).max()
            assert gap <= fit.edge_gap[use.key] * (1 + 1e-9) + 1e-12
            assert gap <= CURVE_TARGET + SURFACE_TARGET  # a wrong map is off by the chart's size


def test_mapped_curves_lie_on_the_level_set_and_end_on_their_roots(cell_fit):
    sk, fit = cell_fit
    images = chart_symmetry.curve_images(sk, chart_symmetry.cell_maps(sk))
    assert images and any(image.reversed for image in images.values())
    for key in images:
        curve, fitted = sk.curves[key], fit.curves[key]
        assert curve_distance(sk, curve, fitted) <= CURVE_TARGET
        assert np.array_equal(fitted.poles[0], curve.points[0]) and np.array_equal(fitted.poles[-1], curve.points[-1])
        assert np.all(fitted.poles[:, curve.face[0]] == curve.points[0, curve.face[0]])


def test_cut_planes_that_are_not_mirror_symmetric_map_nothing():
    spec = make_spec("diamond", porosity=0.7)
    sk = build_skeleton(spec)
    assert chart_symmetry.cell_maps(sk)
    sk.planes = np.array([0, 12, 40, 64, 88, 96])  # 12 would need 84 for x -> L - x
    assert chart_symmetry.cell_maps(sk) == []


def test_a_curve_maps_only_onto_a_curve_of_the_mapped_face():
    """Two faces of one plane that share an edge may hold arcs between the same two roots: the
    image's face is told by the mapped rectangle, not by the plane alone."""
    sk = build_skeleton(make_spec("diamond", porosity=0.7))
    maps = chart_symmetry.cell_maps(sk)
    key, image = next(iter(chart_symmetry.curve_images(sk, maps).items()))
    source, curve = sk.curves[image.source], sk.curves[key]
    source_box, box = chart_symmetry._face_box(sk, source.face), chart_symmetry._face_box(sk, curve.face)
    assert chart_symmetry._same_face(source_box, box, image.R, image.t, sk.spec.cell_size)
    axis, q, pb, pc = curve.face
    neighbour = chart_symmetry._face_box(sk, (axis, q, (pb + 1) % sk.m, pc))  # the same plane, the next face
    assert not chart_symmetry._same_face(source_box, neighbour, image.R, image.t, sk.spec.cell_size)
