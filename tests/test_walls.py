"""Constant walls' mathematics (field/walls.py, field/distance.py): the mid-surface's area and
Euler characteristic measured on the project's own surfaces, Steiner's porosity <-> thickness
against a volume sampled with the exact distance, the exact distance itself, and the range."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc

from tpms_cad import InputError
from tpms_cad.field.distance import LevelSurface
from tpms_cad.field.surfaces import get_surface
from tpms_cad.field.walls import constant_walls, mid_surface

CHI = {"primitive": -4, "gyroid": -8, "diamond": -16, "iwp": -12, "frd": -40}  # genus 3, 5, 9, 7, 21 per cell


@pytest.mark.parametrize("name", list(CHI))
def test_gauss_bonnet_gives_each_surface_its_euler_characteristic(name):
    mid = mid_surface(get_surface(name))
    assert mid.euler == CHI[name] and abs(mid.euler_measured - CHI[name]) < 0.01


@pytest.mark.parametrize("name", ["primitive", pytest.param("gyroid", marks=pytest.mark.slow),
                                  pytest.param("diamond", marks=pytest.mark.slow)])
def test_the_line_integral_area_is_the_marching_cubes_area(name):
    """Another way to the area: marching cubes of F = 0 on a 160^3 periodic grid (its
    triangles' area converges from below as h^2)."""
    import trimesh
    from skimage.measure import marching_cubes

    surface, n = get_surface(name), 160
    g = np.arange(n + 1) * (2 * np.pi / n)
    f = surface.value(g[:, None, None], g[None, :, None], g[None, None, :])
    verts, faces, *_ = marching_cubes(f, 0.0, spacing=(1.0 / n,) * 3)
    area = trimesh.Trimesh(verts, faces, process=False).area
    assert mid_surface(surface).area == pytest.approx(area, rel=2e-3)


@pytest.mark.parametrize("name,porosity", [("gyroid", 0.7), pytest.param("primitive", 0.5, marks=pytest.mark.slow),
                                           pytest.param("diamond", 0.9, marks=pytest.mark.slow)])
def test_steiner_thickness_gives_the_porosity_the_exact_distance_samples(name, porosity):
    """The wall solved from the porosity, then the band |d| <= T/2 of the exact distance
    sampled at 2 x 2^17 scrambled Sobol points: the same volume fraction to 5e-4."""
    surface = get_surface(name)
    thickness, vf = constant_walls(surface, porosity=porosity)
    assert vf == pytest.approx(1 - porosity, abs=1e-12)
    level = LevelSurface(surface, 1.0)
    inside = total = 0
    for seed in (11, 12):
        points = qmc.Sobol(3, scramble=True, seed=seed).random_base2(17)
        found = level.closest(points)
        assert found.converged[np.abs(found.distance) < mid_surface(surface).reach].all()
        inside += int(np.sum(np.abs(found.distance) <= thickness / 2))
        total += len(points)
    assert inside / total == pytest.approx(1 - porosity, abs=5e-4)


def test_the_exact_distance_is_a_closest_point():
    """Feet on F = 0, the offset along the normal there, never farther than the nearest of a
    dense sample of the surface, and the first-order F / |grad F| off by the curvature."""
    level = LevelSurface(get_surface("gyroid"), 2.0)
    p = np.random.default_rng(4).uniform(-1, 3, size=(3000, 3))
    found = level.closest(p)
    foot, d = found.foot, found.distance
    assert found.converged.all()
    assert np.max(np.abs(level.field.value(foot))) < 1e-10
    g = level.field.gradient(foot)
    assert np.max(np.linalg.norm(np.cross(p - foot, g), axis=1) / np.linalg.norm(g, axis=1)) < 1e-9
    dense = LevelSurface(get_surface("gyroid"), 2.0, lines=192)
    nearest, _ = dense._tree.query(np.mod(p, 2.0))
    assert np.all(np.abs(d) <= nearest + 1e-12)
    assert np.all(np.abs(d) >= nearest - 0.02)  # the samples are about 0.01 mm apart
    first_order = level.field.value(p) / np.linalg.norm(level.field.gradient(p), axis=1)
    far = np.abs(d) > 0.2
    assert np.max(np.abs(first_order[far] / d[far] - 1)) > 0.04  # why the first order cannot size a wall


def test_a_wall_past_the_reach_or_a_porosity_out_of_range_is_refused():
    surface = get_surface("gyroid")
    mid = mid_surface(surface)
    hi = mid.thickness_range[1]
    assert hi == pytest.approx(0.8 * min(2 / mid.kappa_max, mid.approach), rel=1e-12)
    assert 0.1 < hi < 0.5
    with pytest.raises(InputError, match=r"thickness 0.8 mm is outside .* 0 < thickness < 0.58\d+ mm"):
        constant_walls(surface, thickness=0.8, cell_size=2.0)
    lo = mid.porosity_range()[0]
    with pytest.raises(InputError, match=rf"{lo:.4f} < porosity < 1.0000"):
        constant_walls(surface, porosity=lo - 0.01)
    t, vf = constant_walls(surface, thickness=0.5 * hi * 2.0, cell_size=2.0)
    assert t == pytest.approx(hi) and vf == pytest.approx(mid.volume_fraction(0.5 * hi))


@pytest.mark.parametrize("name", ["primitive", "gyroid"])
def test_the_shipped_mid_surfaces_equal_a_measurement(name):
    from dataclasses import asdict

    from tpms_cad.field.walls import measure_mid_surface, shipped_mid_surfaces

    surface = get_surface(name)
    shipped = asdict(shipped_mid_surfaces()[surface.expression])
    measured = asdict(measure_mid_surface(surface))
    assert shipped.keys() == measured.keys()
    for key, value in measured.items():
        assert shipped[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_types_lists_the_range_of_constant_walls():
    from helpers import run_cli

    r = run_cli("types")
    assert r.returncode == 0
    assert "constant walls: 0 < thickness < 0.2942 x cell size,  0.1973 < porosity < 1.0000" in r.stdout
    assert "constant walls: not offered" in r.stdout  # the lidinoid


@pytest.mark.parametrize("name", ["gyroid", "diamond"])
def test_the_distance_field_and_the_check_find_the_closest_point_up_to_the_thickest_wall(name):
    """At the thickest wall offered (T/2 = 0.8 of the reach) the walls' field and the check's
    own distance agree with closest points seeded from a denser sample, on every point within
    the wall; and the field's gradient and Hessian are its derivatives (central differences)."""
    from tpms_cad.analysis.verify import mid_surface_distance
    from tpms_cad.field.distance import DistanceField

    surface = get_surface(name)
    h = mid_surface(surface).thickness_range[1] / 2
    field = DistanceField(surface, 1.0, h)
    p = np.random.default_rng(9).uniform(0, 1, size=(6000, 3))
    truth = LevelSurface(surface, 1.0, lines=160).closest(p).distance
    value = field.value(p)
    assert np.array_equal(np.abs(value) <= h, np.abs(truth) <= h)
    wall = np.abs(truth) <= h
    assert np.max(np.abs(value[wall] - truth[wall])) < 1e-9
    assert np.max(np.abs(mid_surface_distance(surface, 1.0, p[wall]) - np.abs(truth[wall]))) < 1e-8
    near = p[(np.abs(truth) > 0.2 * h) & (np.abs(truth) < 0.9 * h)][:200]
    step = 1e-6
    eye = np.eye(3) * step
    fd_grad = np.stack([(field.value(near + e) - field.value(near - e)) / (2 * step) for e in eye], axis=-1)
    fd_hess = np.stack([(field.gradient(near + e) - field.gradient(near - e)) / (2 * step) for e in eye], axis=-1)
    assert np.max(np.abs(field.gradient(near) - fd_grad)) < 1e-6
    assert np.max(np.abs(field.hessian(near) - fd_hess)) < 1e-3 * max(1.0, np.max(np.abs(fd_hess)))
