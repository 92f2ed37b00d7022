"""Tetrahedral volume meshes for FEA with gmsh: `tpms-cad mesh`.

gmsh reads the STEP with its own OpenCASCADE import (what a user's FEA pre-processor would
do with the file), meshes it, and reports element quality. The top and bottom caps of the
lattice box become physical groups "top" and "bottom" (the chapter's compression plates, 3.9),
the solid(s) the group "lattice". Abaqus .inp gets the tetrahedra only (C3D4 / C3D10), an
ELSET lattice and NSETs top, bottom, lattice; .msh keeps everything; .vtu (via meshio) carries the
per-element SICN and gamma for a look in ParaView.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from ..budget import check_memory, surface_triangles, tet_memory
from ..errors import InputError, ValidationError
from ..io.files import SUFFIXES, atomic_path
from ..progress import Progress
from ..quiet import c_stdout_silenced

if TYPE_CHECKING:
    from ..io.deck import Compression

DEFAULT_SIZE_PER_CELL = 0.1  # element size = 0.1 x cell size unless --size
MIN_SICN = 0.1  # below this the mesh is not written unless forced (the bar for our files)
CURVATURE_ELEMENTS = 12  # elements per 2*pi of curvature radius (0: size only)
GMSH_TET = {1: 4, 2: 11}  # gmsh element type per order: 4-node and 10-node tetrahedra
# When a few linear tets fall below the bar, the mesh is made again finer round each (gmsh Ball
# fields, MeshSizeMin unchanged), up to REFINE_ROUNDS times; only when they are at most
# REFINE_MAX_SHARE of the tets (a faceted file's many flat tets are the file's, not the mesh's).
# Round k (from 0) meshes size / REFINE_FACTOR^(k+1) within REFINE_RADIUS x size of each poor
# tet: one that survives a round gets a finer ball, not the same size again (balls of one
# size in every round left poor tets on the benchmark's fills: docs/fill.md).
REFINE_ROUNDS = 3
REFINE_FACTOR = 3.0
REFINE_RADIUS = 1.5
REFINE_MAX_SHARE = 1e-3


@dataclass
class VolumeMesh:
    """What was meshed and how good the elements are."""

    output: str
    size: float
    order: int
    nodes: int
    elements: int
    volumes: int
    sicn_min: float
    sicn_mean: float
    gamma_min: float
    gamma_mean: float
    poor_elements: int  # SICN below MIN_SICN
    mesh_volume: float
    groups: dict[str, int] = field(default_factory=dict)  # physical group -> node count
    straight_sided: bool = False  # order 2 with mid-edge nodes on straight edges (tet_mesh's straighten)
    notes: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


@contextmanager
def _gmsh_session(threads: int = 1) -> Iterator:
    """gmsh is one global state: initialise quietly, always finalise."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", threads)
        yield gmsh
    finally:
        gmsh.finalize()


def _plate_faces(gmsh, rel_tol: float = 1e-6) -> tuple[list[int], list[int]]:
    """Planar faces with normal ±z lying in the lowest and the highest such plane."""
    candidates = []
    for dim, tag in gmsh.model.getEntities(2):
        if gmsh.model.getType(dim, tag) != "Plane":
            continue
        umin, umax = gmsh.model.getParametrizationBounds(dim, tag)
        mid = [(umin[0] + umax[0]) / 2, (umin[1] + umax[1]) / 2]
        n = gmsh.model.getNormal(tag, mid)
        if abs(abs(n[2]) - 1.0) > 1e-9:
            continue
        z = gmsh.model.getValue(dim, tag, mid)[2]
        candidates.append((z, tag))
    if not candidates:
        return [], []
    zs = [z for z, _ in candidates]
    z_lo, z_hi = min(zs), max(zs)
    tol = rel_tol * max(z_hi - z_lo, abs(z_hi), abs(z_lo), 1e-300)  # relative: any cell size
    bottom = [t for z, t in candidates if abs(z - z_lo) <= tol]
    top = [t for z, t in candidates if abs(z - z_hi) <= tol]
    return bottom, top


