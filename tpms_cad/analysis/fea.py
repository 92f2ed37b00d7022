"""Compression of a lattice between plates by linear-elastic FEA: the chapter's 3.8-3.9.

The body is meshed by gmsh (mesh.tets.tet_mesh, quadratic tetrahedra by default) and solved
with scikit-fem: vector P2 (or P1) Lagrange elements, isotropic linear elasticity, assembled
by scikit-fem and solved by scipy's sparse LU (up to DIRECT_DOFS unknowns) or by conjugate
gradients preconditioned with pyamg's smoothed aggregation, given the six rigid-body modes
as near-null space (larger problems, where LU's fill-in costs gigabytes).

Boundary conditions (the chapter's 3.9 set-up): every node of the bottom face z = z_min held
in z, the top face z = z_max moved by -strain * H in z, both free to slide sideways; the
rigid-body motions left are removed by holding one bottom node in x and y and a second one,
at the other end in x, in y (no over-constraint: the lateral faces stay free). The
effective modulus is Hooke's law on the box: E_eff = F / (A_box * strain), F the total
reaction on the top face. A prism of constant cross-section gives E_s * A_solid / A_box
exactly, which is what the tests check.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, ValidationError
from ..progress import Progress

# Young's modulus (MPa) and Poisson's ratio of the implant alloys the chapter's users print
MATERIALS = {"ti6al4v": (110e3, 0.3), "316l": (193e3, 0.3)}
DIRECT_DOFS = 60_000  # above this, AMG-preconditioned CG instead of sparse LU
MAX_STRAIN = 0.05  # linear elasticity is a small-strain model


@dataclass
class FeaResult:
    """What the compression test measured (units mm, N, MPa)."""

    youngs: float
    poisson: float
    strain: float
    height: float
    box_area: float
    reaction: float  # total force on the top face, N (positive in compression)
    e_eff: float
    e_ratio: float  # E_eff / E_s
    relative_density: float  # solid volume of the mesh / box volume
    von_mises_max: float
    von_mises_p99: float  # 99th percentile over the quadrature points
    order: int
    elements: int
    nodes: int
    dofs: int
    solver: str
    iterations: int | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    mesh_size: float | None = None  # gmsh's largest element size (mm), when fea meshed the body
    curvature_elements: int | None = None  # gmsh's elements per 2 pi of curvature radius
    sicn_min: float | None = None  # worst element quality of that mesh
    straight_sided: bool | None = None  # quadratic tets with straight edges: the curved ones failed SICN 0.1

    def as_dict(self) -> dict:
        return asdict(self)


def material(name: str | None = None, youngs: float | None = None, poisson: float | None = None) -> tuple[float, float]:
    """(E, nu) of a named material or given values; one-line errors name the valid range."""
    if youngs is None and poisson is None:
        key = (name or "ti6al4v").strip().lower()
        if key not in MATERIALS:
            raise InputError(f"unknown material '{name}'; valid: {', '.join(MATERIALS)} (or give E and nu)")
        return MATERIALS[key]
    if name is not None:
        raise InputError("give a material name or E and nu, not both")
    if poisson is None:
        raise InputError("poisson is missing: Young's modulus is given, and a material needs Poisson's ratio "
                         "with it (from -1 to 0.5, e.g. 0.3)", param="poisson")
    if youngs is None:
        raise InputError("youngs is missing: Poisson's ratio is given, and a material needs Young's modulus "
                         "with it (a positive number of MPa, e.g. 110000)", param="youngs")
    if not (np.isfinite(youngs) and youngs > 0):
        raise InputError(f"Young's modulus must be a positive number of MPa, got {youngs}")
    if not (np.isfinite(poisson) and -1.0 < poisson < 0.5):
        raise InputError(f"Poisson's ratio must be in (-1, 0.5), got {poisson}")
    return float(youngs), float(poisson)


def hashin_shtrikman_upper(relative_density: float, youngs: float, poisson: float) -> float:
    """Hashin-Shtrikman upper bound on E / E_s of an isotropic porous solid of that solid
    fraction (voids as the second phase): no lattice of the solid may be stiffer (Hashin and Shtrikman, in the README's References)."""
    rho = float(relative_density)
    if not 0.0 < rho <= 1.0:
        raise InputError(f"relative density must be in (0, 1], got {relative_density}")
    K, G = youngs / (3 * (1 - 2 * poisson)), youngs / (2 * (1 + poisson))
    Ku = K + (1 - rho) / (-1 / K + 3 * rho / (3 * K + 4 * G))
    Gu = G + (1 - rho) / (-1 / G + 6 * rho * (K + 2 * G) / (5 * G * (3 * K + 4 * G)))
    return 9 * Ku * Gu / (3 * Ku + Gu) / youngs


def compress_step(step_path: str | os.PathLike, youngs: float, poisson: float, strain: float = 0.01,
                  size: float | None = None, order: int = 2, cell_size: float | None = None,
                  solver: str = "auto", vtu: str | os.PathLike | None = None,
                  progress: Progress | None = None, force: bool = False) -> FeaResult:
    """Mesh a STEP solid with gmsh and compress it along z (see the module docstring).

    A size other than the default refines (or coarsens) the curvature sizing with it
    (curvature_elements), so that a smaller size is a finer mesh everywhere: with the
    curvature count fixed, a smaller size could give fewer tets (docs/fea.md).
    Quadratic tets that fail the SICN bar curved are straightened (mesh.tets.tet_mesh's straighten;
    result.straight_sided) before giving up. force: solve on a mesh below the quality bar, and
    past the memory estimates."""
    from ..mesh.tets import check_element_size, tet_mesh

    _check_strain(strain)
    check_element_size(size)
    progress = progress or Progress.quiet()
    curvature = curvature_elements(size, cell_size)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tpms-cad-fea-") as tmp:
        msh = Path(tmp) / "body.msh"
        mesh = tet_mesh(step_path, msh, size=size, order=order, cell_size=cell_size, curvature=curvature,
                        force=force, memory_force=force, progress=progress, straighten=True)
        points, tets = read_tets(msh, ("tetra10",) if order == 2 else ("tetra",))
    meshed = time.perf_counter() - t0
    result = compress(points, tets, youngs, poisson, strain, solver=solver, vtu=vtu, progress=progress,
                      memory_force=force)
    result.seconds = {"mesh": meshed, **result.seconds}
    result.mesh_size, result.curvature_elements, result.sicn_min = mesh.size, curvature, mesh.sicn_min
    result.straight_sided = mesh.straight_sided
    return result


def curvature_elements(size: float | None, cell_size: float | None) -> int:
    """gmsh's elements per 2 pi of curvature radius for an element size: the mesher's default
    (mesh.tets.CURVATURE_ELEMENTS) at the default size, scaled by default size / size otherwise
    (without a cell size there is no default size to scale from)."""
    from ..mesh.tets import CURVATURE_ELEMENTS, DEFAULT_SIZE_PER_CELL

    if size is None or not cell_size:
        return CURVATURE_ELEMENTS
    return max(1, round(CURVATURE_ELEMENTS * DEFAULT_SIZE_PER_CELL * cell_size / size))


@dataclass
class CalculixResult:
    """CalculiX's answer to the same deck: the total reaction on `top` and what it gives."""

    reaction: float  # N, positive in compression
    e_eff: float
    e_ratio: float
    box_area: float
    height: float
    seconds: float


CCX_HINT = "CalculiX is not installed (Debian/Ubuntu: apt-get install calculix-ccx; it provides 'ccx')"


def ccx_path() -> str:
    """The ccx executable, or an InputError saying how to install it (checked before any work)."""
    import shutil

    ccx = shutil.which("ccx")
    if ccx is None:
        raise InputError(CCX_HINT)
    return ccx


def calculix(deck: str | os.PathLike, youngs: float, strain: float) -> CalculixResult:
    """Run a compression deck (deck.py) in CalculiX's ccx and read the reaction from the .dat."""
    import subprocess

    from ..io.deck import node_table

    ccx = ccx_path()
    deck = Path(deck)
    _, nodes = node_table(deck.read_text())
    from ..parallel import usable_cores

    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS") or str(usable_cores())}
    t0 = time.perf_counter()
    run = subprocess.run([ccx, "-i", deck.stem], cwd=deck.parent, capture_output=True, text=True, env=env)
    dat = deck.with_suffix(".dat")
    if run.returncode != 0 or not dat.is_file():
        tail = (run.stdout + run.stderr).strip().splitlines()[-3:]
        raise ValidationError(f"CalculiX failed on {deck.name}: {' / '.join(tail)}")
    m = re.search(r"total force \(fx,fy,fz\) for set TOP.*?\n\s*\n?\s*(\S+)\s+(\S+)\s+(\S+)",
                  dat.read_text(), flags=re.I | re.S)
    if m is None:
        raise ValidationError(f"no total reaction on 'top' in {dat.name}")
    reaction = -float(m.group(3))
    span = np.ptp(nodes, axis=0)
    area = float(span[0] * span[1])
    e_eff = reaction / (area * strain)
    return CalculixResult(reaction, e_eff, e_eff / youngs, area, float(span[2]), time.perf_counter() - t0)


def read_inp_tets(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and tetrahedra of an Abaqus .inp, for the built-in solver on the very mesh CalculiX gets."""
    return read_tets(path, ("tetra10", "tetra"), file_format="abaqus")


def _check_strain(strain: float) -> None:
    if not (np.isfinite(strain) and 0.0 < strain <= MAX_STRAIN):
        raise InputError(f"strain must be in (0, {MAX_STRAIN:g}] (linear elasticity is a small-strain model), got {strain}")


def read_tets(path: str | os.PathLike, kinds: tuple[str, ...], file_format: str | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and the tetrahedra of the given meshio kinds in a mesh file (meshio's reader)."""
    import meshio

    mesh = meshio.read(path, file_format=file_format)
    blocks = [c.data for c in mesh.cells if c.type in kinds]
    if not blocks:
        raise ValidationError(f"'{Path(path).name}' holds no {' or '.join(kinds)} elements")
    return np.asarray(mesh.points, dtype=float), np.concatenate(blocks)


def compress(points: np.ndarray, tets: np.ndarray, youngs: float, poisson: float, strain: float = 0.01,
             solver: str = "auto", vtu: str | os.PathLike | None = None,
             progress: Progress | None = None, memory_force: bool = False) -> FeaResult:
    """Compress a tetrahedral mesh (4- or 10-node tets in gmsh/meshio node order) along z.

    Refuses (InputError) before assembly a solve whose estimated memory (budget.fea_memory)
    exceeds what is available, unless memory_force."""
    from skfem import Basis, ElementTetP1, ElementTetP2, ElementVector, asm, condense
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    from ..budget import check_memory, fea_memory

    _check_strain(strain)
    if solver not in ("auto", "direct", "amg"):
        raise InputError(f"unknown solver '{solver}'; valid: auto, direct, amg")
    dofs = 3 * len(np.unique(tets))
    check_memory(fea_memory(dofs, 2 if tets.shape[1] == 10 else 1),
                 f"a compression solve of {dofs} unknowns", memory_force)
    progress = progress or Progress.quiet()
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    mesh, order = _skfem_mesh(points, tets)
    element = ElementVector(ElementTetP2() if order == 2 else ElementTetP1())
    basis = Basis(mesh, element, intorder=2 if order == 2 else 1)
    progress.step(f"assembling {basis.N} unknowns on {mesh.nelements} tetrahedra")
    lam, mu = lame_parameters(youngs, poisson)
    K = asm(linear_elasticity(lam, mu), basis)
    times["assemble"] = time.perf_counter() - t0

    z = mesh.p[2]
    z_min, z_max = float(z.min()), float(z.max())
    height = z_max - z_min
    tol = 1e-7 * height
    bottom = basis.get_dofs(lambda x: x[2] < z_min + tol)
    top = basis.get_dofs(lambda x: x[2] > z_max - tol)
    bottom_z, top_z = bottom.all("u^3"), top.all("u^3")
    if not len(bottom_z) or not len(top_z):
        raise ValidationError("the body has no faces on its bottom and top planes to press between")
    held = _rigid_body_holds(basis, bottom)
    u = np.zeros(basis.N)
    u[top_z] = -strain * height
    fixed = np.unique(np.concatenate([bottom_z, top_z, held]))
    A, b, _, free = condense(K, np.zeros(basis.N), x=u, D=fixed)

    t1 = time.perf_counter()
    use_direct = solver == "direct" or (solver == "auto" and len(free) <= DIRECT_DOFS)
    progress.step(f"solving {len(free)} unknowns ({'sparse LU' if use_direct else 'AMG + CG'})")
    if use_direct:
        from scipy.sparse.linalg import spsolve

        u[free] = spsolve(A.tocsc(), b)
        iterations = None
    else:
        u[free], iterations = _amg_solve(A, b, _rigid_body_modes(basis)[free])
    times["solve"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    reaction = float(-(K @ u)[top_z].sum())
    x, y = mesh.p[0], mesh.p[1]
    box_area = float((x.max() - x.min()) * (y.max() - y.min()))
    vm = _von_mises(basis, u, lam, mu)
    volume = float(basis.dx.sum())
    e_eff = reaction / (box_area * strain)
    result = FeaResult(
        youngs=youngs, poisson=poisson, strain=strain, height=height, box_area=box_area,
        reaction=reaction, e_eff=e_eff, e_ratio=e_eff / youngs,
        relative_density=volume / (box_area * height),
        von_mises_max=float(vm.max()), von_mises_p99=float(np.percentile(vm, 99)),
        order=order, elements=int(mesh.nelements), nodes=int(len(points)), dofs=int(basis.N),
        solver="sparse LU" if use_direct else "AMG + CG", iterations=iterations, seconds=times,
    )
    if vtu is not None:
        _write_vtu(vtu, mesh, basis, u, vm)
    times["post"] = time.perf_counter() - t2
    return result


def _skfem_mesh(points: np.ndarray, tets: np.ndarray):
    import meshio
    from skfem import MeshTet
    from skfem.io.meshio import from_meshio

    if tets.shape[1] == 10:
        return from_meshio(meshio.Mesh(points, [("tetra10", tets)])), 2
    if tets.shape[1] == 4:
        used = np.unique(tets)
        index = np.full(len(points), -1)
        index[used] = np.arange(len(used))
        return MeshTet(points[used].T, index[tets].T), 1
    raise InputError(f"tetrahedra must have 4 or 10 nodes, got {tets.shape[1]}")


def _rigid_body_holds(basis, bottom) -> np.ndarray:
    """x and y of the bottom node with the smallest x, y of the one with the largest x."""
    nx, ny = bottom.nodal["u^1"], bottom.nodal["u^2"]
    xs = basis.doflocs[0, nx]
    first, last = int(np.argmin(xs)), int(np.argmax(xs))
    return np.array([nx[first], ny[first], ny[last]])


def _rigid_body_modes(basis) -> np.ndarray:
    """The six rigid-body displacement fields (3 translations, 3 rotations) at every dof."""
    comp = np.zeros(basis.N, dtype=int)
    for c, idx in enumerate(basis.split_indices()):
        comp[idx] = c
    X = basis.doflocs - basis.doflocs.mean(axis=1, keepdims=True)
    B = np.zeros((basis.N, 6))
    for c in range(3):
        B[comp == c, c] = 1.0
    for k, (a, b) in enumerate(((0, 1), (1, 2), (2, 0))):  # rotation in the a-b plane
        B[comp == a, 3 + k] = -X[b, comp == a]
        B[comp == b, 3 + k] = X[a, comp == b]
    return B


def _amg_solve(A, b: np.ndarray, modes: np.ndarray, tol: float = 1e-10, maxiter: int = 2000) -> tuple[np.ndarray, int]:
    import pyamg

    ml = pyamg.smoothed_aggregation_solver(A.tocsr(), B=modes, symmetry="symmetric", strength="symmetric")
    residuals: list[float] = []
    x = ml.solve(b, tol=tol, accel="cg", maxiter=maxiter, residuals=residuals)
    if residuals and residuals[-1] > tol * max(residuals[0], 1e-300) * 10:
        raise ValidationError(f"the AMG solve did not converge ({len(residuals)} iterations, "
                              f"residual {residuals[-1] / residuals[0]:.1e})")
    return x, len(residuals)


def _von_mises(basis, u: np.ndarray, lam: float, mu: float) -> np.ndarray:
    """von Mises stress at every quadrature point (MPa), flattened."""
    from skfem.helpers import sym_grad, trace

    du = basis.interpolate(u)
    eps = sym_grad(du)
    tr = trace(eps)
    s = 2 * mu * eps
    for i in range(3):
        s[i, i] = s[i, i] + lam * tr
    dev = s - np.eye(3)[:, :, None, None] * (trace(s) / 3.0)
    return np.sqrt(1.5 * np.einsum("ij...,ij...->...", dev, dev)).ravel()


def _write_vtu(path: str | os.PathLike, mesh, basis, u: np.ndarray, vm: np.ndarray) -> None:
    """Corner nodes with their displacement, and each element's mean von Mises (ParaView)."""
    import meshio

    from ..io.files import atomic_path

    nodal = basis.nodal_dofs  # (3, vertices): the dofs of u_x, u_y, u_z at the mesh vertices
    displacement = np.stack([u[nodal[c]] for c in range(3)], axis=1)
    per_element = vm.reshape(mesh.nelements, -1).mean(axis=1)
    out = meshio.Mesh(mesh.p[:, :mesh.nvertices].T, [("tetra", mesh.t[:4].T)], point_data={"displacement": displacement},
                      cell_data={"von_mises": [per_element]})
    with atomic_path(Path(path)) as tmp:
        meshio.write(tmp, out, file_format="vtu")
