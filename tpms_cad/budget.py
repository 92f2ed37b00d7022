"""Memory estimates made from the inputs before any work, so a run that cannot fit is refused
with its estimate and the limit (not killed, or swapping, an hour later).

The coefficients are measured peaks over the benchmark cases in docs/memory.md (maximum
resident set; for unitcell and lattice, which fork, the summed PSS of run_measured), which
compares every estimate with its measured peak.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading

import numpy as np

from .errors import InputError
from .spec import LatticeSpec

STL_BASE_BYTES = 200e6  # Python, numpy, scikit-image, trimesh loaded
STL_BYTES_PER_TRIANGLE = 1.1e3  # marching cubes, trimesh's processing and splitting, STL bytes
BREP_BASE_BYTES = 400e6  # OCC loaded, one cell's skeleton and fits
BREP_BYTES_PER_CELL = 18e6  # a cell's OCC faces, pcurves, check triangulation; its STEP text, made beside the checks
FILL_BYTES_PER_SAMPLE = 64.0  # an STL fill's grid: float64 body distance and phi, EDT work arrays for mesh bodies
GMSH_BASE_BYTES = 385e6  # gmsh and OCC loaded, the STEP imported
GMSH_BYTES_PER_TET = 0.8e3  # gmsh's tets with their nodes, qualities, the written file
GMSH_BYTES_PER_TRIANGLE = 1e3  # the surface mesh the volume is grown from
TETS_PER_TRIANGLE = 2.5  # thin sheets: the volume mesh is a few layers under the surface mesh
FEA_BASE_BYTES = 700e6  # Python, OCC, gmsh, scikit-fem loaded
# assembly (COO triplets, then CSR), the AMG hierarchy, von Mises; fitted on whole P2 commands, and
# above what P1 commands measured too, so one coefficient serves both orders (docs/memory.md)
FEA_BYTES_PER_DOF = {2: 10e3, 1: 10e3}
LIMIT_ENV = "TPMS_CAD_MEMORY_LIMIT"  # bytes; overrides the memory available


def memory_limit() -> float:
    """Bytes a run may use: $TPMS_CAD_MEMORY_LIMIT, else the machine's available memory."""
    text = os.environ.get(LIMIT_ENV)
    if text:
        try:
            limit = float(text)
        except ValueError:
            limit = math.nan
        if not (math.isfinite(limit) and limit > 0):
            raise InputError(f"{LIMIT_ENV} must be a number of bytes above 0 (e.g. 8e9 for 8 GB), got {text!r}")
        return limit
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_memory(estimate: float, what: str, force: bool = False) -> None:
    """Refuse (InputError, exit 2) a run whose estimate exceeds the limit, unless force."""
    limit = memory_limit()
    if estimate > limit and not force:
        raise InputError(f"{what} needs about {_gib(estimate)} of memory, more than the {_gib(limit)} available "
                         f"(set {LIMIT_ENV} or --force to run it anyway)")


def _triangles_per_cell(spec: LatticeSpec, resolution: int, probe: int = 16) -> float:
    """Marching-cubes triangles of one cell at resolution, from a coarse probe: the count
    scales with the surface area over h^2, so with resolution squared."""
    from skimage.measure import marching_cubes

    g = (np.arange(probe + 1) / probe) * spec.cell_size
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1)
    phi = spec.network.signed(spec.field.value(pts), spec.level)
    if not (phi.min() < 0 < phi.max()):
        return 6.0 * 2 * resolution**2  # caps only
    _, faces, _, _ = marching_cubes(phi, level=0.0)
    caps = 6.0 * 2 * resolution**2 * spec.volume_fraction  # two triangles per cap square in the solid
    return len(faces) * (resolution / probe) ** 2 + caps


def stl_memory(spec: LatticeSpec, resolution: int) -> float:
    """Peak bytes of `stl`: the sample grid plus per-triangle costs."""
    grid = float(np.prod([n * resolution + 3 for n in spec.cells]))
    triangles = _triangles_per_cell(spec, resolution) * float(np.prod(spec.cells))
    return STL_BASE_BYTES + 16.0 * grid + STL_BYTES_PER_TRIANGLE * triangles