def _tet_volume(points: np.ndarray, corners: np.ndarray) -> float:
    a, b, c, d = (points[corners[:, k]] for k in range(4))
    return float(np.abs(np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))).sum() / 6.0)


def _write_vtu(gmsh, path: str, tet_type: int, sicn: np.ndarray, gamma: np.ndarray) -> None:
    import meshio

    tags, coords, _ = gmsh.model.mesh.getNodes()
    index = np.zeros(int(tags.max()) + 1, dtype=np.int64)
    index[tags.astype(np.int64)] = np.arange(len(tags))
    _, _, nodes = gmsh.model.mesh.getElements(3)
    per = 4 if tet_type == 4 else 10
    conn = index[np.concatenate(nodes).astype(np.int64)].reshape(-1, per)
    cell_type = "tetra" if per == 4 else "tetra10"
    mesh = meshio.Mesh(coords.reshape(-1, 3), [(cell_type, conn)],
                       cell_data={"sicn": [sicn], "gamma": [gamma]})
    mesh.write(path)


def _poor_tet_centres(gmsh, min_sicn: float) -> tuple[np.ndarray, int]:
    """Centroids of the linear tets below min_sicn, and the number of tets."""
    _, etags, enodes = gmsh.model.mesh.getElements(3)
    if not len(etags):
        return np.zeros((0, 3)), 0
    sicn = np.asarray(gmsh.model.mesh.getElementQualities(etags[0], "minSICN"))
    corners = enodes[0].astype(np.int64).reshape(-1, 4)[sicn < min_sicn]
    return _node_points(gmsh)[1][corners].mean(axis=1), len(sicn)


def _node_points(gmsh) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's node tags, and their coordinates in an array indexed by tag."""
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    points = np.zeros((int(node_tags.max()) + 1, 3))
    points[node_tags.astype(np.int64)] = coords.reshape(-1, 3)
    return node_tags, points


def _refine_poor_tets(gmsh, size: float, min_sicn: float, progress: Progress) -> tuple[list[int], int | None]:
    """Mesh again, finer round the few tets below min_sicn (see REFINE_ROUNDS): the counts of
    poor tets of each mesh made ([] when nothing was refined), and None, or, when gmsh refused
    a round's finer mesh, which mesh was made again and kept: the one with the fewest poor tets
    (a round can make more than the last; the first mesh is 0)."""
    counts: list[int] = []
    fields: list[int] = []  # the balls of the rounds gmsh meshed, and each round's Min of them
    made_with: list[int | None] = [None]  # the Min field each mesh was made with (the first: none)
    for round_ in range(REFINE_ROUNDS + 1):
        centres, total = _poor_tet_centres(gmsh, min_sicn)
        counts.append(len(centres))
        if not len(centres) or len(centres) > REFINE_MAX_SHARE * total or round_ == REFINE_ROUNDS:
            break
        progress.step(f"gmsh: {len(centres)} tets below SICN {min_sicn:g}: meshing again, finer round them")
        balls = []
        for centre in centres:
            ball = gmsh.model.mesh.field.add("Ball")
            for key, value in zip(("XCenter", "YCenter", "ZCenter"), centre):
                gmsh.model.mesh.field.setNumber(ball, key, float(value))
            gmsh.model.mesh.field.setNumber(ball, "Radius", REFINE_RADIUS * size)
            gmsh.model.mesh.field.setNumber(ball, "Thickness", REFINE_RADIUS * size)
            gmsh.model.mesh.field.setNumber(ball, "VIn", size / REFINE_FACTOR ** (round_ + 1))
            gmsh.model.mesh.field.setNumber(ball, "VOut", size)
            balls.append(ball)
        smallest = gmsh.model.mesh.field.add("Min")  # a Min of the last round's Min is still the least
        gmsh.model.mesh.field.setNumbers(smallest, "FieldsList", fields + balls)
        gmsh.model.mesh.field.setAsBackgroundMesh(smallest)
        try:
            _mesh_again(gmsh)
        except ValidationError:  # gmsh refused the finer mesh: the best one it made is judged
            kept = int(np.argmin(counts))
            field = made_with[kept]
            if field is not None:
                gmsh.model.mesh.field.setAsBackgroundMesh(field)
            for tag in fields + balls + [smallest]:
                if field is None or tag > field:  # fields are numbered as they were added
                    gmsh.model.mesh.field.remove(tag)
            _mesh_again(gmsh)
            return counts, kept
        fields += balls + [smallest]
        made_with.append(smallest)
    return (counts if len(counts) > 1 else []), None


