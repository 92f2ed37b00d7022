"""Join level curves that meet at a vertex no third curve reaches: fewer edges and vertices.

Merging charts across a box face removes the curve on that face, and the roots at its two
ends are left where just two curves of one plane meet, crossing a box edge smoothly (many of
a merged cell's vertices: docs/brep.md, step 6). Both curves bound the same two faces, so
they are one edge: their points are joined into one curve (fitted as one spline) and every
loop uses it once. Only curves of one plane inside one cell are joined (the box
edge between them is not on a cell boundary), so a lattice cut at its cells never cuts a
joined curve, and caps, which are made per box face and laid out per cell, keep their pieces
here (runs.py joins the runs a lattice's outer planes leave, when the lattice is assembled).
"""

from __future__ import annotations

from .topology import CellSkeleton, Curve, Use, VertexRef, end_to_end, other_axes

VertexClass = tuple  # (level, edge, root): a vertex up to its cell offset


def _joinable(sk: CellSkeleton) -> dict[VertexClass, list[tuple[tuple, str]]]:
    """Vertices where exactly two curves of one plane meet, inside one cell."""
    incident: dict[VertexClass, list[tuple[tuple, str, VertexRef]]] = {}
    for key, curve in sk.curves.items():
        for end, v in (("start", curve.start), ("end", curve.end)):
            incident.setdefault((v.level, v.edge, v.root), []).append((key, end, v))
    out = {}
    for vc, ends in incident.items():
        if len(ends) != 2 or ends[0][0] == ends[1][0] or ends[0][2].offset != ends[1][2].offset:
            continue
        (ka, _, v), (kb, _, _) = ends
        plane = sk.curves[ka].face[:2]
        if sk.curves[kb].face[:2] != plane or v.root < 0:
            continue
        axis_e, _, qb, qc = v.edge
        b, c = other_axes(axis_e)
        separating = qc if plane[0] == b else qb  # node of the axis between the two box faces
        if separating % sk.m != 0:
            out[vc] = [(key, end) for key, end, _ in ends]
    return out


def _chains(sk: CellSkeleton, joinable: dict) -> list[list[tuple[tuple, bool]]]:
    """Runs of curves through joinable vertices, each as (key, walked reversed), in key order;
    closed rings are left alone (an edge needs a vertex)."""
    def vclass(v: VertexRef) -> VertexClass:
        return (v.level, v.edge, v.root)

    seen: set[tuple] = set()
    chains = []
    for key in sorted(sk.curves):
        if key in seen:
            continue
        curve = sk.curves[key]
        start_open = vclass(curve.start) not in joinable
        end_open = vclass(curve.end) not in joinable
        if not (start_open or end_open) or (start_open and end_open):
            continue  # inside a run (found from its end) or a curve with no joinable end
        chain = [(key, not start_open)]
        seen.add(key)
        while True:
            k, rev = chain[-1]
            c = sk.curves[k]
            far = c.start if rev else c.end
            if vclass(far) not in joinable:
                break
            (ka, ea), (kb, eb) = joinable[vclass(far)]
            nk, ne = (kb, eb) if ka == k else (ka, ea)
            if nk in seen:
                break
            chain.append((nk, ne == "end"))
            seen.add(nk)
        if len(chain) > 1:
            chains.append(chain)
    return chains


def _replace_run(loop: list[Use], chain: list[tuple[tuple, bool]], key: tuple) -> list[Use] | None:
    """The loop with its consecutive uses of the chain's curves replaced by one use of `key`
    (walked the chain's way or against it); None if the loop does not hold them so."""
    members = {k: rev for k, rev in chain}
    at = [i for i, u in enumerate(loop) if u.key in members]
    if not at:
        return loop
    if len(at) != len(chain):
        return None
    n = len(loop)
    first = next(i for i in at if (i - 1) % n not in at)  # where the run starts, cyclically
    run = [loop[(first + j) % n] for j in range(len(chain))]
    forward = [(u.key, u.reversed) for u in run]
    backward = [(u.key, not u.reversed) for u in reversed(run)]
    if forward == chain:
        reversed_ = False
    elif backward == chain:
        reversed_ = True
    else:
        return None
    if len({u.offset for u in run}) != 1:
        return None
    rest = [loop[(first + len(chain) + j) % n] for j in range(n - len(chain))]
    return [Use("curve", key, run[0].offset, reversed_)] + rest


def _holders(loops: list[list[Use]]) -> dict[tuple, set[int]]:
    """curve key -> the indices of the loops that use it."""
    out: dict[tuple, set[int]] = {}
    for i, loop in enumerate(loops):
        for use in loop:
            out.setdefault(use.key, set()).add(i)
    return out


def join_curves(sk: CellSkeleton) -> None:
    """Join runs of curves in place: the run's first curve key now holds the whole run. Only
    the charts and caps that use a run's curves are rewritten (the others hold none of them),
    found by index instead of by walking every loop for every run."""
    caps = [cap for loops_on_face in sk.caps.values() for cap in loops_on_face]
    chart_holders = _holders([chart.loop for chart in sk.charts])
    cap_holders = _holders([cap.loop for cap in caps])
    for chain in _chains(sk, _joinable(sk)):
        key = chain[0][0]
        charts = sorted(set().union(*(chart_holders.get(k, ()) for k, _ in chain)))
        replaced = [_replace_run(sk.charts[i].loop, chain, key) for i in charts]
        if any(r is None for r in replaced):
            continue
        pieces = [sk.curves[k].points[::-1] if rev else sk.curves[k].points for k, rev in chain]
        first, last = sk.curves[chain[0][0]], sk.curves[chain[-1][0]]
        start = first.end if chain[0][1] else first.start
        end = last.start if chain[-1][1] else last.end
        joined = Curve(first.level, first.face, first.index, start, end, end_to_end(pieces))
        for i, loop in zip(charts, replaced):
            sk.charts[i].loop = loop  # type: ignore[assignment]
        with_caps = sorted(set().union(*(cap_holders.get(k, ()) for k, _ in chain)))
        for i in with_caps:
            caps[i].loop = _cap_pieces(caps[i].loop, chain, key)
        for k, _ in chain:
            del sk.curves[k]
            chart_holders.pop(k, None)
            cap_holders.pop(k, None)
        # every chart that held the run now holds key; of the caps, some dropped their pieces
        # (kept in the set all the same: a cap without key's curve is left as it is)
        chart_holders[key], cap_holders[key] = set(charts), set(with_caps)
        sk.curves[key] = joined
    for face, keys in sk.curves_on.items():
        sk.curves_on[face] = [k for k in keys if k in sk.curves]


def _cap_pieces(loop: list[Use], chain: list[tuple[tuple, bool]], key: tuple) -> list[Use]:
    """A cap's pieces with the chain's first curve standing for the joined one and the others
    dropped: caps are laid out as pieces per lattice face (cap_regions.outer_face_regions), and
    each curve of the run is in exactly one box face's cap."""
    members = dict(chain)
    out = []
    for u in loop:
        if u.key not in members:
            out.append(u)
        elif u.key == chain[0][0]:
            out.append(Use("curve", key, u.offset, u.reversed != members[u.key]))
    return out
