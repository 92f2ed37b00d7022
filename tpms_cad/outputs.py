"""Write a result's files (STEP or STL, preview, tet mesh, report), all of them or none.

Each file goes to a temp file beside its target and is renamed with the others at the end
(io/files.staged_outputs); a result that failed its checks is written only when forced, and
then flagged.
"""

from __future__ import annotations

import json
import os
import time

from .errors import InputError, ValidationError
from .progress import Progress
from .results import BrepResult, StlResult, step_file
from .spec import LatticeSpec


def describe_title(spec: LatticeSpec) -> str:
    """One line naming the structure, for previews."""
    return (f"{spec.network} {spec.surface.name}, porosity {spec.porosity:.2f}, "
            f"{spec.cells_label} cells of {spec.cell_size:g} mm")


def write_outputs(result: BrepResult | StlResult, *, step: str | os.PathLike | None = None,
                  stl: str | os.PathLike | None = None, ascii: bool = False,
                  preview: str | os.PathLike | None = None, preview_title: str | None = None,
                  preview_px: int = 800, mesh: str | os.PathLike | None = None, report: str | os.PathLike | None = None,
                  force: bool = False, progress: Progress | None = None) -> dict:
    """Write a result's files, all of them or none (each atomically, renamed together at the end).

    Args:
        result: from build_brep (writes step=) or build_stl (writes stl=, ascii=).
        preview: a shaded PNG render; preview_title defaults to describe_title(spec).
        mesh: with a B-rep, also tet-mesh the written STEP with gmsh (.inp, .msh, .vtu).
        report: the measurements as JSON.
        force: write a result that failed its own checks (a STEP is flagged in its header),
            and mesh past the memory estimate.
    Returns:
        The result's report with the paths written (and, for a B-rep, the STEP size and time).
    Raises:
        ValidationError: the result failed its checks and force is False; nothing is written.
        InputError: an output that does not fit the result (stl= for a B-rep, step= for a mesh).
    """
    try:
        return _write_outputs(result, step=step, stl=stl, ascii=ascii, preview=preview, preview_title=preview_title,
                              preview_px=preview_px, mesh=mesh, report=report, force=force, progress=progress)
    finally:
        if isinstance(result, BrepResult):
            result.discard_prepared_step()  # written by then, or not going to be


def _write_outputs(result: BrepResult | StlResult, *, step: str | os.PathLike | None = None,
                   stl: str | os.PathLike | None = None, ascii: bool = False,
                   preview: str | os.PathLike | None = None, preview_title: str | None = None,
                   preview_px: int = 800, mesh: str | os.PathLike | None = None,
                   report: str | os.PathLike | None = None, force: bool = False,
                   progress: Progress | None = None) -> dict:
    from .io.files import atomic_output, check_outputs, staged_outputs, staged_path

    progress = progress or Progress.quiet()
    check_outputs(step=step, stl=stl, preview=preview, mesh=mesh, report=report)
    is_brep = isinstance(result, BrepResult)
    if (stl if is_brep else step) is not None:
        raise InputError(f"a {'B-rep' if is_brep else 'mesh'} is written as {'STEP' if is_brep else 'STL'}, "
                         f"not as {'STL' if is_brep else 'STEP'}")
    if mesh is not None and (not is_brep or step is None):
        raise InputError("a tet mesh is made from a written STEP: give a B-rep (build_brep) and step=")
    spec = result.spec
    out = result.report()
    failed = result.failures()
    if failed and not force:
        if is_brep:
            raise ValidationError(f"the B-rep failed its checks ({'; '.join(failed)}); nothing written "
                                  "(--force writes it, flagged)")
        raise ValidationError(f"mesh failed its checks ({', '.join(failed)}); nothing written (--force writes it)")
    title = describe_title(spec) if preview_title is None else preview_title
    with staged_outputs():  # every output appears together or not at all
        if is_brep and step is not None:
            _write_step(result, step, failed, out)
        if not is_brep and stl is not None:
            from .io.stl import write_stl

            write_stl(result.mesh, str(stl), ascii=ascii)
            out["output"] = str(stl)
        if preview is not None:
            progress.step(f"rendering {preview}")
            from .io.preview import render_png, shape_mesh  # here: a STEP-only command never needs trimesh

            if is_brep:

                render_png(shape_mesh(result.occ, 0.01 * spec.cell_size * max(spec.cells)), str(preview),
                           title=title, size_px=preview_px)
            else:
                render_png(result.mesh, str(preview), title=title, size_px=preview_px)
            out["preview"] = str(preview)
        if mesh is not None:
            from .mesh.tets import tet_mesh

            out["mesh"] = tet_mesh(staged_path(step), mesh, cell_size=spec.cell_size, memory_force=force,
                                   progress=progress).as_dict()
        if report is not None:
            with atomic_output(report, "w") as fh:
                json.dump(out, fh, indent=2)
    if failed and not is_brep:
        out["flagged"] = failed
    return out


def _write_step(result: BrepResult, path: str | os.PathLike, failed: list[str], out: dict) -> None:
    """The B-rep as STEP with the design in its header (and FLAGGED: what failed, if forced);
    the file made beside the checks if there is one (build_brep(prepare_step=True)).
    seconds: step_write is this process's part (the wait for the file made beside, or making
    it, and writing it), step_beside the forked child's making of it."""
    from .io.step import step_bytes, write_step_bytes

    t0 = time.perf_counter()
    if failed:  # the header says what failed: the file made beside does not
        result.discard_prepared_step()
        params = result.header_parameters()
        params["FLAGGED"] = "; ".join(failed)
        data = step_bytes(result.occ, params, name=result.product_name())
    elif result.prepared_step is not None:
        prepared, result.prepared_step = result.prepared_step, None
        data, out["seconds"]["step_beside"] = prepared.result()
    else:
        data, _ = step_file(result.occ, result.spec)
    write_step_bytes(data, path)
    out["seconds"]["step_write"] = time.perf_counter() - t0
    out["step_bytes"] = len(data)
    out["output"] = str(path)
