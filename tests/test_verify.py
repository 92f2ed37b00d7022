"""verify.level_set_distance, the measure behind every deviation figure and the wall thickness:
exact on level sets whose distance is known, and converged far from the surface."""

import numpy as np
import pytest

from tpms_cad.field.surfaces import get_surface
from tpms_cad.analysis.verify import level_set_distance
from tpms_cad.field.protocol import Boundary, SurfaceField


class Sphere:
    """F = |p|^2 (a Field of field/protocol.py, length 1 mm): F = r^2 is the sphere of radius r."""

    length = 1.0
    period = (None, None, None)

    def value(self, p):
        return np.einsum("ij,ij->i", p, p)

    def gradient(self, p):
        return 2 * p

    def value_and_gradient(self, p):
        return self.value(p), self.gradient(p)

    def hessian(self, p):
        return np.broadcast_to(2 * np.eye(3), (len(p), 3, 3))


def _sphere(r2: float) -> list[Boundary]:
    return [Boundary(Sphere(), r2, 1.0)]


def test_planes_of_cos_x_at_their_known_distance():
    """cos(2 pi x / L) = +-c: the planes x = +-x0 (mod L), x0 = L acos(c) / 2 pi."""
    L, c = 2.0, 0.3
    x0 = L * np.arccos(c) / (2 * np.pi)
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, L, size=(500, 3))
    x1 = L * np.arccos(-c) / (2 * np.pi)  # the other level
    planes = np.array([x0, L - x0, x1, L - x1])
    want = np.min(np.abs(pts[:, :1] - planes[None, :]), axis=1)
    # the nearest level by value is not always the nearest in space: keep points within 0.05 L
    near = want < 0.05 * L
    field = SurfaceField(get_surface(equation="cos(X)"), L)
    got = level_set_distance([Boundary(field, -c, -1.0), Boundary(field, c, 1.0)], pts[near])
    assert near.sum() > 50 and np.allclose(got, want[near], rtol=0, atol=1e-12 * L)


def test_sphere_from_near_and_far():
    pts = np.array([[1.2, 0, 0], [0, 0.5, 0], [3, 4, 0], [0, 0, 100.0], [60, -80, 0]])
    got = level_set_distance(_sphere(1.0), pts)
    assert got == pytest.approx(np.abs(np.linalg.norm(pts, axis=1) - 1), abs=1e-9)
    # 8 Newton steps (the fixed count this replaced) stop 0.01 short from 99 off
    assert got[3] == pytest.approx(99.0, abs=1e-9)


def test_an_unconverged_point_is_not_reported_nearer():
    """Cut to 3 steps, the point 99 off has moved only 87.5 (100 -> 50 -> 25 -> 12.5): the last
    step is added, so the distance is not under-reported (99.96 >= 99)."""
    got = level_set_distance(_sphere(1.0), np.array([[0, 0, 100.0]]), iterations=3)[0]
    assert 99.0 <= got < 101.0


def test_face_samples_of_a_moved_shape_lie_on_it():
    """face_sample_points (the deviation's samples) on a sphere moved by a location, as a STEP
    assembly's parts are: the mesh nodes and the surface points at the triangles' (u, v)
    centroids lie on the moved sphere (the centroids were once moved twice, 10 mm off)."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeSphere
    from OCP.gp import gp_Trsf, gp_Vec
    from OCP.TopLoc import TopLoc_Location

    from tpms_cad.analysis.verify import face_sample_points

    shift = gp_Trsf()
    shift.SetTranslation(gp_Vec(10, 0, 0))
    sphere = BRepPrimAPI_MakeSphere(1.0).Shape().Moved(TopLoc_Location(shift))
    pts = np.concatenate(face_sample_points(sphere, 0.01))
    assert len(pts) > 100
    assert np.linalg.norm(pts - [10.0, 0.0, 0.0], axis=1) == pytest.approx(1.0, abs=1e-9)


def test_faces_mesh_the_same_on_one_thread_or_several(monkeypatch):
    """mesh_faces meshes on several threads when it may: the nodes and triangles of every face of
    a diamond cell are the same as on one thread, so a check reports the same deviation."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy

    from tpms_cad.api import build_brep
    import tpms_cad.parallel as pool
    from tpms_cad.occtools import faces, mesh_faces, triangles, triangulation
    from tpms_cad.spec import make_spec

    shape = build_brep(make_spec("diamond", porosity=0.7)).occ
    meshes = []
    for workers in (1, 2):
        monkeypatch.setattr(pool, "worker_count", lambda items, n=workers: n)
        copy = BRepBuilderAPI_Copy(shape).Shape()  # no mesh of the last round
        mesh_faces(copy, 0.002, 0.3)
        meshes.append([(m[0], triangles(m[1])) for m in map(triangulation, faces(copy))])
    assert len(meshes[0]) == len(meshes[1]) > 100
    for (n1, t1), (n2, t2) in zip(*meshes):
        assert np.array_equal(n1, n2) and np.array_equal(t1, t2)


def test_deviation_measured_beside_is_the_one_measured_here():
    """A command measures the deviation in a forked child while it checks validity and volume
    (check_brep(beside=True)): the same largest deviation and sample count as measured in one
    process, and the command's own process meshed nothing (OCCT's thread pool not started, so
    a refit may still fork). Run as its own process: the test processes keep to one core,
    where nothing is forked."""
    script = """
import json
from tpms_cad.analysis.verify import check_brep
from tpms_cad.api import build_brep
from tpms_cad.parallel import several_workers
from tpms_cad.occtools import may_have_occt_threads
from tpms_cad.spec import make_spec
assert several_workers(), "one core: nothing is forked"
spec = make_spec("primitive", porosity=0.7)
result = build_brep(spec)
threads = may_have_occt_threads()
here = check_brep(result.occ, spec.boundaries, caps=spec.cap_planes)
print(json.dumps([threads, result.check.deviation_max, result.check.deviation_points, result.check.deviation_rms,
                  here.deviation_max, here.deviation_points, here.deviation_rms]))
"""
    import json
    import subprocess
    import sys

    from helpers import user_environment

    from tpms_cad.parallel import usable_cores

    if usable_cores() < 2:
        pytest.skip("one core: the deviation is measured in this process")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600,
                         env=user_environment())
    assert out.returncode == 0, out.stderr
    threads, beside_max, beside_n, beside_rms, here_max, here_n, here_rms = json.loads(out.stdout.splitlines()[-1])
    assert threads is False
    assert beside_n == here_n > 1000
    assert beside_max == here_max and 0 < beside_max < 1e-3
    assert beside_rms == pytest.approx(here_rms, rel=1e-12)
