"""Fill a body with a TPMS lattice: the lattice of whole cells over the body's bounding box,
cut to the body, with an optional solid skin; then the same kind of checks as a lattice gets.

Plan first (plan.py: every input checked, the cell count and a face estimate from one cell's
skeleton, refused past a stated limit before any B-rep is built), then build_fill: the lattice
B-rep (build.build_covering_lattice: its cell must pass build_brep's checks), moved to the
lattice's origin, cut (booleans.py), its floating pieces dropped and reported, and measured
(result.py): validity, one solid, free edges, volume, the lattice faces' deviation from the
level sets, and the cut faces' distance from the body's surface.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from OCP.TopoDS import TopoDS_Shape

from ..build import build_covering_lattice
from ..errors import ValidationError
from ..occtools import solids, volume
from ..progress import Progress
from ..results import BrepResult
from .bodies import moved
from .booleans import _hollowed, _lattice_part, _share_holds
from .cut import FUZZY_SHARE
from .edge_ends import pin_edge_ends
from .plan import FillPlan, cut_region, plan_fill
from .result import FillResult, measure

__all__ = ["FillPlan", "FillResult", "build_fill", "plan_fill"]

RETRIES = 3  # placements tried after a lost lattice: the next best-ranked ones (default origin only)


def _placement_notes(plan: FillPlan, used: int) -> list[str]:
    """How the default placement was chosen (used: the index of the one cut), for the report;
    nothing when the user placed the lattice."""
    if plan.origin_given or not plan.placements:
        return []
    taken = plan.placements[used]
    note = (f"the lattice's corner at {tuple(round(c, 6) for c in taken.corner)} (ranked {used + 1} of "
            f"{len(plan.placements)}): the smallest sampled angle between its cut and the level surfaces is "
            f"{taken.angle:.1f} degrees")
    if not taken.planes_clear:
        note += "; a face extreme of the cut surface lies near a box plane" + (
            "" if any(p.planes_clear for p in plan.placements) else " (no candidate was clear)")
    centred = next((p for p in plan.placements if p.centred), None)
    if centred is not None and centred is not taken:
        note += f"; centred on the body: {centred.angle:.1f} degrees" + (
            "" if centred.planes_clear else ", near a box plane")
    return [note]


def _placements(plan: FillPlan):
    """(corner, spec) to try: the plan's, then (default origin only) the next RETRIES ranked
    placements with their cell counts."""
    yield plan.corner, plan.spec
    if plan.origin_given:
        return
    for other in plan.placements[1:1 + RETRIES]:
        yield other.corner, replace(plan.spec, cells=other.cells)


def build_fill(plan: FillPlan, progress: Progress | None = None, force: bool = False) -> FillResult:
    """The lattice B-rep, moved and cut to the body (hollowing it with a skin), measured.

    OCCT's booleans sometimes lose the lattice (an empty common, and an empty cut, whatever
    the fuzzy value or seam: docs/fill.md), so each result's lattice share is compared with the target first; one off by more
    than FILL_FRACTION_ERROR is tried again with the lattice shifted (default origin only),
    and the shift is reported."""
    progress = progress or Progress.quiet()
    body, t = plan.body, plan.skin
    times: dict[str, float] = {}
    notes: list[str] = []
    t0 = time.perf_counter()
    body_volume = volume(body.shape)
    region = plan.region if plan.region is not None else cut_region(body, t)
    region_volume = volume(region) if t else body_volume
    built: dict[tuple, tuple[TopoDS_Shape, BrepResult]] = {}
    for attempt, (corner, spec) in enumerate(_placements(plan)):
        t1 = time.perf_counter()
        if spec.cells not in built:
            built[spec.cells] = build_covering_lattice(spec, progress=progress, skeleton=plan.skeleton)
        covering, lattice = built[spec.cells]
        failed = lattice.failures()
        if failed and not force:
            raise ValidationError(f"the covering lattice's cell failed its checks ({'; '.join(failed)})")
        times["lattice"] = times.get("lattice", 0.0) + time.perf_counter() - t1
        t1 = time.perf_counter()
        fuzzy = FUZZY_SHARE * spec.tolerance
        cut_part = _lattice_part(moved(covering, corner), region, region_volume, fuzzy, body, t, spec, corner,
                                 progress)
        if cut_part.route == "split" and not _share_holds(cut_part, spec):
            # closed and outward, yet the wrong share: not the split's to trust; OCCT's boolean on this placement
            notes.append(f"the split cut gave a lattice share of {cut_part.share:.4f} (target "
                         f"{spec.volume_fraction:.4f}), so OCCT's boolean cut the whole lattice")
            cut_part = _lattice_part(moved(covering, corner), region, region_volume, fuzzy, body, t, spec, corner,
                                     progress, split_cut=False)
        times["booleans"] = times.get("booleans", 0.0) + time.perf_counter() - t1
        if _share_holds(cut_part, spec):
            break
        notes.append(f"OCCT's boolean gave a lattice share of {cut_part.share:.4f} (target "
                     f"{spec.volume_fraction:.4f}) with the lattice's corner at {tuple(round(c, 6) for c in corner)}")
    else:
        raise ValidationError(f"OCCT's booleans lost the lattice in every placement tried ({'; '.join(notes)}); "
                              + ("another --origin may avoid it, or STL output" if plan.origin_given else
                                 "STL output (-o part.stl) does not use them"))
    if attempt:
        notes[-1] += f"; the lattice was shifted to a corner at {tuple(round(c, 6) for c in corner)}"
    if cut_part.unclear:
        notes.append(f"the split cut was not clear ({cut_part.unclear}), so OCCT's boolean cut the whole lattice")
    part, part_volume, route, part_volumes = cut_part.part, cut_part.volume, cut_part.route, cut_part.volumes
    result = part
    if t:
        t1 = time.perf_counter()
        result = _hollowed(body, body_volume - part_volume, part, region, t, fuzzy, progress)
        times["booleans"] += time.perf_counter() - t1
    boundaries = [body.shape, region] if t else [body.shape]
    skin_volume = body_volume - region_volume if t else 0.0
    pieces = solids(result)
    if not pieces:
        raise ValidationError("OCCT's boolean left no solid while hollowing the body by the pores")
    # the largest piece is kept; a single one needs no volume here (measure() takes it), and
    # a volume integral is slow on a fill's faces
    if not t and part_volumes is not None:
        volumes = part_volumes
    else:
        volumes = [volume(p) for p in pieces] if len(pieces) > 1 else [0.0]
    keep = int(np.argmax(volumes))
    dropped = [v for i, v in enumerate(volumes) if i != keep]
    t2 = time.perf_counter()
    progress.step("pinning the cut edges' ends to their vertices")
    shape, pinned = pin_edge_ends(pieces[keep])
    times["pin_ends"] = time.perf_counter() - t2
    t2 = time.perf_counter()
    progress.step("checking validity, deviation and the cut faces")
    placed_plan = replace(plan, spec=spec, corner=corner)
    check, cut_faces, cut_off = measure(shape, placed_plan, boundaries)
    check.notes.extend(_placement_notes(plan, attempt) + notes)
    times["verify"] = time.perf_counter() - t2
    times["total"] = time.perf_counter() - t0
    return FillResult(spec, shape, check, stage_seconds=times, boxes_per_cell=lattice.boxes_per_cell,
                      max_poles=lattice.max_poles, fit_attempts=lattice.fit_attempts, fit_share=lattice.fit_share,
                      plan=placed_plan, body_volume=body_volume, skin_volume=skin_volume,
                      dropped_pieces=dropped, cut_faces=cut_faces, cut_faces_off=cut_off, pinned_ends=pinned,
                      cut_route=route)
