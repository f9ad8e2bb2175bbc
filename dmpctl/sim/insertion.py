"""When a peg counts as inserted: judged against the simulation's *true* hole, never against a planned depth.

A trajectory's goal depth is planned with the nominal robot model, so on the true robot it lands a few
tenths of a millimetre to millimetres above or below where the demonstration ended; a criterion relative to
the demonstrated depth (the earlier 90 % of it) failed pegs that were in the hole at their commanded depth.
The criterion here uses only the true hole (rim centre, axis, bottom) and the peg tip's true position:

* **inside**: the tip within the cell's radial clearance of the hole's axis plus a polygon allowance —
  :data:`LATERAL_TOL_M` in the thesis's cell: 0.9 mm plus 0.05 mm for the simulated hole's 24-sided polygon
  (its free radius reaches 6.05 mm at the corners); in a hole of another diameter (``--hole-diameter``,
  :func:`dmpctl.pegs.round_cell`) its own radial clearance plus 0.05 mm scaled with it (5.6 % of the
  clearance: the polygon is built within 5 %);
* **engaged**: the tip at least :data:`MIN_DEPTH_M` below the rim — past the 1 mm chamfer by
  :data:`ENGAGEMENT_M` = 10 mm, one peg diameter in the bore. A peg held up on the surface or the chamfer ends
  within 1 mm of the rim; a peg that can still jam or wedge is engaged by less than μ·D ≈ 3 mm (friction 0.3,
  Ø 10.2 mm; Whitney 1982); one that went 10 mm down a 0.9 mm-clearance bore is in.
* **seated** (reported, not required): the tip within :data:`SEATED_TOL_M` of the bottom of the blind hole,
  where the simulated teacher ends every demonstration.

An episode that a safety stop ended (force guard, protective stop, a limit) is a failure whatever the depth:
see :func:`dmpctl.stages.execute.classify`.
"""

from __future__ import annotations

from dmpctl import pegs, scenario
from dmpctl.pegs import Peg

#: Radial clearance between peg and hole [m] (0.9 mm in the thesis's set-up).
CLEARANCE = (scenario.HOLE_DIAMETER - scenario.PEG_DIAMETER) / 2
#: Largest distance of an inserted tip from the hole's axis [m]: clearance + the polygon's tolerance.
LATERAL_TOL_M = CLEARANCE + 0.05e-3
#: How far past the chamfer an inserted peg's tip must be [m]: one peg diameter, rounded.
ENGAGEMENT_M = 0.010
#: Depth below the rim an inserted tip must reach [m].
MIN_DEPTH_M = scenario.HOLE_CHAMFER + ENGAGEMENT_M
#: How close to the bottom a seated tip is [m] (contact penetration is < 0.05 mm; the rest is margin).
SEATED_TOL_M = 0.3e-3
#: Depth of the bottom of the blind hole below its rim [m]: where the simulated teacher seats the peg.
SEAT_DEPTH_M = scenario.HOLE_DEPTH

MISSED = "missed"
SHALLOW = "shallow"
INSERTED = "inserted"


def lateral_tol(peg: str | Peg | None = None) -> float:
    """Largest distance of an inserted tip from the axis [m]: :data:`LATERAL_TOL_M` for the round peg in the
    thesis's hole, the cell's own (:attr:`dmpctl.pegs.Peg.lateral_tol_m`) in a hole of another diameter
    (``peg`` a :func:`dmpctl.pegs.round_cell`); for the square one the corner of its bore's clearance square,
    √2 × 0.4 mm, + 0.05 mm (:mod:`dmpctl.pegs`: a square peg pushed into a corner is in the hole 0.57 mm off
    the axis)."""
    p = pegs.peg(peg)
    return LATERAL_TOL_M if p is pegs.ROUND else p.lateral_tol_m


def min_depth(peg: str | Peg | None = None) -> float:
    """Depth below the rim an inserted tip must reach [m]: past the hole's chamfer by :data:`ENGAGEMENT_M`
    (for the square peg too: 10 mm is its side)."""
    return MIN_DEPTH_M if pegs.peg(peg).name == "round" else pegs.peg(peg).chamfer_m + ENGAGEMENT_M


def judge(depth: float, lateral: float, peg: str | Peg | None = None) -> str:
    """``"inserted"``, ``"missed"`` (outside the hole) or ``"shallow"`` (inside, not engaged) for a tip
    ``depth`` [m] below the true rim and ``lateral`` [m] from the true axis (``peg``: None = round; a
    :class:`~dmpctl.pegs.Peg` of :func:`dmpctl.pegs.round_cell`: the round peg in that cell's hole)."""
    if not lateral <= lateral_tol(peg):  # NaN counts as outside
        return MISSED
    if not depth >= min_depth(peg):
        return SHALLOW
    return INSERTED


def seated(depth: float, lateral: float, peg: str | Peg | None = None) -> bool:
    """True if the tip rests on the bottom of the hole (inside, within SEATED_TOL_M of the bottom)."""
    return bool(lateral <= lateral_tol(peg) and depth >= SEAT_DEPTH_M - SEATED_TOL_M)


def criteria(peg: str | Peg | None = None) -> dict[str, float]:
    """The numbers of the criterion, as execution logs record them."""
    return {
        "min_depth_m": min_depth(peg),
        "max_lateral_m": lateral_tol(peg),
        "seated_depth_m": SEAT_DEPTH_M - SEATED_TOL_M,
        "demonstrated_depth_m": SEAT_DEPTH_M,
    }
