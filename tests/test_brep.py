"""B-rep solids: valid, closed, the right volume, on the level sets, re-readable, reproducible.

The default run covers the chapter's grid as unit cells (P, G, D, I-WP x porosity 0.5 / 0.7 /
0.9) and one lattice (G 0.7 2x2x2). The other 2x2x2 cases (P 0.5 and D 0.9 among them), the I-WP
0.9 2x2x1 and the diamond at tolerance 1e-4 / 1e-5 L are marked slow (`pytest -m slow`);
scripts/mesh_grid.py builds and checks every 2x2x2 case of the grid
at porosity 0.5-0.9 and tet-meshes it (docs/meshing.md).
"""

import json

import numpy as np
import pytest
from build123d import import_step

from tpms_cad import build_brep, export_step, make_spec
from tpms_cad.build import DEVIATION_SHARE, FIT_FRACTION_ERROR
from tpms_cad.errors import ValidationError
from tpms_cad.io.step import read_step_parameters
from tpms_cad.analysis.verify import check_brep
from tpms_cad.occtools import volume

from helpers import built

GRID = [(t, p, n) for t in ("primitive", "gyroid", "diamond", "iwp") for p in (0.5, 0.7, 0.9) for n in (1, 2)]
# the default run: every cell of the grid and two lattices (the others of the grid are slow)
FAST = [case for case in GRID if case[2] == 1] + [("gyroid", 0.7, 2)]
SLOW = [case for case in GRID if case not in FAST] + [("iwp", 0.9, (2, 2, 1))]
# builds whose first fit the independent check sends back, and how many fits they take (a
# lattice has its cell's fits). None since 2026-12-15; before, P 0.5's first fit kept 0.4 of
# the tolerance by its own probes but the check found a face at 0.54 (> 0.5)
REFITS: dict[tuple[str, float], int] = {}


def _check_case(name, porosity, cells, tmp_path, tolerance=None, first_fit=True):
    spec, result = built(name, porosity, cells, tolerance=tolerance)
    c = result.check
    assert c.valid, result.report()
    assert c.solids == 1 and c.shells == 1  # a sheet is one piece (corner fragments dropped, reported)
    assert c.free_edges == 0
    assert c.volume > 0
    # the budget as promised, tighter than the acceptance gate (deviation <= tolerance, volume
    # fraction within 0.002): the fits keep their shares at the first try (a fit that misses
    # them shows as a refit), the independent check finds every face within DEVIATION_SHARE of
    # the tolerance and the volume (with the dropped corner fragments) within FIT_FRACTION_ERROR
    if first_fit:
        assert result.fit_attempts == REFITS.get((name, porosity), 1), (result.fit_attempts, result.fit_share)
    assert abs((c.volume + sum(result.dropped_fragments)) / spec.box_volume - spec.volume_fraction) <= FIT_FRACTION_ERROR
    assert c.deviation_max is not None and c.deviation_max <= DEVIATION_SHARE * spec.tolerance
    assert c.deviation_points > 1000
    assert c.max_edge_tolerance <= spec.tolerance
    assert c.faces_by_kind.get("bsplinesurface", 0) > 0 and c.faces_by_kind.get("plane", 0) > 0
    assert set(c.faces_by_kind) == {"bsplinesurface", "plane"}
    path = tmp_path / "out.step"
    size = export_step(result.shape, path, spec.describe(), name="cell")
    assert size == path.stat().st_size > 0
    again = import_step(str(path))
    rc = check_brep(again.wrapped)
    assert rc.valid and rc.solids == 1 and rc.free_edges == 0
    assert rc.faces == c.faces  # the reader split or merged nothing
    # adaptive to 1e-7: within 7e-8 of the 1e-9 integral on I-WP 0.5 (2.1 s a call against 4.8 s), enough to see 1e-6
    assert abs(volume(again.wrapped, 1e-7) / volume(result.shape.wrapped, 1e-7) - 1) < 1e-6
    params = read_step_parameters(path)
    assert params["surface"] == name and float(params["porosity"]) == pytest.approx(porosity)
    assert float(params["level"]) == pytest.approx(spec.level, rel=1e-9)
    return result


