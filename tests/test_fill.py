"""tpms-cad fill: a lattice cut to a body, with and without a skin. Each result is checked
against OCCT directly (validity, one solid, free edges, STEP re-read) and against an
independent volume estimate: two million random points, inside the body (analytic) and inside
the TPMS network or the skin band (the equations written out here)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import occ_free_edges, occ_read_step, occ_valid, occ_volume, run_cli

from tpms_cad.errors import InputError, ValidationError
from tpms_cad.implant import bodies
from tpms_cad.implant.fill import build_fill, plan_fill
from tpms_cad.implant.implicit import fill_mesh
from tpms_cad.io.step import export_step
from tpms_cad.occtools import faces

POINTS = 2_000_000


def gyroid(q):
    x, y, z = q.T
    return np.sin(x) * np.cos(y) + np.sin(y) * np.cos(z) + np.sin(z) * np.cos(x)


def diamond(q):
    x, y, z = q.T
    return np.cos(x) * np.cos(y) * np.cos(z) - np.sin(x) * np.sin(y) * np.sin(z)


def in_cylinder(p, d, h, inset=0.0):
    r = d / 2
    return (((p[:, 0] - r) ** 2 + (p[:, 1] - r) ** 2 <= (r - inset) ** 2)
            & (p[:, 2] >= inset) & (p[:, 2] <= h - inset))


def in_tube(p, do, di, h, inset=0.0):
    rr = (p[:, 0] - do / 2) ** 2 + (p[:, 1] - do / 2) ** 2
    return (rr <= (do / 2 - inset) ** 2) & (rr >= (di / 2 + inset) ** 2) & (p[:, 2] >= inset) & (p[:, 2] <= h - inset)


def estimate(result, inside, field, box_hi, skin, box_lo=(0.0, 0.0, 0.0)):
    """Volume of {inside the body} and ({in the network} or {in the skin band}), by sampling
    the box [box_lo, box_hi]."""
    rng = np.random.default_rng(7)
    lo = np.asarray(box_lo, float)
    p = lo + rng.random((POINTS, 3)) * (np.asarray(box_hi) - lo)
    spec = result.spec
    corner = result.corner  # a FillPlan's or a FillMesh's
    q = (p - np.array(corner)) * (2 * np.pi / spec.cell_size)
    net = np.abs(field(q)) <= spec.level
    solid = inside(p, 0.0) & (net | ~inside(p, skin)) if skin else inside(p, 0.0) & net
    share, size = solid.mean(), np.prod(np.asarray(box_hi) - lo)
    return size * share, size * np.sqrt(share * (1 - share) / POINTS)


def fill_report(*args):
    """`tpms-cad fill ... --json -q`: its report, once it has passed as one closed solid."""
    r = run_cli("fill", *args, "--json", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["failures"] == [] and rep["solids"] == 1 and rep["free_edges"] == 0
    return rep


def cut_face_points(shape):
    """Triangulation nodes of the faces that are not B-splines (the body's planes and cylinder)."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.GeomAbs import GeomAbs_BSplineSurface

    from tpms_cad.occtools import faces, triangulation

    BRepMesh_IncrementalMesh(shape, 0.02, False, 0.3, False)
    pts = [triangulation(f)[0] for f in faces(shape) if BRepAdaptor_Surface(f).GetType() != GeomAbs_BSplineSurface]
    return np.concatenate(pts)


def cylinder_distance(p, d, h):
    """Distance of points on or in a cylinder's surface to that surface."""
    r = np.hypot(p[:, 0] - d / 2, p[:, 1] - d / 2)
    return np.minimum.reduce([np.abs(r - d / 2), np.abs(p[:, 2]), np.abs(p[:, 2] - h)])


@pytest.fixture(scope="module", params=[0.0, 0.4], ids=["no-skin", "skin-0.4"])
def small_cylinder(request, tmp_path_factory):
    """Cylinder D 4 x H 3 mm, gyroid 0.7, 2 mm cells: the result and its STEP (via the CLI)."""
    skin = request.param
    out = tmp_path_factory.mktemp("fill") / "cyl.step"
    r = run_cli("fill", "--cylinder", 4, 3, "--type", "gyroid", "--porosity", 0.7, "--cell-size", 2,
                "--skin", skin, "-o", out, "--json", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    plan = plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2, skin=skin)
    assert list(plan.corner) == rep["parameters"]["lattice_corner"]
    return skin, plan, out, rep


def test_filled_cylinder_is_one_valid_closed_solid(small_cylinder):
    skin, plan, out, rep = small_cylinder
    assert rep["failures"] == []
    assert rep["valid"] and rep["solids"] == 1 and rep["free_edges"] == 0
    assert rep["deviation_points"] > 1000 and rep["deviation_max_mm"] <= 2e-3
    assert rep["cut_faces"] > 0 and rep["cut_faces_off_surface"] == 0
    assert rep["cut_route"] == "split"  # a built-in body: only the faces crossing its surface are cut
    shape = occ_read_step(out)
    assert occ_valid(shape) and occ_free_edges(shape) == 0
    # The booleans' curve ends are pinned to their vertices (implant.edge_ends): before that the
    # reader closed the gaps its own way and the volume came back 1.2e-5 off.
    assert rep["pinned_curve_ends"] > 0 and rep["largest_pinned_gap_mm"] <= plan.spec.tolerance
    assert occ_volume(shape) == pytest.approx(rep["volume_mm3"], rel=1e-6)


def test_filled_cylinder_survives_a_second_step_round_trip(small_cylinder, tmp_path):
    """What the reader built, written and read again, is the same solid: nothing is left for
    a reader to decide (unpinned, each round trip moved the volume by 4e-6 to 1.5e-5)."""
    _, _, out, rep = small_cylinder
    first = occ_read_step(out)
    export_step(first, tmp_path / "again.step")
    second = occ_read_step(tmp_path / "again.step")
    assert occ_valid(second) and occ_free_edges(second) == 0
    assert occ_volume(second) == pytest.approx(occ_volume(first), rel=1e-9)


def test_filled_cylinder_volume_matches_an_independent_estimate(small_cylinder):
    skin, plan, _, rep = small_cylinder
    v, sigma = estimate(plan, lambda p, t: in_cylinder(p, 4, 3, t), gyroid, (4, 4, 3), skin)
    assert sigma / v < 0.002
    assert rep["volume_mm3"] == pytest.approx(v, rel=0.005)


def test_filled_cylinder_outer_surface_is_the_cylinder(small_cylinder):
    skin, plan, out, _ = small_cylinder
    pts = cut_face_points(occ_read_step(out))
    outer = cylinder_distance(pts, 4, 3) <= 1e-2
    assert outer.sum() > 100
    assert cylinder_distance(pts[outer], 4, 3).max() <= plan.spec.tolerance
    if skin:  # the rest lie on the skin's inner surface
        inner = cylinder_distance(pts[~outer] - skin, 4 - 2 * skin, 3 - 2 * skin)
        assert inner.max() <= plan.spec.tolerance


def test_fill_api_takes_a_build123d_solid():
    import build123d as bd

    import tpms_cad

    body = bd.Box(2.8, 2.8, 2.8, align=(bd.Align.MIN, bd.Align.MIN, bd.Align.MIN))
    part = tpms_cad.fill(body, "primitive", porosity=0.7, cell_size=1.5)  # 2 x 2 x 2 cells over it
    assert isinstance(part, bd.Solid) and part.is_valid
    plan = plan_fill(bodies.from_shape(body.wrapped, "box"), "primitive", porosity=0.7, cell_size=1.5)
    v, _ = estimate(plan, in_box((0, 0, 0), (2.8,) * 3), primitive, (2.8,) * 3, 0.0)
    assert part.volume == pytest.approx(v, rel=0.005)


def _box(lo, hi):
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pnt

    return BRepPrimAPI_MakeBox(gp_Pnt(*lo), gp_Pnt(*hi)).Shape()


def test_hollowing_adds_each_pore_as_a_void_and_cuts_when_a_pore_holds_an_island(monkeypatch):
    """booleans._hollowed on boxes: pores lying in the skin's inset become voids of the body (no
    boolean: OCCT's cut is not called; one valid solid, a shell per pore). A pore that holds an
    island of material (two shells), or an inset nearer the body than half the skin, goes to
    OCCT's cut, which leaves the island as a second solid."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    from tpms_cad.implant import booleans
    from tpms_cad.occtools import shells, solids
    from tpms_cad.progress import Progress

    calls = []
    boolean = booleans.cut
    monkeypatch.setattr(booleans, "cut", lambda *a: calls.append(a[2]) or boolean(*a))
    body = bodies.box(10, 10, 10)
    region = body.inset(1.0)
    pores, builder = TopoDS_Compound(), BRep_Builder()
    builder.MakeCompound(pores)
    for lo, hi in (((2, 2, 2), (3, 3, 3)), ((5, 5, 5), (7, 7, 7))):
        builder.Add(pores, _box(lo, hi))
    voided = booleans._hollowed(body, 991.0, pores, region, 1.0, 1e-5, Progress.quiet())
    assert calls == []
    assert type(voided).__name__ == "TopoDS_Solid" and len(shells(voided)) == 3
    assert occ_valid(voided) and occ_free_edges(voided) == 0
    assert occ_volume(voided) == pytest.approx(1000 - 1 - 8, rel=1e-12)
    near = booleans._hollowed(body, 991.0, pores, body.inset(0.4), 1.0, 1e-5, Progress.quiet())  # inset 0.4 < t / 2 away
    assert len(calls) == 1 and occ_volume(near) == pytest.approx(991, rel=1e-12)
    island = BRepAlgoAPI_Cut(_box((2, 2, 2), (8, 8, 8)), _box((4, 4, 4), (6, 6, 6))).Shape()
    cut = booleans._hollowed(body, 1000.0 - occ_volume(island), island, region, 1.0, 1e-5, Progress.quiet())
    assert len(calls) == 2
    assert sorted(round(occ_volume(p), 9) for p in solids(cut)) == [8.0, 1000 - 216]


def test_a_real_skin_fill_is_hollowed_without_a_boolean(monkeypatch):
    """The pores of a gyroid lattice in the D 4 mm cylinder's 0.4 mm skin become voids without
    OCCT's cut (its volume integral differs from body - pores by ~3e-9, not the 1e-9 a first
    version demanded, which sent every real fill to the cut), and the solid is OCCT's cut's."""
    from tpms_cad.occtools import volume
    from tpms_cad.api import build_brep
    from tpms_cad.implant import booleans
    from tpms_cad.occtools import shells
    from tpms_cad.progress import Progress

    body = bodies.cylinder(4, 3)
    plan = plan_fill(body, "gyroid", porosity=0.7, cell_size=2, skin=0.4)
    placed = bodies.moved(build_brep(plan.spec).occ, plan.corner)
    pores, pores_volume, *_ = booleans._lattice_part(placed, plan.region, volume(plan.region), 1e-4, body, 0.4,
                                                 plan.spec, plan.corner, Progress.quiet())
    by_cut = booleans.cut(body.shape, pores, "the test's cut", 1e-4)

    def no_boolean(*args):
        raise AssertionError("the hollowing ran OCCT's cut")

    monkeypatch.setattr(booleans, "cut", no_boolean)
    voided = booleans._hollowed(body, volume(body.shape) - pores_volume, pores, plan.region, 0.4, 1e-4,
                             Progress.quiet())
    assert len(shells(voided)) == 1 + len(shells(pores))
    assert occ_valid(voided) and occ_free_edges(voided) == 0
    assert occ_volume(voided) == pytest.approx(occ_volume(by_cut), rel=1e-12)


def test_a_skinned_fill_covers_only_the_skins_inside():
    """With a skin t the lattice covers the body's box less t / 2 on every side (it only meets the
    skin's inside): a 12.2 mm box with a 0.4 mm skin takes 4 cells of 3 mm, not 5; without a
    skin it is covered with CUT_MARGIN to spare (5)."""
    from tpms_cad.implant.plan import CUT_MARGIN

    for skin, cells in ((0.4, 4), (0.0, 5)):
        plan = plan_fill(bodies.box(12.2, 12.2, 5), "gyroid", porosity=0.7, cell_size=3, skin=skin)
        assert plan.spec.cells[:2] == (cells, cells)
        margin = skin / 2 if skin else -CUT_MARGIN * 3
        assert plan.corner[0] <= margin + 1e-12 and plan.corner[0] + 3 * cells >= 12.2 - margin - 1e-12


def test_face_limit_is_estimated_first():
    with pytest.raises(InputError, match=r"needs about \d+ faces \(\d+ per cell\), more than the limit of 500"):
        plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2, max_faces=500)


@pytest.mark.parametrize("args, message", [
    (["--cylinder", "4", "3", "--cell-size", "5"], "--cell-size 5 mm is larger than the body cylinder D 4 x H 3 mm"),
    (["--cylinder", "4", "3", "--cell-size", "2", "--skin", "1.5"],
     "--skin must be 0 (none) or from 0.02 to 1.48 mm (10 x tolerance to half the thinnest part of the body "
     "cylinder D 4 x H 3 mm, 3 mm, less 10 x tolerance), got 1.5"),
    (["--cylinder", "4", "3", "--skin", "-1"], "--skin must be 0 (none) or from 0.01 to"),
    (["--cylinder", "4", "3", "--origin", "1", "nan", "0"], "--origin takes three finite numbers"),
    (["--cylinder", "4", "3", "--max-faces", "0"], "--max-faces must be a whole number of at least 1"),
    (["--cylinder", "4", "3", "--resolution", "4", "-o", "x.stl"], "--resolution must be from 8 to 400"),
    (["--cylinder", "-4", "3"], "cylinder diameter must be a positive length"),
    (["--tube", "6", "8", "3"], "--tube: the inner diameter (8 mm) must be smaller than the outer (6 mm)"),
    (["--box", "3", "3", "3", "--cells", "2"], "fill sizes the lattice to the body; --cells is not used"),
    (["--body", "missing.step"], "missing.step"),
])
def test_bad_fill_input_is_one_line_and_writes_nothing(args, message, tmp_path):
    out = tmp_path / "x.step"
    r = run_cli("fill", *args, *([] if "-o" in args else ["-o", out]), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert list(tmp_path.iterdir()) == []


def _open_box_step(path):
    """A STEP of a box's shell with one face left out: not closed, not a solid."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pnt
    from OCP.TopoDS import TopoDS_Shell

    from tpms_cad import export_step

    shell, builder = TopoDS_Shell(), BRep_Builder()
    builder.MakeShell(shell)
    for face in list(faces(BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), gp_Pnt(3, 3, 3)).Shape()))[1:]:
        builder.Add(shell, face)
    export_step(shell, path)


