"""Implant-shaped lattices: a TPMS lattice cut to a body (built-in box, cylinder or tube, or a
STEP solid), with an optional solid skin. See fill.py for the pipeline and its checks.

    from tpms_cad.implant import cylinder
    part = tpms_cad.fill(cylinder(10, 5), "gyroid", porosity=0.7, cell_size=2, skin=0.5)
"""

from .bodies import Body, box, cylinder, from_step, tube

__all__ = ["Body", "box", "cylinder", "tube", "from_step"]