@pytest.mark.parametrize("name,porosity,cells", FAST)
def test_brep_fast(name, porosity, cells, tmp_path):
    _check_case(name, porosity, cells, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name,porosity,cells", SLOW)
def test_brep_chapter_grid(name, porosity, cells, tmp_path):
    _check_case(name, porosity, cells, tmp_path)


@pytest.mark.parametrize("name,share", [("gyroid", 1e-2), ("diamond", 1e-2),
                                        pytest.param("gyroid", 1e-5, marks=pytest.mark.slow),
                                        pytest.param("diamond", 1e-5, marks=pytest.mark.slow),
                                        # 1e-4: a pcurve gap once peaked between samples
                                        pytest.param("diamond", 1e-4, marks=pytest.mark.slow)])
def test_tolerance_drives_the_fit(name, share, tmp_path):
    """A loose tolerance still gives a valid solid within its budget, a tight one works too (at
    1e-2 L the fewest poles bias the volume fraction, so the build refits closer)."""
    result = _check_case(name, 0.7, 1, tmp_path, tolerance=share, first_fit=share < 1e-2)
    assert result.check.deviation_max > 0.02 * share  # spent, not 100x inside


def test_looser_tolerance_gives_fewer_poles():
    poles = [built("gyroid", 0.7, tolerance=t)[1].max_poles for t in (None, 1e-4)]
    assert poles[0] < poles[1]


def test_a_fit_that_misses_its_share_is_fitted_again(monkeypatch):
    """The refit gate on its own: with the surface share at 2 x the tolerance (the fits keep
    0.8 of it), the independent check finds faces beyond DEVIATION_SHARE, so the build cuts the
    shares and fits again until it is within."""
    from tpms_cad import build

    monkeypatch.setattr(build, "SURFACE_SHARE", 2.0)
    monkeypatch.setattr(build, "BIAS_MARGIN", 0.0)  # no refit before the check: the check's own is tested
    spec, first = built("gyroid", 0.7)
    result = build_brep(spec)
    assert result.fit_attempts > 1 and result.fit_share < 0.6
    assert result.check.deviation_max <= DEVIATION_SHARE * spec.tolerance < first.check.deviation_max * 10
    assert result.failures() == []


def test_a_loose_tolerance_is_fitted_again_before_the_b_rep_is_made():
    """At 1e-2 L the diamond cell's fewest poles bias the volume fraction past the refit gate.
    The fit's own estimate of that bias (the fitted minus the exact heights over each chart)
    has the checked bias's sign and a share of its size that BIAS_MARGIN covers, so the first
    fit is made again before any B-rep (a refit after the assembly and checks cost 0.5-0.8 s
    each), at the default tolerance's shares: the build then assembles and checks once, within
    the gate, with a refit left for the check."""
    from tpms_cad.build import BIAS_MARGIN, CURVE_SHARE, MAX_FITS, SURFACE_SHARE, _first_fit
    from tpms_cad.brep.assemble import assemble_lattice
    from tpms_cad.brep.cells import build_skeleton
    from tpms_cad.brep.template import fit_template
    from tpms_cad.progress import Progress

    spec = make_spec("diamond", porosity=0.7, tolerance=1e-2)
    sk = build_skeleton(spec)
    fit = fit_template(sk, CURVE_SHARE * spec.tolerance, SURFACE_SHARE * spec.tolerance)
    asm = assemble_lattice(sk, fit, spec.cells)
    checked = (volume(asm.solids[0]) + sum(asm.dropped)) / spec.box_volume - spec.volume_fraction
    estimate = fit.volume_bias / spec.cell_size ** 3
    assert checked > FIT_FRACTION_ERROR and BIAS_MARGIN * estimate > FIT_FRACTION_ERROR
    assert 1.0 < checked / estimate < 2 * BIAS_MARGIN
    refitted = _first_fit(spec, None, Progress.quiet(), skeleton=sk)[1]
    assert refitted.fits == 2 < MAX_FITS and refitted.share == pytest.approx(0.1)  # the default tolerance's shares
    assert abs(BIAS_MARGIN * refitted.volume_bias / spec.cell_size ** 3) <= FIT_FRACTION_ERROR
    result = build_brep(spec, skeleton=sk)
    assert (result.fit_attempts, result.fit_share) == (2, refitted.share)  # no refit after the checks
    whole = (result.check.volume + sum(result.dropped_fragments)) / spec.box_volume
    assert abs(whole - spec.volume_fraction) <= FIT_FRACTION_ERROR and result.failures() == []


def test_the_smallest_face_area_is_exact_whether_or_not_the_faces_are_meshed(monkeypatch):
    """A box less a hole, one edge chamfered by 0.01 mm (the smallest face, 0.01 x sqrt 2 x 2 mm):
    without a triangulation every face is integrated; meshed coarsely, the triangulated areas
    screen the faces and only the chamfer is integrated, to the same value."""
    from build123d import Box, Cylinder, chamfer
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepGProp import BRepGProp
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.GeomAbs import GeomAbs_Cylinder
    from OCP.GProp import GProp_GProps

    import tpms_cad.analysis.verify as verify
    from tpms_cad.occtools import faces

    shape = chamfer((Box(2, 2, 2) - Cylinder(0.5, 2)).edges().sort_by()[0], 0.01).wrapped
    calls = []
    real = verify.face_area
    monkeypatch.setattr(verify, "face_area", lambda f, eps=1e-3: calls.append(1) or real(f, eps))
    assert verify.smallest_face_area(shape) == pytest.approx(0.02 * 2 ** 0.5, rel=1e-9) and len(calls) == 8
    BRepMesh_IncrementalMesh(shape, 0.3, False, 0.5, False)
    calls.clear()
    assert verify.smallest_face_area(shape) == pytest.approx(0.02 * 2 ** 0.5, rel=1e-9) and len(calls) == 1
    # the screen read the triangulation: the hole's coarse facets miss its area by 0.2 %
    hole = next(f for f in faces(shape) if BRepAdaptor_Surface(f).GetType() == GeomAbs_Cylinder)
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(hole, props, False, True)
    assert abs(props.Mass() / real(hole, 1e-9) - 1) > 1e-3


def _plane_faces(shape):
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_Plane

    from tpms_cad.occtools import face_area
    from tpms_cad.occtools import faces
    return [face_area(f, 1e-9) for f in faces(shape) if BRepAdaptor_Surface(f).GetType() == GeomAbs_Plane]


def _regions_on_outer_faces(spec, n=400):
    """Connected regions of the solid on the six outer faces, counted on a raster (scipy)."""
    import numpy as np
    from scipy import ndimage

    size = spec.box_size[0]
    g = (np.arange(n) + 0.5) * size / n
    A, B = np.meshgrid(g, g, indexing="ij")
    count = 0
    for axis in range(3):
        for value in (0.0, size):
            pts = np.zeros((n, n, 3))
            b, c = [a for a in range(3) if a != axis]
            pts[..., axis], pts[..., b], pts[..., c] = value, A, B
            f = spec.surface.field(pts, spec.cell_size)
            inside = np.abs(f) <= spec.level if spec.network == "sheet" else f <= spec.level
            count += ndimage.label(inside)[1]
    return count


def test_lattice_reuses_the_cell_and_caps_only_the_outside():
    _, one = built("primitive", 0.6)
    spec2, two = built("primitive", 0.6, 2)
    k1, k2 = one.check.faces_by_kind, two.check.faces_by_kind
    assert k2["bsplinesurface"] == 8 * k1["bsplinesurface"]  # every cell's charts, no more
    caps1, caps2 = _plane_faces(one.shape.wrapped), _plane_faces(two.shape.wrapped)
    assert sum(caps2) == pytest.approx(4 * sum(caps1), rel=1e-9)  # caps on the outer boundary only
    assert len(caps2) == _regions_on_outer_faces(spec2)  # one cap per connected region, not per box
    # the same cell 8 times, but for the runs of curves on the caps (runs.py): a cell's run is
    # one curve where the lattice's inner cell faces keep the pieces, each within the curve
    # share of the level curve: 1.3e-6 of the volume here
    assert two.check.volume == pytest.approx(8 * one.check.volume, rel=3e-6)


def test_step_uncertainty_covers_every_edge(tmp_path):
    """STEP has no edge tolerances: OCCT's reader re-makes the pcurves of edges whose gap
    exceeds the file's uncertainty (it did, and the re-read diamond 0.9 moved by 5e-4)."""
    import re

    spec, result = built("diamond", 0.9)
    path = tmp_path / "d.step"
    export_step(result.shape, path, spec.describe())
    value = float(re.search(r"LENGTH_MEASURE\(([^)]*)\)", path.read_text()).group(1))
    assert result.check.max_edge_tolerance <= value <= 2 * result.check.max_edge_tolerance


def test_same_inputs_give_byte_identical_step(tmp_path, monkeypatch):
    """Also with the chart fits on one process and on two (parallel.py): the split must not matter."""
    spec = make_spec("gyroid", porosity=0.8)
    paths = []
    for k, workers in enumerate(("1", "2")):
        monkeypatch.setenv("TPMS_CAD_WORKERS", workers)
        p = tmp_path / f"{k}.step"
        export_step(build_brep(spec).shape, p, spec.describe())
        paths.append(p)
    assert paths[0].read_bytes() == paths[1].read_bytes()


def test_the_cli_in_two_processes_writes_the_same_bytes(tmp_path):
    """`tpms-cad unitcell` run as its own process and through cli.main in this one."""
    from helpers import run_cli, run_process

    args = ["unitcell", "--type", "P", "--porosity", "0.7", "--quiet", "-o"]
    # the process leaves by cli.run's os._exit: its stdout (a pipe here) and report must be whole
    proc = run_process(*args, tmp_path / "a.step", "--report", tmp_path / "a.json")
    assert proc.returncode == 0
    assert proc.stdout.startswith("wrote ") and proc.stdout.rstrip().splitlines()[-1].startswith("  time ")
    assert json.loads((tmp_path / "a.json").read_text())["valid"] is True
    assert run_cli(*args, tmp_path / "b.step").returncode == 0
    assert (tmp_path / "a.step").read_bytes() == (tmp_path / "b.step").read_bytes()
    bad = run_process("unitcell", "--porosity", "2", "-o", tmp_path / "c.step")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and not (tmp_path / "c.step").exists()


def test_the_iwp_cell_is_the_same_from_a_command_and_in_process(tmp_path):
    """As its own process, the command builds the skeleton in a forked child (pool.Beside;
    for I-WP 0.7 the first plane set fails there before the next works) and fits on every
    core; through cli.main here, with OCP loaded and one worker, it does both itself."""
    from helpers import run_cli, run_process

    args = ["unitcell", "--type", "iwp", "--porosity", "0.7", "--quiet", "-o"]
    proc = run_process(*args, tmp_path / "a.step")
    assert proc.returncode == 0, proc.stderr
    assert run_cli(*args, tmp_path / "b.step").returncode == 0
    assert (tmp_path / "a.step").read_bytes() == (tmp_path / "b.step").read_bytes()


def test_chart_fits_fork_only_when_it_pays(monkeypatch):
    from tpms_cad.parallel import MIN_ITEMS_PER_WORKER, worker_count

    monkeypatch.setenv("TPMS_CAD_WORKERS", "4")
    assert worker_count(4 * MIN_ITEMS_PER_WORKER) == 4
    assert worker_count(MIN_ITEMS_PER_WORKER - 1) == 1
    monkeypatch.setenv("TPMS_CAD_WORKERS", "1")
    assert worker_count(1000) == 1


def test_one_blas_thread_covers_the_blas_that_scipy_linalg_loads():
    """threadpoolctl limits only the libraries already loaded, and scipy.linalg brings its own
    OpenBLAS: a command that loaded it inside the limit ran its Cholesky solves on every core in
    each fit worker (the diamond cell at 1e-5 L: 5-24 s instead of 5). A fresh process, with the
    user's environment (not the test workers' one-thread settings)."""
    import subprocess
    import sys

    from helpers import user_environment

    code = """
import sys
from tpms_cad.parallel import one_blas_thread
assert "scipy.linalg" not in sys.modules
with one_blas_thread():
    import scipy.linalg
    from threadpoolctl import threadpool_info
    blas = [x for x in threadpool_info() if x["user_api"] == "blas"]
    print(len(blas), sorted({x["num_threads"] for x in blas}))
"""
    env = {**user_environment(), "OPENBLAS_NUM_THREADS": "2"}  # as on a 2-core machine, also on one core
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    count, threads = out.stdout.split(" ", 1)
    assert int(count) >= 1 and threads.strip() == "[1]"


def test_work_beside_runs_in_a_child_and_falls_back_to_this_process(monkeypatch):
    """pool.Beside: the skeleton is built in a forked child while a command imports OCP. Its
    answer, its errors and every way it can fail to answer (an answer that does not pickle, a
    child killed) must end as if the task had run here."""
    import os
    import pickle
    import signal

    from tpms_cad.parallel import Beside

    import threading

    import tpms_cad.parallel as pool

    here = os.getpid()
    monkeypatch.setenv("TPMS_CAD_WORKERS", "2")
    monkeypatch.setattr(pool.threading, "active_count", lambda: 1)  # pytest-xdist runs threads here
    assert Beside(os.getpid).result() != here  # it ran in another process
    if os.path.exists("/proc/self/oom_score_adj"):  # the out-of-memory killer takes the child first
        assert Beside(lambda: open("/proc/self/oom_score_adj").read().strip()).result() == "1000"
        here_adj = open("/proc/self/oom_score_adj").read().strip()  # not for one that forks a pool:
        assert Beside(lambda: open("/proc/self/oom_score_adj").read().strip(), forks=True).result() == here_adj
    pid, values = Beside(lambda: (os.getpid(), np.arange(5.0))).result()
    assert pid != here and values.tolist() == [0, 1, 2, 3, 4]

    def fails():
        raise ValidationError(f"two loops bound one surface piece (in {'the child' if os.getpid() != here else 'here'})")

    with pytest.raises(ValidationError, match=r"\(in the child\)") as raised:
        Beside(fails).result()
    assert "raised in the forked child" in "".join(raised.value.__notes__)

    def unpicklable():
        return lambda: os.getpid()

    assert Beside(unpicklable).result()() == here  # made again here

    def dies_in_the_child():
        if os.getpid() != here:
            os.kill(os.getpid(), signal.SIGKILL)
        return "done here"

    assert Beside(dies_in_the_child).result() == "done here"
    monkeypatch.setenv("TPMS_CAD_WORKERS", "1")
    assert Beside(os.getpid).result() == here  # one worker: no child
    monkeypatch.undo()  # the real thread count again, and another thread running: no fork
    monkeypatch.setenv("TPMS_CAD_WORKERS", "2")
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert Beside(os.getpid).result() == here
    finally:
        stop.set()
        other.join()
    # the skeleton of a spec whose generated function does not pickle goes without its spec
    from tpms_cad.build import _detached
    from tpms_cad.brep.cells import build_skeleton

    spec = make_spec(equation="cos(X) + cos(Y) + cos(Z)", porosity=0.7)
    assert pickle.loads(pickle.dumps(_detached(build_skeleton(spec)))).charts


def test_the_first_fit_needs_no_occ():
    """A command builds the skeleton and fits it in a forked child while it imports OCP
    (build._build_brep): that pays only while nothing the fit imports pulls OCP in. A fresh
    process, fits on one core."""
    import subprocess
    import sys

    from helpers import user_environment

    code = """
import sys
from tpms_cad import make_spec
from tpms_cad.build import _first_fit
from tpms_cad.progress import Progress
sk, fit, seconds = _first_fit(make_spec("primitive", porosity=0.7), None, Progress.quiet())
assert len(fit.surfaces) == len(sk.charts) > 0 and set(seconds) == {"skeleton", "fit"}
print(sorted(name for name in sys.modules if name.split(".")[0] == "OCP"))
"""
    env = {**user_environment(), "TPMS_CAD_WORKERS": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_a_child_that_forks_workers_takes_them_with_it(monkeypatch, tmp_path):
    """Beside(forks=True): the child may fork fit workers of its own (a daemonic one may not),
    and when it is cancelled its workers die with it instead of waiting on their task queue
    for ever (pool._worker_signals asks for SIGTERM when their parent ends)."""
    import os
    import sys
    import time

    import tpms_cad.parallel as pool

    monkeypatch.setenv("TPMS_CAD_WORKERS", "2")
    monkeypatch.setattr(pool.threading, "active_count", lambda: 1)  # pytest-xdist runs threads here
    count = 2 * pool.MIN_ITEMS_PER_WORKER

    def fitted():
        return os.getpid(), pool.worker_count(count), list(pool.ordered_map(lambda i: (i * i, os.getpid()), count))

    child, workers, values = pool.Beside(fitted, forks=True).result()
    assert child != os.getpid() and workers == 2
    assert [v for v, _ in values] == [i * i for i in range(count)] and child not in {p for _, p in values}
    if not sys.platform.startswith("linux"):
        return
    marker = tmp_path / "pids"

    def stuck():
        def task(i):
            with open(marker, "a") as fh:
                fh.write(f"{os.getpid()}\n")
            time.sleep(600)

        list(pool.ordered_map(task, count))

    beside = pool.Beside(stuck, forks=True)
    deadline = time.time() + 60
    while not (marker.exists() and marker.read_text().strip()) and time.time() < deadline:
        time.sleep(0.05)
    beside.cancel()
    pids = {int(p) for p in marker.read_text().split()}
    assert pids

    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False

    while any(alive(p) for p in pids) and time.time() < deadline:
        time.sleep(0.05)
    assert not any(alive(p) for p in pids)


def test_gyroid_fragments_are_dropped_and_reported_or_kept():
    spec, dropped = built("gyroid", 0.5)
    assert len(dropped.dropped_fragments) == 2
    assert all(v < 1e-3 * dropped.check.volume for v in dropped.dropped_fragments)
    kept = build_brep(spec, keep_fragments=True)
    assert kept.check.solids == 3 and kept.check.valid
    assert kept.check.volume == pytest.approx(dropped.check.volume + sum(dropped.dropped_fragments), rel=1e-6)


def test_dropped_fragments_count_toward_the_volume_gate():
    """Gyroid 0.4: the two dropped corner fragments are 0.0014 of the box, more than the gate's
    0.001; the cell was refused although its surfaces were right (found by the study test)."""
    spec, result = built("gyroid", 0.4)
    dropped = sum(result.dropped_fragments) / spec.box_volume
    assert dropped > 0.001 and len(result.dropped_fragments) == 2
    assert result.failures() == []
    assert abs(result.volume_fraction + dropped - spec.volume_fraction) <= FIT_FRACTION_ERROR


def test_public_api_returns_build123d_solids():
    import tpms_cad
    from build123d import Solid

    from tpms_cad.analysis.verify import bounding_box

    cell = tpms_cad.unit_cell("P", porosity=0.7, cell_size=2.0)
    assert isinstance(cell, Solid) and cell.is_valid
    assert cell.volume == pytest.approx(0.3 * 8.0, abs=0.001 * 8.0)
    # the faces as trimmed (build123d's bounding_box also counts the untrimmed corners of each
    # B-spline face's (u, v) rectangle)
    lo, hi = bounding_box(cell.wrapped, 0.01)
    assert lo == pytest.approx((0, 0, 0), abs=1e-6) and hi == pytest.approx((2, 2, 2), abs=1e-6)


@pytest.mark.parametrize("name", ["primitive", "gyroid"])
def test_solid_network_cell(name):
    spec, result = built(name, 0.6, network="solid")
    assert result.check.valid and result.check.free_edges == 0 and result.check.solids == 1
    assert result.fit_attempts == 1 and abs(result.volume_fraction - 0.4) <= FIT_FRACTION_ERROR
    assert result.check.deviation_max <= DEVIATION_SHARE * spec.tolerance


def test_iwp_cut_planes_keep_crossings_away_from_box_corners():
    """At porosity 0.6 the I-WP's k/8 planes meet the sheet 0.004 L from a box corner (before the
    curve joins that left a 4 um B-rep edge and SICN 0.09 tets; now the shortest edge is 0.0167 L
    and the worst SICN 0.254). The skeleton takes the candidate plane set with the widest
    clearance: its B-rep's shortest edge measured 0.0207 L."""
    import numpy as np

    from tpms_cad.brep.cells import build_skeleton, sample_lattice
    from tpms_cad.brep.planes import cut_planes, root_clearance

    from helpers import occ_edge_lengths

    spec, result = built("iwp", 0.6)
    assert min(occ_edge_lengths(result.occ)) > 0.019 * spec.cell_size  # k/8 planes: 0.0167 L
    n = 96
    eighths = np.array([k * n // 8 for k in range(8)] + [n])
    assert root_clearance(sample_lattice(spec, n), eighths, [-spec.level, spec.level]) < 0.005  # why
    # types with one plane set keep it (their geometry does not move)
    gyroid = make_spec("gyroid", porosity=0.7)
    assert len(cut_planes(gyroid)) == 1
    assert list(build_skeleton(gyroid).planes) == [0, 24, 48, 72, 96]


def test_euler_characteristics_tell_disks_from_annuli_and_spheres():
    """The pieces' Euler characteristics on marching-cubes meshes of known shape: a sphere cut
    by the box (a cap, a disk: 1), a tube's wall through the box (an annulus: 0), a whole
    sphere (2); counted from the vertices on the box's faces (what surface_pieces uses) as by
    counting the edges one by one."""
    from skimage.measure import marching_cubes

    from tpms_cad.brep.charts import _components, euler_characteristics

    g = np.linspace(-1, 1, 41)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")

    def pieces(field, level):
        verts, faces, _, _ = marching_cubes(field, level)
        on_face = np.any((verts == 0) | (verts == np.array(field.shape) - 1), axis=1)
        labels, chi = _components([(verts, faces, on_face)])[0]
        exact = euler_characteristics(labels, faces)
        assert np.all(chi <= exact)  # never more than the edges' count
        return sorted(exact.tolist()), sorted(chi.tolist())

    sphere = x * x + y * y + z * z
    assert pieces(sphere, 0.5) == ([2], [2])
    assert pieces(sphere[:, :, 25:], 0.5) == ([1], [1])  # the cap above z = 0.25
    assert pieces(x * x + y * y, 0.3) == ([0], [0])  # a tube through the box
    # two pieces at once: a whole small sphere, and half of one cut by the box's face x = 1
    # (samples on that face at the level: vertices on the face inside the piece)
    assert pieces(np.minimum(sphere - 0.1, (x - 1.0) ** 2 + y * y + z * z - 0.04), 0.0) == ([1, 2], [0, 2])
    assert pieces(np.minimum(sphere - 0.1, (x - 1.0) ** 2 + y * y + z * z - 0.041), 0.0) == ([1, 2], [1, 2])


def test_the_boxes_pieces_have_the_euler_characteristic_of_their_edges():
    """The count from boundary vertices holds on real cells: every piece of every box of the
    diamond and I-WP cells (and of the I-WP's refused plane set) as counted edge by edge."""
    from tpms_cad.brep.cells import sample_lattice
    from tpms_cad.brep.charts import _box_meshes, _components, euler_characteristics
    from tpms_cad.brep.planes import cut_planes
    from tpms_cad.brep.topology import CellSkeleton

    checked = 0
    for name, which in [("diamond", 0), ("iwp", 1), ("iwp", 3)]:
        spec = make_spec(name, porosity=0.7)
        n = 120 if name == "diamond" else 192
        planes = np.array([int(round(f * n)) for f in cut_planes(spec)[which]] + [n])
        sk = CellSkeleton(spec, planes, spec.network.levels(spec.level), spec.network.signs())
        meshes = _box_meshes(sk, sample_lattice(spec, n), list(np.ndindex(sk.m, sk.m, sk.m)))
        for (_, _, v, f, on), (labels, chi) in zip(meshes, _components([(v, f, on) for _, _, v, f, on in meshes])):
            assert euler_characteristics(labels, f).tolist() == chi.tolist()
            checked += len(chi)
    assert checked > 500


def test_a_plane_set_with_an_annulus_is_refused_before_curves_are_traced():
    """I-WP at 0.7: its second plane set holds an annulus in box (2, 2, 2). surface_pieces
    refuses it from the meshes alone (the curves cost 0.5 s more), and the skeleton goes on to
    the next set, as it did when the annulus was found among the charts."""
    from tpms_cad.brep.cells import build_skeleton, sample_lattice
    from tpms_cad.brep.charts import surface_pieces
    from tpms_cad.brep.planes import cut_planes
    from tpms_cad.brep.topology import CellSkeleton

    spec = make_spec("iwp", porosity=0.7)
    n = 192
    planes = np.array([int(round(f * n)) for f in cut_planes(spec)[1]] + [n])
    sk = CellSkeleton(spec, planes, spec.network.levels(spec.level), spec.network.signs())
    with pytest.raises(ValidationError, match=r"box \(2, 2, 2\) level 1: a surface piece that is not a disk"):
        surface_pieces(sk, sample_lattice(spec, n))
    assert not sk.curves and not sk.charts
    assert list(build_skeleton(spec).planes) == [int(round(f * n)) for f in cut_planes(spec)[3]] + [n]


def test_a_thick_gyroid_sheet_falls_back_to_eighth_boxes():
    """At porosity 0.3 a quarter-cell box holds a gyroid piece that is not a disk; the
    skeleton then cuts at k/8 (a valid input must not fail for want of boxes)."""
    spec, result = built("gyroid", 0.3)
    assert result.boxes_per_cell == 8
    assert result.failures() == []
    assert result.check.valid and result.check.free_edges == 0 and result.check.solids == 1
    assert result.volume_fraction == pytest.approx(0.7, abs=0.001)


def _two_edge_vertices_in_one_plane(shape, L, on_cell_planes=False):
    """Vertices where exactly two edges meet, both in one coordinate plane, off every cell
    boundary plane (the joins join.py makes; on a boundary plane the neighbour cell of a
    lattice adds edges) or, with on_cell_planes, on one (the runs runs.py joins on the caps),
    counted on the OCC shape: (such vertices, edges)."""
    import numpy as np
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.collections import IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher as Map
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_VERTEX
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS

    def plane(edge):
        c = BRepAdaptor_Curve(TopoDS.Edge(edge))
        p = np.array([[c.Value(t).X(), c.Value(t).Y(), c.Value(t).Z()]
                      for t in np.linspace(c.FirstParameter(), c.LastParameter(), 9)])
        axis = int(np.argmin(np.ptp(p, axis=0)))
        return (axis, round(p[0, axis] / L, 9)) if np.ptp(p[:, axis]) < 1e-9 * L else None

    amap = Map()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_VERTEX, TopAbs_EDGE, amap)
    joinable = 0
    for i in range(1, amap.Size() + 1):
        edges = []
        for e in amap.FindFromIndex(i):
            if not any(e.IsSame(o) for o in edges):
                edges.append(e)
        if len(edges) != 2 or plane(edges[0]) is None or plane(edges[0]) != plane(edges[1]):
            continue
        p = BRep_Tool.Pnt_s(TopoDS.Vertex(amap.FindKey(i)))
        if all(abs(v / L - round(v / L)) > 1e-9 for v in (p.X(), p.Y(), p.Z())) != on_cell_planes:
            joinable += 1
    emap = Map()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_VERTEX, emap)
    return joinable, emap.Size()


def test_curves_that_meet_only_each_other_are_one_edge():
    """After merging charts, an I-WP 0.7 cell had 314 vertices where just two curves of one
    plane meet (900 edges); join.py makes each such run one edge."""
    spec, result = built("iwp", 0.7)
    joinable, edges = _two_edge_vertices_in_one_plane(result.occ, spec.cell_size)
    assert joinable == 0
    assert edges <= 640  # 900 before the joins
    assert result.check.valid and result.check.free_edges == 0


@pytest.mark.parametrize("cells", [1, 2])
def test_runs_of_curves_on_the_caps_are_one_edge(cells):
    """A diamond 0.7 cell's caps met its charts at 52 vertices no other edge reached (585
    edges); runs.py makes each run one edge, here all of them, and so it does on a lattice's
    outer planes (where the neighbour cells' curves reach the roots of the inner cell faces)."""
    spec, result = built("diamond", 0.7, cells)
    joinable, edges = _two_edge_vertices_in_one_plane(result.occ, spec.cell_size, on_cell_planes=True)
    assert joinable == 0
    if cells == 1:
        assert edges <= 540
    assert result.check.valid and result.check.free_edges == 0
    assert result.check.max_edge_tolerance <= spec.tolerance


def test_a_loop_uses_a_run_once_however_it_starts_and_walks():
    """LatticeBuilder._elements: the run's pieces b, c become one use, also when the loop
    starts between them (c, d, a, b) and when it walks them the other way (the chart's side)."""
    from tpms_cad.brep.assemble import LatticeBuilder
    from tpms_cad.brep.topology import Use

    def use(name, rev=False):
        return Use("curve", ("curve", name), (0, 0, 0), rev)

    a, b, c, d = (use(n) for n in "abcd")
    builder = LatticeBuilder.__new__(LatticeBuilder)
    builder._run_of = {(b.key, b.offset): (0, False), (c.key, c.offset): (0, False)}
    forward, backward = Use("run", ("run", 0), (0, 0, 0), False), Use("run", ("run", 0), (0, 0, 0), True)
    assert builder._elements([a, b, c, d], (0, 0, 0)) == [a, forward, d]
    assert builder._elements([c, d, a, b], (0, 0, 0)) == [forward, d, a]
    walked_back = [use("d", True), use("c", True), use("b", True), use("a", True)]
    assert builder._elements(walked_back, (0, 0, 0)) == [use("d", True), backward, use("a", True)]
    # a chart's loop holds template offsets; the cell moves them onto the run's absolute ones
    shifted = Use("curve", ("curve", "b"), (-1, 0, 0), False)
    assert builder._elements([shifted], (1, 0, 0)) == [forward]


def test_curve_samples_are_numpys_linspace_of_each_span():
    """SplineCurve.samples spreads every knot span in one broadcast: the same parameters to the
    bit as np.linspace(a, b, per_span, endpoint=False) per span, then the last knot (the fits'
    bytes depend on it), at any scale and with repeated knots."""
    from tpms_cad.brep.fit import SplineCurve

    rng = np.random.default_rng(11)
    for _ in range(2000):
        inner = np.sort(rng.uniform(-3, 7, size=rng.integers(1, 9))) * rng.choice([1e-3, 1.0, 1e3])
        knots = np.concatenate([[inner[0] - rng.uniform(0.01, 2)] * 4, inner, [inner[-1] + rng.uniform(0.01, 2)] * 4])
        curve = SplineCurve(knots, np.zeros((len(knots) - 4, 2)))
        values = np.unique(knots)
        for per_span in (8, 16, 64):
            spans = [np.linspace(a, b, per_span, endpoint=False) for a, b in zip(values[:-1], values[1:])]
            assert np.array_equal(curve.samples(per_span), np.concatenate(spans + [values[-1:]]))


def test_a_spline_curve_pickles_to_the_same_writable_arrays():
    """SplineCurve pickles as byte strings (fit workers and the forked child send thousands):
    it comes back with the same knots and poles to the bit, float64 and writable."""
    import pickle

    from tpms_cad.brep.fit import SplineCurve

    rng = np.random.default_rng(3)
    for dim in (2, 3):
        curve = SplineCurve(np.sort(rng.uniform(size=11)), rng.normal(size=(7, dim)))
        back = pickle.loads(pickle.dumps(curve))
        assert np.array_equal(back.knots, curve.knots) and np.array_equal(back.poles, curve.poles)
        assert back.poles.shape == (7, dim) and back.poles.dtype == np.float64 and back.degree == curve.degree
        back.poles[0, 0] = 1.0  # a fit pins poles in place
        back.knots[0] = 0.0


def test_the_direct_cholesky_solve_is_scipys_to_the_bit():
    """fit.cholesky_solve calls LAPACK's potrf and potrs as scipy's cho_factor and cho_solve
    do, without their wrappers: the same numbers (the B-rep's bytes must not move), and
    LinAlgError for a matrix that is not positive definite (runs.py takes it as a form that
    does not fit)."""
    from scipy.linalg import cho_factor, cho_solve

    from tpms_cad.brep.fit import cholesky_solve

    rng = np.random.default_rng(7)
    for n in (3, 17, 120):
        A = rng.normal(size=(3 * n, n))
        normal = A.T @ A
        for rhs in (rng.normal(size=n), rng.normal(size=(n, 3))):
            assert np.array_equal(cholesky_solve(normal, rhs), cho_solve(cho_factor(normal), rhs))
    with pytest.raises(np.linalg.LinAlgError):
        cholesky_solve(np.array([[1.0, 2.0], [2.0, 1.0]]), np.ones(2))


def test_height_fit_solves_the_stacked_least_squares():
    """fit.height_coef (normal equations with the cached roughness matrix) gives the
    coefficients of the stacked problem [A; w Du; w Dv] c = [h; 0; 0] it replaced."""
    from tpms_cad.brep.fit import clamped_knots, design, height_coef

    rng = np.random.default_rng(5)
    uv = rng.uniform(0, 1, size=(300, 2))
    h = np.sin(3 * uv[:, 0]) * np.cos(2 * uv[:, 1])
    nu, nv, smoothing = 6, 5, 1e-3
    Bu, Bv = design(clamped_knots(0, 1, nu), uv[:, 0]), design(clamped_knots(0, 1, nv), uv[:, 1])
    A = (Bu[:, :, None] * Bv[:, None, :]).reshape(len(uv), nu * nv)
    Du = np.kron(np.diff(np.eye(nu), 2, axis=0), np.eye(nv))
    Dv = np.kron(np.eye(nu), np.diff(np.eye(nv), 2, axis=0))
    w = np.sqrt(smoothing * len(uv) / (nu * nv))
    stacked = np.linalg.lstsq(np.concatenate([A, w * Du, w * Dv]),
                              np.concatenate([h, np.zeros(len(Du) + len(Dv))]), rcond=None)[0]
    assert np.allclose(height_coef(Bu, Bv, h, smoothing).ravel(), stacked, rtol=0, atol=1e-10)


def test_forked_workers_of_a_process_that_checked_a_cell_can_check_cells(tmp_path):
    """OCCT's thread pool, started by the parent (BRepMesh on its threads, as a check's meshing
    once did in the command's own process), is copied into forked children without its
    threads: a child's check used to wait on them for ever (scripts/mesh_grid.py hung). Now
    such a child meshes on its own thread. Run with the user's environment: a test process's
    one-core settings would keep OCCT off its threads."""
    import subprocess
    import sys

    from helpers import user_environment

    from tpms_cad.parallel import usable_cores

    if usable_cores() < 2:
        pytest.skip("one core: OCCT never starts its thread pool")
    script = tmp_path / "fork_after_check.py"
    script.write_text(
        "from concurrent.futures import ProcessPoolExecutor\n"
        "from tpms_cad import build_brep, make_spec\n"
        "from tpms_cad.occtools import may_have_occt_threads, mesh_faces\n"
        "def case(p):\n"
        "    return build_brep(make_spec('primitive', porosity=p)).check.valid\n"
        "if __name__ == '__main__':\n"
        "    first = build_brep(make_spec('primitive', porosity=0.6))\n"
        "    mesh_faces(first.occ, 0.01, 0.3)\n"
        "    assert first.check.valid and may_have_occt_threads()\n"
        "    with ProcessPoolExecutor(2) as pool:\n"
        "        print(list(pool.map(case, [0.5, 0.7])))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=240,
                         env=user_environment())
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[True, True]"


def test_fit_pool_workers_ignore_the_clis_sigterm_handler():
    """The CLI raises on SIGTERM (like Ctrl-C); forked fit workers inherited that, so the pool's
    terminate() made them raise inside its queue locks: tracebacks on stderr, and now and then
    a worker that never exited and a command that hung (once in ~40 benchmark runs)."""
    import subprocess
    import sys

    code = """
import os, signal
import numpy as np
import tpms_cad.parallel as pool
def raise_on_term(signum, frame):
    raise KeyboardInterrupt
signal.signal(signal.SIGTERM, raise_on_term)
os.environ["TPMS_CAD_WORKERS"] = "2"
def task(i):
    a = np.random.default_rng(i).normal(size=(40, 40))
    return float(np.linalg.eigvalsh(a @ a.T).max())
for _ in range(25):
    assert len(list(pool.ordered_map(task, 2 * pool.MIN_ITEMS_PER_WORKER))) == 2 * pool.MIN_ITEMS_PER_WORKER
print("done")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "done" and "Traceback" not in out.stderr, out.stderr[-2000:]


def test_the_merges_skip_the_axis_search_only_where_it_cannot_matter(monkeypatch):
    """merge._pair_cones skips the axis search of a pair whose cone lower bound is past the
    limit: the bound never exceeds the cone the search finds, and the diamond and I-WP cells
    merge into the same charts, with the same axes to the bit, as with every pair searched."""
    from tpms_cad.brep import charts, merge
    from tpms_cad.brep.cells import build_skeleton
    from tpms_cad.spec import make_spec

    checked = []
    calls = []

    def bound_checked(a, b):
        bound = found(a, b)
        calls.append(1)
        if len(calls) % 8 == 0:  # the search, one pair at a time, for every 8th pair
            nrm = merge._union_normals(a, b)
            axis = merge.cone_axes([nrm], sample=128)[0]
            checked.append(bound <= charts.cone_degrees(nrm, axis) + 1e-12)
        return bound

    found = merge._cone_lower_bound
    for name in ("diamond", "iwp"):
        spec = make_spec(name, porosity=0.7)
        with monkeypatch.context() as m:
            m.setattr(merge, "_cone_lower_bound", bound_checked)
            skipped = build_skeleton(spec)
        with monkeypatch.context() as m:
            m.setattr(merge, "_cone_lower_bound", lambda a, b: 0.0)  # every pair searched
            every = build_skeleton(spec)
        assert len(skipped.charts) == len(every.charts) < 200
        for a, b in zip(skipped.charts, every.charts):
            assert a.loop == b.loop and np.array_equal(a.normal, b.normal)
    assert len(checked) > 200 and all(checked)