def test_a_body_that_is_not_a_closed_solid_is_refused(tmp_path):
    body = tmp_path / "open.step"
    _open_box_step(body)
    out = tmp_path / "x.step"
    r = run_cli("fill", "--body", body, "-o", out)
    assert r.returncode == 2
    assert "must be one closed solid; it holds 0 solids" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


def primitive(q):
    return np.cos(q[:, 0]) + np.cos(q[:, 1]) + np.cos(q[:, 2])


def in_box(lo, size):
    lo, size = np.asarray(lo, float), np.asarray(size, float)
    return lambda p, t: np.all((p >= lo + t) & (p <= lo + size - t), axis=1)


def test_a_step_body_is_filled(tmp_path):
    """A STEP solid from another tool (a build123d box, away from the origin), with a skin:
    its volume within 0.5 % of the estimate, and the box's own volumes exact."""
    import build123d as bd

    lo, size = (5.0, -3.0, 1.7), (4.0, 4.0, 2.5)
    body = tmp_path / "block.step"
    bd.export_step(bd.Pos(*lo) * bd.Box(*size, align=(bd.Align.MIN, bd.Align.MIN, bd.Align.MIN)), str(body))
    out = tmp_path / "block_filled.step"
    rep = fill_report("--body", body, "--type", "primitive", "--cell-size", 2, "--skin", 0.3, "-o", out)
    assert rep["body_volume_mm3"] == pytest.approx(40.0, rel=1e-9)
    assert rep["skin_volume_mm3"] == pytest.approx(40.0 - 3.4 * 3.4 * 1.9, rel=1e-6)
    plan = plan_fill(bodies.from_step(body), "primitive", porosity=0.7, cell_size=2, skin=0.3)
    assert list(plan.corner) == pytest.approx(rep["parameters"]["lattice_corner"])
    hi = np.add(lo, size)
    v, _ = estimate(plan, in_box(lo, size), primitive, hi, 0.3, lo)
    assert rep["volume_mm3"] == pytest.approx(v, rel=0.005)
    assert occ_valid(occ_read_step(out))
    assert rep["cut_route"] == "occt"  # a STEP body has no exact distance to split by


