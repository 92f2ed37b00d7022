"""Where the lattice sits when the user gives no origin: clear of near-tangent cut planes.

A lattice's cells are cut into boxes by planes (the skeleton's cut planes, a few per cell and
axis), and its faces end on them. Where the surface the lattice is cut by (the body's, or with
a skin its inside's) touches a plane normal to an axis — a face's extreme along that axis —
close to one of those cut planes, the cut runs along the faces' boundary curves for a long
way. Exactly on a cut plane OCCT's fuzzy booleans take it in their stride (a cylinder D 10 mm
flush with the 2 mm gyroid cells' planes). The diamond tube's inside (3 mm cells) was lost by
OCCT's cut with a plane 0.025 mm and 0.013 mm outside its extreme (0.008 and 0.004 cell), and
kept with the plane 0.016 mm inside it and 0.075 mm or 0.175 mm off.
So the default placement (centred on the body) is moved, per axis and by the least shift up
to MAX_SHIFT, when a face extreme lies between EXACT and PLANE_CLEARANCE from a cut plane.
"""

from __future__ import annotations

import numpy as np

PLANE_CLEARANCE = 0.03  # x cell size: a face extreme this far from every cut plane is clear
EXACT = 1e-6  # x cell size: this close, the extreme is on the plane (the fuzzy boolean's case)
MAX_SHIFT = 0.125  # x cell size: how far the default placement may move, per axis
_STEPS = 201  # shifts tried per axis, evenly over [-MAX_SHIFT, MAX_SHIFT]


def face_extremes(shape) -> list[np.ndarray]:
    """Per axis, the distinct coordinates of each face's lowest and highest point along it
    (its tight bounding box, without tolerances): where planes normal to the axis touch the
    face, at a point of tangency or on its boundary. A bump inside a face that is not its
    extreme is not seen."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    from ..occtools import faces

    lows, highs = [], []
    for face in faces(shape):
        box = Bnd_Box()
        BRepBndLib.AddOptimal_s(face, box, False, False)
        lo, hi = box.CornerMin(), box.CornerMax()
        lows.append((lo.X(), lo.Y(), lo.Z()))
        highs.append((hi.X(), hi.Y(), hi.Z()))
    both = np.concatenate([np.array(lows), np.array(highs)]) if lows else np.zeros((0, 3))
    return [np.unique(np.round(both[:, axis], 12)) for axis in range(3)]


def gaps(extremes: np.ndarray, corner: float, cell_size: float, fractions: np.ndarray) -> np.ndarray:
    """Each extreme's distance (x cell size) to the nearest cut plane corner + L (k + fraction)."""
    phase = np.mod((extremes - corner) / cell_size, 1.0)[:, None] - np.asarray(fractions)[None, :]
    return np.abs(phase - np.round(phase)).min(axis=1)


def _is_clear(g: np.ndarray) -> bool:
    return bool(np.all((g <= EXACT) | (g >= PLANE_CLEARANCE)))


def clear_corner(corner, extremes: list[np.ndarray], cell_size: float, fractions: np.ndarray) -> tuple[float, ...]:
    """corner, moved along each axis where a face extreme is near (not on) a cut plane, by the
    least shift that clears every extreme (or, if none does, the one with the widest gap)."""
    shifts = np.linspace(-MAX_SHIFT, MAX_SHIFT, _STEPS)
    shifts = shifts[np.argsort(np.abs(shifts), kind="stable")]  # 0 first, then outwards
    out = []
    for axis, x in enumerate(extremes):
        best, widest = 0.0, -1.0
        for s in shifts:
            g = gaps(x, corner[axis] + s * cell_size, cell_size, fractions) if x.size else np.ones(1)
            if _is_clear(g):
                best = s
                break
            off = g[g > EXACT]  # on-plane extremes are fine: the narrowest of the others counts
            if off.min() > widest:
                best, widest = s, float(off.min())
        out.append(float(corner[axis] + best * cell_size))
    return tuple(out)