def _mesh_again(gmsh) -> None:
    gmsh.model.mesh.clear()
    _gmsh_step("the surfaces", lambda: gmsh.model.mesh.generate(2))
    _gmsh_step("the volume", lambda: gmsh.model.mesh.generate(3))


def _gmsh_step(what: str, step) -> None:
    """One of gmsh's meshing steps; its failure (a bare Exception, e.g. "PLC Error: A segment
    and a facet intersect" where two faces' surface meshes cross) as one line, not a traceback."""
    try:
        with c_stdout_silenced():
            step()
    except Exception as exc:
        raise ValidationError(f"gmsh could not mesh {what} ({' '.join(str(exc).split())}); nothing written") from None


def check_element_size(size: float | None) -> float | None:
    """The largest element size in mm (None: the default), refused unless finite and above 0."""
    if size is not None and not (np.isfinite(size) and size > 0):
        raise InputError(f"size must be a positive length in mm, got {size:g}", param="size")
    return size


def tet_mesh(step_path: str | os.PathLike, output: str | os.PathLike, size: float | None = None,
             order: int = 1, cell_size: float | None = None, curvature: int = CURVATURE_ELEMENTS,
             min_sicn: float = MIN_SICN,
             force: bool = False, memory_force: bool = False, progress: Progress | None = None,
             load: "Compression | None" = None, straighten: bool = False) -> VolumeMesh:
    """Mesh a STEP solid with tetrahedra and write .msh / .inp / .vtu (atomically).

    Args:
        step_path: the STEP solid to mesh.
        output: the mesh file; its suffix picks the format (.msh, .inp, .vtu).
        size: target element size in mm; default 0.1 x cell_size (from the argument, else the
            smaller of the box's x and y extent).
        order: 1 (linear) or 2 (quadratic tets).
        cell_size: the lattice's cell in mm, for the default size.
        curvature: > 0 also refines where the faces bend (that many elements per 2 pi of
            curvature radius), which keeps thin, curved sheets' volume; 0 off.
        min_sicn: the worst element quality (SICN) accepted.
        force: write a mesh that fails the quality bar.
        memory_force: mesh past the memory estimate.
        load: a compression test (io/deck.py) to write into an .inp.
        straighten: (order 2) if the curved quadratic tets fail the SICN bar, put every
            mid-edge node on its straight edge instead (the linear mesh's quality, a polyhedral
            boundary), noted in the result, rather than refuse: gmsh's curving flattens or
            inverts a few tets on thin sheets whose linear mesh passes (docs/fea.md).
    Returns:
        VolumeMesh: counts, quality and seconds (as_dict() for reports). An .inp gets a
        *HEADING with the STEP header's design parameters (no paths).
    Raises:
        InputError: a bad suffix, order, size or cell size, or (unless memory_force) an
            estimated memory above what is available, before meshing.
        ValidationError: an inverted element or a worst SICN below min_sicn (unless force);
            nothing is written.
    """
    progress = progress or Progress.quiet()
    out = Path(output)
    if out.suffix.lower() not in SUFFIXES["mesh"]:
        raise InputError(f"mesh output '{out}' must end in {' or '.join(SUFFIXES['mesh'])}")
    if load is not None and out.suffix.lower() != ".inp":
        raise InputError(f"a compression deck is an Abaqus .inp; '{out}' is not")
    if order not in GMSH_TET:
        raise InputError(f"--order must be 1 or 2, got {order}")
    check_element_size(size)
    if cell_size is not None and not (np.isfinite(cell_size) and cell_size > 0):
        raise InputError(f"cell_size must be a positive length in mm, got {cell_size:g}", param="cell_size")
    times: dict[str, float] = {}
    with _gmsh_session() as gmsh:
        t0 = time.perf_counter()
        progress.step(f"gmsh: importing {Path(step_path).name}")
        try:
            gmsh.model.occ.importShapes(str(step_path))
        except Exception as exc:  # gmsh raises a bare Exception with its last error
            raise InputError(f"gmsh could not import '{step_path}': {exc}") from None
        gmsh.model.occ.synchronize()
        volumes = [tag for _, tag in gmsh.model.getEntities(3)]
        if not volumes:
            raise ValidationError(f"'{step_path}' has no solid for gmsh to mesh")
        xmin, ymin, _, xmax, ymax, _ = gmsh.model.getBoundingBox(-1, -1)
        if size is None:
            size = DEFAULT_SIZE_PER_CELL * (cell_size if cell_size else min(xmax - xmin, ymax - ymin))
        solid = sum(gmsh.model.occ.getMass(3, tag) for tag in volumes)
        area = sum(gmsh.model.occ.getMass(2, tag) for _, tag in gmsh.model.getEntities(2))
        what = f"a tet mesh of {solid:.3g} mm^3 at element size {size:.3g} mm"
        # twice: before the surface mesh (its floor), and on the surface mesh made
        check_memory(tet_memory(solid, size, surface_triangles(area, size)), what, memory_force)
        bottom, top = _plate_faces(gmsh)
        gmsh.model.addPhysicalGroup(3, volumes, name="lattice")
        if bottom and top:
            gmsh.model.addPhysicalGroup(2, bottom, name="bottom")
            gmsh.model.addPhysicalGroup(2, top, name="top")
        times["import"] = time.perf_counter() - t0

        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.MeshSizeMin", size / 20)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", curvature)
        # gmsh's own optimiser leaves a few flat tets where the cells' cut curves meet; Netgen's
        # optimiser lifts them well above the bar for a little more time (docs/fea.md, the set-up).
        gmsh.option.setNumber("Mesh.OptimizeNetgen", 1)
        gmsh.option.setNumber("Mesh.ElementOrder", 1)
        t1 = time.perf_counter()
        progress.step(f"gmsh: meshing surfaces (size {size:.3g} mm)")
        _gmsh_step("the surfaces", lambda: gmsh.model.mesh.generate(2))
        triangles = sum(len(t) for t in gmsh.model.mesh.getElements(2)[1])
        check_memory(tet_memory(solid, size, triangles), what, memory_force)
        progress.step("gmsh: meshing the volume")
        _gmsh_step("the volume", lambda: gmsh.model.mesh.generate(3))
        refined, kept = _refine_poor_tets(gmsh, size, min_sicn, progress)
        result_notes = []
        if kept is not None and len(refined) == 1:
            result_notes.append(f"{refined[0]} tets below SICN {min_sicn:g}: gmsh could not mesh finer round "
                                "them, so the first mesh is kept")
        elif kept is not None:
            which = "the first mesh" if kept == 0 else f"the mesh with {refined[kept]}"
            result_notes.append(f"tets below SICN {min_sicn:g} meshed again finer round them: "
                                + " -> ".join(map(str, refined)) + f" poor tets; gmsh could not mesh finer "
                                f"again, so {which} is kept")
        elif refined:
            result_notes.append(f"tets below SICN {min_sicn:g} meshed again finer round them: "
                                + " -> ".join(map(str, refined)) + " poor tets")
        if order == 2:
            progress.step("gmsh: second-order elements")
            _gmsh_step("second-order elements", lambda: gmsh.model.mesh.setOrder(2))
        times["mesh"] = time.perf_counter() - t1

        etypes, etags, enodes = gmsh.model.mesh.getElements(3)
        tet_type = GMSH_TET[order]
        if list(etypes) != [tet_type]:
            raise ValidationError(f"gmsh made elements of types {list(etypes)}, expected tetrahedra only")
        tags = etags[0]
        sicn = np.asarray(gmsh.model.mesh.getElementQualities(tags, "minSICN"))
        straightened = None
        if order == 2 and straighten and sicn.min() < min_sicn:
            straightened = (int((sicn < min_sicn).sum()), float(sicn.min()))
            progress.step("gmsh: straight-sided second-order elements (the curved ones failed the SICN bar)")
            gmsh.option.setNumber("Mesh.SecondOrderLinear", 1)
            with c_stdout_silenced():
                gmsh.model.mesh.setOrder(1)
                gmsh.model.mesh.setOrder(2)
            etypes, etags, enodes = gmsh.model.mesh.getElements(3)
            tags = etags[0]
            sicn = np.asarray(gmsh.model.mesh.getElementQualities(tags, "minSICN"))
        gamma = np.asarray(gmsh.model.mesh.getElementQualities(tags, "gamma"))
        node_tags, points = _node_points(gmsh)
        per = 4 if order == 1 else 10
        corners = enodes[0].astype(np.int64).reshape(-1, per)[:, :4]
        groups = {}
        for dim, ptag in gmsh.model.getPhysicalGroups():
            name = gmsh.model.getPhysicalName(dim, ptag)
            groups[name] = int(len(gmsh.model.mesh.getNodesForPhysicalGroup(dim, ptag)[0]))
        result = VolumeMesh(
            output=str(out), size=float(size), order=order, nodes=int(len(node_tags)), elements=int(len(tags)),
            volumes=len(volumes), sicn_min=float(sicn.min()), sicn_mean=float(sicn.mean()),
            gamma_min=float(gamma.min()), gamma_mean=float(gamma.mean()),
            poor_elements=int((sicn < min_sicn).sum()), mesh_volume=_tet_volume(points, corners),
            groups=groups, seconds=times,
        )
        result.notes.extend(result_notes)
        if not (bottom and top):
            result.notes.append("no planar faces normal to z: no 'top' / 'bottom' plate groups")
        if straightened:
            result.straight_sided = True
            result.notes.append(f"curved quadratic tets had {straightened[0]} below SICN {min_sicn:g} (min "
                                f"{straightened[1]:.3g}): mid-edge nodes put on the straight edges")
        failed = mesh_failures(result, min_sicn)
        if failed and not force:
            tried = f"; {result_notes[0]}" if result_notes else ""
            raise ValidationError(f"the mesh failed its checks ({'; '.join(failed)}{tried}); nothing written "
                                  "(--force writes it)")
        t2 = time.perf_counter()
        with atomic_path(out) as tmp:
            if out.suffix.lower() == ".vtu":
                _write_vtu(gmsh, tmp, tet_type, sicn, gamma)
            else:
                if out.suffix.lower() == ".inp":
                    gmsh.option.setNumber("Mesh.SaveGroupsOfNodes", 1)  # NSET per physical group
                    gmsh.option.setNumber("Mesh.SaveGroupsOfElements", -1000)  # only 3-D element sets
                gmsh.write(tmp)
                if out.suffix.lower() == ".inp":
                    _finish_deck(tmp, step_path, load)
        times["write"] = time.perf_counter() - t2
    return result


def _finish_deck(path: str, step_path: str | os.PathLike, load) -> None:
    from ..io.deck import rewrite
    from ..io.step import read_step_parameters

    text = Path(path).read_text()
    if "*NODE" not in text.upper():
        return  # gmsh wrote nothing usable: left as it is for the output check to refuse
    Path(path).write_text(rewrite(text, read_step_parameters(step_path), load))


def mesh_failures(mesh: VolumeMesh, min_sicn: float = MIN_SICN) -> list[str]:
    """Why a mesh is not fit for FEA (empty when it is)."""
    out = []
    if mesh.sicn_min <= 0:
        out.append(f"inverted or flat elements (min SICN {mesh.sicn_min:.3g})")
    elif mesh.sicn_min < min_sicn:
        out.append(f"{mesh.poor_elements} elements with SICN below {min_sicn:g} (min {mesh.sicn_min:.3g})")
    return out
