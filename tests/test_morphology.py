"""Morphology against cases computed another way: by hand (a thin P sheet, the P chamber's
symmetry), by topology (Gauss-Bonnet) and by a fine marching-cubes mesh (surface area)."""

import json
import math
import subprocess

import numpy as np
import pytest
import trimesh
from skimage.measure import marching_cubes

from tpms_cad import make_spec
from tpms_cad.analysis.morphology import morphology
from tpms_cad.field.level_samples import level_samples
from tpms_cad.field.surfaces import TWO_PI, get_surface

from helpers import EXE, run_cli


def _mc_area(surface, level, n=200):
    """Area of F = level in one cell from a fine marching-cubes mesh (phase units)."""
    g = np.linspace(0.0, TWO_PI, n + 1)
    F = surface.value(g[:, None, None], g[None, :, None], g[None, None, :])
    verts, faces, _, _ = marching_cubes(F, level, spacing=(g[1] - g[0],) * 3)
    return trimesh.Trimesh(verts, faces, process=False).area


@pytest.mark.parametrize("name,level", [("primitive", 0.5), ("gyroid", 0.9), ("diamond", 0.3), ("iwp", 1.0)])
def test_surface_area_matches_a_fine_mesh(name, level):
    s = get_surface(name)
    assert level_samples(s, level).area == pytest.approx(_mc_area(s, level), rel=0.01)


@pytest.mark.parametrize("name,chi", [("primitive", -4), ("gyroid", -8), ("diamond", -16)])
def test_gauss_bonnet_per_cell(name, chi):
    """Integral of K over one level surface in the cubic cell is 2 pi chi (genus 3, 5, 9)."""
    spec = make_spec(name, porosity=0.7)
    m = morphology(spec, voxels=32)
    area_one_surface = m.surface_area_mm2 / 2  # two level surfaces per sheet, congruent for P, G, D
    assert m.gaussian_curvature_mean * area_one_surface == pytest.approx(2 * math.pi * chi, rel=0.01)


@pytest.mark.slow  # 34 s: the default suite must stay under 12 min on CI
def test_thin_p_sheet_walls_by_hand():
    """A sheet -c <= F <= c of small c is 2c/|grad F| thick along the normal. On F = 0 of the P
    surface |grad F| runs from 1 (at e.g. (pi/2, 0, pi)) to sqrt(3) (at (pi/2, pi/2, pi/2)),
    so the wall is 2c/sqrt(3) to 2c thick, in phase units, times L/2pi."""
    c, L = 0.05, 2.0
    spec = make_spec("primitive", level=c, cell_size=L)
    m = morphology(spec, voxels=32)
    scale = L / TWO_PI
    assert m.wall_thickness_min_mm == pytest.approx(2 * c / math.sqrt(3) * scale, rel=0.01)
    assert m.wall_thickness_max_mm == pytest.approx(2 * c * scale, rel=0.01)
    # mean wall = sheet volume / mid-surface area (thin sheet)
    mid_area = level_samples(spec.surface, 0.0).area * scale ** 2
    assert m.wall_thickness_mean_mm == pytest.approx(spec.volume_fraction * L ** 3 / mid_area, rel=0.01)


def test_p_chamber_largest_sphere_by_symmetry():
    """The void F > c of a P sheet has its widest chamber at the origin (F = 3 there). Its
    inscribed sphere touches F = c where the rays from the origin first reach it; marching
    along 20 000 rays gives that radius independently of the report's KD-tree."""
    spec = make_spec("primitive", porosity=0.7)
    s = spec.surface
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(20000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # add the symmetry directions (body diagonals) where the nearest point is expected
    dirs = np.vstack([dirs, np.array([[a, b, d] for a in (1, -1) for b in (1, -1) for d in (1, -1)]) / math.sqrt(3)])
    t = np.linspace(0.0, math.pi, 4001)
    hit = np.full(len(dirs), np.inf)
    for k, d in enumerate(dirs):
        f = s.value(t * d[0], t * d[1], t * d[2]) - spec.level
        below = np.nonzero(f <= 0)[0]
        if below.size:
            i = below[0]
            hit[k] = t[i - 1] + (t[i] - t[i - 1]) * f[i - 1] / (f[i - 1] - f[i])
    radius_by_rays = hit.min() * spec.cell_size / TWO_PI
    # on the body diagonal, F = 3 cos(t) = c at t = arccos(c/3): the closed form
    diagonal = math.sqrt(3) * math.acos(spec.level / 3) * spec.cell_size / TWO_PI
    assert radius_by_rays == pytest.approx(diagonal, rel=1e-3)
    m = morphology(spec)
    assert m.pore_size_max_mm == pytest.approx(2 * radius_by_rays, rel=0.01)
    assert m.pore_size_mean_mm < m.pore_size_max_mm
    assert m.void_networks == 2 and m.void_interconnected  # a sheet parts two labyrinths


def test_solid_network_has_one_void_and_thick_struts():
    m = morphology(make_spec("gyroid", porosity=0.6, network="solid"), voxels=48)
    assert m.void_networks == 1 and m.void_interconnected
    assert 0 < m.wall_thickness_min_mm <= m.wall_thickness_mean_mm <= m.wall_thickness_max_mm


def test_report_command_and_verdict():
    r = subprocess.run([*EXE, "report", "--type", "gyroid", "--porosity", "0.7", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["porosity"] == pytest.approx(0.7)
    assert rep["biomedical_verdict"].startswith("inside")
    lo, hi = rep["cell_size_for_window_mm"]
    assert lo < 1.0 < hi
    big = run_cli("report", "--type", "gyroid", "--porosity", "0.7", "--cell-size", str(1.5 * hi))
    assert big.returncode == 0 and "outside the bone-ingrowth window: mean pore size" in big.stdout