def test_origin_shifts_the_lattice_phase(tmp_path):
    """--origin puts a cell corner there (a far-away corner of the same lattice gives the same
    body): the mesh's lattice vertices lie on the level surfaces of the lattice placed there."""
    import trimesh

    level = plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2, stl_resolution=48).spec.level
    volumes = []
    for origin in ((0.3, 0.2, 0.1), (200.3, -99.8, 40.1)):
        out = tmp_path / "shifted.stl"
        r = run_cli("fill", "--cylinder", 4, 3, "--cell-size", 2, "--origin", *origin, "-o", out, "--json", "-q")
        assert r.returncode == 0, r.stderr
        volumes.append(json.loads(r.stdout)["volume_mm3"])
        v = trimesh.load_mesh(out).vertices
        inner = v[in_cylinder(v, 4, 3, 0.05)]  # away from the cut: lattice vertices only
        assert len(inner) > 1000

        def off_level(corner):
            return np.abs(np.abs(gyroid((inner - np.array(corner)) * np.pi)) - level).max()

        assert off_level((0.3, 0.2, 0.1)) < 1e-6
        assert off_level((0.8, 0.2, 0.1)) > 0.1  # a quarter-cell off: the check can fail
    assert volumes[1] == pytest.approx(volumes[0], rel=1e-6)