def brep_memory(spec: LatticeSpec) -> float:
    """Peak bytes of `unitcell` / `lattice`: the cell's fit, then per cell of the lattice."""
    return BREP_BASE_BYTES + BREP_BYTES_PER_CELL * float(np.prod(spec.cells))


def fill_stl_memory(spec: LatticeSpec, resolution: int, samples: float, cells: float) -> float:
    """Peak bytes of an STL `fill`: its grid of `samples` points (the body's distance, the
    field, the distance transform's work arrays for a mesh body) and the triangles of the
    lattice in `cells` cells' worth of the body's box."""
    triangles = _triangles_per_cell(spec, resolution) * cells
    return STL_BASE_BYTES + FILL_BYTES_PER_SAMPLE * samples + STL_BYTES_PER_TRIANGLE * triangles


def tet_memory(solid_volume: float, size: float, triangles: float) -> float:
    """Peak bytes of a gmsh tet mesh of solid_volume (mm^3) with largest element size (mm),
    grown from a surface mesh of `triangles`: a thick solid fills with tets of edge ~size
    (volume size^3 / (6 sqrt 2)), a thin sheet with a few layers under its surface mesh."""
    tets = max(TETS_PER_TRIANGLE * triangles, solid_volume / (size**3 / 8.49))
    return GMSH_BASE_BYTES + GMSH_BYTES_PER_TET * tets + GMSH_BYTES_PER_TRIANGLE * triangles


def surface_triangles(area: float, size: float) -> float:
    """Triangles of edge `size` covering area (mm^2): a floor, before curvature refines them."""
    return area / (0.433 * size**2)


def fea_memory(dofs: float, order: int = 2) -> float:
    """Peak bytes of `fea` (whole command) for a solve of that many unknowns: the assembled
    matrix and the solver's hierarchy grow with the unknowns (fitted on docs/fea_grid.md's rows)."""
    return FEA_BASE_BYTES + FEA_BYTES_PER_DOF[order] * dofs


def _tree(pid: int) -> list[int]:
    """pid and its descendants (Linux /proc: the children forked by each of its threads)."""
    out = [pid]
    try:
        threads = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in threads:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as fh:
                children = fh.read().split()
        except OSError:
            continue
        for child in children:
            out += _tree(int(child))
    return out


def _pss(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/smaps_rollup") as fh:
            for line in fh:
                if line.startswith("Pss:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def run_measured(argv: list[str], interval: float = 0.5, timeout: float | None = None,
                 **kwargs) -> tuple[subprocess.CompletedProcess, float]:
    """Run a command (Popen's keyword arguments; output captured, killed after `timeout` s as
    subprocess.run does, raising TimeoutExpired); return its result
    and its peak memory in bytes: the largest sum, sampled every `interval` s, of the
    proportional set sizes (PSS) of the process and its descendants. A command forks (the
    STEP file is made beside the checks, the fits on every core); forked processes share
    pages, which PSS counts once in all, where adding their resident sets would count them
    twice and the largest one alone misses the others. What the estimates here are checked
    against. Reading smaps_rollup walks the process's page tables, so sampling it often slows
    the command it measures (docs/memory.md has what the interval costs and misses). Where
    /proc has no smaps_rollup (not Linux), ru_maxrss of the largest process."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)
    peak = 0
    done = threading.Event()

    def sample() -> None:
        nonlocal peak
        while not done.is_set():
            peak = max(peak, sum(_pss(pid) for pid in _tree(proc.pid)))
            done.wait(interval)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    try:
        out, err = proc.communicate(timeout=timeout)
    except BaseException:  # timed out, interrupted: the command does not outlive the call
        proc.kill()
        proc.wait()
        raise
    finally:
        done.set()
        sampler.join()
    if not peak:
        import resource

        scale = 1 if sys.platform == "darwin" else 1024  # bytes on macOS, kB on Linux
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * scale
    return subprocess.CompletedProcess(argv, proc.returncode, out, err), float(peak)