@pytest.mark.parametrize("skin", [0.0, 0.4])
def test_stl_fill_of_a_cylinder(skin):
    """The same cylinder for printing: watertight, one body, volume within 1 % of the estimate."""
    plan = plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2, skin=skin, stl_resolution=48)
    result = fill_mesh(plan.body, plan.spec, plan.corner, skin, 48)
    assert result.failures() == []
    m = result.mesh
    assert m.is_watertight and m.is_winding_consistent and result.bodies == 1
    v, sigma = estimate(result, lambda p, t: in_cylinder(p, 4, 3, t), gyroid, (4, 4, 3), skin)
    assert float(m.volume) == pytest.approx(v, rel=0.01)
    x, y, z = m.vertices.T  # every vertex on or inside the cylinder (the cut is not rounded outward)
    assert np.max(np.maximum.reduce([np.hypot(x - 2, y - 2) - 2, -z, z - 3])) <= 1e-3


def test_an_stl_body_fills_to_stl(tmp_path):
    """A sphere of radius 4 from trimesh, as an STL body: to STL output, watertight, one body,
    volume within 1 % of the estimate; to STEP output it is refused in one line (20,480 triangles
    are more than a B-rep fill takes)."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=5, radius=4.0)
    body = tmp_path / "sphere.stl"
    sphere.export(body)
    out = tmp_path / "filled.stl"
    r = run_cli("fill", "--body", body, "--type", "gyroid", "--porosity", 0.7, "--cell-size", 2, "-o", out,
                "--resolution", 32, "--json", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["watertight"] and rep["bodies"] == 1 and rep["failures"] == []
    filled = trimesh.load_mesh(out)
    assert filled.is_watertight and filled.volume == pytest.approx(rep["volume_mm3"], rel=1e-6)
    corner = rep["parameters"]["lattice_corner"]

    class Result:  # what estimate() reads
        spec = plan_fill(bodies.from_mesh(sphere, "sphere"), "gyroid", porosity=0.7, cell_size=2,
                         stl_resolution=32).spec

    Result.corner = corner
    v, _ = estimate(Result, lambda p, t: np.linalg.norm(p, axis=1) <= 4.0, gyroid, (4, 4, 4), 0.0, (-4, -4, -4))
    assert rep["volume_mm3"] == pytest.approx(v, rel=0.01)
    step = tmp_path / "filled.step"
    r = run_cli("fill", "--body", body, "--cell-size", 2, "-o", step)
    assert r.returncode == 2 and "has 20480 triangles, more than the 2000 a STEP fill takes" in r.stderr
    assert "use STL output" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not step.exists()


@pytest.fixture(scope="module")
def small_sphere(tmp_path_factory):
    """An STL sphere of radius 1 mm (320 triangles) centred at the origin."""
    import trimesh

    path = tmp_path_factory.mktemp("sphere") / "sphere.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=1.0).export(path)
    return path


@pytest.mark.parametrize("suffix", [".step", ".stl"])
def test_a_body_in_a_pore_misses_the_lattice(small_sphere, suffix, tmp_path):
    """The solid primitive at porosity 0.75 is struts through the cells' face centres, 0.71 L
    from a cell corner: in a sphere of radius L/2 round the corner the field's lowest value is
    -0.72 against the level -0.87 (a pore); round a cell centre the sphere is lattice."""
    out = tmp_path / f"x{suffix}"
    args = ["--body", small_sphere, "--type", "primitive", "--network", "solid", "--porosity", 0.75,
            "--cell-size", 2, "-o", out]
    r = run_cli("fill", *args, "--origin", 0, 0, 0)
    assert r.returncode == 2 and "'sphere.stl' misses the lattice" in r.stderr, r.stderr
    assert "(--origin)" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
    if suffix == ".stl":  # the same sphere round a cell centre is filled
        r = run_cli("fill", *args, "--origin", 1, 1, 1, "-q")
        assert r.returncode == 0, r.stderr
        assert out.exists()


@pytest.mark.parametrize("suffix", [".step", ".stl"])
def test_a_skin_whose_inside_sits_in_a_pore_misses_the_lattice(suffix, tmp_path):
    """Primitive sheet at porosity 0.9 in 8 mm cells, a cell corner at the centre of a cylinder
    D 8 x H 8: the sheet's nearest points lie ~3.3 mm from the corner, inside the body (whose
    rim reaches 5.7 mm) but outside a 2 mm skin's inside (2.8 mm at most). Without the check
    the implant would be skin alone; with a 1 mm skin the inside reaches the sheet."""
    out = tmp_path / f"x{suffix}"
    args = ["--cylinder", 8, 8, "--type", "primitive", "--porosity", 0.9, "--cell-size", 8, "--origin", 4, 4, 4,
            "-o", out]
    r = run_cli("fill", *args, "--skin", 2)
    assert r.returncode == 2, r.stderr
    assert "the inside of cylinder D 8 x H 8 mm's 2 mm skin misses the lattice" in r.stderr, r.stderr
    assert "a thinner skin" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
    if suffix == ".stl":  # a thinner skin's inside meets the sheet
        r = run_cli("fill", *args, "--skin", 1, "-q")
        assert r.returncode == 0 and out.exists(), r.stderr


def test_a_skins_inside_thinner_than_a_sample_asks_for_resolution_not_a_move(tmp_path):
    """Cylinder D 2 x H 2 with a 0.9 mm skin: its inside (r 0.1 mm, 0.2 mm high) holds no sample
    at 0.25 mm; the cure is the resolution, not --origin (it is not a pore)."""
    out = tmp_path / "x.stl"
    r = run_cli("fill", "--cylinder", 2, 2, "--cell-size", 2, "--skin", 0.9, "--resolution", 8, "-o", out)
    assert r.returncode == 2 and "lies in the inside of cylinder D 2 x H 2 mm's 0.9 mm skin" in r.stderr, r.stderr
    assert "higher --resolution" in r.stderr and "misses" not in r.stderr and not out.exists()


def test_a_skin_on_a_mesh_body_is_stl_work(small_sphere, tmp_path):
    out = tmp_path / "x.step"
    r = run_cli("fill", "--body", small_sphere, "--cell-size", 0.5, "--skin", 0.1, "-o", out)
    assert r.returncode == 2 and "is a triangle mesh: a --skin on it is made in STL output" in r.stderr, r.stderr
    assert not out.exists()


def test_a_mesh_becomes_a_planar_brep():
    """as_brep: one planar face per triangle, sewn closed, coplanar neighbours merged."""
    import trimesh

    from tpms_cad.analysis.verify import check_brep

    box = bodies.as_brep(bodies.from_mesh(trimesh.creation.box((2, 3, 4)), "box"))
    check = check_brep(box.shape)
    assert check.valid and check.free_edges == 0 and check.faces == 6
    assert check.volume == pytest.approx(24.0, rel=1e-12)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    check = check_brep(bodies.as_brep(bodies.from_mesh(sphere, "sphere")).shape)
    assert check.valid and check.free_edges == 0 and check.faces == 320
    assert check.volume == pytest.approx(sphere.volume, rel=1e-12)
    two = trimesh.util.concatenate([trimesh.creation.box((2, 2, 2)),
                                    trimesh.creation.box((2, 2, 2)).apply_translation((5, 0, 0))])
    with pytest.raises(InputError, match="sew into 2 shells, not one"):
        bodies.as_brep(bodies.from_mesh(two, "two cubes"))


def assert_step_round_trip(result, path):
    """Written and read back by OCCT: valid, closed, the same volume to 1e-6."""
    export_step(result.occ, path)
    shape = occ_read_step(path)
    assert occ_valid(shape) and occ_free_edges(shape) == 0
    assert occ_volume(shape) == pytest.approx(result.check.volume, rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("skin", [0.0, 0.5])
def test_the_issues_cylinder(skin, tmp_path):
    """Cylinder D 10 x H 5 mm, gyroid 0.7, 2 mm cells (the issue's case; ~70 s each)."""
    plan = plan_fill(bodies.cylinder(10, 5), "gyroid", porosity=0.7, cell_size=2, skin=skin)
    result = build_fill(plan)
    assert result.failures() == []
    c = result.check
    assert c.valid and c.solids == 1 and c.free_edges == 0
    assert_step_round_trip(result, tmp_path / "cylinder.step")
    v, _ = estimate(result.plan, lambda p, t: in_cylinder(p, 10, 5, t), gyroid, (10, 10, 5), skin)
    assert c.volume == pytest.approx(v, rel=0.005)
    pts = cut_face_points(result.occ)
    outer = cylinder_distance(pts, 10, 5) <= 1e-2
    assert cylinder_distance(pts[outer], 10, 5).max() <= result.spec.tolerance


@pytest.mark.slow
def test_the_issues_tube(tmp_path):
    """A spinal-cage-like tube D 12 / 6 x 8 mm, diamond 0.6, skin 0.4 mm, 3 mm cells."""
    plan = plan_fill(bodies.tube(12, 6, 8), "diamond", porosity=0.6, cell_size=3, skin=0.4)
    result = build_fill(plan)
    assert result.failures() == []
    c = result.check
    assert c.valid and c.solids == 1 and c.free_edges == 0
    v, _ = estimate(result.plan, lambda p, t: in_tube(p, 12, 6, 8, t), diamond, (12, 12, 8), 0.4)
    assert c.volume == pytest.approx(v, rel=0.005)
    assert_step_round_trip(result, tmp_path / "tube.step")


@pytest.mark.slow
def test_a_small_stl_body_fills_to_step(tmp_path):
    """An STL sphere of radius 4 (1,280 triangles) to STEP output: each triangle a planar face
    (as_brep), cut by OCCT; one valid solid, the volume of the faceted sphere's fill within 1 %
    of the point estimate (~110 s)."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=4.0)
    body = tmp_path / "sphere.stl"
    sphere.export(body)
    out = tmp_path / "sphere.step"
    rep = fill_report("--body", body, "--type", "gyroid", "--porosity", 0.7, "--cell-size", 2, "-o", out)
    assert rep["cut_faces_off_surface"] == 0
    shape = occ_read_step(out)
    assert occ_valid(shape) and occ_volume(shape) == pytest.approx(rep["volume_mm3"], rel=1e-6)
    normals, offsets = sphere.face_normals, np.einsum("ij,ij->i", sphere.face_normals, sphere.triangles[:, 0])

    def in_polyhedron(p, t):  # convex: inside every face's plane (in chunks: 1,280 planes)
        return np.concatenate([np.all(c @ normals.T <= offsets + 1e-12, axis=1) for c in np.array_split(p, 200)])

    class Placed:  # what estimate() reads
        spec = plan_fill(bodies.from_mesh(sphere, "sphere"), "gyroid", porosity=0.7, cell_size=2,
                         stl_resolution=32).spec
        corner = rep["lattice_corner_mm"]

    v, _ = estimate(Placed, in_polyhedron, gyroid, (4, 4, 4), 0.0, (-4, -4, -4))
    assert rep["volume_mm3"] == pytest.approx(v, rel=0.01)


def test_pinning_moves_the_cut_edges_ends_onto_their_vertices_and_leaves_its_input_alone():
    """implant.edge_ends on the raw common of the D 4 mm cylinder: the boolean's gaps (up to
    ~1e-3 mm) are gone from the copy's B-spline ends, 3-D curves (on the vertex) and pcurves
    (on the vertex's foot point on the face) alike; the input keeps them; the copy is valid."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d
    from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
    from OCP.GeomAbs import GeomAbs_BSplineCurve
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp, TopExp_Explorer
    from OCP.TopoDS import TopoDS

    from tpms_cad.api import build_brep
    from tpms_cad.implant.bodies import moved
    from tpms_cad.implant.cut import FUZZY_SHARE, common
    from tpms_cad.implant.edge_ends import GAP, pin_edge_ends
    from tpms_cad.occtools import faces

    def ends(edge):
        first, last = BRep_Tool.Range_s(edge)
        return ((first, BRep_Tool.Pnt_s(TopExp.FirstVertex_s(edge))), (last, BRep_Tool.Pnt_s(TopExp.LastVertex_s(edge))))

    def largest_3d_gap(shape):
        worst, exp = 0.0, TopExp_Explorer(shape, TopAbs_EDGE)
        while exp.More():
            edge = TopoDS.Edge(exp.Current())
            exp.Next()
            curve = BRep_Tool.Curve_s(edge, *BRep_Tool.Range_s(edge))
            worst = max([worst] + [curve.Value(t).Distance(p) for t, p in ends(edge)])
        return worst

    def largest_pcurve_end_offset(shape):
        """How much farther a B-spline pcurve's end lies from its vertex than the vertex's foot
        point on the face does (0 when the end is the foot point)."""
        worst = 0.0
        for face in faces(shape):
            surface = BRep_Tool.Surface_s(face)
            exp = TopExp_Explorer(face, TopAbs_EDGE)
            while exp.More():
                edge = TopoDS.Edge(exp.Current())
                exp.Next()
                pcurve = BRepAdaptor_Curve2d(edge, face)
                if pcurve.GetType() != GeomAbs_BSplineCurve:
                    continue
                for t, p in ends(edge):
                    uv = pcurve.Value(t)
                    foot = GeomAPI_ProjectPointOnSurf(p, surface).LowerDistance()
                    worst = max(worst, surface.Value(uv.X(), uv.Y()).Distance(p) - foot)
        return worst

    plan = plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2)
    lattice = build_brep(plan.spec)
    raw = common(moved(lattice.occ, plan.corner), plan.body.shape, "the test's common", FUZZY_SHARE * plan.spec.tolerance)
    gap, offset, raw_volume = largest_3d_gap(raw), largest_pcurve_end_offset(raw), occ_volume(raw)
    assert 1e-5 < gap < plan.spec.tolerance and offset > 1e-5
    pinned, counts = pin_edge_ends(raw)
    assert counts.ends > 100 and counts.left == 0 and counts.largest_gap == pytest.approx(gap, rel=0.5)
    assert largest_3d_gap(pinned) <= GAP and largest_pcurve_end_offset(pinned) < 1e-7
    assert largest_3d_gap(raw) == gap and largest_pcurve_end_offset(raw) == offset and occ_volume(raw) == raw_volume
    assert occ_valid(pinned) and occ_free_edges(pinned) == 0
    assert occ_volume(pinned) == pytest.approx(raw_volume, rel=1e-3)


def test_pinning_makes_lines_b_splines_that_end_on_their_vertices(tmp_path):
    """A box with one corner moved 2e-4 mm off its three edges' lines (as a boolean leaves
    lines where the cut meets a body's planar face): pin_edge_ends makes each of those lines
    and its pcurves the degree-1 B-splines they are, with their ends on the vertex (the STL
    sphere's fill re-read 1.4e-6 off in volume while its lines' ends were left alone), each
    still the same line between its ends (the tolerance grows by no more than the move); the
    other nine edges keep their lines; the box is valid and its STEP file re-reads to the same
    volume. A trimmed line converts as the line does."""
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.Geom import Geom_BSplineCurve, Geom_Line, Geom_TrimmedCurve
    from OCP.Geom2d import Geom2d_BSplineCurve
    from OCP.gp import gp_Dir, gp_Pnt
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_VERTEX
    from OCP.TopExp import TopExp, TopExp_Explorer
    from OCP.TopoDS import TopoDS

    from tpms_cad.implant.edge_ends import GAP, _as_bspline, pin_edge_ends

    def shapes(shape, kind, cast):
        exp, out = TopExp_Explorer(shape, kind), []
        while exp.More():
            out.append(cast(exp.Current()))
            exp.Next()
        return out

    box = BRepPrimAPI_MakeBox(10.0, 10.0, 10.0).Shape()
    corner = next(v for v in shapes(box, TopAbs_VERTEX, TopoDS.Vertex) if BRep_Tool.Pnt_s(v).Distance(gp_Pnt(10, 10, 10)) < 1e-9)
    shift = 2e-4 / np.sqrt(3)  # off all three lines that meet there
    BRep_Builder().UpdateVertex(corner, gp_Pnt(10 + shift, 10 + shift, 10 + shift), 1e-3)
    pinned, counts = pin_edge_ends(box)
    assert counts.left == 0 and counts.ends >= 3 * 3 and counts.largest_gap == pytest.approx(2e-4, rel=1e-6)
    kinds = {}
    for face in shapes(pinned, TopAbs_FACE, TopoDS.Face):
        surface = BRep_Tool.Surface_s(face)
        for edge in shapes(face, TopAbs_EDGE, TopoDS.Edge):
            first, last = BRep_Tool.Range_s(edge)
            curve = BRep_Tool.Curve_s(edge, first, last)
            moved = any(BRep_Tool.Pnt_s(v).X() > 10 for v in (TopExp.FirstVertex_s(edge), TopExp.LastVertex_s(edge)))
            pcurve = BRep_Tool.CurveOnSurface_s(edge, face, first, last)
            kinds.setdefault(moved, set()).add((type(curve), curve.Degree() if moved else None))
            assert max(curve.Value(t).Distance(BRep_Tool.Pnt_s(v))
                       for t, v in ((first, TopExp.FirstVertex_s(edge)), (last, TopExp.LastVertex_s(edge)))) <= GAP
            if moved:
                assert isinstance(pcurve, Geom2d_BSplineCurve) and pcurve.Degree() == 1
                assert BRep_Tool.Tolerance_s(edge) <= 2.1e-4
                for t in np.linspace(first, last, 5):  # the pcurve is where the 3-D curve is, at the same parameters
                    uv = pcurve.Value(t)
                    assert surface.Value(uv.X(), uv.Y()).Distance(curve.Value(t)) <= 2.1e-4
    assert kinds == {True: {(Geom_BSplineCurve, 1)}, False: {(Geom_Line, None)}}
    assert occ_valid(pinned) and occ_free_edges(pinned) == 0
    export_step(pinned, tmp_path / "box.step")
    assert occ_volume(occ_read_step(tmp_path / "box.step")) == pytest.approx(occ_volume(pinned), rel=1e-9)
    trimmed = _as_bspline(Geom_TrimmedCurve(Geom_Line(gp_Pnt(1, 2, 3), gp_Dir(0, 0, 1)), -2.5, 4.0), -2.5, 4.0)
    assert (trimmed.Degree(), trimmed.NbPoles(), trimmed.FirstParameter(), trimmed.LastParameter()) == (1, 2, -2.5, 4.0)
    assert trimmed.Value(1.0).Distance(gp_Pnt(1, 2, 4)) < 1e-12


def test_the_fill_builds_the_cells_skeleton_once(monkeypatch):
    """plan_fill builds one cell's skeleton for its face estimate, and the lattice is built on it
    (no second build_skeleton). That the lattice on it is the one a fresh skeleton gives is
    the next test's (build_brep builds its own)."""
    import tpms_cad.brep.cells as cells

    plan = plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2)
    assert plan.skeleton is not None
    calls = []
    real = cells.build_skeleton
    monkeypatch.setattr(cells, "build_skeleton", lambda *a, **k: calls.append(1) or real(*a, **k))
    reused = build_fill(plan)
    assert calls == [] and reused.failures() == []


def test_the_covering_lattice_is_the_lattice_with_its_cell_measured():
    """build_covering_lattice lays out the same faces as build_brep over the plan's cells (same
    count, volume to 1e-12; build_brep builds its own skeleton, the covering lattice takes the
    plan's), a valid solid with no free edges, and its result is the one cell's measure (its
    face count and volume are the unit cell's), without the whole lattice's checks."""
    from dataclasses import replace

    from tpms_cad.api import build_brep, build_covering_lattice

    plan = plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2)
    assert max(plan.spec.cells) > 1
    shape, cell = build_covering_lattice(plan.spec, skeleton=plan.skeleton)
    whole = build_brep(plan.spec)
    assert whole.check.faces == sum(1 for _ in faces(shape))
    assert occ_volume(shape) == pytest.approx(whole.check.volume, rel=1e-12)
    assert occ_valid(shape) and occ_free_edges(shape) == 0
    unit = build_brep(replace(plan.spec, cells=(1, 1, 1)))
    assert (cell.check.faces, cell.spec.cells) == (unit.check.faces, (1, 1, 1))
    assert cell.check.volume == pytest.approx(unit.check.volume, rel=1e-12) and cell.failures() == []


def test_a_fill_refuses_a_lattice_whose_cell_fails_its_checks(monkeypatch):
    """The cell's failures stop the fill before any boolean (the checks are stubbed to fail)."""
    import tpms_cad.analysis.verify as verify
    import tpms_cad.implant.booleans as booleans

    plan = plan_fill(bodies.cylinder(4, 3), "gyroid", porosity=0.7, cell_size=2)
    monkeypatch.setattr(verify, "judge", lambda *a, **k: ["a stubbed failure"])
    monkeypatch.setattr(booleans, "common", lambda *a, **k: pytest.fail("a boolean ran"))
    with pytest.raises(ValidationError, match=r"cell failed its checks \(a stubbed failure\)"):
        build_fill(plan)
